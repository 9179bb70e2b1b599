"""Fault injection into saved checkpoints and models: every damage is found on restore, or cannot
change a value (and the restore is exact); resuming steps back over corrupt steps.

Each file of a saved step and of a saved model gets bytes flipped (seeded positions and values),
one copy per flip, each in a folder of its own: tensorstore caches what it read by path, so a
damaged copy at a path read before could be served from that cache.
"""

import dataclasses
import json
import logging
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

import fuzzyjax
from fuzzyjax import ClusteringConfig, FinetuneConfig, FitConfig
from fuzzyjax.checkpoint import (
    CheckpointError,
    CorruptCheckpointError,
    latest_step,
    load_model,
    restore_train_state,
    resume_train_state,
    save_model,
    save_train_state,
)
from fuzzyjax.cli.main import main
from fuzzyjax.train import Batch, init_state, run_epochs

# a failed read of damaged files can leave tensorstore callbacks that report "Event loop is
# closed" after the read has failed cleanly (see tests/test_checkpoint.py)
pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")

CFG = FinetuneConfig(method="gradient", epochs=6, batch_size=32, patience=1000)
RUN_CONFIG = {"finetune": {"method": "gradient", "epochs": 6}, "seed": 3}
FLIPS = 2  # seeded flips per file
FLIP_BYTES = 32


@pytest.fixture(scope="module")
def problem():
    rng = np.random.default_rng(0)
    x = rng.uniform(-2, 2, (96, 2)).astype(np.float32)
    y = (np.sin(x[:, :1]) * np.cos(x[:, 1:])).astype(np.float32)
    config = FitConfig(clustering=ClusteringConfig(n_rules=3), finetune=FinetuneConfig(epochs=0))
    params = fuzzyjax.fit(x, y, config=config, key=0)
    val = (np.arange(96) >= 72).astype(np.float32)
    batch = Batch(jnp.asarray(x), jnp.ones((96, 1)), jnp.asarray(y), jnp.asarray(1 - val), jnp.asarray(val))
    start = init_state(params, batch, jax.random.key(3), CFG)
    return params, start, run_epochs(start, batch, 2, CFG)


def raw(leaf):
    return jax.random.key_data(leaf) if jnp.issubdtype(leaf.dtype, jax.dtypes.prng_key) else leaf


def same(a, b) -> bool:
    """Equal pytrees, leaf by leaf and bit for bit (NaN where NaN: the unrun loss history)."""
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    return jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b) and all(
        x.dtype == y.dtype and np.array_equal(np.asarray(raw(x)), np.asarray(raw(y)), equal_nan=True)
        for x, y in zip(la, lb)
    )


def flip(path: Path, seed: int) -> None:
    """XOR ``FLIP_BYTES`` consecutive bytes at a seeded position with seeded nonzero values."""
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(seed)
    at = int(rng.integers(0, max(1, len(data) - FLIP_BYTES)))
    for i in range(at, min(len(data), at + FLIP_BYTES)):
        data[i] ^= int(rng.integers(1, 256))
    path.write_bytes(bytes(data))


# What a flip must give, by file. Found, every time: the array data (orbax's OCDBT manifest and
# the b-tree nodes under d/) and the JSON items this module writes and checksums. Found or
# harmless: orbax's own JSON metadata (_METADATA, array_metadatas/), found when it no longer
# parses or no longer matches, else unable to change a value. Exact: the files a restore never
# reads back: commit markers, _CHECKPOINT_METADATA (timestamps, item handler names), _sharding
# (the restore gives the shardings) and the per-process OCDBT copy that the top-level database
# was merged from.


def category(rel: str) -> str:
    """What a flip in the file ``rel`` (relative to the step or model folder) must give."""
    parts = rel.split("/")
    if "ocdbt.process_0" in parts or parts[-1] in ("commit_success.txt", "_CHECKPOINT_METADATA", "_sharding"):
        return "exact"
    if parts[-1] in ("manifest.ocdbt", "config.json", "layout.json", "checksums.json") or parts[-2:-1] == ["d"]:
        return "detected"
    return "either"  # orbax's JSON metadata: _METADATA, array_metadatas/


def outcome(load, ref) -> str:
    try:
        got = load()
    except CorruptCheckpointError as err:
        assert "\n" not in str(err)
        return "detected"
    return "exact" if same(got, ref) else "CHANGED SILENTLY"


def run_flips(folder: Path, copy_root: Path, tmp_path: Path, load, ref) -> dict[str, list[str]]:
    """``{file: [outcome per flip]}`` for every file under ``folder`` (``copy_root`` is copied whole)."""
    results = {}
    for f in sorted(p for p in folder.rglob("*") if p.is_file()):
        rel = f.relative_to(folder).as_posix()
        results[rel] = []
        for seed in range(FLIPS):
            copy = tmp_path / f"copy{len(results)}-{seed}"
            shutil.copytree(copy_root, copy)
            target = copy / folder.relative_to(copy_root) / rel
            flip(target, seed)
            results[rel].append(outcome(lambda: load(copy), ref))
    return results


