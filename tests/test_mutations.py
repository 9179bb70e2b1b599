"""Property-based mutations (hypothesis) of a valid run config and of a valid trials file, fed to
``fuzzyjax train``: every outcome is exit 0 with finite metrics, or exit 2 with one error line
(naming the data file, for a damaged one) and no traceback."""

import contextlib
import io
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_cli import write_config

from fuzzyjax import cli

pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning", "ignore::UserWarning")

SETTINGS = settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

# leaves whose valid values set the run's cost: mutated only within a small range, never deleted
COSTLY = {
    "fit.finetune.epochs",
    "fit.finetune.steps_per_epoch",
    "fit.finetune.batch_size",
    "fit.clustering.n_rules",
    "checkpoint.every",
}
# deleting these would fall back to the paper-size data set (simulated) or a folder outside the test's
KEPT = {"data.path", "data.simulate", "output"}

ANY = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.lists(st.integers(-3, 3), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=1),
)
SMALL = st.one_of(st.integers(-3, 12), st.floats(-3, 12), st.none(), st.text(max_size=3))


def _leaves(tree: dict, prefix: str = "") -> list[str]:
    out = []
    for key, value in tree.items():
        path = f"{prefix}{key}"
        out += _leaves(value, path + ".") if isinstance(value, dict) else [path]
    return out


def _set(tree: dict, path: str, value) -> None:
    *parents, leaf = path.split(".")
    for p in parents:
        if not isinstance(tree.get(p), dict):
            tree[p] = {}
        tree = tree[p]
    tree[leaf] = value


def _delete(tree: dict, path: str) -> None:
    *parents, leaf = path.split(".")
    for p in parents:
        tree = tree[p]
    del tree[leaf]


def _run_train(config: Path) -> tuple[int, str, Path]:
    """``fuzzyjax train config`` in a fresh folder: (exit code, stderr, output folder)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["train", str(config)])
    return code, err.getvalue(), Path(yaml.safe_load(config.read_text())["output"])


def _assert_clean(code: int, err: str, run: Path, named: str | None = None) -> None:
    assert code in (0, 2), (code, err)
    assert "Traceback" not in err, err
    if code == 2:
        last = err.strip().splitlines()[-1]
        assert last.startswith("fuzzyjax train: error: "), err
        assert named is None or named in last, last
    else:
        metrics = json.loads((run / "metrics.json").read_text())
        assert all(math.isfinite(v) for scope in metrics.values() for k, v in scope.items() if k != "n_test"), metrics


@pytest.fixture(scope="module")
def base(data_path, tmp_path_factory):
    """tests/test_cli.py's tiny run config, as a dict with absolute paths."""
    raw = yaml.safe_load(write_config(tmp_path_factory.mktemp("mutations"), data_path).read_text())
    raw["data"]["simulate"] = str(Path(raw["data"]["simulate"]).resolve())
    return raw


# a leaf of the config (by index), set to any value or deleted; or a key of the defaults (absent from
# the base config) or an unknown one, set
CONFIG_MUTATIONS = st.lists(
    st.one_of(
        st.tuples(st.just("leaf"), st.integers(0, 10**6), ANY),
        st.tuples(st.just("delete"), st.integers(0, 10**6), st.none()),
        st.tuples(
            st.just("set"),
            st.sampled_from(
                [
                    "fit.model.degree",
                    "fit.finetune.learning_rate",
                    "fit.lstsq.mode",
                    "calibration.coverage",
                    "calibration",
                    "data.premise",
                    "fit.model.membership",
                    "unknown.key",
                ]
            ),
            ANY,
        ),
    ),
    min_size=1,
    max_size=3,
)


