"""The variable-projection methods (hybrid, and Levenberg–Marquardt by optimistix) and the consequent penalty."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fuzzyjax
from fuzzyjax import ClusteringConfig, FinetuneConfig, FitConfig, LstsqConfig, ModelConfig
from fuzzyjax.fit import Penalty, coefficient_penalty, fit_rules, initial_centres
from fuzzyjax.model import rule_weights_one, standardise
from fuzzyjax.polynomial import consequent_features
from fuzzyjax.train import Batch, init_state, lm_residuals, loss, projected_objective, run_epochs, solve_consequents


def _problem(n=240, seed=0):
    rng = np.random.default_rng(seed)
    z = rng.uniform(-2, 2, (n, 2))
    y = np.sin(1.5 * z[:, 0]) + 0.3 * z[:, 1] ** 2 + 0.05 * rng.normal(size=n)
    return z, y


def _ls_params(z, y, lstsq, degree=1, n_rules=4, membership="gauss_std", reduction="b_weighted"):
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=n_rules),
        model=ModelConfig(degree=degree, membership=membership, type_reduction=reduction),
        lstsq=lstsq,
        finetune=FinetuneConfig(epochs=0),
    )
    params = fuzzyjax.fit(z, y, config=cfg, key=0)
    # move b off 1/2 so that the b-weighted reduction is not Nie–Tan's
    return dataclasses.replace(params, raw_b=params.raw_b + jnp.linspace(-0.5, 0.5, params.n_rules)[:, None])


def _batch(params, z, y, ls):
    z, y = jnp.asarray(z), jnp.asarray(y).reshape(-1, 1)
    pen = coefficient_penalty(
        z.shape[1], params.degree, 1, Penalty(jnp.asarray(ls.ridge), jnp.asarray(ls.degree_penalty))
    )
    n = z.shape[0]
    return Batch(z, jnp.ones((n, 1)), y, jnp.ones(n), jnp.zeros(n), penalty=pen)


def _premise_fd(f, params, eps=1e-6):
    """Central finite differences of ``f`` w.r.t. every premise leaf (float64)."""
    out = {}
    for name in ("centres", "raw_sigma", "raw_uncertainty", "raw_b"):
        a = np.asarray(getattr(params, name))
        g = np.zeros_like(a)
        for idx in np.ndindex(a.shape):
            step = np.zeros_like(a)
            step[idx] = eps
            hi = f(dataclasses.replace(params, **{name: jnp.asarray(a + step)}))
            lo = f(dataclasses.replace(params, **{name: jnp.asarray(a - step)}))
            g[idx] = (hi - lo) / (2 * eps)
        out[name] = g
    return out


@pytest.mark.parametrize(
    "ls",
    [
        LstsqConfig(mode="global", huber_delta=None, ridge=1e-4, degree_penalty=1e-3),
        pytest.param(
            LstsqConfig(mode="local", huber_delta=None, ridge=1e-3, degree_penalty=0.0), marks=pytest.mark.slow
        ),
    ],
    ids=["envelope", "through-solve"],
)
def test_projected_gradient_matches_finite_differences(x64, ls):
    z, y = _problem()
    params = _ls_params(z, y, ls)
    batch = _batch(params, z, y, ls)
    cfg = FinetuneConfig(method="hybrid")

    @jax.jit
    def value(p):  # L(p, theta*(p)) with the solve inside, nothing held fixed
        p = dataclasses.replace(p, theta=solve_consequents(p, batch, ls))
        return projected_objective(p, batch, cfg, ls)

    true_value = lambda p: float(value(p))

    at_optimum = dataclasses.replace(params, theta=solve_consequents(params, batch, ls))
    grad = jax.grad(projected_objective)(at_optimum, batch, cfg, ls)
    fd = _premise_fd(true_value, at_optimum)
    for name, g in fd.items():
        np.testing.assert_allclose(np.asarray(getattr(grad, name)), g, rtol=2e-5, atol=1e-10, err_msg=name)
    assert max(np.abs(g).max() for g in fd.values()) > 1e-4  # the check is not vacuous


@pytest.mark.parametrize("reduction", ["b_weighted", "nie_tan", "km"])
def test_solved_consequents_are_the_numpy_least_squares_optimum(x64, reduction):
    """The hybrid's consequents are the ridge LS of the model's own mixing weights (NumPy)."""
    z, y = _problem(160)
    ls = LstsqConfig(mode="global", huber_delta=None, ridge=1e-5, degree_penalty=1e-3)
    params = _ls_params(z, y, ls, degree=1, n_rules=3, reduction=reduction)
    batch = _batch(params, z, y, ls)
    theta = np.asarray(solve_consequents(params, batch, ls))
    z_std, u_std = standardise(params, batch.z, batch.u)
    feats = np.asarray(jax.vmap(consequent_features, in_axes=(0, 0, None))(z_std, u_std, 1))
    mix = np.asarray(jax.vmap(rule_weights_one, in_axes=(None, 0, 0))(params, z_std, u_std))[:, :, 0]
    X = (mix[:, :, None] * feats[:, None, :]).reshape(len(y), -1)
    target = y / float(params.scaler.y_scale[0])
    pen = np.tile(np.asarray(batch.penalty), params.n_rules) * len(y)
    ref = np.linalg.solve(X.T @ X + np.diag(pen), X.T @ target)
    np.testing.assert_allclose(theta[:, 0].reshape(-1), ref, rtol=1e-7, atol=1e-9)
    if reduction == "km":  # new consequents move KM's switch points: the next step re-weights
        return
    # and the model with them predicts X @ theta: the weights are the ones the reduction mixes with
    pred = np.asarray(fuzzyjax.predict(dataclasses.replace(params, theta=jnp.asarray(theta)), z))[:, 0]
    np.testing.assert_allclose(pred, X @ ref * float(params.scaler.y_scale[0]), rtol=1e-6, atol=1e-9)


# every reduction by default, each with all rows or with gathered stopping rows; the two other
# pairings of b_weighted and km (about 12 s each) with -m slow
@pytest.mark.parametrize(
    ("reduction", "gathered"),
    [
        pytest.param("b_weighted", False, id="all-rows-b_weighted"),
        pytest.param("b_weighted", True, id="stop-rows-b_weighted", marks=pytest.mark.slow),
        pytest.param("nie_tan", False, id="all-rows-nie_tan"),
        pytest.param("nie_tan", True, id="stop-rows-nie_tan"),
        pytest.param("km", False, id="all-rows-km", marks=pytest.mark.slow),
        pytest.param("km", True, id="stop-rows-km"),
    ],
)
def test_hybrid_epoch_records_the_stopping_loss_of_its_result(x64, reduction, gathered):
    """The stopping loss a hybrid epoch records (from the LS's own firing, or for KM evaluated
    anew) is the plain loss of the parameters it ends with, on the validation rows."""
    z, y = _problem(200)
    ls = LstsqConfig(mode="global", huber_delta=None, ridge=1e-5, degree_penalty=0.0)
    params = _ls_params(z, y, ls, n_rules=3, reduction=reduction)
    val = np.arange(len(y)) % 5 == 0
    batch = _batch(params, z, y, ls)._replace(train_w=jnp.asarray(~val, float), val_w=jnp.asarray(val, float))
    if gathered:
        batch = batch._replace(stop_rows=jnp.asarray(np.concatenate([np.nonzero(val)[0], [len(y)] * 3])))
    cfg = FinetuneConfig(method="hybrid", epochs=3, val_fraction=0.0)
    state = run_epochs(init_state(params, batch, jax.random.key(0), cfg, ls), batch, 1, cfg, ls)
    want = loss(state.params, batch.z, batch.u, batch.y, batch.val_w, cfg)
    np.testing.assert_allclose(float(state.history[0, 1]), float(want), rtol=1e-10)


def test_hybrid_fit_reaches_the_exact_optimum_of_a_linear_problem(x64):
    """Target linear in the consequents' regressors: the hybrid fit interpolates it."""
    rng = np.random.default_rng(3)
    z = rng.uniform(-1, 1, (300, 2))
    y = 1.0 + 2.0 * z[:, 0] - 0.5 * z[:, 1]  # any rule mix reproduces an affine target exactly
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=3),
        lstsq=LstsqConfig(mode="global", huber_delta=None, ridge=1e-14, degree_penalty=0.0),
        finetune=FinetuneConfig(method="hybrid", epochs=20, val_fraction=0.0),
    )
    params, info = fuzzyjax.fit(z, y, config=cfg, key=0, return_info=True)
    assert int(info.train_state.step) == 20
    np.testing.assert_allclose(np.asarray(fuzzyjax.predict(params, z))[:, 0], y, atol=1e-9)


