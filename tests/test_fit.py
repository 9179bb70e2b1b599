import dataclasses
import functools
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fuzzyjax
from fuzzyjax import ClusteringConfig, FinetuneConfig, FitConfig, LstsqConfig, ModelConfig
from fuzzyjax.model import Scaler, init_params
from fuzzyjax.polynomial import n_monomials

LS_ONLY = FitConfig(finetune=FinetuneConfig(epochs=0))


def true_system(dtype):
    """A known 3-rule IT2 polynomial fuzzy system (degree 2, u = [1, s]) with blob premises."""
    d, q, m, deg = 2, 2, 2, 2
    k = n_monomials(d, deg) * q
    rng = np.random.default_rng(0)
    centres = np.array([[-2.0, 0.0], [2.0, 1.5], [0.0, -2.5]])
    scaler = Scaler(
        z_mean=jnp.zeros(d, dtype), z_scale=jnp.ones(d, dtype), u_scale=jnp.ones(q, dtype), y_scale=jnp.ones(m, dtype)
    )
    # narrow true rules: cross-firing between blobs is below 1e-20, so each blob is locally polynomial
    p = init_params(
        jnp.asarray(centres, dtype),
        jnp.full((3, d), 0.25, dtype),
        jnp.full((3, d), 0.05, dtype),
        jnp.asarray(rng.normal(size=(3, m, k)), dtype),
        scaler,
        degree=deg,
    )
    return p, centres


def blob_data(centres, n_per, dtype, seed=1):
    rng = np.random.default_rng(seed)
    z = np.concatenate([c + 0.08 * rng.normal(size=(n_per, 2)) for c in centres])
    u = np.c_[np.ones(len(z)), rng.uniform(-1, 1, len(z))]
    return jnp.asarray(z, dtype), jnp.asarray(u, dtype)


@pytest.mark.parametrize("mode", ["local", "global"])
def test_recovers_known_polynomial_fuzzy_system(x64, mode):
    true, centres = true_system(jnp.float64)
    z, u = blob_data(centres, 150, jnp.float64)
    y = fuzzyjax.predict(true, z, u)
    cfg = FitConfig(
        model=ModelConfig(degree=2),
        lstsq=LstsqConfig(mode=mode, ridge=1e-13, degree_penalty=0.0),
        finetune=FinetuneConfig(epochs=0),
        clustering=ClusteringConfig(radius=0.3),
    )
    params = fuzzyjax.fit(z, y, u, config=cfg, key=0)
    assert params.n_rules == 3
    found = np.asarray(params.centres * params.scaler.z_scale[None] + params.scaler.z_mean[None])
    np.testing.assert_allclose(found[np.lexsort(found.T[::-1])], centres[np.lexsort(centres.T[::-1])], atol=0.05)
    zt, ut = blob_data(centres, 50, jnp.float64, seed=2)
    yt = fuzzyjax.predict(true, zt, ut)
    err = np.abs(np.asarray(fuzzyjax.predict(params, zt, ut) - yt)).max()
    assert err < 1e-8 * float(jnp.abs(yt).max())


def smooth_problem(n, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-3, 3, (n, 2))
    return x, np.sin(x[:, 0]) * np.cos(x[:, 1])


def nrmse(pred, y):
    return float(np.sqrt(np.mean((np.asarray(pred).reshape(y.shape) - y) ** 2)) / y.std())


def test_defaults_give_a_good_model_on_smooth_regression():
    x, y = smooth_problem(1500, 0)
    noisy = y + 0.02 * np.random.default_rng(1).normal(size=y.shape)
    params = fuzzyjax.fit(x, noisy, key=0)
    xt, yt = smooth_problem(1000, 2)
    assert nrmse(fuzzyjax.predict(params, xt), yt) < 0.05


def test_defaults_identify_a_nonlinear_spring_damper():
    dt = 0.01
    t = np.arange(2500) * dt
    x = 0.5 * np.sin(1.3 * t) + 0.3 * np.sin(3.1 * t + 1)
    v = np.gradient(x, dt)
    z, u = fuzzyjax.dynamics_inputs(x[:, None], v[:, None], dt)
    a, vv, xx = np.asarray(u[:, 0]), np.asarray(u[:, 1]), np.asarray(u[:, 2])
    force = 0.5 * a + (0.3 + 2 * xx**2) * vv + 4 * xx + 8 * xx**3
    tr = np.arange(len(force)) < 1800
    params = fuzzyjax.fit(z[tr], force[tr], u[tr], key=0)
    assert nrmse(fuzzyjax.predict(params, z[~tr], u[~tr]), force[~tr]) < 0.05


