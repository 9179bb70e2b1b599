"""``python -m benchmarks`` runs end to end at the tiny size and writes the table (no timing checks)."""

import csv
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import numpy_reference as ref
from benchmarks import problems
from benchmarks.table import COLUMNS

ROOT = Path(__file__).resolve().parents[1]


def python_m(*args: str, **env: str) -> subprocess.CompletedProcess:
    """``python -m ARGS`` as users start it: its own JAX runtime, one CPU device; ``env`` added."""
    return subprocess.run(
        [sys.executable, "-m", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        env={"JAX_PLATFORMS": "cpu", "PATH": "", "PYTHONPATH": str(ROOT), **env},
    )


@pytest.mark.slow
def test_entry_point_tiny_writes_every_workload(tmp_path):
    out = tmp_path / "bench.csv"
    proc = python_m("benchmarks", "--size", "tiny", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "load average" in proc.stdout and "wall_s" in proc.stdout
    with open(out) as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert tuple(reader.fieldnames) == COLUMNS
    kinds = {(r["workload"], r["variant"]) for r in rows}
    assert {
        ("inference", "b_weighted"),
        ("km", "type_reduction"),
        ("km", "model"),
        ("lstsq", "local"),
        ("lstsq", "global"),
        ("sweep", "lkv_paper"),
        ("sweep", "it2pfmbl"),
        ("sweep", "all models"),
        ("fit", "default"),
        ("fit", "fixed penalty"),
        ("fit", "gradient"),
        ("fit", "select K=5"),
        ("compile", "ts"),
    } <= kinds
    workloads = {"inference", "km", "lstsq", "epoch", "hybrid", "sweep", "sim", "fit", "compile"}
    assert {r["workload"] for r in rows} == workloads
    for r in rows:
        peer = r["variant"] == "anfis-toolbox"  # NumPy, nothing compiled
        assert r["backend"] == ("numpy" if peer else "cpu") and not r["note"].startswith("skipped")
        assert float(r["wall_s"]) > 0 and float(r["throughput"]) > 0 and (peer or float(r["compile_s"]) >= 0)
    # JAX (float32) computes the same model as the float64 references
    assert all(float(r["max_err"]) < 1e-4 for r in rows if r["max_err"])
    # the fits learn the function, even at 20 epochs; the selection row says what it is compared with
    fits = {r["variant"]: r for r in rows if r["workload"] == "fit"}
    assert all(int(r["epochs"]) >= 1 and 0 < float(r["test_nrmse"]) < 0.5 for r in fits.values())
    assert float(fits["default"]["ratio"]) > 0 and float(fits["select K=5"]["ratio"]) > 0
    assert float(fits["fixed penalty"]["ratio"]) > 0
    assert fits["select K=5"]["target"] == "<=5x one fit" and "selection alone" in fits["select K=5"]["note"]


def test_hybrid_peer_starts_from_anfis_toolboxs_own_model():
    from benchmarks import anfis_peer

    peer, ours = anfis_peer.hybrid({"hybrid": [(500, 3)], "runs": 1, "budget_s": 1.0})
    assert (peer["variant"], ours["variant"]) == ("anfis-toolbox", "fuzzyjax")
    # the same 16-rule grid and the same LS: the same error before the first premise step
    assert abs(ours["start_rmse"] / peer["start_rmse"] - 1) < 1e-3, (ours["start_rmse"], peer["start_rmse"])
    assert ours["train_rmse"] < ours["start_rmse"] and ours["ratio"] == peer["wall_s"] / ours["wall_s"]


def test_only_rejects_unknown_workload():
    proc = python_m("benchmarks", "--only", "inference,nope")
    assert proc.returncode == 2 and "nope" in proc.stderr


def test_profile_finds_the_dominant_op(tmp_path):
    """A traced program with one big matmul and a small add: the matmul tops the table."""
    import jax
    import jax.numpy as jnp

    from benchmarks import profile

    a = jnp.ones((1024, 1024))
    f = jax.jit(lambda a: (a @ a @ a @ a).sum() + 1.0)
    f(a).block_until_ready()
    with profile.trace(tmp_path):
        for _ in range(3):
            f(a).block_until_ready()
    rows = profile.hottest(tmp_path, top=3)
    assert rows and all(ms > 0 and n >= 1 for _, _, ms, n in rows)
    # XLA:GPU runs the program as one CUDA graph, named command_buffer in the trace
    assert rows[0][1].startswith("dot") or "fusion" in rows[0][1] or rows[0][1].startswith("command_buffer")
    assert "hlo_module" in profile.format_hottest(rows)
    with pytest.raises(FileNotFoundError, match="--profile"):
        profile.hottest(tmp_path / "empty")


def test_pyit2fls_tsk_agrees_with_fuzzyjax_km(x64):
    """pyit2fls' IT2 TSK with KM type reduction, built from the same memberships, rules and
    consequents, gives fuzzyjax's ``type_reduction="km"`` output and KM interval (float64)."""
    pytest.importorskip("pyit2fls")
    import dataclasses

    import fuzzyjax
    from benchmarks import pyit2fls_reference as pyref
    from fuzzyjax.type_reduction import karnik_mendel

    z, u, _ = problems.spring_damper(300)
    z, u = np.asarray(z, np.float64), np.asarray(u, np.float64)
    params = dataclasses.replace(problems.random_params(z, u, 5, 2), type_reduction="km")
    p = ref.params_to_numpy(params)
    got = pyref.tsk_predict(pyref.tsk_system(p), pyref.tsk_inputs(p, z[:40], u[:40]))
    want = np.asarray(fuzzyjax.predict(params, z[:40], u[:40]))
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())

    lo, hi, y = (a.astype(np.float64) for a in problems.random_intervals(200, 7))
    y_l, y_r = karnik_mendel(lo, hi, y)
    np.testing.assert_allclose(pyref.km_intervals(lo, hi, y), np.stack([y_l, y_r], 1), rtol=1e-12, atol=1e-12)


def test_programs_times_each_program_as_jax_logs_it(tmp_path):
    out = tmp_path / "programs.csv"
    # JAX's own log of each XLA compilation is the reference for the per-program seconds
    command = ["simulate", "configs/pressing_small.yaml", "--out", str(tmp_path / "d.npz")]
    proc = python_m(
        "benchmarks.programs", "--csv", str(out), "--", *command, JAX_LOG_COMPILES="1", FUZZYJAX_COMPILATION_CACHE="off"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    logged = {}
    for name, seconds in re.findall(r"Finished XLA compilation of (\S+) in ([0-9.e-]+) sec", proc.stderr):
        key = name.removeprefix("jit(").removesuffix(")")
        logged[key] = logged.get(key, 0.0) + float(seconds)
    with open(out) as f:
        rows = {r["program"]: r for r in csv.DictReader(f)}
    compiled = {name: float(r["compile_s"]) for name, r in rows.items() if int(r["builds"])}
    assert compiled.keys() == logged.keys()
    for name, seconds in logged.items():
        assert compiled[name] == pytest.approx(seconds, abs=2e-3), name
    line = re.search(r"; ([0-9.]+) s of the process's ([0-9.]+) s", proc.stderr)
    assert line, proc.stderr[-2000:]
    built, wall = map(float, line.groups())
    assert built == pytest.approx(sum(float(r["total_s"]) for r in rows.values()), abs=0.1) and built < wall


def test_programs_needs_the_separator():
    proc = python_m("benchmarks.programs", "simulate")
    assert proc.returncode == 2 and "usage" in proc.stderr


def test_a_cpu_fit_is_bit_equal_from_one_process_to_the_next():
    def run():
        proc = python_m("benchmarks.repeat_fit", "pfmb")
        assert proc.returncode == 0, proc.stderr[-3000:]
        return re.search(r"pfmb: cpu params sha256 ([0-9a-f]{16})", proc.stdout)

    first, second = run(), run()
    assert first and second
    assert first.group(1) == second.group(1)