@pytest.mark.slow
def test_hybrid_training_lowers_the_loss_and_moves_only_the_premise():
    z, y = _problem(400)
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=4),
        lstsq=LstsqConfig(mode="global", huber_delta=None, ridge=1e-6, degree_penalty=0.0),
        finetune=FinetuneConfig(method="hybrid", epochs=200, val_fraction=0.0, patience=1000),
    )
    params, info = fuzzyjax.fit(z, y, config=cfg, key=0, return_info=True)
    hist = np.asarray(info.train_state.history)
    assert hist[-1, 0] < 0.7 * hist[0, 0]
    assert not np.allclose(np.asarray(params.centres), np.asarray(info.ls_params.centres))
    # the consequents of the result are the LS optimum of its premise
    ls = cfg.lstsq
    batch = _batch(params, z, y, ls)._replace(z=jnp.asarray(z, jnp.float32), y=jnp.asarray(y, jnp.float32)[:, None])
    np.testing.assert_allclose(
        np.asarray(params.theta), np.asarray(solve_consequents(params, batch, ls)), rtol=2e-3, atol=2e-4
    )


def test_degree_penalty_shrinks_toward_takagi_sugeno(x64):
    """A huge degree penalty leaves only the constant monomial: the T-S (degree-0) model."""
    z, y = _problem(300)
    base = dict(clustering=ClusteringConfig(n_rules=3), finetune=FinetuneConfig(epochs=0))
    poly = fuzzyjax.fit(
        z,
        y,
        config=FitConfig(model=ModelConfig(degree=2), lstsq=LstsqConfig(ridge=1e-6, degree_penalty=1e9), **base),
        key=0,
    )
    ts = fuzzyjax.fit(
        z,
        y,
        config=FitConfig(model=ModelConfig(degree=0), lstsq=LstsqConfig(ridge=1e-6, degree_penalty=0.0), **base),
        key=0,
    )
    assert np.abs(np.asarray(poly.theta[..., 1:])).max() < 1e-6
    np.testing.assert_allclose(np.asarray(poly.theta[..., :1]), np.asarray(ts.theta), rtol=1e-5, atol=1e-8)


