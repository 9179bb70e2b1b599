"""Metrics, splits, baselines and the vectorised sweep of the force experiment."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import EXPERIMENT_LSTSQ

import fuzzyjax
from fuzzyjax import metrics
from fuzzyjax.config import ClusteringConfig, FinetuneConfig, FitConfig, LstsqConfig
from fuzzyjax.fit import fit_rules, sample_centres
from fuzzyjax.force.data import stratified_split, validation_split
from fuzzyjax.force.models import MODEL_NAMES, kelvin_voigt_coefficients, model_spec
from fuzzyjax.polynomial import dynamics_inputs
from fuzzyjax.sweep import evaluate, fit_many, predict_many


def test_metrics_hand_computed():
    y = np.zeros((2, 2, 2), np.float32)
    y_hat = np.array([[[1, 1], [1, 1]], [[3, 0], [0, 0]]], np.float32)  # trial 0: e = 1; trial 1: one 3
    pt = metrics.per_trial(jnp.asarray(y_hat), jnp.asarray(y))
    np.testing.assert_allclose(pt["rmse"], [1.0, np.sqrt(9 / 4)])
    np.testing.assert_allclose(pt["mae"], [1.0, 3 / 4])
    np.testing.assert_allclose(pt["rmse_axis"][1], [np.sqrt(9 / 2), 0.0])
    s = metrics.summary(jnp.asarray(y_hat), jnp.asarray(y), jnp.array([1, 1]))
    assert float(s["srmse"]) == pytest.approx(1 + 1.5)
    assert float(s["smae"]) == pytest.approx(1 + 0.75)
    assert float(s["rmse"]) == pytest.approx(1.25)
    only_second = metrics.summary(jnp.asarray(y_hat), jnp.asarray(y), jnp.array([0, 1]))
    assert float(only_second["srmse"]) == pytest.approx(1.5)


def test_nrmse_is_one_for_the_mean_predictor():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(4, 50, 1)).astype(np.float32)
    s = metrics.summary(jnp.full_like(jnp.asarray(y), y.mean()), jnp.asarray(y), jnp.ones(4))
    assert float(s["nrmse"]) == pytest.approx(1.0, rel=1e-5)


def test_rrmse_closed_form_is_the_same_relative_error_at_every_depth():
    # per trial a constant force c on every axis and a constant error of 10 % of it: the deep trials'
    # errors are 10x the shallow ones' (SRMSE is dominated by them), the relative RMSE is 0.1 at each depth
    c = np.array([1.0, 1.0, 10.0, 10.0], np.float32)
    y = np.broadcast_to(c[:, None, None], (4, 5, 3)).astype(np.float32)
    y_hat = 1.1 * y
    for level in ([1, 1, 0, 0], [0, 0, 1, 1]):
        s = metrics.summary(jnp.asarray(y_hat), jnp.asarray(y), jnp.array(level))
        assert float(s["rrmse"]) == pytest.approx(0.1, rel=1e-5)
    # both depths pooled: mean RMSE (0.1 + 0.1 + 1 + 1) / 4 over the RMS sqrt((1 + 1 + 100 + 100) / 4)
    s = metrics.summary(jnp.asarray(y_hat), jnp.asarray(y), jnp.ones(4))
    assert float(s["rrmse"]) == pytest.approx(0.55 / np.sqrt(50.5), rel=1e-5)
    assert float(s["srmse"]) == pytest.approx(2.2, rel=1e-5)


def test_rrmse_and_per_axis_sums_against_numpy():
    rng = np.random.default_rng(1)
    y = rng.normal(2.0, 1.0, (5, 30, 3)).astype(np.float32)
    y_hat = (y + rng.normal(0, 0.3, y.shape)).astype(np.float32)
    test = np.array([1, 0, 1, 1, 0])
    s = metrics.summary(jnp.asarray(y_hat), jnp.asarray(y), jnp.asarray(test))
    sel = test.astype(bool)
    per_trial = np.sqrt(((y_hat - y) ** 2).mean((1, 2)))
    np.testing.assert_allclose(s["rrmse"], per_trial[sel].mean() / np.sqrt((y[sel] ** 2).mean()), rtol=1e-5)
    np.testing.assert_allclose(s["srmse_axis"], np.sqrt(((y_hat - y) ** 2).mean(1))[sel].sum(0), rtol=1e-5)


def test_mask_excludes_samples():
    y = jnp.zeros((1, 3, 1))
    y_hat = jnp.array([[[1.0], [1.0], [100.0]]])
    pt = metrics.per_trial(y_hat, y, jnp.array([[1.0, 1.0, 0.0]]))
    assert float(pt["rmse"][0]) == pytest.approx(1.0)


def test_splits_are_disjoint_stratified_and_reproducible():
    levels = np.repeat([0, 1, 2], 50)
    for f, n in [(0.1, 15), (0.02, 3), (0.9, 135)]:
        m = stratified_split(levels, f, 3)
        assert m.sum() == n and (~m).sum() == 150 - n  # train and test partition the trials
        counts = [m[levels == g].sum() for g in range(3)]
        assert max(counts) - min(counts) <= 1
        np.testing.assert_array_equal(m, stratified_split(levels, f, 3))
    assert not np.array_equal(stratified_split(levels, 0.1, 0), stratified_split(levels, 0.1, 1))
    v = validation_split(stratified_split(levels, 0.1, 0), 0.2, 0)
    assert v.sum() == 3 and np.all(stratified_split(levels, 0.1, 0)[v])
    with pytest.raises(ValueError, match="fraction"):
        stratified_split(levels, 1.0, 0)


def spring_damper_trials(n_trials=6, T=400, dt=0.01, seed=0, n_axes=3):
    rng = np.random.default_rng(seed)
    t = np.arange(T) * dt
    # equal amplitudes: test trials stay inside the range the training trials cover
    x = np.stack(
        [
            np.stack([0.8 * np.sin(w * t + p) for w, p in rng.uniform([2, 0], [6, 6], (n_axes, 2))], -1)
            for _ in range(n_trials)
        ]
    )
    v = np.gradient(x, dt, axis=1)
    return x.astype(np.float32), v.astype(np.float32), dt


def test_lkv_paper_recovers_stiffness_and_damping_matrices(x64):
    x, v, dt = spring_damper_trials()
    K = np.array([[120.0, 5, 0], [0, 80, -3], [2, 0, 200]])
    C = np.array([[3.0, 0, 0], [0.5, 2, 0], [0, 0, 6]])
    f0 = np.array([0.2, -0.1, 1.5])
    z, u = jax.vmap(lambda a, b: dynamics_inputs(a, b, dt))(jnp.asarray(x, jnp.float64), jnp.asarray(v, jnp.float64))
    xx, vv = np.asarray(u[..., 6:9]), np.asarray(u[..., 3:6])
    y = xx @ K.T + vv @ C.T + f0
    spec = model_spec("lkv_paper", FitConfig(lstsq=LstsqConfig(ridge=1e-12, degree_penalty=0.0)))
    zf, uf, yf = (jnp.asarray(a).reshape(-1, a.shape[-1]) for a in (z, u, y))
    cols = spec.columns(3)
    w = jnp.ones(zf.shape[0])
    params, _ = fit_rules(
        zf,
        yf,
        uf[:, cols],
        w,
        jnp.zeros_like(w),
        sample_centres(zf, w, 1, jax.random.key(0)),
        jax.random.key(1),
        spec.config,
    )
    K_hat, C_hat, f_hat = kelvin_voigt_coefficients(params, 3)
    np.testing.assert_allclose(K_hat, K, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(C_hat, C, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(f_hat, f0, rtol=1e-6, atol=1e-6)


def test_model_specs_cover_all_names_and_reject_unknown():
    for name in MODEL_NAMES:
        assert model_spec(name, FitConfig()).name == name
    for unknown in ("gp", "lkv"):  # lkv is the family of lkv_paper, kv and hunt_crossley, not a model
        with pytest.raises(ValueError, match=rf"^model: unknown '{unknown}'; allowed: \('lkv_paper', 'kv', "):
            model_spec(unknown, FitConfig())


@pytest.fixture(scope="module")
def tiny_sweep():
    # one axis, 4 s: every trial covers the whole premise range (with 3 axes, two trials sample
    # the 9-D premise along two Lissajous curves only, and every model with cross terms extrapolates)
    x, v, dt = spring_damper_trials(n_trials=6, T=400, n_axes=1)
    z, u = jax.vmap(lambda a, b: dynamics_inputs(a, b, dt))(jnp.asarray(x), jnp.asarray(v))
    z, u = np.asarray(z), np.asarray(u)
    xx, vv = u[..., 2:3], u[..., 1:2]
    y = (50 * xx + 40 * xx**3 + 2 * vv).astype(np.float32)
    levels = np.array([0, 0, 1, 1, 2, 2])
    masks = np.stack([stratified_split(levels, f, s) for f in (0.34, 0.5) for s in range(2)])
    keys = jax.random.split(jax.random.key(0), 4)
    base = FitConfig(
        clustering=ClusteringConfig(n_rules=2, fcm_m=1.5),
        lstsq=EXPERIMENT_LSTSQ,
        finetune=FinetuneConfig(method="gradient", epochs=5, batch_size=64, steps_per_epoch=2),
    )
    return z, u, y, levels, masks, keys, base


def _flat_points(z, masks):
    """Samples of ``(trials, T, .)`` arrays as rows, and the ``(P, trials * T)`` training weights of ``masks``."""
    trials, t, _ = z.shape
    flat = lambda a: jnp.asarray(a).reshape(trials * t, -1)
    return flat, jnp.repeat(jnp.asarray(masks, jnp.float32), t, axis=1)


def test_vmapped_sweep_equals_separate_fits(tiny_sweep):
    z, u, y, levels, masks, keys, base = tiny_sweep
    spec = model_spec("it2pfmbl", base).config
    flat, weights = _flat_points(z, masks)
    batched = fit_many(spec, flat(z), flat(y), flat(u), weights, jnp.zeros_like(weights), keys, batch_size=2)
    for i in range(len(keys)):
        single = fit_many(
            spec,
            flat(z),
            flat(y),
            flat(u),
            weights[i : i + 1],
            jnp.zeros_like(weights[i : i + 1]),
            keys[i : i + 1],
            batch_size=None,
        )
        for a, b in zip(jax.tree_util.tree_leaves(single), jax.tree_util.tree_leaves(batched)):
            np.testing.assert_allclose(a[0], b[i], rtol=2e-3, atol=2e-4)
    res = evaluate(spec, z, u, y, y, masks, keys, levels, batch_size=2)
    assert res["srmse"].shape == (4,) and np.all(np.isfinite(res["srmse"]))
    # per-level sums add up to the overall sum
    np.testing.assert_allclose(sum(res[f"level{k}/srmse"] for k in range(3)), res["srmse"], rtol=1e-5)
    # the per-trial test RMSE and the per-depth RRMSE against NumPy on the same fits' predictions
    pred = np.asarray(predict_many(spec, batched, flat(z), flat(u), batch_size=2)).reshape(len(keys), *y.shape)
    rmse = np.sqrt(((pred - y[None]) ** 2).mean((2, 3)))  # (P, trials)
    assert res["rmse_trial"].shape == masks.shape
    assert np.all(np.isnan(res["rmse_trial"][masks]))  # training trials
    np.testing.assert_allclose(res["rmse_trial"][~masks], rmse[~masks], rtol=2e-3, atol=1e-4)
    np.testing.assert_allclose(np.nansum(res["rmse_trial"], 1), res["srmse"], rtol=1e-5)
    for k in range(3):
        for p in range(len(keys)):
            sel = ~masks[p] & (levels == k)
            want = rmse[p, sel].mean() / np.sqrt((y[sel] ** 2).mean()) if sel.any() else 0.0
            np.testing.assert_allclose(res[f"level{k}/rrmse"][p], want, rtol=2e-3, atol=1e-6)


def test_per_point_ridges_and_widths_equal_fits_with_those_settings_and_share_one_program(tiny_sweep):
    import dataclasses

    from fuzzyjax import sweep
    from fuzzyjax.fit import fit_point

    rep = dataclasses.replace
    z, u, y, levels, masks, keys, base = tiny_sweep
    cfg = model_spec("pfmb", base).config
    flat, weights = _flat_points(z, masks)
    zero = jnp.zeros_like(weights)
    ridges, widths = [1e-3, 1e-1, 1e-3, 1e-1], [0.5, 2.0, 2.0, 0.5]
    args = (flat(z), flat(y), flat(u), weights, zero, keys)
    got = fit_many(cfg, *args, batch_size=2, ridges=ridges, spread_scales=widths)
    programs = sweep._fit_points._cache_size()
    other = fit_many(cfg, *args, batch_size=2, ridges=ridges[::-1], spread_scales=[2.0, 0.5, 0.5, 2.0])
    assert sweep._fit_points._cache_size() == programs  # other settings, the same program
    single = jax.jit(fit_point, static_argnames=("config",))
    for i, (ridge, width) in enumerate(zip(ridges, widths)):
        c = rep(cfg, lstsq=rep(cfg.lstsq, ridge=ridge), clustering=rep(cfg.clustering, spread_scale=width))
        ref, _ = single(flat(z), flat(y), flat(u), weights[i], zero[i], keys[i], config=c)
        for a, b in zip(jax.tree_util.tree_leaves(ref), jax.tree_util.tree_leaves(got)):
            np.testing.assert_allclose(b[i], a, rtol=2e-3, atol=2e-4)
    # the settings act: swapped widths (4x apart) move every point's widths
    moved = np.abs(np.asarray(got.raw_sigma) - np.asarray(other.raw_sigma))
    assert np.all(moved.max(axis=tuple(range(1, moved.ndim))) > 0.1)


def test_per_point_settings_refuse_bad_values_naming_the_argument(tiny_sweep):
    import dataclasses

    z, u, y, levels, masks, keys, base = tiny_sweep
    cfg = model_spec("pfmb", base).config
    flat, w = _flat_points(z, masks)
    args = (flat(z), flat(y), flat(u), w, jnp.zeros_like(w), keys)
    with pytest.raises(ValueError, match=r"^ridges: must be 4 finite values > 0 \(one per point\), got shape \(3,\)$"):
        fit_many(cfg, *args, ridges=[1e-3] * 3)
    with pytest.raises(ValueError, match=r"^spread_scales: must be 4 finite values > 0"):
        evaluate(cfg, z, u, y, y, masks, keys, levels, spread_scales=[1.0, 0.0, 1.0, 1.0])
    several = dataclasses.replace(cfg, lstsq=dataclasses.replace(cfg.lstsq, ridge=(1e-3, 1e-1)))
    with pytest.raises(ValueError, match=r"^ridges: config\.lstsq lists several penalty strengths"):
        fit_many(several, *args, ridges=[1e-3] * 4)


def test_fuzzy_models_beat_lkv_paper_on_a_cubic_spring(tiny_sweep):
    z, u, y, levels, masks, keys, base = tiny_sweep
    lkv_paper, it2 = (
        evaluate(s.config, z, s.signal_of(u), y, y, masks, keys, levels)
        for s in (model_spec("lkv_paper", base), model_spec("it2pfmbl_ls", base))
    )
    assert np.all(it2["rmse"] < 0.5 * lkv_paper["rmse"]), (it2["rmse"], lkv_paper["rmse"])


def test_sweep_refuses_arrays_of_the_wrong_shape_naming_them(tiny_sweep):
    z, u, y, levels, masks, keys, base = tiny_sweep
    cfg = model_spec("it2pfmbl", base).config
    flat, w = _flat_points(z, masks)
    with pytest.raises(ValueError, match=r"^y: must have shape \(2394, \*\), got \(2393, 1\)$"):
        fit_many(cfg, flat(z), flat(y)[1:], flat(u), w, jnp.zeros_like(w), keys)
    with pytest.raises(ValueError, match=r"^keys: must have shape \(4,\), got \(3,\)$"):
        fit_many(cfg, flat(z), flat(y), flat(u), w, jnp.zeros_like(w), keys[:3])
    with pytest.raises(ValueError, match=r"^train_masks: must have shape \(4, 6\), got \(4, 5\)$"):
        evaluate(cfg, z, u, y, y, masks[:, :5], keys, levels)
    with pytest.raises(ValueError, match=r"^levels: must have shape \(6,\)"):
        evaluate(cfg, z, u, y, y, masks, keys, levels[:2])


def test_kv_recovers_a_contact_gated_kelvin_voigt_law(x64):
    """F = k pen+ + c pen' 1[contact] + f on every axis, from the position and velocity of the pressing axis."""
    x, v, dt = spring_damper_trials()
    x = x - 0.5 * x[..., 2:3].max()  # part of every trial below the surface z = 0
    z, u = jax.vmap(lambda a, b: dynamics_inputs(a, b, dt))(jnp.asarray(x, jnp.float64), jnp.asarray(v, jnp.float64))
    h, vz = np.asarray(u[..., 8]), np.asarray(u[..., 5])
    k, c, f0 = np.array([300.0, 20.0, 900.0]), np.array([1.0, 0.5, 12.0]), np.array([0.1, -0.2, 0.3])
    pen, rate = np.maximum(-h, 0)[..., None], np.where(h < 0, -vz, 0)[..., None]
    y = pen * k + rate * c + f0
    assert 0.2 < (h < 0).mean() < 0.8
    spec = model_spec("kv", FitConfig(lstsq=LstsqConfig(ridge=1e-12, degree_penalty=0.0)))
    su = spec.signal_of(np.asarray(u))
    np.testing.assert_allclose(su[..., 0], pen[..., 0])
    np.testing.assert_allclose(su[..., 1], rate[..., 0])
    params = fuzzyjax.fit(np.asarray(z).reshape(-1, 9), y.reshape(-1, 3), su.reshape(-1, 3), config=spec.config, key=0)
    s = params.scaler
    coef = np.asarray(params.theta[0]) * np.asarray(s.y_scale)[:, None] / np.asarray(s.u_scale)[None, :]
    np.testing.assert_allclose(coef, np.column_stack([k, c, f0]), rtol=1e-6, atol=1e-6)


