"""Sweep points sharded over devices: the sharded sweep equals the
single-device one, its outputs really are split over the devices, and bad device counts fail
with the config key. The test process has 2 host CPU devices (``conftest.py``); the 4-device
case runs in a subprocess, since the device count is fixed when JAX starts."""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fuzzyjax.force.config import CompareConfig, FewshotConfig
from fuzzyjax.schema import from_dict
from fuzzyjax.sweep import evaluate, fit_many, point_mesh, predict_many

# float32 reassociation only: a device's block is vmapped in other batch widths than the
# single-device run's, so XLA may sum in another order; splits and keys are identical
RTOL, ATOL = 1e-4, 1e-5
# the tests that build meshes of two or four devices, which the CPU gets from XLA_FLAGS
FORCED_DEVICES = pytest.mark.cpu_only("two or four forced host CPU devices")

TINY = """
import numpy as np, jax, jax.numpy as jnp
from fuzzyjax.force.models import model_spec
from fuzzyjax.config import ClusteringConfig, FinetuneConfig, FitConfig, LstsqConfig
from fuzzyjax.force.data import stratified_split
from fuzzyjax.polynomial import dynamics_inputs

def tiny(n_points, name="it2pfmbl"):
    rng = np.random.default_rng(0)
    dt, t = 0.01, np.arange(400) * 0.01
    x = np.stack([0.8 * np.sin(w * t + p)[:, None] for w, p in rng.uniform([2, 0], [6, 6], (6, 2))])
    v = np.gradient(x, dt, axis=1)
    z, u = jax.vmap(lambda a, b: dynamics_inputs(a, b, dt))(jnp.asarray(x, jnp.float32), jnp.asarray(v, jnp.float32))
    z, u = np.asarray(z), np.asarray(u)
    y = (50 * u[..., 2:3] + 40 * u[..., 2:3] ** 3 + 2 * u[..., 1:2]).astype(np.float32)
    levels = np.array([0, 0, 1, 1, 2, 2])
    grid = [(f, s) for f in (0.34, 0.5) for s in range(2)][:n_points]
    masks = np.stack([stratified_split(levels, f, s) for f, s in grid])
    keys = jax.random.split(jax.random.key(0), n_points)
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=2, fcm_m=1.5),
        lstsq=LstsqConfig(mode="local", ridge=1e-3, degree_penalty=0.0, huber_delta=1.345),
                    finetune=FinetuneConfig(method="gradient", epochs=5, batch_size=64, steps_per_epoch=2))
    spec = model_spec(name, cfg)
    return spec.config, z, spec.signal_of(u), y, levels, masks, keys
"""
exec(TINY)  # the same tiny data set here and in the subprocess


def assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k, value in a.items():
        np.testing.assert_allclose(value, b[k], rtol=RTOL, atol=ATOL, err_msg=k)


@pytest.fixture(scope="module")
def sweep3():
    return tiny(3)  # noqa: F821  (defined by exec above)


@pytest.mark.cpu_only("two forced host CPU devices (conftest's XLA_FLAGS)")
def test_two_devices_are_visible():
    assert jax.device_count() == 2  # conftest's XLA_FLAGS
    assert point_mesh(None).devices.size == 2 and point_mesh(None).axis_names == ("points",)
    assert point_mesh(1) is None


@pytest.mark.slow
@FORCED_DEVICES
def test_sharded_evaluate_equals_single_device_with_padding(sweep3):
    spec, z, u, y, levels, masks, keys = sweep3  # P = 3 on 2 devices: one padded point
    one = evaluate(spec, z, u, y, y, masks, keys, levels, batch_size=2, devices=1)
    two = evaluate(spec, z, u, y, y, masks, keys, levels, batch_size=2, devices=2)
    assert two["rmse"].shape == (3,) and np.all(np.isfinite(two["rmse"]))
    assert_same(one, two)
    assert_same(two, evaluate(spec, z, u, y, y, masks, keys, levels, batch_size=2))  # default: all devices