def test_penalty_is_in_the_training_objective():
    """Gradient training with a strong ridge ends with smaller consequents than without."""
    z, y = _problem(300)
    norms = []
    for ridge in (1e-8, 1e-1):
        cfg = FitConfig(
            clustering=ClusteringConfig(n_rules=3),
            lstsq=LstsqConfig(ridge=ridge, degree_penalty=0.0),
            finetune=FinetuneConfig(method="gradient", epochs=100, val_fraction=0.0, patience=1000),
        )
        params = fuzzyjax.fit(z, y, config=cfg, key=0)
        norms.append(float(jnp.sum(params.theta**2)))
    assert norms[1] < 0.5 * norms[0]


def test_hybrid_refuses_minibatches():
    with pytest.raises(ValueError, match="finetune.batch_size"):
        FitConfig(finetune=FinetuneConfig(method="hybrid", batch_size=32))


LM_LS = LstsqConfig(mode="global", huber_delta=None, ridge=1e-4, degree_penalty=1e-3)


def test_residuals_are_the_projected_objective(x64):
    """Half the squared norm of the LM residuals is the hybrid method's objective L(p, theta*(p))."""
    z, y = _problem(200)
    params = _ls_params(z, y, LM_LS, degree=2)
    batch = _batch(params, z, y, LM_LS)._replace(train_w=jnp.asarray(np.random.default_rng(1).uniform(0, 2, 200)))
    params = dataclasses.replace(params, theta=solve_consequents(params, batch, LM_LS))
    cfg = FinetuneConfig(method="lm")
    premise = {f: getattr(params, f) for f in ("centres", "raw_sigma", "raw_uncertainty", "raw_b")}
    res, _ = lm_residuals(premise, (params, batch), LM_LS)
    half = 0.5 * sum(float(jnp.sum(r**2)) for r in res)
    np.testing.assert_allclose(half, float(projected_objective(params, batch, cfg, LM_LS)), rtol=1e-12)