def _hunt_crossley_law(x, v, dt, n):
    """Three-axis trials below the surface part of the time, and the force of a Hunt–Crossley law with exponent n."""
    x = x - 0.5 * x[..., 2:3].max()
    z, u = jax.vmap(lambda a, b: dynamics_inputs(a, b, dt))(jnp.asarray(x), jnp.asarray(v))
    z, u = np.asarray(z, np.float64), np.asarray(u, np.float64)
    pen = np.maximum(-u[..., 8:9], 0)
    rate = -u[..., 5:6]
    k, lam, d, f0 = np.array([400.0, 30.0, 900.0]), 0.5, np.array([2.0, -1.0, 0.5]), np.array([0.1, 0.2, 0.3])
    y = pen**n * k * (1 + lam * rate) + u[..., 3:4] * d + f0
    return z, u, y, np.column_stack([k, k * lam, d, np.zeros(3), f0])


def test_hunt_crossley_recovers_its_law_at_the_true_exponent(x64):
    x, v, dt = spring_damper_trials()
    z, u, y, coef = _hunt_crossley_law(x, v, dt, 1.5)
    spec = model_spec("hunt_crossley", FitConfig(lstsq=LstsqConfig(ridge=1e-12, degree_penalty=0.0)))
    assert spec.exponent == 1.5
    su = spec.signal_of(u)
    params = fuzzyjax.fit(z.reshape(-1, 9), y.reshape(-1, 3), su.reshape(-1, su.shape[-1]), config=spec.config, key=0)
    s = params.scaler
    got = np.asarray(params.theta[0]) * np.asarray(s.y_scale)[:, None] / np.asarray(s.u_scale)[None, :]
    # u = [pen^n, pen^n pen', v_x, v_y, 1]; the law's planar term is d * v_x only
    np.testing.assert_allclose(got, coef, rtol=1e-5, atol=1e-5)


