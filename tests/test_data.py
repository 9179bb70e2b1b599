"""Tests of the Trials container and its .npz format."""

import json
from pathlib import Path

import numpy as np
import pytest

from fuzzyjax.sim.pressing.trials import Trials


def make_trials(n=4, T=5, seed=0) -> Trials:
    rng = np.random.default_rng(seed)
    arr = lambda: rng.normal(size=(n, T, 3)).astype(np.float32)
    return Trials(
        x=arr(),
        v=arr(),
        force=arr(),
        depth_level=np.array([0, 1, 2, 1][:n], np.int32),
        dt=0.01,
        contact_force=arr(),
        material={"force_ref": rng.uniform(7, 9, n), "exponent": np.full(n, 1.6)},
        metadata=json.dumps({"config": {"trials": {"per_level": 1}}, "fuzzyjax_version": "test"}),
    )


def test_save_load_round_trip(tmp_path):
    trials = make_trials()
    path = tmp_path / "t.npz"
    trials.save(path)
    with np.load(path) as f:
        assert sorted(f.files) == sorted(
            [
                "x",
                "v",
                "force",
                "depth_level",
                "dt",
                "contact_force",
                "material_force_ref",
                "material_exponent",
                "metadata",
            ]
        )
        assert f["dt"].shape == () and f["metadata"].dtype.kind == "U"
    loaded = Trials.load(path)
    for name in ("x", "v", "force", "contact_force", "depth_level"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(trials, name))
        assert getattr(loaded, name).dtype == getattr(trials, name).dtype
    assert loaded.dt == trials.dt and loaded.metadata == trials.metadata
    assert loaded.material.keys() == trials.material.keys()
    np.testing.assert_array_equal(loaded.material["force_ref"], trials.material["force_ref"])
    assert loaded.config == {"trials": {"per_level": 1}}


def test_save_keeps_exact_path(tmp_path):
    path = tmp_path / "data.bin"  # np.savez would append ".npz" to a plain string path
    make_trials().save(str(path))
    assert path.exists() and Trials.load(path).n_trials == 4


def test_subset():
    trials = make_trials()
    sub = trials.subset(trials.depth_level == 1)
    assert sub.n_trials == 2 and sub.n_samples == 5
    np.testing.assert_array_equal(sub.x, trials.x[[1, 3]])
    np.testing.assert_array_equal(sub.material["force_ref"], trials.material["force_ref"][[1, 3]])
    np.testing.assert_array_equal(trials.subset(slice(0, 1)).force, trials.force[:1])


@pytest.mark.parametrize("drop", ["x", "force", "dt", "metadata", "depth_level"])
def test_load_missing_key(tmp_path, drop):
    path = tmp_path / "t.npz"
    make_trials().save(path)
    with np.load(path) as f:
        contents = {k: f[k] for k in f.files if k != drop}
    np.savez(path, **contents)
    with pytest.raises(ValueError, match=f"missing key '{drop}'"):
        Trials.load(path)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("v", np.zeros((4, 6, 3)), "key 'v' must have shape"),
        ("x", np.zeros((4, 5, 2)), "key 'x' must have shape"),
        ("depth_level", np.array([0, 1, 2, 3]), "key 'depth_level' must be in"),
        ("depth_level", np.zeros(4), "key 'depth_level' must be ints"),
        ("material_exponent", np.ones(3), "key 'material_exponent' must have shape"),
        ("dt", np.zeros(2), "key 'dt' must be a scalar"),
        ("metadata", np.asarray("not json"), "key 'metadata' must be a JSON string"),
        ("extra", np.zeros(1), "unexpected key 'extra'"),
    ],
)
def test_load_bad_contents(tmp_path, key, value, message):
    path = tmp_path / "t.npz"
    make_trials().save(path)
    with np.load(path) as f:
        contents = {k: f[k] for k in f.files}
    contents[key] = value
    np.savez(path, **contents)
    with pytest.raises(ValueError, match=message):
        Trials.load(path)


def _flip_middle(path):
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 16] = bytes(b ^ 0xFF for b in data[mid : mid + 16])
    path.write_bytes(bytes(data))


UNREADABLE = {  # damage -> what the one-line message says after the file name
    "not a zip archive": (lambda p: p.write_text("x,y\n1,2\n"), "not an .npz archive"),
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "truncated or damaged"),
    "bytes flipped inside an array": (_flip_middle, "truncated or damaged"),
    "a bare .npy array": (lambda p: np.save(open(p, "wb"), np.zeros(3)), "holds one .npy array"),
    "empty": (lambda p: p.write_bytes(b""), "not a readable trials .npz file"),
}


@pytest.mark.parametrize("damage", UNREADABLE)
def test_unreadable_file_is_one_line_naming_it(tmp_path, damage):
    write, message = UNREADABLE[damage]
    path = tmp_path / "t.npz"
    make_trials().save(path)
    write(path)
    with pytest.raises(ValueError) as err:
        Trials.load(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value) and "\n" not in str(err.value)


def test_folder_or_missing_file_is_named(tmp_path):
    with pytest.raises(ValueError, match=f"^{tmp_path}: is a directory"):
        Trials.load(tmp_path)
    with pytest.raises(ValueError, match="none.npz: file not found$"):
        Trials.load(tmp_path / "none.npz")


