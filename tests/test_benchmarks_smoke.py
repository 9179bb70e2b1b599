"""The benchmark script's entry point runs end to end (``--quick``), so it cannot rot unnoticed."""

import csv

from benchmarks import bench_model


def test_bench_model_quick_runs_and_writes_csv(tmp_path, capsys):
    path = tmp_path / "bench.csv"
    rows = bench_model.main(["--quick", "--csv", str(path)])
    out = capsys.readouterr().out
    assert "backend" in out and "fit (default FitConfig" in out
    assert {r["task"] for r in rows} == {"predict", "interval", "fit"}
    # JAX (float32) and the float64 NumPy reference compute the same model
    assert all(r["max_err"] < 1e-4 for r in rows if r["task"] != "fit")
    with open(path) as f:
        assert len(list(csv.DictReader(f))) == len(rows)