def test_selection_finds_the_hunt_crossley_exponent():
    from fuzzyjax.force.config import ForceSelectConfig
    from fuzzyjax.force.select import _cv_folds, _cv_mse, candidates, rule_counts

    x, v, dt = spring_damper_trials()
    z, u, y, _ = _hunt_crossley_law(x, v, dt, 1.75)
    y = y + 0.01 * np.random.default_rng(0).normal(size=y.shape)
    levels = np.array([0, 0, 1, 1, 2, 2])
    masks = np.stack([np.ones(6, bool)])
    sel = ForceSelectConfig(folds=3, ridges=(1e-6,), val_trials=0.0)
    spec = model_spec("hunt_crossley", FitConfig(lstsq=LstsqConfig(ridge=1e-6, degree_penalty=0.0)))
    cands = candidates(spec, sel)
    assert [c["exponent"] for c, _ in cands] == list(sel.exponents)
    assert all("exponent" not in c for c, _ in candidates(model_spec("kv", spec.config), sel))
    keys = jax.random.split(jax.random.key(0), 1)
    folds = _cv_folds(masks, levels, keys, sel, z.shape[1])
    specs = [c for _, c in cands]
    zf, rows = z.reshape(-1, z.shape[-1]), folds.weights + folds.val_weights
    rules = [rule_counts(c.config, zf, rows, folds.keys) for c in specs]
    cv = _cv_mse(specs, z, u, y, folds, rules, "auto", None)[:, 0]
    assert sel.exponents[int(np.argmin(cv))] == 1.75