def _two_rule_truth():
    """Noise-free data of a known 2-rule, degree-1 model on a 1-D premise (nonlinear in the premise)."""
    z = np.linspace(-3, 3, 161)[:, None]
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=2),
        lstsq=LstsqConfig(mode="global", huber_delta=None, ridge=1e-12, degree_penalty=0.0),
        finetune=FinetuneConfig(epochs=0),
    )
    truth = fuzzyjax.fit(z, np.tanh(z[:, 0]), config=cfg, key=0)
    truth = dataclasses.replace(truth, centres=jnp.asarray([[-1.0], [1.2]]), raw_sigma=truth.raw_sigma - 0.3)
    y = np.asarray(fuzzyjax.predict(truth, z))[:, 0]
    return z, y, cfg


@pytest.mark.slow
def test_lm_recovers_a_known_model_where_adam_does_not(x64):
    z, y, cfg = _two_rule_truth()
    losses = {}
    for method in ("lm", "hybrid"):
        c = dataclasses.replace(cfg, finetune=FinetuneConfig(method=method, epochs=60, val_fraction=0.0, patience=1000))
        params, info = fuzzyjax.fit(z, y, config=c, key=0, return_info=True)
        losses[method] = float(np.nanmin(np.asarray(info.train_state.history)[:, 0]))
        if method == "lm":
            np.testing.assert_allclose(np.asarray(fuzzyjax.predict(params, z))[:, 0], y, atol=1e-6)
            hist = np.asarray(info.train_state.history)[:, 0]
            assert np.all(np.diff(hist) <= 1e-15)  # accepted steps only: never uphill
    assert losses["lm"] < 1e-10 and losses["lm"] < 1e-3 * losses["hybrid"], losses


# 35-40 s of LM compilation on the 2-core CI; the default methods' vmap = loop tests run by default
@pytest.mark.slow
def test_lm_under_vmap_matches_separate_fits():
    z, y = _problem(160)
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=3),
        model=ModelConfig(degree=1),
        lstsq=LM_LS,
        finetune=FinetuneConfig(method="lm", epochs=8, val_fraction=0.0),
    )
    z, y = jnp.asarray(z, jnp.float32), jnp.asarray(y, jnp.float32)[:, None]
    u = jnp.ones((len(z), 1), jnp.float32)
    w = jnp.stack([jnp.ones(len(z)), (jnp.arange(len(z)) % 3 > 0).astype(jnp.float32)])
    centres0 = initial_centres(z, jnp.ones(len(z)), cfg, jax.random.key(0))
    keys = jax.random.split(jax.random.key(1), 2)
    # one compilation for both separate fits (the LM loop compiles slowly)
    run = jax.jit(lambda wi, k: fit_rules(z, y, u, wi, jnp.zeros(len(z)), centres0, k, cfg)[0].centres)
    batched = jax.vmap(run)(w, keys)
    for i in range(2):
        np.testing.assert_allclose(batched[i], run(w[i], keys[i]), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(
    "finetune, message",
    [
        (dict(method="lm", loss="huber"), "finetune.loss: must be 'mse' for method 'lm'"),
        (dict(method="lm", freeze=("centres", "spreads", "type_reduction")), "finetune.freeze: method 'lm'"),
        (dict(method="lm", batch_size=64), "finetune.batch_size: must be null for method 'lm'"),
    ],
)
def test_lm_config_errors(finetune, message):
    with pytest.raises(ValueError, match=message):
        FinetuneConfig(**finetune)
