"""Fault injection: ``fuzzyjax train`` SIGKILLed at seeded moments (in the start-up, in a piece,
in and around checkpoint saves, in the model save), then continued with ``--resume RUN_DIR``
until it finishes, must end with the model and metrics of an uninterrupted run, bit for bit."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_cli import write_config
from test_runner import assert_same_tree

from fuzzyjax import cli
from fuzzyjax.checkpoint import latest_step, load_model

pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")

DRIVER = Path(__file__).with_name("kill_train.py")
EPOCHS, EVERY = 6, 2  # three checkpoint saves, then the model


def kill_points(seed: int = 0) -> list[tuple[str, float]]:
    """Twelve (when, delay) of tests/kill_train.py, seeded: after the start (imports, data, LS start),
    in the piece after a checkpoint, inside checkpoint saves and inside the model save (the saves
    take some tens of ms here, so delays of a few ms land mid-save)."""
    rng = np.random.default_rng(seed)
    after_start = [("start", float(d)) for d in rng.uniform(1.5, 5.0, 3)]
    in_pieces = [(f"after:{n}", float(d)) for n, d in zip((1, 2), rng.uniform(0.0, 0.01, 2))]
    in_saves = [(f"save:{n}", float(d)) for n, d in zip((1, 2, 2, 3), rng.uniform(0.0, 0.03, 4))]
    in_model = [("model", float(d)) for d in rng.uniform(0.0, 0.03, 3)]
    return after_start + in_pieces + in_saves + in_model


def _env(cache: Path) -> dict:
    """The subprocesses' environment: the program's persistent compilation cache in ``cache``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    return dict(env, FUZZYJAX_COMPILATION_CACHE=str(cache))


def _train_args(config: Path, run: Path) -> list[str]:
    """What a user types next: resume when a checkpoint is there, else start again."""
    return ["--resume", str(run)] if latest_step(run / "checkpoints") is not None else [str(config)]


def _finished(run: Path) -> bool:
    return (run / "metrics.json").is_file()


def _config(tmp: Path, data_path: Path, run: Path) -> Path:
    """tests/test_cli.py's tiny run with more pieces, written to ``run``."""
    raw = yaml.safe_load(write_config(tmp, data_path).read_text())
    raw["fit"]["finetune"]["epochs"], raw["checkpoint"]["every"], raw["output"] = EPOCHS, EVERY, str(run)
    path = tmp / f"{run.name}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """The subprocesses' persistent compilation cache: each one after the first skips compiling."""
    return tmp_path_factory.mktemp("jax-cache")


@pytest.fixture(scope="module")
def reference(data_path, tmp_path_factory):
    """The uninterrupted run's folder."""
    tmp = tmp_path_factory.mktemp("faults")
    assert cli.main(["train", str(_config(tmp, data_path, tmp / "reference"))]) == 0
    return tmp / "reference"


# the default run kills inside a checkpoint save and inside the model save (the moments a torn
# write can happen); all twelve (after the start and after a piece as well) run with -m slow
FIRST = (5, 9)
FIRST_AND_REST = [
    pytest.param(FIRST, id="in-the-saves"),
    pytest.param(tuple(i for i in range(12) if i not in FIRST), id="the-rest", marks=pytest.mark.slow),
]


# On an H200 one of 27 centres of a resumed run ended 1 ulp from the uninterrupted one's: XLA:GPU
# does not promise bit-identical results across processes (autotuned kernels, atomic reductions)
@pytest.mark.cpu_only("bit-identical results across processes are XLA:CPU's")
@pytest.mark.timeout(600)
@pytest.mark.parametrize("chosen", FIRST_AND_REST)
def test_sigkill_at_any_moment_then_resume_ends_bit_identical(reference, cache, data_path, tmp_path, capsys, chosen):
    survived, points = 0, [kill_points()[i] for i in chosen]
    for i, (when, delay) in zip(chosen, points):
        run = tmp_path / f"run{i}"
        config = _config(tmp_path, data_path, run)
        argv = [sys.executable, str(DRIVER), when, str(delay), "--", str(config)]
        done = subprocess.run(argv, env=_env(cache), capture_output=True, text=True, timeout=300)
        assert done.returncode in (0, -9), done.stderr
        assert "Traceback" not in done.stderr, done.stderr
        survived += done.returncode == -9
        while not _finished(run):
            assert cli.main(["train", *_train_args(config, run)]) == 0, capsys.readouterr().err
        err = capsys.readouterr().err
        assert "Traceback" not in err, err
        assert_same_tree(load_model(run / "model")[0], load_model(reference / "model")[0])
        assert json.loads((run / "metrics.json").read_text()) == json.loads((reference / "metrics.json").read_text())
    assert survived >= len(points) - 1, f"only {survived} of {len(points)} runs were killed before finishing"
    assert len(list(cache.iterdir())) > 50  # the program cached what it compiled (fuzzyjax.cli.compile_cache)


def _handler_installed(pid: int) -> bool:
    """Whether process ``pid`` holds the wakeup pipe of :func:`fuzzyjax.cli.interrupt.exit_on_interrupt`
    (its two ends beside the stderr pipe). Before that, Python is still importing, and a SIGINT there
    is an ordinary ``KeyboardInterrupt``. Without ``/proc``: ``True``."""
    fds = Path(f"/proc/{pid}/fd")
    if not fds.is_dir():
        return True
    try:
        links = [os.readlink(fd) for fd in fds.iterdir()]
    except OSError:  # an fd closed while listing
        return False
    return sum(link.startswith("pipe:") for link in links) >= 3


def _interrupt_when(argv: list[str], ready: Path | None, delay: float, cache: Path) -> tuple[int, str, float]:
    """Start ``fuzzyjax`` ``argv``, send SIGINT ``delay`` s after the path ``ready`` appears (``None``:
    after the program installed its Ctrl-C handler), and return (exit code, stderr, seconds from the
    signal to the exit)."""
    env = _env(cache)
    cmd = [sys.executable, "-m", "fuzzyjax.cli", *argv]
    # stderr its only pipe, so that the handler's two are told apart
    proc = subprocess.Popen(
        cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    while not (_handler_installed(proc.pid) if ready is None else ready.exists()):
        assert proc.poll() is None and time.monotonic() < deadline, "the program ended before it got there"
        time.sleep(0.05)
    time.sleep(delay)
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err, time.perf_counter() - sent


def test_ctrl_c_inside_a_long_computation_ends_the_program_at_once(cache, data_path, tmp_path):
    """SIGINT while XLA compiles the simulator (Python's own handler would wait for it to finish),
    and in the middle of a training run, which then says how to resume it."""
    out = tmp_path / "data.npz"
    simulate = ["simulate", str(Path(__file__).parents[1] / "configs/pressing_small.yaml"), "--out", str(out)]
    code, err, seconds = _interrupt_when(simulate, None, 6.0, cache)
    assert (code, err.strip().splitlines()[-1]) == (130, "fuzzyjax simulate: interrupted"), err
    assert seconds < 3 and "Traceback" not in err and not out.exists()
    run = tmp_path / "run"
    raw = yaml.safe_load(_config(tmp_path, data_path, run).read_text())
    raw["fit"]["finetune"]["epochs"] = 100_000  # still running when the signal comes
    config = tmp_path / "long.yaml"
    config.write_text(yaml.safe_dump(raw))
    code, err, seconds = _interrupt_when(["train", str(config)], run / "checkpoints" / str(EVERY), 0.5, cache)
    assert code == 130 and seconds < 3 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1].endswith(f"continue with: fuzzyjax train --resume {run}"), err
    assert latest_step(run / "checkpoints") is not None