def _recorded(calls, name, real, config, *args, **kwargs):
    """``real(config, *args, **kwargs)``, noting ``(name, config, points)`` in ``calls``."""
    points = args[3] if name == "fit_many" else args[4]  # fit_many's weights, evaluate's train_masks
    calls.append((name, config, len(points)))
    return real(config, *args, **kwargs)


@pytest.fixture(scope="module")
def selected_t1(tiny_sweep):
    """One point (a training trial per level: 3 folds of one trial each) of ``t1_tuned`` selected
    over two widths at a radius whose fold fits get two rule counts, LS only; with the calls to
    fit_many and evaluate. (Every degree and rule count compiles its own programs: few of them.)"""
    import functools

    from fuzzyjax.force import select as force_select
    from fuzzyjax.force.config import ForceSelectConfig
    from fuzzyjax.force.select import evaluate_selected

    z, u, y, levels, _, _, _ = tiny_sweep
    mask = np.isin(np.arange(6), [0, 2, 4])[None]
    keys = jax.random.split(jax.random.key(4), 1)
    base = FitConfig(
        clustering=ClusteringConfig(n_rules=2, fcm_m=1.5, max_rules=5),
        lstsq=LstsqConfig(mode="local", ridge=1e-3, degree_penalty=0.0, huber_delta=None),
        finetune=FinetuneConfig(epochs=0),
    )
    sel = ForceSelectConfig(folds=3, degrees=(1,), ridges=(1e-3,), widths=(0.5, 2.0), radii=(1.0,), val_trials=0.0)
    calls = []
    with pytest.MonkeyPatch.context() as mp:
        for name in ("fit_many", "evaluate"):
            mp.setattr(force_select, name, functools.partial(_recorded, calls, name, getattr(force_select, name)))
        res, report = evaluate_selected(model_spec("t1_tuned", base), z, u, y, y, mask, keys, levels, sel, devices=1)
    out = dict(z=z, u=u, y=y, levels=levels, mask=mask, keys=keys, base=base, sel=sel)
    return out | dict(res=res, report=report, calls=calls)