@pytest.mark.slow
@FORCED_DEVICES
def test_fit_many_outputs_are_sharded_over_points(sweep3):
    spec, z, u, y, _, masks, keys = sweep3
    trials, t, _ = z.shape
    flat = lambda a: jnp.asarray(a).reshape(trials * t, -1)
    w = jnp.repeat(jnp.asarray(masks[[0, 1, 2, 2]], jnp.float32), t, axis=1)  # P = 4: no padding
    k = keys[jnp.array([0, 1, 2, 2])]
    args = (spec, flat(z), flat(y), flat(u), w, jnp.zeros_like(w), k)
    sharded = fit_many(*args, batch_size=1, devices=2)
    single = fit_many(*args, batch_size=1, devices=1)
    for leaf, ref in zip(jax.tree.leaves(sharded), jax.tree.leaves(single)):
        assert leaf.sharding.spec[0] == "points" and len(leaf.sharding.device_set) == 2
        assert {s.data.shape[0] for s in leaf.addressable_shards} == {2}  # two points per device
        np.testing.assert_allclose(leaf, ref, rtol=RTOL, atol=ATOL)
    assert len(jax.tree.leaves(single)[0].devices()) == 1
    pred = predict_many(spec, sharded, flat(z), flat(u), batch_size=1, devices=2)
    assert pred.sharding.spec[0] == "points" and len(pred.sharding.device_set) == 2
    np.testing.assert_allclose(pred, predict_many(spec, single, flat(z), flat(u), devices=1), rtol=RTOL, atol=1e-4)
    # the padded duplicate of point 2 is the same fit as point 2
    np.testing.assert_array_equal(pred[2], pred[3])


def test_too_many_devices_names_the_config_key(sweep3):
    spec, z, u, y, levels, masks, keys = sweep3
    n = jax.device_count()
    with pytest.raises(ValueError, match=rf"sweep\.devices.*1\.\.{n}"):
        evaluate(spec, z, u, y, y, masks, keys, levels, devices=n + 1)
    with pytest.raises(ValueError, match=r"sweep\.devices"):
        point_mesh(0)


def test_config_devices_field_is_validated():
    fit = {"clustering": {"n_rules": 2}}
    assert from_dict(FewshotConfig, {"fit": fit}).sweep.devices is None
    assert from_dict(FewshotConfig, {"sweep": {"devices": 2}, "fit": fit}).sweep.devices == 2
    assert from_dict(CompareConfig, {"devices": 1, "fit": fit}).devices == 1
    with pytest.raises(ValueError, match=r"^sweep\.devices: must be null"):
        from_dict(FewshotConfig, {"sweep": {"devices": 0}, "fit": fit})
    with pytest.raises(ValueError, match=r"^sweep\.devices: must be int"):
        from_dict(FewshotConfig, {"sweep": {"devices": "all"}, "fit": fit})
    with pytest.raises(ValueError, match=r"^devices: must be null"):
        from_dict(CompareConfig, {"devices": -1, "fit": fit})


@pytest.mark.slow
@FORCED_DEVICES
def test_four_host_devices_equal_one(tmp_path):
    # every model, the IT2 and type-1 polynomial ones included: their LS solves used to
    # deadlock in XLA:CPU's batched LAPACK on forced host devices (docs/performance.md)
    script = TINY + textwrap.dedent(f"""
        assert jax.device_count() == 4, jax.devices()
        from fuzzyjax.sweep import evaluate
        for name in ("lkv_paper", "ts", "pfmb", "it2pfmbl"):
            spec, z, u, y, levels, masks, keys = tiny(3, name)  # 3 points on 4 devices: one padded
            one = evaluate(spec, z, u, y, y, masks, keys, levels, batch_size=2, devices=1)
            four = evaluate(spec, z, u, y, y, masks, keys, levels, batch_size=2)
            for k in one:
                assert four[k].shape == one[k].shape, k
                np.testing.assert_allclose(four[k], one[k], rtol={RTOL:g}, atol={ATOL:g}, err_msg=name + "/" + k)
        print("ok", jax.device_count())
    """)
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4", "JAX_PLATFORMS": "cpu"}
    done = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path, check=False
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip().endswith("ok 4")
