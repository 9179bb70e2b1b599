"""Training runs (fuzzyjax.cli.runner): resume after an interrupt, evaluate, record, refusals."""

import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

import fuzzyjax
from fuzzyjax.checkpoint import CheckpointError, latest_step, load_model
from fuzzyjax.cli import runner
from fuzzyjax.cli.run_config import TrainConfig
from fuzzyjax.force.data import take_by_level
from fuzzyjax.force.recording import CALIBRATED_SERIES, FORCE_SERIES
from fuzzyjax.schema import ConfigError, from_dict
from fuzzyjax.sim.pressing.trials import Trials

EPOCHS, EVERY = 6, 2


def tiny_trials(n_per_level: int = 2, n_samples: int = 60, seed: int = 0) -> Trials:
    """Smooth synthetic presses: tip height h dips below the surface, F_z grows with depth and speed."""
    rng = np.random.default_rng(seed)
    n = 3 * n_per_level
    t = np.arange(n_samples) * 0.01
    level = np.repeat(np.arange(3), n_per_level).astype(np.int32)
    depth = 0.0015 * (level + 1)[:, None] * np.sin(np.pi * t / t[-1])[None] ** 2
    sway = np.broadcast_to(0.005 * np.sin(3 * t), depth.shape)
    x = np.stack([0.01 * rng.uniform(0.5, 2, (n, 1)) * t, sway, 0.001 - depth], -1)
    v = np.gradient(x, 0.01, axis=1)
    pen = np.clip(-x[..., 2], 0, None)
    force = np.stack([0.2 * x[..., 0] * 100, 0.1 * x[..., 1] * 100, 8.0 * (pen / 0.003) ** 1.6], -1)
    force = force + 0.02 * rng.standard_normal(force.shape)
    return Trials(
        x=x.astype(np.float32),
        v=v.astype(np.float32),
        force=force.astype(np.float32),
        depth_level=level,
        dt=0.01,
        contact_force=force.astype(np.float32),
        material={},
    )


def tiny_config(data_path, output, **changes) -> TrainConfig:
    raw = {
        "data": {"path": str(data_path), "simulate": str(Path(__file__).parents[1] / "configs/pressing_small.yaml")},
        "split": {"fraction": 0.5, "seed": 0},
        "fit": {
            "clustering": {"n_rules": 3, "fcm_m": 1.5},
            # minibatches and a validation hold-out: the PRNG state must survive the resume
            "finetune": {
                "method": "gradient",
                "epochs": EPOCHS,
                "batch_size": 64,
                "steps_per_epoch": 2,
                "patience": 100,
            },
        },
        "checkpoint": {"every": EVERY, "keep": 2},
        "output": str(output),
        "record": {"trials": 4},
    }
    for key, value in changes.items():
        *parents, leaf = key.split("__")
        node = raw
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return from_dict(TrainConfig, raw)