def check(results: dict[str, list[str]]) -> None:
    assert results
    for rel, outs in results.items():
        want = category(rel)
        allowed = {"detected", "exact"} if want == "either" else {want}
        assert set(outs) <= allowed, f"{rel}: {outs}, expected {sorted(allowed)}"


def test_every_flip_in_a_step_folder_is_detected_or_harmless(problem, tmp_path):
    _, start, state = problem
    save_train_state(tmp_path / "saved", state, RUN_CONFIG)
    step = tmp_path / "saved" / str(int(state.step))
    results = run_flips(step, tmp_path / "saved", tmp_path, lambda c: restore_train_state(c, like=start), state)
    check(results)
    # every kind of file is there: the data files, and the files that cannot change a value
    assert {category(r) for r in results} == {"detected", "exact", "either"}


@pytest.mark.slow  # the step folder's flips above cover the same files and checks
def test_every_flip_in_a_model_folder_is_detected_or_harmless(problem, tmp_path):
    params, _, _ = problem
    save_model(tmp_path / "model", params, RUN_CONFIG)
    results = run_flips(tmp_path / "model", tmp_path / "model", tmp_path, lambda c: load_model(c)[0], params)
    check(results)
    assert any(r.startswith("params/d/") for r in results)


def _transplant_state(tmp_path: Path, into: Path, state, config=RUN_CONFIG) -> None:
    """Replace the arrays of the step folder ``into`` by those of ``state``, saved elsewhere at the same
    step: a damage orbax reads without complaint (valid files, other values)."""
    other = tmp_path / "other"
    shutil.rmtree(other, ignore_errors=True)
    save_train_state(other, state, config)
    shutil.rmtree(into / "state")
    shutil.copytree(other / into.name / "state", into / "state")


def test_changed_values_are_caught_by_the_checksums(problem, tmp_path):
    _, start, state = problem
    folder = save_train_state(tmp_path / "ck", state, RUN_CONFIG)
    moved = state._replace(params=jax.tree.map(lambda a: a + 1, state.params))
    _transplant_state(tmp_path, folder, moved)
    with pytest.raises(CorruptCheckpointError, match=rf"^{folder}: leaf \.params\.centres does not match its checksum"):
        restore_train_state(tmp_path / "ck", like=start)


def test_non_finite_values_where_finite_were_saved_are_refused(problem, tmp_path):
    _, start, state = problem
    folder = save_train_state(tmp_path / "ck", state, RUN_CONFIG)
    nan = state._replace(params=dataclasses.replace(state.params, theta=state.params.theta.at[0, 0, 0].set(np.nan)))
    _transplant_state(tmp_path, folder, nan)
    with pytest.raises(CorruptCheckpointError, match=rf"^{folder}: leaf \.params\.theta holds NaN or inf"):
        restore_train_state(tmp_path / "ck", like=start)


def test_a_diverged_state_saved_with_nan_restores_as_saved(problem, tmp_path):
    _, start, state = problem
    nan = state._replace(params=dataclasses.replace(state.params, theta=state.params.theta * np.nan))
    save_train_state(tmp_path / "ck", nan, RUN_CONFIG)
    assert same(restore_train_state(tmp_path / "ck", like=start), nan)


def test_a_model_with_nan_is_not_saved(problem, tmp_path):
    params, _, _ = problem
    bad = dataclasses.replace(params, theta=params.theta.at[1].set(np.inf))
    with pytest.raises(CheckpointError, match=r"model: params\.theta holds NaN or inf; refusing"):
        save_model(tmp_path / "model", bad, {})
    assert not (tmp_path / "model").exists()


def _as_saved_before_checksums(folder: Path) -> None:
    """What a folder saved by a fuzzyjax without checksums looks like: no checksums item, a layout without the key."""
    shutil.rmtree(folder / "checksums")
    layout_file = folder / "layout" / "layout.json"
    layout = json.loads(layout_file.read_text())
    del layout["checksums"]
    layout_file.write_text(json.dumps(layout))


def test_folders_saved_before_checksums_are_read_with_a_warning(problem, tmp_path, caplog):
    params, start, state = problem
    step = save_train_state(tmp_path / "ck", state, RUN_CONFIG)
    model = save_model(tmp_path / "model", params, RUN_CONFIG)
    for folder in (step, model):
        _as_saved_before_checksums(folder)
    with caplog.at_level(logging.WARNING, logger="fuzzyjax"):
        assert same(restore_train_state(tmp_path / "ck", like=start), state)
        assert same(load_model(model)[0], params)
    assert [r.getMessage() for r in caplog.records if r.name == "fuzzyjax"] == [
        f"{step}: saved without checksums (an earlier fuzzyjax); its integrity is not verified",
        f"{model}: saved without checksums (an earlier fuzzyjax); its integrity is not verified",
    ]