def _subtractive_count(z, trials, radius, c: ClusteringConfig) -> int:
    """The reference rule count: subtractive clustering of the samples of ``trials``, as MATLAB's subclust."""
    from fuzzyjax.clustering import subtractive

    data = np.asarray(z)[trials].reshape(-1, np.shape(z)[-1])
    kw = dict(squash=c.squash, accept_ratio=c.accept_ratio, reject_ratio=c.reject_ratio, max_clusters=c.max_rules)
    return subtractive(data, radius, **kw).shape[0]


def test_t1_tuned_candidates_are_degrees_ridges_widths_and_the_cv_argmin_wins(selected_t1):
    import itertools

    from fuzzyjax.force.config import ForceSelectConfig
    from fuzzyjax.force.select import candidates

    s = selected_t1
    assert model_spec("t1_tuned", s["base"]).config == model_spec("pfmb", s["base"]).config  # no selection: pfmb
    sel = ForceSelectConfig(degrees=(0, 1), ridges=(1e-3, 1e-1), widths=(0.5, 1.0, 2.0))
    cands = candidates(model_spec("t1_tuned", s["base"]), sel)
    grid = list(itertools.product((0, 1), (1e-3, 1e-1), (0.5, 1.0, 2.0)))
    assert [(c["degree"], c["ridge"], c["width"]) for c, _ in cands] == grid
    assert all("radius" not in c for c, _ in cands)
    for (degree, ridge, width), (_, spec) in zip(grid, cands):
        cfg = spec.config
        assert (cfg.model.degree, cfg.lstsq.ridge, cfg.clustering.spread_scale) == (degree, ridge, width)
        assert cfg.clustering.n_rules == 2 and cfg.model.membership == "gauss"  # type-1, the fixed count
    for other in ("pfmb", "it2pfmbl", "ts"):  # the widths are t1_tuned's only
        assert all("width" not in c for c, _ in candidates(model_spec(other, s["base"]), sel))
    (point,) = s["report"]
    assert point["candidates"] == [{"degree": 1, "ridge": 1e-3, "width": w, "radius": 1.0} for w in (0.5, 2.0)]
    best = int(np.argmin(point["cv_mse"]))
    assert point["chosen"] == point["candidates"][best]
    assert abs(point["cv_mse"][0] - point["cv_mse"][1]) > 1e-3 * min(point["cv_mse"])  # else any width is an argmin
    for k in ("rmse", "srmse", "smae", "nrmse"):  # the returned scores are the chosen candidate's
        assert s["res"][k][0] == pytest.approx(point["test"][best][k], rel=1e-6)