def test_load_or_simulate_replaces_a_stale_simulation_but_never_measured_data(tmp_path, monkeypatch, caplog):
    import dataclasses

    import fuzzyjax.sim
    from fuzzyjax.force.data import load_or_simulate

    calls = []

    def fake_simulate(config, seed):
        calls.append(seed)
        meta = json.dumps({"config": config.to_dict(), "seed": seed, "fuzzyjax_version": "test"})
        return dataclasses.replace(make_trials(seed=seed), metadata=meta)

    monkeypatch.setattr(fuzzyjax.sim, "simulate", fake_simulate)
    path, config = tmp_path / "trials.npz", "configs/pressing_small.yaml"
    first = load_or_simulate(path, config, 0)
    again = load_or_simulate(path, config, 0)
    assert calls == [0]
    np.testing.assert_array_equal(first.x, again.x)
    with caplog.at_level("WARNING", logger="fuzzyjax"):
        other = load_or_simulate(path, config, 1)
    assert calls == [0, 1] and "simulated from another config or seed" in caplog.text
    assert not np.array_equal(other.x, first.x)
    load_or_simulate(path, "configs/pressing_small_clean.yaml", 1)
    assert calls == [0, 1, 1]
    # a config that runs the same trials in other chunks asks for the same data
    rechunked = tmp_path / "rechunked.yaml"
    clean = Path("configs/pressing_small_clean.yaml").read_text()
    rechunked.write_text(clean.replace("chunk_size: 12", "chunk_size: auto"))
    load_or_simulate(path, rechunked, 1)
    assert calls == [0, 1, 1]
    measured = tmp_path / "measured.npz"
    dataclasses.replace(make_trials(), metadata="{}").save(measured)
    load_or_simulate(measured, config, 0)
    assert calls == [0, 1, 1]


def test_load_or_simulate_tells_relaxation_apart(tmp_path, monkeypatch):
    """``material.relaxation`` is part of the recorded config: a cache simulated without it is
    stale for a config with it, and the other way round; the preset differs in that key only."""
    import dataclasses

    import yaml

    import fuzzyjax.sim
    from fuzzyjax.force.data import load_or_simulate
    from fuzzyjax.schema import load_config
    from fuzzyjax.sim import PressingConfig

    calls = []

    def fake_simulate(config, seed):
        calls.append(config.material.relaxation)
        meta = json.dumps({"config": config.to_dict(), "seed": seed, "fuzzyjax_version": "test"})
        return dataclasses.replace(make_trials(seed=seed), metadata=meta)

    monkeypatch.setattr(fuzzyjax.sim, "simulate", fake_simulate)
    relaxed = tmp_path / "relaxed.yaml"
    small = yaml.safe_load(open("configs/pressing_small.yaml"))
    relaxed.write_text(yaml.safe_dump({**small, "material": {"relaxation": [[0.12, 0.3], [0.08, 3.0]]}}))
    path = tmp_path / "trials.npz"
    load_or_simulate(path, "configs/pressing_small.yaml", 0)
    load_or_simulate(path, relaxed, 0)
    load_or_simulate(path, relaxed, 0)
    load_or_simulate(path, "configs/pressing_small.yaml", 0)
    assert calls == [(), ((0.12, 0.3), (0.08, 3.0)), ()]
    assert json.loads(Trials.load(path).metadata)["config"]["material"]["relaxation"] == []
    preset = load_config(PressingConfig, "configs/pressing_relaxation.yaml")
    paper = load_config(PressingConfig, "configs/pressing.yaml")
    assert preset.material.relaxation == ((0.12, 0.3), (0.08, 3.0))
    assert dataclasses.replace(preset, material=dataclasses.replace(preset.material, relaxation=())) == paper


def test_causal_premise_reads_nothing_after_its_sample():
    from fuzzyjax.force.data import dynamics_dataset

    trials = make_trials(n=2, T=8)
    z, u, y = dynamics_dataset(trials, "causal")
    assert z.shape == (2, 7, 6) and u.shape == (2, 7, 10) and y.shape == (2, 7, 3)
    np.testing.assert_allclose(z[:, 2], np.concatenate([trials.x[:, 3], trials.v[:, 3]], -1))
    np.testing.assert_allclose(u[:, 2, :3], (trials.v[:, 3] - trials.v[:, 2]) / trials.dt, rtol=1e-6)
    later = dataclasses_replace_after(trials, 5)
    z2, u2, y2 = dynamics_dataset(later, "causal")
    for a, b in ((z, z2), (u, u2), (y, y2)):
        np.testing.assert_array_equal(a[:, :4], b[:, :4])  # rows k = 1..4
        assert not np.array_equal(a[:, 4:], b[:, 4:])
    zp, _, _ = dynamics_dataset(later, "paper")
    assert not np.array_equal(zp[:, 4], dynamics_dataset(trials, "paper")[0][:, 4])  # the paper's z reads k + 1
    with pytest.raises(ValueError, match="data.premise: must be one of"):
        dynamics_dataset(trials, "future")


def dataclasses_replace_after(trials, k):
    """A copy of ``trials`` whose samples from ``k`` on differ."""
    import dataclasses

    bump = lambda a: np.concatenate([a[:, :k], a[:, k:] + 1.0], 1)
    return dataclasses.replace(trials, x=bump(trials.x), v=bump(trials.v), force=bump(trials.force))
