"""The memory model: its bytes against XLA's own buffer assignment, the
automatic batch size, chunked predictions equal to unchunked ones, and clear errors."""

import logging
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_sharding import assert_same, tiny

from fuzzyjax import memory, sweep
from fuzzyjax.config import ClusteringConfig, FinetuneConfig, FitConfig, LstsqConfig, ModelConfig
from fuzzyjax.force.config import FewshotConfig
from fuzzyjax.force.models import model_spec
from fuzzyjax.model import Scaler, init_params
from fuzzyjax.schema import from_dict


@pytest.fixture(scope="module")
def sweep3():
    return tiny(3)


def _random_data(n, axes=3):
    rng = np.random.default_rng(0)
    return (
        rng.normal(size=(n, 3 * axes)).astype(np.float32),
        rng.normal(size=(n, 3 * axes + 1)).astype(np.float32),
        rng.normal(size=(n, axes)).astype(np.float32),
    )


# the model is XLA:CPU's buffer assignment; XLA:GPU adds ~32 MiB of its own to any program
# (33.6 MB for a 0.29 MB lkv_paper fit on an H200), outside what fuzzyjax.memory plans
@pytest.mark.cpu_only("fuzzyjax.memory models XLA:CPU's buffer assignment")
# each shape once by default, with a fixed or a cross-validated penalty; its other penalty with -m slow
@pytest.mark.parametrize(
    ("name", "n", "rules", "degree", "batch", "cv"),
    [
        pytest.param(*case, cv, id="-".join(map(str, case)) + ("-cross-validated" if cv else "-fixed"), marks=m)
        for case, default_cv in [
            (("it2pfmbl", 1000, 3, 1, 2), False),
            (("it2pfmbl", 1000, 2, 2, 1), True),
            (("lkv_paper", 1000, 1, 0, 1), True),
            (("it2pfmbl", 20000, 3, 1, 1), False),  # N > lstsq.GRAM_CHUNK: the Gram matrices summed in chunks
        ]
        for cv, m in ((default_cv, ()), (not default_cv, pytest.mark.slow))
    ],
)
def test_fit_bytes_within_stated_factor_of_compiled(name, n, rules, degree, batch, cv):
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=rules, fcm_m=1.5),
        model=ModelConfig(degree=degree),
        lstsq=LstsqConfig() if cv else LstsqConfig(ridge=1e-7, degree_penalty=0.0),
        finetune=FinetuneConfig(method="gradient", epochs=5, batch_size=256, steps_per_epoch=2),
    )
    spec = model_spec(name, cfg)
    z, u, y = _random_data(n)
    w = jnp.ones((batch, n))
    keys = jax.random.split(jax.random.key(0), batch)
    su = spec.signal_of(u)
    settings = [jnp.full(batch, v) for v in (1e-3, 1.0)]  # the per-point ridge and width
    compiled = sweep._fit_points.lower(
        sweep.shared_config(spec.config), z, y, su, w, 0 * w, keys, *settings, batch_size=batch, mesh=None
    ).compile()
    temp = compiled.memory_analysis().temp_size_in_bytes
    c = spec.config
    strengths = len(c.lstsq.strengths(c.model.degree))
    model = batch * memory.fit_point_bytes(
        n,
        c.clustering.n_rules,
        9,
        su.shape[1],
        3,
        c.model.degree,
        ls_mode=c.lstsq.mode,
        robust=c.lstsq.huber_delta is not None,
        cv_folds=c.lstsq.cv_folds if strengths > 1 else 0,
        n_strengths=strengths,
    )
    assert 1 / memory.STATED_FACTOR <= temp / model <= memory.STATED_FACTOR, (temp, model)


@pytest.mark.parametrize(("rules", "degree", "chunk"), [(6, 1, None), (6, 0, None), (3, 2, 256)])
def test_predict_bytes_within_stated_factor_of_compiled(rules, degree, chunk):
    n, d, q, m, batch = 2000, 9, 10, 3, 2
    spec = model_spec(
        "it2pfmbl", FitConfig(clustering=ClusteringConfig(n_rules=rules), model=ModelConfig(degree=degree))
    )
    k = memory.regressors(d, q, degree)
    one = init_params(
        jnp.zeros((rules, d)),
        jnp.ones((rules, d)),
        jnp.full((rules, d), 0.1),
        jnp.zeros((rules, m, k)),
        Scaler(jnp.zeros(d), jnp.ones(d), jnp.ones(q), jnp.ones(m)),
        degree=degree,
    )
    params = jax.tree.map(lambda a: jnp.broadcast_to(a, (batch, *a.shape)), one)
    z, u, _ = _random_data(n)
    compiled = sweep._predict_points.lower(
        spec.config, params, z, u, batch_size=batch, chunk_size=chunk, mesh=None
    ).compile()
    temp = compiled.memory_analysis().temp_size_in_bytes
    model = batch * (chunk or n) * memory.predict_sample_bytes(rules, d, q, m, degree)
    assert 1 / memory.STATED_FACTOR <= temp / model <= memory.STATED_FACTOR, (temp, model)