def test_radius_rule_counts_are_subtractive_on_each_fit_s_own_training_trials(selected_t1):
    s = selected_t1
    c, train = s["base"].clustering, [0, 2, 4]
    (point,) = s["report"]
    refit = _subtractive_count(s["z"], train, 1.0, c)
    folds = sorted(_subtractive_count(s["z"], [t for t in train if t != i], 1.0, c) for i in train)
    assert len(set(folds)) > 1 and refit != c.n_rules  # two fold counts, neither the fixed one
    assert point["chosen"]["radius"] == 1.0
    assert point["n_rules"] == refit and point["candidate_n_rules"] == [refit, refit]
    assert sorted(point["cv_n_rules"]) == folds
    # fits of one count are one call for both widths: one fit_many per distinct fold count (the 3
    # fold fits of each width in all) and one evaluate of both refits
    calls = [(name, cfg.clustering.n_rules, n) for name, cfg, n in s["calls"]]
    fits = [(n_rules, n) for name, n_rules, n in calls if name == "fit_many"]
    assert sorted(n_rules for n_rules, _ in fits) == sorted(set(folds)) and sum(n for _, n in fits) == 3 * 2
    assert [(n_rules, n) for name, n_rules, n in calls if name == "evaluate"] == [(refit, 2)]


def test_rule_counts_follow_the_radius_and_the_cap(tiny_sweep):
    import dataclasses

    from fuzzyjax.force.select import rule_counts

    z = tiny_sweep[0]
    trials = [[0, 2, 4], [1, 3], [0, 1, 2, 3, 4]]  # at most 2000 samples: subtractive clusters all of them
    weights = np.stack([np.repeat(np.isin(np.arange(6), t), z.shape[1]) for t in trials]).astype(np.float32)
    keys = jax.random.split(jax.random.key(1), len(trials))
    base = ClusteringConfig(n_rules=None, max_rules=5)
    got = {}
    for radius in (0.3, 1.0, 1.5):
        cfg = FitConfig(clustering=dataclasses.replace(base, radius=radius))
        got[radius] = rule_counts(cfg, z.reshape(-1, z.shape[-1]), weights, keys).tolist()
        assert got[radius] == [_subtractive_count(z, t, radius, cfg.clustering) for t in trials], radius
    assert got[0.3] == [5, 5, 5] and len({tuple(v) for v in got.values()}) == 3  # capped; the radius matters
    fixed = FitConfig(clustering=ClusteringConfig(n_rules=2))
    assert rule_counts(fixed, z.reshape(-1, z.shape[-1]), weights, keys).tolist() == [2, 2, 2]