# km (16 s) with -m slow: a km training epoch is checked by default in tests/test_hybrid.py
@pytest.mark.parametrize("type_reduction", ["b_weighted", pytest.param("km", marks=pytest.mark.slow)])
def test_finetuning_improves_or_keeps_validation_error(type_reduction):
    """Also through the batched Karnik–Mendel reducer (its custom JVP inside the training loss)."""
    x, y = smooth_problem(800, 3)
    y = y + 0.05 * np.random.default_rng(4).normal(size=y.shape)
    val = np.zeros(len(y))
    val[600:] = 1.0
    cfg = FitConfig(model=ModelConfig(type_reduction=type_reduction), finetune=FinetuneConfig(epochs=200))
    params, info = fuzzyjax.fit(x, y, config=cfg, weights=1 - val, val_weights=val, key=0, return_info=True)
    mse = lambda p: float(np.mean((np.asarray(fuzzyjax.predict(p, x[600:]))[:, 0] - y[600:]) ** 2))
    assert mse(params) <= mse(info.ls_params) * (1 + 1e-6)
    assert mse(params) < 0.9 * mse(info.ls_params)  # and it does help on this problem
    hist = np.asarray(info.train_state.history)
    assert np.isfinite(hist[0]).all()


def test_zero_weights_equal_fitting_the_subset():
    x, y = smooth_problem(600, 5)
    keep = np.random.default_rng(6).uniform(size=600) < 0.5
    a = fuzzyjax.fit(x, y, weights=keep.astype(float), config=LS_ONLY, key=3)
    b = fuzzyjax.fit(x[keep], y[keep], config=LS_ONLY, key=3)
    xt, _ = smooth_problem(200, 7)
    np.testing.assert_allclose(fuzzyjax.predict(a, xt), fuzzyjax.predict(b, xt), rtol=1e-3, atol=1e-4)


# km compiles its sort-based type reduction in every fit (19 s): b_weighted runs by default
@pytest.mark.parametrize("type_reduction", ["b_weighted", pytest.param("km", marks=pytest.mark.slow)])
def test_vmap_over_weights_and_keys_equals_separate_fits(type_reduction):
    x, y = smooth_problem(400, 8)
    z, yy, u, _, _ = fuzzyjax.fit.__globals__["check_data"](x, y)
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=4),
        model=ModelConfig(type_reduction=type_reduction),
        finetune=FinetuneConfig(epochs=20),
    )
    rng = np.random.default_rng(9)
    W = jnp.asarray((rng.uniform(size=(3, 400)) < 0.6).astype(np.float32))
    keys = jax.random.split(jax.random.key(0), 3)
    centres0 = jnp.asarray(fuzzyjax.initial_centres(z, jnp.ones(400), cfg, jax.random.key(1)))
    core = functools.partial(fuzzyjax.fit_rules, config=cfg)
    batched, _ = jax.vmap(core, in_axes=(None, None, None, 0, None, None, 0))(
        z, yy, u, W, jnp.zeros(400), centres0, keys
    )
    single_fit = jax.jit(core)  # one program for the three fits
    for i in range(3):
        single, _ = single_fit(z, yy, u, W[i], jnp.zeros(400), centres0, keys[i])
        for a, b in zip(jax.tree_util.tree_leaves(single), jax.tree_util.tree_leaves(batched)):
            np.testing.assert_allclose(a, b[i], rtol=2e-3, atol=2e-4)


# the three cases share the gather: "validation set" (8 s) runs by default, the others (32 s, 17 s) with -m slow
@pytest.mark.parametrize(
    "case",
    [
        pytest.param("random split", marks=pytest.mark.slow),
        "validation set",
        pytest.param("training loss", marks=pytest.mark.slow),
    ],
)
def test_gathered_early_stopping_rows_equal_all_rows(x64, case):
    """``stop_rows`` = the sweep's count of early-stopping rows gives the same fine-tuning as the
    loss over all rows (float64: the same sums up to rounding); one row fewer drops a row. The
    gradient method, as the sweeps fine-tune: the hybrid reads its stopping loss off the rows its
    LS has evaluated anyway, all of them."""
    from fuzzyjax.fit import stage_keys
    from fuzzyjax.sweep import _stop_counts

    x, y = smooth_problem(400, 8)
    z, yy, u, _, _ = fuzzyjax.fit.__globals__["check_data"](x, y)
    rng = np.random.default_rng(11)
    w = jnp.asarray((rng.uniform(size=400) < 0.6).astype(np.float64))
    vw = jnp.zeros(400)
    if case == "validation set":
        vw = jnp.where(w > 0, 0.0, jnp.asarray(rng.uniform(size=400) < 0.3, jnp.float64))
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=3),
        finetune=FinetuneConfig(
            method="gradient", epochs=15, patience=4, val_fraction=0.0 if case == "training loss" else 0.2
        ),
    )
    key = jax.random.key(4)
    count = int(_stop_counts(w[None], vw[None], key[None], cfg)[0])
    expected = {"random split": (40, 140), "validation set": (30, 80), "training loss": (200, 280)}[case]
    assert expected[0] < count < expected[1]
    centres0 = jnp.asarray(fuzzyjax.initial_centres(z, jnp.ones(400), cfg, jax.random.key(1)))
    k_fit = stage_keys(key)[1]
    hist = {
        rows: np.asarray(fuzzyjax.fit_rules(z, yy, u, w, vw, centres0, k_fit, cfg, rows)[1].train_state.history)
        for rows in (None, count, count - 1)
    }
    np.testing.assert_allclose(hist[count], hist[None], rtol=1e-12)
    assert np.nanmax(np.abs(hist[count - 1][:, 1] - hist[None][:, 1])) > 1e-9


