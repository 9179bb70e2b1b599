import numpy as np
import pytest

import fuzzyjax
from fuzzyjax import ClusteringConfig, FinetuneConfig, FitConfig
from fuzzyjax.force.recording import CALIBRATED_SERIES, FORCE_SERIES, TrialRecord, trial_record, write_recording

# every test here reads a rerun recording: without rerun-sdk installed there is nothing to test
rr = pytest.importorskip("rerun")
RrdReader = rr.chunk.RrdReader
N_RULES = 4


def synthetic_trial(name, depth, n, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.002
    measured = rng.normal(size=(n, 3))
    predicted = measured + 0.1 * rng.normal(size=(n, 3))
    return TrialRecord(
        name=name,
        depth=depth,
        t=t,
        measured=measured,
        predicted=predicted,
        lower=predicted - 0.2,
        upper=predicted + 0.3,
        position=rng.normal(size=(n, 3)),
        press_depth=rng.uniform(0, 0.01, n),
        firing=rng.dirichlet(np.ones(N_RULES), n),
    )


@pytest.fixture(scope="module")
def trials():
    # unequal lengths, and a name that needs escaping in an entity path
    return [
        synthetic_trial("trial 0", "shallow", 50, 0),
        synthetic_trial("t1", "shallow", 80, 1),
        synthetic_trial("t2", "deep", 120, 2),
    ]


def base(trial):
    return f"/trials/{rr.escape_entity_path_part(trial.depth)}/{rr.escape_entity_path_part(trial.name)}"


def calibrated(trial, coverage=0.9):
    return trial._replace(
        calibrated_lower=trial.predicted - 0.5, calibrated_upper=trial.predicted + 0.7, coverage=coverage
    )


def read_series(path):
    """Rows per non-static entity and their values, through rerun's own RRD reader."""
    rows, values = {}, {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        values.setdefault(chunk.entity_path, []).extend(batch.column("Scalars:scalars").to_pylist())
    return rows, {k: np.asarray(v) for k, v in values.items()}


def read_static(path, column):
    """``{entity: values}`` of one component column of the static chunks."""
    out = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if chunk.is_static and column in batch.schema.names:
            out[chunk.entity_path] = batch.column(column).to_pylist()
    return out


def view_names(path):
    reader = RrdReader(path)
    (blueprint,) = reader.blueprints()
    names = []
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            names += [n for row in batch.column("ViewBlueprint:display_name").to_pylist() for n in row]
    return names


def test_recording_holds_every_series_with_one_row_per_sample(trials, tmp_path):
    history = np.full((40, 2), np.nan)
    history[:25, 0] = np.linspace(1, 0.1, 25)
    history[:23, 1] = np.linspace(1.2, 0.3, 23)  # validation may stop earlier than training
    path = write_recording(tmp_path / "out" / "run.rrd", trials, loss_history=history)
    assert path == tmp_path / "out" / "run.rrd" and not (tmp_path / "out" / "run.rrd.partial").exists()
    rows, values = read_series(path)

    expected = {"/training/loss/train": 25, "/training/loss/val": 23}
    for trial in trials:
        n = len(trial.t)
        for axis in trial.axis_names:
            expected.update({f"{base(trial)}/force/{axis}/{kind}": n for kind in FORCE_SERIES})
        expected.update({f"{base(trial)}/position": n, f"{base(trial)}/press_depth": n})
        expected.update({f"{base(trial)}/firing/rule_{rule}": n for rule in range(N_RULES)})
    assert rows == expected

    first = trials[0]
    np.testing.assert_array_equal(values[f"{base(first)}/force/y/measured"][:, 0], first.measured[:, 1])
    np.testing.assert_allclose(
        values[f"{base(first)}/force/z/error"][:, 0], first.predicted[:, 2] - first.measured[:, 2]
    )
    np.testing.assert_array_equal(values[f"{base(first)}/position"], first.position)  # x, y, z per row
    np.testing.assert_array_equal(values["/training/loss/val"][:, 0], history[:23, 1])


def test_recording_opens_on_a_blueprint_with_a_tab_per_trial(trials, tmp_path):
    path = write_recording(tmp_path / "run.rrd", trials, loss_history=np.ones((3, 2)), blueprint_trials=2)
    assert sorted(view_names(path)) == sorted(
        [
            "force x (band: IT2 interval)",
            "force y (band: IT2 interval)",
            "force z (band: IT2 interval)",
            "error (predicted - measured)",
            "finger position",
            "press depth",
            "rule firing",
        ]
        * 2
        + ["training loss (timeline: epoch)"]
    )


def test_calibrated_band_is_recorded_beside_the_km_band(trials, tmp_path):
    trial = calibrated(trials[0], coverage=0.85)
    path = write_recording(tmp_path / "run.rrd", [trial, trials[1]], blueprint_trials=2)
    rows, values = read_series(path)
    b = base(trial)
    for axis in trial.axis_names:
        assert {f"{b}/force/{axis}/{kind}" for kind in FORCE_SERIES + CALIBRATED_SERIES} <= set(rows)
    assert not any("calibrated" in entity for entity in rows if entity.startswith(base(trials[1])))
    np.testing.assert_array_equal(values[f"{b}/force/z/calibrated_lower"][:, 0], trial.calibrated_lower[:, 2])
    np.testing.assert_array_equal(values[f"{b}/force/x/calibrated_upper"][:, 0], trial.calibrated_upper[:, 0])
    # the nominal coverage: in a text document, the series names and the view titles
    assert "nominal coverage 85 %" in read_static(path, "TextDocument:text")[f"{b}/calibration"][0][0]
    names = read_static(path, "SeriesLines:names")
    assert names[f"{b}/force/y/calibrated_upper"] == [["calibrated 85 % upper y"]]
    assert names[f"{b}/force/y/upper"] == [["upper y"]]
    assert "force z (bands: IT2 interval, calibrated 85 %)" in view_names(path)
    assert "force z (band: IT2 interval)" in view_names(path)  # the uncalibrated trial


def test_bad_trials_are_rejected(trials, tmp_path):
    short = trials[0]._replace(predicted=trials[0].predicted[:-1])
    with pytest.raises(ValueError, match=r"trial 'trial 0': predicted must have shape \(50, 3\)"):
        write_recording(tmp_path / "a.rrd", [short])
    with pytest.raises(ValueError, match="two trials share depth 'shallow' and name 't1'"):
        write_recording(tmp_path / "a.rrd", [trials[1], trials[1]])
    with pytest.raises(ValueError, match=r"loss_history: must have shape \(epochs, 2\)"):
        write_recording(tmp_path / "a.rrd", trials, loss_history=np.ones(5))
    with pytest.raises(ValueError, match="calibrated_lower, calibrated_upper and coverage go together"):
        write_recording(tmp_path / "a.rrd", [calibrated(trials[0])._replace(coverage=None)])
    with pytest.raises(ValueError, match=r"trial 'trial 0': coverage must be in \(0, 1\), got 1\.0"):
        write_recording(tmp_path / "a.rrd", [calibrated(trials[0], coverage=1.0)])
    bad = calibrated(trials[0])._replace(calibrated_upper=trials[0].predicted[:, :2])
    with pytest.raises(ValueError, match=r"calibrated_upper must have shape \(50, 3\)"):
        write_recording(tmp_path / "a.rrd", [bad])
    assert not list(tmp_path.iterdir())


def test_trial_record_from_a_model(tmp_path):
    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (150, 2)).astype(np.float32)
    y = np.stack([np.sin(2 * z[:, 0]), z[:, 0] * z[:, 1]], 1).astype(np.float32)
    config = FitConfig(clustering=ClusteringConfig(n_rules=3), finetune=FinetuneConfig(epochs=0))
    params = fuzzyjax.fit(z, y, config=config, key=0)
    t = np.arange(150) * 0.01
    record = trial_record(
        params,
        z,
        None,
        y,
        name="t0",
        depth="mid",
        t=t,
        position=np.zeros((150, 3)),
        press_depth=np.zeros(150),
        axis_names=("x", "z"),
    )
    assert record.firing.shape == (150, 3) and record.predicted.shape == (150, 2)
    np.testing.assert_allclose(record.firing.sum(1), 1.0, rtol=1e-5)
    # a b-weighted output is a firing-weighted mean inside the Karnik-Mendel interval
    assert np.all(record.lower <= record.predicted + 1e-5) and np.all(record.predicted <= record.upper + 1e-5)
    rows, _ = read_series(write_recording(tmp_path / "m.rrd", [record]))
    assert rows["/trials/mid/t0/force/z/upper"] == 150 and "/trials/mid/t0/firing/rule_2" in rows
    assert record.coverage is None and record.calibrated_lower is None

    # a calibrated model: the record's band is predict_interval's at that coverage, on the same inputs
    params = fuzzyjax.calibrate(params, z[::2], y[::2])
    record = trial_record(
        params, z, None, y, name="t0", depth="mid", t=t, position=np.zeros((150, 3)), press_depth=np.zeros(150),
        axis_names=("x", "z"), coverage=0.8,
    )  # fmt: skip
    lo, hi = fuzzyjax.predict_interval(params, z, coverage=0.8)
    assert record.coverage == 0.8
    np.testing.assert_array_equal(record.calibrated_lower, np.asarray(lo))
    np.testing.assert_array_equal(record.calibrated_upper, np.asarray(hi))
    _, values = read_series(write_recording(tmp_path / "c.rrd", [record]))
    np.testing.assert_array_equal(values["/trials/mid/t0/force/z/calibrated_upper"][:, 0], np.asarray(hi)[:, 1])