def test_every_candidates_test_scores_equal_a_separate_evaluate(selected_t1):
    import dataclasses

    rep = dataclasses.replace
    s = selected_t1
    (point,) = s["report"]
    pfmb = model_spec("pfmb", s["base"])
    assert len(point["test"]) == len(point["candidates"])
    for cand, got, n_rules in zip(point["candidates"], point["test"], point["candidate_n_rules"]):
        assert set(got) == {"rmse", "srmse", "smae", "nrmse"} and all(isinstance(v, float) for v in got.values())
        clustering = rep(pfmb.config.clustering, n_rules=n_rules, spread_scale=cand["width"], radius=cand["radius"])
        cfg = rep(pfmb.config, clustering=clustering, lstsq=rep(pfmb.config.lstsq, ridge=cand["ridge"]))
        ref = evaluate(
            cfg, s["z"], pfmb.signal_of(s["u"]), s["y"], s["y"], s["mask"], s["keys"], s["levels"], devices=1
        )
        for k, v in got.items():  # both candidates' refits are one batch of 2 here: float32 reassociation
            assert v == pytest.approx(float(ref[k][0]), rel=1e-5), (cand, k)


def test_test_trial_targets_never_change_a_choice(selected_t1):
    from fuzzyjax.force.select import evaluate_selected

    s = selected_t1
    y = s["y"].copy()
    y[~s["mask"][0]] = 50.0 - 3.0 * y[~s["mask"][0]]
    _, report = evaluate_selected(
        model_spec("t1_tuned", s["base"]), s["z"], s["u"], y, y, s["mask"], s["keys"], s["levels"], s["sel"], devices=1
    )
    (before,), (after,) = s["report"], report
    for k in ("chosen", "cv_mse", "n_rules", "cv_n_rules", "candidate_n_rules", "candidates"):
        assert after[k] == before[k], k
    assert all(a["srmse"] > 2 * b["srmse"] for a, b in zip(after["test"], before["test"]))  # the test scores did move


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("select.widths=[]", r"^select\.widths: must be a non-empty list of finite values > 0, got \[\]$"),
        ("select.widths=[0.5, 0]", r"^select\.widths: must be a non-empty list of finite values > 0"),
        ("select.widths=[-1.0]", r"^select\.widths: must be"),
        ("select.widths=[.inf]", r"^select\.widths\[0\]: must be a finite number"),
        ("select.radii=[]", r"^select\.radii: must be null or a non-empty list of finite values in \(0, 2\]"),
        ("select.radii=[0.5, 0.0]", r"^select\.radii: must be null or"),
        ("select.radii=[-0.3]", r"^select\.radii: must be null or"),
        ("select.radii=[3.0]", r"^select\.radii: must be null or"),
        ("select.radii=[.nan]", r"^select\.radii\[0\]: must be a finite number"),
        ("models=[lkv, ts]", r"^models: unknown model 'lkv'; allowed: \('lkv_paper', 'kv', 'hunt_crossley', 'ts'"),
    ],
)
def test_compare_config_rejects_bad_widths_radii_and_models_naming_the_key(override, message):
    from fuzzyjax.force.config import CompareConfig
    from fuzzyjax.schema import load_config

    with pytest.raises(ValueError, match=message):
        load_config(CompareConfig, "configs/compare.yaml", [override])