def test_deterministic_from_seed_and_no_recompile():
    x, y = smooth_problem(300, 10)
    cfg = FitConfig(finetune=FinetuneConfig(epochs=10))
    a = fuzzyjax.fit(x, y, config=cfg, key=7)
    size = fuzzyjax.fit_rules._cache_size()
    b = fuzzyjax.fit(x, y, config=cfg, key=7)
    assert fuzzyjax.fit_rules._cache_size() == size
    for la, lb in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(la, lb)


def test_warns_when_data_are_too_few_for_the_coefficients():
    x, y = smooth_problem(12, 11)
    cfg = FitConfig(
        clustering=ClusteringConfig(n_rules=3), model=ModelConfig(degree=3), finetune=FinetuneConfig(epochs=0)
    )
    with pytest.warns(fuzzyjax.FuzzyjaxWarning, match="too few training samples"):
        params = fuzzyjax.fit(x, y, config=cfg, key=0)
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree_util.tree_leaves(params))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(z=np.zeros((10, 2)), y=np.zeros(9)), "y: must be"),
        (dict(z=np.zeros(10), y=np.zeros(10)), "z: must be"),
        (dict(z=np.zeros((10, 2)), y=np.zeros(10), u=np.zeros((9, 1))), "u: must be"),
        (dict(z=np.full((10, 2), np.nan), y=np.zeros(10)), "z: contains NaN"),
        (dict(z=np.zeros((10, 2)), y=np.full(10, np.inf)), "y: contains NaN"),
        (dict(z=np.zeros((10, 2)), y=np.zeros(10), weights=np.zeros(10)), "weights: the selection is empty"),
        (dict(z=np.zeros((10, 2)), y=np.zeros(10), weights=-np.ones(10)), "weights: must be nonnegative"),
        (dict(z=np.zeros((10, 2)), y=np.zeros(10), weights=np.ones(3)), "weights: must have shape"),
        (
            dict(
                z=np.random.default_rng(0).normal(size=(10, 2)),
                y=np.zeros(10),
                config=FitConfig(clustering=ClusteringConfig(n_rules=11)),
            ),
            "clustering.n_rules",
        ),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        fuzzyjax.fit(**kwargs)


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: ModelConfig(degree=4), "^model.degree: must be in 0..3, got 4$"),
        (lambda: ClusteringConfig(n_rules=0), "^clustering.n_rules: must be null or in 1..256, got 0$"),
        (lambda: dataclasses.replace(FitConfig().finetune, epochs=-1), "^finetune.epochs: must be >= 0, got -1$"),
    ],
)
def test_configs_validate_when_built(build, match):
    """Every way of building a config validates it, ``dataclasses.replace`` included."""
    with pytest.raises(ValueError, match=match):
        build()


def test_config_from_dict_errors_name_the_key_path():
    from fuzzyjax.schema import from_dict

    cfg = from_dict(FitConfig, {"model": {"degree": 2}, "finetune": {"freeze": ["centres"]}})
    assert cfg.model.degree == 2 and cfg.finetune.freeze == ("centres",)
    with pytest.raises(ValueError, match=r"model: unknown key\(s\) \['degre'\]"):
        from_dict(FitConfig, {"model": {"degre": 2}})
    with pytest.raises(ValueError, match="model.degree: must be int"):
        from_dict(FitConfig, {"model": {"degree": "2"}})
    with pytest.raises(ValueError, match="lstsq.ridge: must be finite and > 0"):
        from_dict(FitConfig, {"lstsq": {"ridge": 0.0}})
    with pytest.raises(ValueError, match="finetune.freeze: unknown group"):
        from_dict(FitConfig, {"finetune": {"freeze": ["everything"]}})