@pytest.mark.slow
@settings(SETTINGS, max_examples=30)  # about half of them train (3 s each)
@given(mutations=CONFIG_MUTATIONS)
def test_mutated_configs_run_or_fail_in_one_line(base, mutations):
    raw = json.loads(json.dumps(base))
    leaves = _leaves(raw)
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        raw["output"] = str(Path(tmp) / "run")
        for kind, where, value in mutations:
            leaves = _leaves(raw) or leaves
            if kind == "set":
                _set(raw, where, value)
                continue
            path = leaves[where % len(leaves)]
            if kind == "delete" and path not in COSTLY | KEPT:
                _delete(raw, path)
            elif kind == "leaf" and path not in KEPT:
                _set(raw, path, value if path not in COSTLY else _small(value))
        config = Path(tmp) / "mutated.yaml"
        config.write_text(yaml.safe_dump(raw))
        _assert_clean(*_run_train(config))


def _small(value):
    """A costly leaf's mutation: kept small when it is a number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return value
    return value % 13 - 3


DATA_MUTATIONS = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("flip"), st.floats(0, 1)),
    st.tuples(
        st.just("value"),
        st.sampled_from(["x", "v", "force", "contact_force"]),
        st.sampled_from([np.nan, np.inf, -np.inf, 1e30, 0.0]),
    ),
    st.tuples(
        st.just("shape"),
        st.sampled_from(["x", "v", "force", "depth_level", "dt"]),
        st.sampled_from(["drop", "empty", "one", "scalar"]),
    ),
    st.tuples(
        st.just("dtype"),
        st.sampled_from(["x", "force", "depth_level", "dt"]),
        st.sampled_from(["bool", "str", "float", "int"]),
    ),
    st.tuples(
        st.just("key"),
        st.sampled_from(["x", "force", "depth_level", "metadata", "extra"]),
        st.sampled_from(["delete", "add"]),
    ),
    # (metadata naming a simulation config would make a mismatching file be simulated again: minutes)
    st.tuples(st.just("metadata"), st.sampled_from(["{", "[]", '"text"', '{"seed": 1}'])),
    st.tuples(st.just("levels"), st.sampled_from([-1, 3, 7])),
)


def _mutate_arrays(arrays: dict, mutation) -> dict:
    kind, *how = mutation
    if kind == "value":
        name, value = how
        arrays[name] = arrays[name].copy()
        arrays[name][0, len(arrays[name][0]) // 2, 2] = value
    elif kind == "shape":
        name, change = how
        a = arrays[name]
        if change == "drop":
            arrays[name] = a[..., 0] if a.ndim else a[None]
        elif change == "scalar":
            arrays[name] = np.asarray(a.flat[0])
        else:  # a scalar (dt) keeps its shape: indexing it is no mutation
            arrays[name] = a if not a.ndim else a[: 0 if change == "empty" else 1]
    elif kind == "dtype":
        name, dtype = how
        arrays[name] = arrays[name].astype({"bool": bool, "str": str, "float": np.float32, "int": np.int64}[dtype])
    elif kind == "key":
        name, change = how
        if change == "delete":
            del arrays[name]
        else:
            arrays[f"{name}_more"] = np.zeros(3)
    elif kind == "metadata":
        arrays["metadata"] = np.asarray(how[0])
    elif kind == "levels":
        arrays["depth_level"] = arrays["depth_level"].copy()
        arrays["depth_level"][0] = how[0]
    return arrays


@SETTINGS
@given(mutation=DATA_MUTATIONS)
def test_mutated_data_files_train_or_fail_in_one_line_naming_the_file(base, data_path, mutation):
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "mutated.npz"
        if mutation[0] in ("truncate", "flip"):
            raw = bytearray(data_path.read_bytes())
            at = int(mutation[1] * (len(raw) - 1))
            if mutation[0] == "truncate":
                del raw[at:]
            else:
                raw[at] ^= 0xFF
            data.write_bytes(bytes(raw))
        else:
            with np.load(data_path) as f:
                arrays = _mutate_arrays({k: f[k] for k in f.files}, mutation)
            with open(data, "wb") as out:
                np.savez(out, **arrays)
        raw_config = json.loads(json.dumps(base))
        raw_config["data"]["path"], raw_config["output"] = str(data), str(Path(tmp) / "run")
        config = Path(tmp) / "run.yaml"
        config.write_text(yaml.safe_dump(raw_config))
        _assert_clean(*_run_train(config), named=str(data))