@pytest.fixture(scope="module")
def finished(data_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "full"
    return runner.train(tiny_config(data_path, out), progress=False)


def assert_same_tree(a, b):
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def interrupt(step):
    raise KeyboardInterrupt  # what Ctrl-C does between two pieces


def test_resume_after_interrupt_gives_identical_parameters(data_path, finished, tmp_path):
    cfg = tiny_config(data_path, tmp_path / "run")
    with pytest.raises(KeyboardInterrupt):
        runner.train(cfg, progress=False, after_save=interrupt)
    assert latest_step(tmp_path / "run" / "checkpoints") == EVERY
    assert not (tmp_path / "run" / "model").exists()

    resumed = runner.train(cfg, resume=True, progress=False)
    assert resumed.steps == finished.steps == EPOCHS
    assert_same_tree(resumed.params, finished.params)
    assert_same_tree(load_model(tmp_path / "run" / "model")[0], load_model(finished.run_dir / "model")[0])
    assert resumed.metrics == finished.metrics


def test_train_seed_gives_the_model_of_fit_with_that_key(data_path, finished):
    """``fuzzyjax train`` with seed s fine-tunes in checkpointed pieces; its model is
    ``fuzzyjax.fit(key=s)`` on the same training trials."""
    cfg = tiny_config(data_path, "unused")
    split = runner.load_split(cfg)
    flat = lambda a: a[split.train].reshape(-1, a.shape[-1])
    with pytest.warns(fuzzyjax.FuzzyjaxWarning, match="too few training samples"):  # a tiny run: 3 rules of degree 1
        params = fuzzyjax.fit(flat(split.z), flat(split.y), flat(split.u), config=cfg.fit, key=cfg.seed)
    for a, b in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(finished.params)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


def test_run_folder_holds_config_checkpoints_model_and_metrics(finished):
    d = finished.run_dir
    assert (d / "config.yaml").is_file() and (d / "metrics.json").is_file()
    assert sorted(int(p.name) for p in (d / "checkpoints").iterdir()) == [EPOCHS - EVERY, EPOCHS]  # keep: 2
    assert set(finished.metrics) == {"all", "shallow", "medium", "deep"}
    assert finished.metrics["all"]["n_test"] == 3
    assert all(np.isfinite(m[k]) for m in finished.metrics.values() for k in runner.METRICS)


def test_evaluate_reloads_the_model_and_reproduces_the_metrics(finished):
    again = runner.evaluate(finished.run_dir)
    assert again.metrics == finished.metrics and again.table == finished.table
    assert_same_tree(again.params, finished.params)


def _unfinished_copy(finished, tmp_path) -> Path:
    """The finished run as if killed after its last checkpoint, before writing its model."""
    run = tmp_path / "copy"
    shutil.copytree(finished.run_dir, run)
    shutil.rmtree(run / "model")
    (run / "metrics.json").unlink()
    return run


def test_resume_refuses_a_changed_config_but_not_another_folder(data_path, finished, tmp_path):
    run = _unfinished_copy(finished, tmp_path)
    changed = tiny_config(data_path, run, fit__finetune__learning_rate=0.5)
    with pytest.raises(CheckpointError, match=r"saved config differs .* at fit\.finetune\.learning_rate"):
        runner.train(changed, resume=True, progress=False)
    resumed = runner.train(runner.resume_config(run), resume=True, progress=False)
    assert resumed.metrics == finished.metrics
    assert_same_tree(resumed.params, finished.params)


def test_resume_refuses_a_finished_run(finished):
    with pytest.raises(ValueError, match=r"the run is finished .* fuzzyjax evaluate"):
        runner.train(runner.resume_config(finished.run_dir), resume=True, progress=False)


@pytest.mark.parametrize("where", ["file", "below a file", "proc"])
def test_an_output_that_cannot_be_written_is_refused_before_any_work(data_path, tmp_path, where):
    (tmp_path / "a file").write_text("")
    output = {
        "file": tmp_path / "a file",
        "below a file": tmp_path / "a file" / "run",
        # not writable even for root: the kernel's view of a process
        "proc": Path("/proc/self/run"),
    }[where]
    cfg = tiny_config(
        data_path, output, data__path=str(tmp_path / "none.npz"), data__simulate=str(tmp_path / "none.yaml")
    )
    with pytest.raises(ConfigError, match=r"^output: ") as err:
        runner.train(cfg, progress=False)
    assert str(output) in str(err.value)


def test_a_new_run_does_not_overwrite_checkpoints(data_path, finished):
    with pytest.raises(ValueError, match="holds checkpoints of an earlier run .* --resume"):
        runner.train(tiny_config(data_path, finished.run_dir), progress=False)


def test_recorded_trials_take_turns_over_depth_levels():
    levels = np.array([0, 0, 0, 1, 1, 2, 2, 2])
    test = np.array([1, 1, 1, 1, 0, 1, 1, 0], bool)
    assert take_by_level(levels, test, 4) == [0, 3, 5, 1]
    assert take_by_level(levels, test, 10) == [0, 3, 5, 1, 6, 2]


def test_recording_holds_the_recorded_test_trials_and_the_loss(finished, data_path, tmp_path):
    rr = pytest.importorskip("rerun")
    path = runner.record(finished.run_dir, tmp_path / "run.rrd")
    rows, depth = {}, {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
            if chunk.entity_path.endswith("/press_depth"):
                depth[chunk.entity_path] = np.asarray(chunk.to_record_batch().column("Scalars:scalars").to_pylist())
    trials = tiny_trials()
    split = runner.load_split(tiny_config(data_path, finished.run_dir))
    picked = take_by_level(trials.depth_level, ~split.train, 4)
    assert len(picked) == 3  # every test trial: fewer than record.trials
    n = trials.n_samples - 1
    expected = {"/training/loss/train": EPOCHS, "/training/loss/val": EPOCHS}
    for i in picked:
        level = ("shallow", "medium", "deep")[trials.depth_level[i]]
        base = f"/trials/{level}/{rr.escape_entity_path_part(f'trial_{i:03d}')}"
        expected.update({f"{base}/force/{a}/{k}": n for a in "xyz" for k in FORCE_SERIES})
        expected.update({f"{base}/position": n, f"{base}/press_depth": n})
        expected.update({f"{base}/firing/rule_{r}": n for r in range(3)})
        np.testing.assert_allclose(depth[f"{base}/press_depth"][:, 0], np.clip(-trials.x[i, :n, 2], 0, None), rtol=1e-6)
    assert rows == expected


# --- calibrated runs: 4 training trials, 2 of them held out to calibrate, 2 test trials --------

COVERAGE = 0.8


def calibrated_config(data_path, output, **changes) -> TrainConfig:
    changes = {"split__fraction": 0.67, "calibration": {"trials": 0.5, "coverage": COVERAGE}, **changes}
    return tiny_config(data_path, output, **changes)


@pytest.fixture(scope="module")
def calibrated(data_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "calibrated"
    return runner.train(calibrated_config(data_path, out), progress=False)


def test_calibration_trials_are_training_trials_held_out_of_the_fit(data_path, calibrated):
    # after the calibrated run: its LS initialisation is compiled already
    split = runner.load_split(calibrated_config(data_path, "unused"))
    assert split.train.sum() == 4 and split.calibration.sum() == 2 and split.fit.sum() == 2
    assert not (split.calibration & ~split.train).any() and not (split.calibration & split.fit).any()
    # the fit (LS and fine-tuning, early stopping included) sees exactly the fitting trials' samples
    _, batch = runner.initial_state(calibrated_config(data_path, "unused"), split)
    np.testing.assert_array_equal(np.asarray(batch.y), split.y[split.fit].reshape(-1, 3))
    assert runner.load_split(tiny_config(data_path, "unused")).calibration.sum() == 0  # off by default


def test_calibrated_run_scores_the_calibration_trials_and_its_model_reloads(data_path, calibrated):
    split = runner.load_split(calibrated_config(data_path, calibrated.run_dir))
    loaded, _ = load_model(calibrated.run_dir / "model")
    assert loaded.conformity is not None
    # the scores, from first principles: how far each calibration sample lies outside the KM interval
    z, u, y = (a[split.calibration].reshape(-1, a.shape[-1]) for a in (split.z, split.u, split.y))
    lower, upper = (np.asarray(a) for a in fuzzyjax.predict_interval(loaded, z, u))
    np.testing.assert_allclose(np.asarray(loaded.conformity), np.sort(np.maximum(lower - y, y - upper), 0), atol=1e-6)
    n, t = split.z.shape[:2]
    zz, uu = split.z.reshape(n * t, -1), split.u.reshape(n * t, -1)
    for a, b in zip(
        fuzzyjax.predict_interval(loaded, zz, uu, coverage=COVERAGE),
        fuzzyjax.predict_interval(calibrated.params, zz, uu, coverage=COVERAGE),
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_calibrated_metrics_report_the_band_on_the_test_trials(data_path, calibrated):
    split = runner.load_split(calibrated_config(data_path, calibrated.run_dir))
    test = ~split.train
    z, u, y = (a[test].reshape(-1, a.shape[-1]) for a in (split.z, split.u, split.y))
    lo, hi = (np.asarray(a) for a in fuzzyjax.predict_interval(calibrated.params, z, u, coverage=COVERAGE))
    m = calibrated.metrics["all"]
    assert m["n_test"] == 2
    assert m["coverage"] == pytest.approx(np.mean((y >= lo) & (y <= hi)), rel=1e-6)  # float32 sums
    assert m["width"] == pytest.approx(np.mean(hi - lo), rel=1e-5)
    assert "coverage [%] (nominal 80)" in calibrated.table and "band width [N]" in calibrated.table
    again = runner.evaluate(calibrated.run_dir)
    assert again.metrics == calibrated.metrics and again.table == calibrated.table
    assert (calibrated.run_dir / "band.png").stat().st_size > 0


def test_recording_of_a_calibrated_run_holds_the_calibrated_band(data_path, calibrated, tmp_path):
    rr = pytest.importorskip("rerun")
    path = runner.record(calibrated.run_dir, tmp_path / "run.rrd")
    values, documents = {}, {}
    for chunk in rr.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if "Scalars:scalars" in batch.schema.names and not chunk.is_static:
            values.setdefault(chunk.entity_path, []).extend(batch.column("Scalars:scalars").to_pylist())
        if "TextDocument:text" in batch.schema.names:
            documents[chunk.entity_path] = batch.column("TextDocument:text").to_pylist()
    split = runner.load_split(calibrated_config(data_path, calibrated.run_dir))
    picked = take_by_level(split.trials.depth_level, ~split.train, 4)
    assert len(picked) == 2
    for i in picked:
        base = f"/trials/{('shallow', 'medium', 'deep')[split.trials.depth_level[i]]}/trial_{i:03d}"
        want = fuzzyjax.predict_interval(calibrated.params, split.z[i], split.u[i], coverage=COVERAGE)
        for kind, band in zip(CALIBRATED_SERIES, want):
            for j, axis in enumerate("xyz"):
                got = np.asarray(values[f"{base}/force/{axis}/{kind}"])[:, 0]
                np.testing.assert_array_equal(got, np.asarray(band, np.float64)[:, j])
        assert "nominal coverage 80 %" in documents[f"{base}/calibration"][0][0]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"calibration": {"coverage": 1.0}}, r"calibration\.coverage: must be in \(0, 1\), got 1\.0"),
        ({"calibration": {"coverage": 0.0}}, r"calibration\.coverage: must be in \(0, 1\), got 0\.0"),
        ({"calibration": {"trials": 1.0}}, r"calibration\.trials: must be in \(0, 1\), got 1\.0"),
        ({"fit__model__membership": "gauss"}, "calibration: needs an IT2 model .* the type-1 'gauss'"),
    ],
)
def test_bad_calibration_configs_name_the_key(data_path, changes, message):
    with pytest.raises(ConfigError, match=message):
        calibrated_config(data_path, "unused", **changes)


def test_too_few_calibration_trials_or_samples_are_refused_before_any_work(data_path, tmp_path):
    few = calibrated_config(data_path, tmp_path / "run", calibration={"trials": 0.2, "coverage": 0.9})
    with pytest.raises(
        ConfigError, match=r"calibration\.trials: 0\.2 of 4 training trials gives 1 calibration trials; .* at least 2"
    ):
        runner.train(few, progress=False)
    strict = calibrated_config(data_path, tmp_path / "run", calibration={"trials": 0.5, "coverage": 0.999})
    with pytest.raises(
        ConfigError, match=r"calibration\.coverage: 0\.999 needs at least 999 calibration samples; the 2 .* hold 118"
    ):
        runner.train(strict, progress=False)
    assert not (tmp_path / "run").exists()