def test_batch_size_is_evened_out_and_bounded():
    assert memory.batch_size(point_bytes=100, n_points=14, free=1000) == 7  # 10 fit: 2 steps of 7
    assert memory.batch_size(point_bytes=100, n_points=14, free=10) == 1  # never below one point
    assert memory.batch_size(point_bytes=1, n_points=14, free=10**9) == 14
    assert memory.chunk_size(sample_bytes=10, n_samples=1000, n_parallel=4, free=400) == 10
    assert memory.chunk_size(sample_bytes=10, n_samples=1000, n_parallel=4, free=10**9) == 1000
    # the simulator's chunks too: 100 trials of which 30 fit are 4 chunks of 25, not 3 of 30 and a padded one
    assert memory.batch_size(point_bytes=10, n_points=100, free=300) == 25
    assert memory.batch_size(point_bytes=10, n_points=100, free=5) == 1
    assert memory.batch_size(point_bytes=10, n_points=100, free=10**9) == 100


def test_free_bytes_from_device_stats_or_host_ram(monkeypatch):
    gpu = types.SimpleNamespace(memory_stats=lambda: {"bytes_limit": 1000, "bytes_in_use": 200})
    assert memory.free_bytes(gpu) == int(memory.GPU_FRACTION * 800)
    cpu = jax.devices("cpu")[0]
    assert cpu.memory_stats() is None  # XLA:CPU keeps no pool statistics: host RAM instead
    fake = types.SimpleNamespace(virtual_memory=lambda: types.SimpleNamespace(available=8 * 2**30))
    monkeypatch.setitem(sys.modules, "psutil", fake)
    assert memory.free_bytes(cpu, sharing=2) == int(memory.CPU_FRACTION * 8 * 2**30) // 2
    monkeypatch.setitem(sys.modules, "psutil", None)  # not installed: os.sysconf
    assert memory.free_bytes(cpu) > 0


def _flat(z, u, y):
    trials, t, _ = z.shape
    return [jnp.asarray(a).reshape(trials * t, -1) for a in (z, u, y)]


def test_chunked_predictions_and_metrics_equal_unchunked(sweep3):
    spec, z, u, y, levels, masks, keys = sweep3
    zf, uf, yf = _flat(z, u, y)
    t = z.shape[1]
    w = jnp.repeat(jnp.asarray(masks, jnp.float32), t, axis=1)
    params = sweep.fit_many(spec, zf, yf, uf, w, jnp.zeros_like(w), keys, batch_size=3, devices=1)
    whole = sweep.predict_many(spec, params, zf, uf, batch_size=3, devices=1, chunk_size=None)
    for chunk in (7, 1000):  # 2394 samples: a remainder step, and few large chunks
        chunked = sweep.predict_many(spec, params, zf, uf, batch_size=3, devices=1, chunk_size=chunk)
        # every sample is the same per-sample program; only the vmap width differs, at which
        # XLA:CPU blocks the firing matmul differently: float32 tolerance, not bitwise
        np.testing.assert_allclose(chunked, whole, rtol=1e-5, atol=1e-5)
    args = (spec, z, u, y, y, masks, keys, levels)
    assert_same(
        sweep.evaluate(*args, batch_size=3, devices=1, chunk_size=None),
        sweep.evaluate(*args, batch_size=3, devices=1, chunk_size=50),
    )


@pytest.mark.slow
def test_auto_batch_size_equals_one_and_all(sweep3, monkeypatch, caplog):
    spec, z, u, y, levels, masks, keys = sweep3
    args = (spec, z, u, y, y, masks, keys, levels)
    one = sweep.evaluate(*args, batch_size=1, devices=1)
    every = sweep.evaluate(*args, batch_size=3, devices=1)
    # the sweep logs its plan through the "fuzzyjax" logger at INFO
    with caplog.at_level(logging.INFO, logger="fuzzyjax"):
        auto = sweep.evaluate(*args, devices=1)  # the default: "auto"
    assert "batch_size auto = 3 of 3 points" in caplog.text
    caplog.clear()
    # room for two points only: the auto batch evens 3 points out to 2 steps of 2
    point = memory.fit_point_bytes(z.shape[0] * z.shape[1], 2, z.shape[2], u.shape[2], y.shape[2], 1)
    monkeypatch.setattr(memory, "free_bytes", lambda device, sharing=1: 2 * point + 1)
    with caplog.at_level(logging.INFO, logger="fuzzyjax"):
        two = sweep.evaluate(*args, devices=1)
    assert "batch_size auto = 2 of 3 points" in caplog.text
    for res in (every, auto, two):
        assert_same(one, res)


def test_bad_batch_and_chunk_sizes_name_the_field(sweep3):
    spec, z, u, y, levels, masks, keys = sweep3
    args = (spec, z, u, y, y, masks, keys, levels)
    for bad in (0, -3, 2.5, "all", True):
        with pytest.raises(ValueError, match=r"^sweep\.batch_size: must be 'auto', None or an integer"):
            sweep.evaluate(*args, batch_size=bad)
    with pytest.raises(ValueError, match=r"^chunk_size: must be 'auto'"):
        sweep.evaluate(*args, chunk_size=0)
    fit = {"clustering": {"n_rules": 2}}
    assert from_dict(FewshotConfig, {"fit": fit}).sweep.batch_size == "auto"
    assert from_dict(FewshotConfig, {"sweep": {"batch_size": 4}, "fit": fit}).sweep.batch_size == 4
    with pytest.raises(ValueError, match=r"^sweep\.batch_size: must be 'auto' or an integer >= 1, got 0"):
        from_dict(FewshotConfig, {"sweep": {"batch_size": 0}, "fit": fit})
    with pytest.raises(ValueError, match=r"^sweep\.batch_size: must be int or 'auto', got 2\.5"):
        from_dict(FewshotConfig, {"sweep": {"batch_size": 2.5}, "fit": fit})