def test_without_checksums_non_finite_parameters_are_still_refused(problem, tmp_path, caplog):
    _, start, state = problem
    step = save_train_state(tmp_path / "ck", state, RUN_CONFIG)
    best = dataclasses.replace(state.best_params, raw_sigma=state.best_params.raw_sigma * np.nan)
    _transplant_state(tmp_path, step, state._replace(best_params=best))
    _as_saved_before_checksums(step)
    with caplog.at_level(logging.ERROR, logger="fuzzyjax"):  # the warning is the test above's
        with pytest.raises(CorruptCheckpointError, match=r"leaf \.best_params\.raw_sigma holds NaN or inf"):
            restore_train_state(tmp_path / "ck", like=start)


def test_a_missing_checksums_file_is_damage_not_an_old_folder(problem, tmp_path):
    params, _, _ = problem
    model = save_model(tmp_path / "model", params, RUN_CONFIG)
    shutil.rmtree(model / "checksums")
    with pytest.raises(CorruptCheckpointError, match=r"model: incomplete or corrupt checkpoint"):
        load_model(model)


def save_steps(directory: Path, start, steps) -> None:
    for s in steps:
        save_train_state(directory, start._replace(step=jnp.asarray(s, jnp.int32)), RUN_CONFIG)


def test_resume_steps_back_over_corrupt_steps_and_sets_them_aside(problem, tmp_path, caplog):
    _, start, _ = problem
    ck = tmp_path / "ck"
    save_steps(ck, start, (1, 2, 3))
    (ck / "3" / "layout" / "layout.json").write_text("{")  # damaged JSON
    _transplant_state(tmp_path, ck / "2", start._replace(step=jnp.asarray(2, jnp.int32), key=jax.random.key(9)))
    with caplog.at_level(logging.WARNING, logger="fuzzyjax"):
        resumed = resume_train_state(ck, like=start, config=RUN_CONFIG)
    assert int(resumed.step) == 1
    lines = [r.getMessage() for r in caplog.records if r.name == "fuzzyjax"]
    assert lines[0].startswith(f"{ck / '3'}: incomplete or corrupt checkpoint")
    assert lines[1] == f"{ck / '2'}: leaf .key does not match its checksum (corrupt data)"
    assert lines[2] == f"{ck}: falling back to step 1, the newest intact one (the corrupt kept as 3.corrupt, 2.corrupt)"
    assert all("\n" not in line for line in lines)
    assert sorted(p.name for p in ck.iterdir()) == ["1", "2.corrupt", "3.corrupt"] and latest_step(ck) == 1
    save_steps(ck, start, (2,))  # the continued run saves those steps again
    assert latest_step(ck) == 2


def test_resume_with_no_intact_step_is_refused(problem, tmp_path):
    _, start, _ = problem
    ck = tmp_path / "ck"
    save_steps(ck, start, (1, 2))
    for s in ("1", "2"):
        next((ck / s / "state" / "d").iterdir()).unlink()
    with pytest.raises(CorruptCheckpointError, match=rf"^{ck}: no intact checkpoint step: every saved step \(2, 1\)"):
        resume_train_state(ck, like=start)
    assert sorted(p.name for p in ck.iterdir()) == ["1", "2"]  # nothing renamed


def test_resume_does_not_step_back_over_a_config_mismatch(problem, tmp_path):
    _, start, _ = problem
    ck = tmp_path / "ck"
    save_steps(ck, start, (1, 2))
    with pytest.raises(CheckpointError, match=r"2: the saved config differs from the given one at seed") as err:
        resume_train_state(ck, like=start, config={**RUN_CONFIG, "seed": 4})
    assert not isinstance(err.value, CorruptCheckpointError)


def test_failed_reads_print_nothing_of_orbax(problem, tmp_path, capfd):
    _, start, _ = problem
    ck = tmp_path / "ck"
    save_steps(ck, start, (1,))
    next((ck / "1" / "state" / "d").iterdir()).unlink()
    capfd.readouterr()
    with pytest.raises(CorruptCheckpointError, match=r"leaf \.\S+ cannot be read \(state/d/\w+: NOT_FOUND\)"):
        restore_train_state(ck, like=start)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_evaluate_and_record_refuse_a_corrupt_model_in_one_line(problem, tmp_path, data_path, capsys):
    """Exit code 2 and one line naming the model folder, before the data are read or anything compiles."""
    params, _, _ = problem
    run = tmp_path / "run"
    config = {"data": {"path": str(data_path)}, "output": str(run)}
    run.mkdir()
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    model = save_model(run / "model", params, config)
    flip(next((model / "params" / "d").iterdir()), seed=0)
    for command in ("evaluate", "record"):
        assert main([command, str(run)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"fuzzyjax {command}: error: {model}: "), err
