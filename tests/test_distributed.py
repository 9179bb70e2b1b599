"""``fuzzyjax sweep --distributed`` in two local processes on the CPU (gloo collectives) against the
same sweep in one process: the same points, the same per-trial errors, one set of files."""

import csv
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = {
    "data": {"simulate": "configs/pressing_small.yaml", "seed": 0},
    "sweep": {
        "fractions": [0.34, 0.5],
        "seeds": 2,
        "models": ["lkv_paper", "kv"],
        "batch_size": 1,
        "select": {"folds": 2, "degrees": [0], "ridges": [1.0e-3, 1.0e-1], "val_trials": 0.0},
    },
    "fit": {"clustering": {"n_rules": 3}},
}
# one CPU device per process, so that the two-process mesh has one device on each
ENV = {**os.environ, "JAX_PLATFORMS": "cpu", "FUZZYJAX_COMPILATION_CACHE": "off", "PYTHONPATH": str(ROOT)}
ENV.pop("XLA_FLAGS", None)


def _sweep(config: Path, *args: str, before: str = "") -> subprocess.Popen:
    """``fuzzyjax sweep config *args`` as the program, with the Python statements ``before`` run first."""
    steps = ["import sys", "sys.argv = ['fuzzyjax', *sys.argv[1:]]", before, "from fuzzyjax.cli import main"]
    code = "; ".join(filter(None, [*steps, "sys.exit(main())"]))
    return subprocess.Popen(
        [sys.executable, "-c", code, "sweep", str(config), *args],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _wait(*procs: subprocess.Popen) -> list[str]:
    logs = [p.communicate(timeout=600)[0] for p in procs]
    for p, log in zip(procs, logs):
        assert p.returncode == 0, log[-3000:]
    return logs


def _csv(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_give_the_single_process_sweep(tmp_path):
    data = tmp_path / "small.npz"
    paths = {}
    for name in ("ref", "dist"):
        config = {**CONFIG, "data": {**CONFIG["data"], "path": str(data)}}
        config["sweep"] = {**CONFIG["sweep"], "output": str(tmp_path / name)}
        paths[name] = tmp_path / f"{name}.yaml"
        paths[name].write_text(yaml.safe_dump(config))
    # an interrupted earlier try of the distributed run, with lkv_paper finished (its partial/ kept)
    keep = "from fuzzyjax.partial import Partial; Partial.clear = lambda self: None"
    _wait(
        _sweep(
            paths["ref"], "--set", "sweep.models=[lkv_paper]", "--set", f"sweep.output={tmp_path / 'dist'}", before=keep
        )
    )
    assert (tmp_path / "dist" / "partial" / "lkv_paper.npz").exists()
    port = _free_port()
    ranks = [
        _sweep(
            paths["dist"],
            "--distributed",
            "--coordinator",
            f"localhost:{port}",
            "--num-processes",
            "2",
            "--process-id",
            str(i),
        )
        for i in range(2)
    ]
    ref = _sweep(paths["ref"])
    logs = _wait(*ranks, ref)
    # every process reused process 0's finished model and ran the other one over both devices
    for log in logs[:2]:
        assert "lkv_paper: results of an interrupted try reused" in log and "kv: 4 fits" in log, log[-2000:]
    assert not (tmp_path / "dist" / "partial").exists()
    for table in ("points.csv", "trials.csv"):
        got, want = _csv(tmp_path / "dist" / table), _csv(tmp_path / "ref" / table)
        assert len(got) == len(want) > 0
        for g, w in zip(got, want):
            assert g.keys() == w.keys()
            for k in g:
                try:
                    np.testing.assert_allclose(float(g[k]), float(w[k]), rtol=1e-5, err_msg=f"{table} {k}")
                except ValueError:
                    assert g[k] == w[k], (table, k)


def test_distributed_options_are_checked_before_any_work(tmp_path, capsys):
    from fuzzyjax import cli

    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump({**CONFIG, "sweep": {**CONFIG["sweep"], "output": str(tmp_path / "out")}}))
    assert cli.main(["sweep", str(config), "--coordinator", "localhost:1"]) == 2
    assert "--coordinator, --num-processes and --process-id: only with --distributed" in capsys.readouterr().err
    two = ["--coordinator", "localhost:1", "--num-processes", "2"]
    assert cli.main(["sweep", str(config), "--distributed", *two]) == 2
    assert "give --coordinator, --num-processes and --process-id together (missing --process-id)" in (
        capsys.readouterr().err
    )
    args = ["--coordinator", "localhost:1", "--num-processes", "2", "--process-id", "2"]
    assert cli.main(["sweep", str(config), "--distributed", *args]) == 2
    assert "--process-id: must be in 0..1, got 2" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
