import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fuzzyjax
from fuzzyjax import FinetuneConfig, FitConfig
from fuzzyjax.train import Batch, finetune, init_state, is_done, loss, run_epochs


@pytest.fixture(scope="module")
def problem():
    rng = np.random.default_rng(0)
    x = rng.uniform(-3, 3, (600, 2)).astype(np.float32)
    y = (np.sin(x[:, 0]) * np.cos(x[:, 1]) + 0.05 * rng.normal(size=600)).astype(np.float32)[:, None]
    params = fuzzyjax.fit(x, y, config=FitConfig(finetune=FinetuneConfig(epochs=0)), key=0)
    val = (np.arange(600) >= 450).astype(np.float32)
    batch = Batch(jnp.asarray(x), jnp.ones((600, 1)), jnp.asarray(y), jnp.asarray(1 - val), jnp.asarray(val))
    return params, batch


def leaves_equal(a, b):
    def raw(x):
        return jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x

    for la, lb in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(raw(la)), np.asarray(raw(lb)))


def test_loss_matches_numpy(problem):
    params, batch = problem
    cfg = FinetuneConfig(method="gradient")
    pred = np.asarray(fuzzyjax.predict(params, batch.z, batch.u))
    r = (pred - np.asarray(batch.y)) / np.asarray(params.scaler.y_scale)
    w = np.asarray(batch.train_w)
    want = np.sum(w[:, None] * 0.5 * r**2) / w.sum()
    assert float(loss(params, batch.z, batch.u, batch.y, batch.train_w, cfg)) == pytest.approx(want, rel=1e-4)


@pytest.mark.parametrize("batch_size", [None, 128])
@pytest.mark.parametrize("kind", ["mse", "huber"])
def test_finetuning_lowers_training_loss_and_keeps_best_validation(problem, batch_size, kind):
    params, batch = problem
    cfg = FinetuneConfig(method="gradient", epochs=60, batch_size=batch_size, loss=kind, patience=1000)
    state = jax.jit(finetune, static_argnames="cfg")(params, batch, jax.random.key(0), cfg)
    hist = np.asarray(state.history)
    assert hist[-1, 0] < hist[0, 0]
    start_val = float(loss(params, batch.z, batch.u, batch.y, batch.val_w, cfg))
    assert float(state.best_val) <= start_val
    assert float(state.best_val) == pytest.approx(np.nanmin(np.r_[hist[:, 1], start_val]), rel=1e-6)


def test_frozen_groups_do_not_move(problem):
    params, batch = problem
    cfg = FinetuneConfig(method="gradient", epochs=20, freeze=("centres", "spreads"), patience=1000)
    state = finetune(params, batch, jax.random.key(0), cfg)
    p = state.params
    leaves_equal(
        (p.centres, p.raw_sigma, p.raw_uncertainty, p.scaler),
        (params.centres, params.raw_sigma, params.raw_uncertainty, params.scaler),
    )
    assert not np.allclose(p.theta, params.theta)
    assert not np.allclose(p.raw_b, params.raw_b)


def test_early_stopping_fires(problem):
    params, batch = problem
    # a huge learning rate diverges at once: validation never improves, patience ends the run
    cfg = FinetuneConfig(method="gradient", epochs=500, learning_rate=50.0, patience=5)
    state = finetune(params, batch, jax.random.key(0), cfg)
    assert bool(is_done(state, cfg)) and int(state.step) < 500
    leaves_equal(state.best_params, params)


def test_resumed_run_equals_uninterrupted_run(problem):
    params, batch = problem
    cfg = FinetuneConfig(method="gradient", epochs=30, batch_size=200, patience=1000)
    full = finetune(params, batch, jax.random.key(3), cfg)
    state = init_state(params, batch, jax.random.key(3), cfg)
    for _ in range(3):  # three pieces of 10 epochs, as a checkpointed run would do
        state = run_epochs(state, batch, 10, cfg)
    assert int(state.step) == int(full.step) == 30
    leaves_equal(state, full)


def test_vmap_over_keys_matches_loop(problem):
    params, batch = problem
    cfg = FinetuneConfig(method="gradient", epochs=15, batch_size=150)
    keys = jax.random.split(jax.random.key(5), 3)
    batched = jax.vmap(lambda k: finetune(params, batch, k, cfg))(keys)
    single_fit = jax.jit(lambda k: finetune(params, batch, k, cfg))  # one program for the three keys
    for i in range(3):
        single = single_fit(keys[i])
        np.testing.assert_allclose(batched.best_params.theta[i], single.best_params.theta, rtol=1e-4, atol=1e-5)