def _smooth_problem():
    z = np.random.default_rng(0).uniform(-2, 2, (200, 2)).astype(np.float32)
    return z, np.sin(z[:, 0])


SCALE_CONFIG = FitConfig(clustering=ClusteringConfig(n_rules=3), finetune=FinetuneConfig(epochs=20))


# 1e30 (20 s) with -m slow: the same overflow-free statistics as 1e20
@pytest.mark.parametrize("scale", [1e20, pytest.param(1e30, marks=pytest.mark.slow)])
def test_a_huge_unit_fits_the_same_model(scale):
    """Targets or premises in another unit give the same model in that unit: the scaler's
    statistics are computed without squaring values whose squares overflow float32."""
    z, y = _smooth_problem()
    base = np.asarray(fuzzyjax.predict(fuzzyjax.fit(z, y, config=SCALE_CONFIG), z))
    scaled_y = fuzzyjax.fit(z, y * scale, config=SCALE_CONFIG)
    np.testing.assert_allclose(np.asarray(fuzzyjax.predict(scaled_y, z)) / scale, base, rtol=1e-4, atol=1e-5)
    scaled_z = fuzzyjax.fit(z * scale, y, config=SCALE_CONFIG)
    np.testing.assert_allclose(np.asarray(fuzzyjax.predict(scaled_z, z * scale)), base, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(
    "which, message",
    [
        # where the overflow first shows depends on the arithmetic; the cause is the magnitude
        ("y", r"^fit: the (least squares|clustering) gave NaN or inf \(.*\); targets \(y\) of magnitude 1e\+38"),
        ("z", r"^fit: the (standardisation|clustering) gave NaN or inf \(.*\); premises \(z\) of magnitude 2e\+38"),
    ],
)
def test_data_at_the_limit_of_float32_fit_the_same_model_or_raise_naming_the_stage(which, message):
    """Either the same model in that unit (XLA:GPU's arithmetic stayed finite there on an H200)
    or one error naming the stage and the magnitude (XLA:CPU overflows): never NaN output."""
    z, y = _smooth_problem()
    big = dict(z=z, y=y)
    big[which] = big[which] * np.float32(1e38)
    try:
        model = fuzzyjax.fit(**big, config=SCALE_CONFIG)
    except ValueError as e:
        assert re.match(message, str(e)), str(e)
        return
    base = np.asarray(fuzzyjax.predict(fuzzyjax.fit(z, y, config=SCALE_CONFIG), z))
    pred = np.asarray(fuzzyjax.predict(model, big["z"])) / (np.float32(1e38) if which == "y" else 1)
    np.testing.assert_allclose(pred, base, rtol=1e-3, atol=1e-4)


def test_values_beyond_float32_are_named_not_called_inf():
    z, y = _smooth_problem()
    with pytest.raises(ValueError, match=r"^y: values of magnitude up to 1e\+300 do not fit float32"):
        fuzzyjax.fit(z, np.full(200, 1e300))
    with pytest.raises(ValueError, match=r"^z: values of magnitude up to 1e\+39 do not fit float32"):
        fuzzyjax.fit(np.full((200, 2), -1e39), y)


def test_a_non_finite_model_names_the_stage_that_gave_it():
    from fuzzyjax.fit import check_finite_fit

    z, y = _smooth_problem()
    params = fuzzyjax.fit(z, y, config=dataclasses.replace(SCALE_CONFIG, finetune=FinetuneConfig(epochs=0)))
    data = dict(z=jnp.asarray(z), y=jnp.asarray(y)[:, None])
    check_finite_fit(params, data)  # finite: nothing to say
    nan_theta = dataclasses.replace(params, theta=params.theta * np.nan)
    with pytest.raises(ValueError, match=r"least squares gave NaN or inf \(params\.theta\); the consequents' systems"):
        check_finite_fit(nan_theta, data)
    inf_scale = dataclasses.replace(params.scaler, y_scale=params.scaler.y_scale * np.inf)
    nan_scale = dataclasses.replace(nan_theta, scaler=inf_scale)
    with pytest.raises(ValueError, match=r"the standardisation gave NaN or inf \(params\.scaler\.y_scale\)"):
        check_finite_fit(nan_scale, data)  # the earliest stage is named
    with pytest.raises(ValueError, match=r"the fine-tuning gave NaN or inf .*lower finetune\.learning_rate"):
        check_finite_fit(nan_theta, data, stage="fine-tuning")