def test_force_select_config_rejects_non_finite_widths_and_radii_built_in_python():
    from fuzzyjax.force.config import ForceSelectConfig

    for key in ("widths", "radii"):
        for bad in ((), (float("nan"),), (float("inf"),), (0.0,), (-1.0,)):
            with pytest.raises(ValueError, match=rf"^select\.{key}(\[0\])?: must be"):
                ForceSelectConfig(**{key: bad})
    assert ForceSelectConfig(radii=None).radii is None and ForceSelectConfig(radii=(0.5, 2.0)).radii == (0.5, 2.0)


def test_selection_refuses_a_point_with_one_training_trial(tiny_sweep):
    from fuzzyjax.force.config import ForceSelectConfig
    from fuzzyjax.force.select import evaluate_selected

    z, u, y, levels, masks, keys, base = tiny_sweep
    one = np.stack([masks[0], np.isin(np.arange(6), [3])])
    with pytest.raises(
        ValueError, match=r"^select: grouped cross-validation needs at least 2 training trials.* 1 has 1 "
    ):
        evaluate_selected(model_spec("ts", base), z, u, y, y, one, keys[:2], levels, ForceSelectConfig())


def test_compiled_programs_are_dropped_near_the_mapping_limit(monkeypatch):
    import os

    from fuzzyjax.force import select as force_select

    if not os.path.exists("/proc/self/maps"):
        pytest.skip("no /proc: nothing to count")
    dropped = []
    monkeypatch.setattr(force_select.jax, "clear_caches", lambda: dropped.append(True))
    monkeypatch.setattr(force_select, "MAPPINGS_SHARE", 1.0)  # a process never holds all it may
    assert not force_select._release_programs() and not dropped
    monkeypatch.setattr(force_select, "MAPPINGS_SHARE", 0.0)
    assert force_select._release_programs() and dropped == [True]
