import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks import numpy_reference as ref
from fuzzyjax import model, type_reduction
from fuzzyjax.model import Scaler, init_params
from fuzzyjax.polynomial import n_monomials
from fuzzyjax.type_reduction import karnik_mendel


def random_params(key, R=4, d=3, q=2, m=2, degree=2, kind="gauss_std", tr="b_weighted", b_per_output=True):
    ks = jax.random.split(key, 8)
    k = n_monomials(d, degree) * q
    scaler = Scaler(
        z_mean=jax.random.normal(ks[0], (d,)),
        z_scale=1 + jax.random.uniform(ks[1], (d,)),
        u_scale=1 + jax.random.uniform(ks[2], (q,)),
        y_scale=1 + jax.random.uniform(ks[3], (m,)),
    )
    p = init_params(
        jax.random.normal(ks[4], (R, d)),
        0.6 + jax.random.uniform(ks[5], (R, d)),
        0.3 * jax.random.uniform(ks[6], (R, d)),
        0.5 * jax.random.normal(ks[7], (R, m, k)),
        scaler,
        membership_kind=kind,
        degree=degree,
        type_reduction=tr,
        b_per_output=b_per_output,
    )
    import dataclasses

    return dataclasses.replace(p, raw_b=jax.random.normal(ks[0], p.raw_b.shape))


def sample_inputs(key, n=200, d=3, q=2, scale=1.0):
    k1, k2 = jax.random.split(key)
    return scale * jax.random.normal(k1, (n, d)), jax.random.normal(k2, (n, q))


@pytest.mark.parametrize("kind", ["gauss_std", "gauss_mean", "gauss"])
@pytest.mark.parametrize("b_per_output", [False, True])
def test_b_weighted_prediction_matches_numpy(kind, b_per_output):
    p = random_params(jax.random.key(1), kind=kind, b_per_output=b_per_output)
    z, u = sample_inputs(jax.random.key(2))
    got = model.predict(p, z, u)
    want = ref.predict_b_weighted(ref.params_to_numpy(p), np.asarray(z, np.float64), np.asarray(u, np.float64))
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=2e-4)


def test_nie_tan_is_b_half():
    p = random_params(jax.random.key(3), b_per_output=False)
    z, u = sample_inputs(jax.random.key(4))
    import dataclasses

    p_half = dataclasses.replace(p, raw_b=jnp.zeros_like(p.raw_b))
    p_nt = dataclasses.replace(p, type_reduction="nie_tan")
    np.testing.assert_allclose(model.predict(p_nt, z, u), model.predict(p_half, z, u), rtol=1e-5, atol=1e-5)


def brute_force_km(lo, hi, y):
    """min/max of the weighted mean over every vertex of the weight box (2^R corners)."""
    best_l, best_r = np.inf, -np.inf
    for corner in itertools.product((0, 1), repeat=len(y)):
        w = np.where(np.array(corner) == 1, hi, lo)
        val = (w * y).sum() / w.sum()
        best_l, best_r = min(best_l, val), max(best_r, val)
    return best_l, best_r


def test_karnik_mendel_matches_brute_force_and_iterative():
    rng = np.random.default_rng(0)
    n, R = 300, 7
    lo = rng.uniform(0.01, 1, (n, R))
    hi = lo + rng.uniform(0, 1, (n, R))
    y = rng.normal(size=(n, R))
    y_l, y_r = karnik_mendel(jnp.asarray(lo), jnp.asarray(hi), jnp.asarray(y))
    bf = np.array([brute_force_km(lo[i], hi[i], y[i]) for i in range(n)])
    np.testing.assert_allclose(y_l, bf[:, 0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(y_r, bf[:, 1], rtol=1e-5, atol=1e-6)
    it_l, it_r = ref.karnik_mendel_iterative(lo, hi, y)
    np.testing.assert_allclose(y_l, it_l, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(y_r, it_r, rtol=1e-5, atol=1e-6)


def test_karnik_mendel_ties_and_batch_dims():
    """Repeated rule outputs (candidates share a mask), one rule, and several leading dims."""
    rng = np.random.default_rng(1)
    n, R = 200, 6
    lo = rng.uniform(0.0, 1, (n, R))
    hi = lo + rng.uniform(0, 1, (n, R))
    y = rng.integers(-2, 3, (n, R)).astype(np.float64)  # 5 values over 6 rules: always ties
    y_l, y_r = karnik_mendel(jnp.asarray(lo), jnp.asarray(hi), jnp.asarray(y))
    bf = np.array([brute_force_km(lo[i], hi[i], y[i]) for i in range(n)])
    np.testing.assert_allclose(np.c_[y_l, y_r], bf, rtol=1e-5, atol=1e-6)
    b_l, b_r = karnik_mendel(
        jnp.asarray(lo).reshape(10, 20, R), jnp.asarray(hi).reshape(10, 20, R), jnp.asarray(y).reshape(10, 20, R)
    )
    assert b_l.shape == b_r.shape == (10, 20)
    np.testing.assert_array_equal(np.c_[b_l.ravel(), b_r.ravel()], np.c_[y_l, y_r])
    one = karnik_mendel(jnp.array([[0.3]]), jnp.array([[0.9]]), jnp.array([[1.5]]))
    np.testing.assert_allclose(np.ravel(one), [1.5, 1.5], rtol=1e-6)


def test_karnik_mendel_many_rules_chunks_and_gradient(x64):
    """37 rules (padded to lane blocks) and 600 samples (several loop chunks) against the
    classical iterative KM, and the custom JVP against central differences."""
    rng = np.random.default_rng(2)
    n, R = 600, 37
    lo = rng.uniform(0.01, 1, (n, R))
    hi = lo + rng.uniform(0, 1, (n, R))
    y = rng.normal(size=(n, R))
    y[:50, 5:10] = y[:50, :1]  # repeated outputs
    y_l, y_r = karnik_mendel(jnp.asarray(lo), jnp.asarray(hi), jnp.asarray(y))
    it_l, it_r = ref.karnik_mendel_iterative(lo, hi, y)
    np.testing.assert_allclose(np.c_[y_l, y_r], np.c_[it_l, it_r], rtol=1e-12, atol=1e-12)
    f32 = karnik_mendel(*(jnp.asarray(a, jnp.float32) for a in (lo, hi, y)))
    np.testing.assert_allclose(np.stack(f32, 1), np.c_[it_l, it_r], rtol=1e-5, atol=1e-5)

    args = [jnp.asarray(a[:3]) for a in (lo, hi, y)]

    def f(lo, hi, y):
        a, b = karnik_mendel(lo, hi, y)
        return (a + 2 * b).sum()

    grads = jax.grad(f, argnums=(0, 1, 2))(*args)
    h = 1e-6
    for k, g in enumerate(grads):
        d = np.asarray(rng.normal(size=g.shape))
        plus = [a + h * d if i == k else a for i, a in enumerate(args)]
        minus = [a - h * d if i == k else a for i, a in enumerate(args)]
        fd = (f(*plus) - f(*minus)) / (2 * h)
        np.testing.assert_allclose(np.sum(np.asarray(g) * d), fd, rtol=1e-6, atol=1e-8)


def test_karnik_mendel_cpu_chunks_equal_one_loop_and_vmap():
    """The CPU path (chunks of 16384 / R samples, the last one shifted back to overlap) gives
    bitwise the GPU path's single loop over all samples, also under vmap and for no samples."""
    rng = np.random.default_rng(3)
    lo = rng.uniform(0.01, 1, (2, 1000, 20)).astype(np.float32)  # 24 padded rules: chunks of 682
    hi = lo + rng.uniform(0, 1, lo.shape).astype(np.float32)
    y = rng.normal(size=lo.shape).astype(np.float32)
    whole = jax.jit(lambda *a: type_reduction._km_whole(*a, 1e-30))
    chunked = jax.jit(jax.vmap(karnik_mendel))(lo, hi, y)
    for k in range(2):
        np.testing.assert_array_equal(np.stack([c[k] for c in chunked]), np.stack(whole(lo[k], hi[k], y[k])))
    empty = (jnp.zeros((0, 5)),) * 3
    assert [e.shape for e in karnik_mendel(*empty)] == [(0,), (0,)]
    # the GPU path on its own: it failed there on zero samples (a reshape with -1)
    assert [e.shape for e in whole(*empty)] == [(0,), (0,)]


def test_km_degenerate_interval_is_type1_mean():
    w = jnp.array([0.2, 0.5, 0.3])
    y = jnp.array([1.0, -2.0, 4.0])
    y_l, y_r = karnik_mendel(w, w, y)
    np.testing.assert_allclose([y_l, y_r], [(w * y).sum() / w.sum()] * 2, rtol=1e-6)


def test_prediction_lies_inside_km_interval():
    for tr in model.TYPE_REDUCTIONS:
        p = random_params(jax.random.key(5), tr=tr)
        z, u = sample_inputs(jax.random.key(6), scale=3.0)
        y = model.predict(p, z, u)
        lo, hi = model.predict_interval(p, z, u)
        assert np.all(lo <= y + 1e-4) and np.all(y <= hi + 1e-4)
        assert np.all(lo <= hi)


def test_km_predict_batched_equals_per_sample():
    """``predict`` runs KM once over the batch; ``predict_one`` per sample (the partner's path)."""
    p = random_params(jax.random.key(17), tr="km")
    z, u = sample_inputs(jax.random.key(18), n=300, scale=2.0)
    one = jax.jit(model.predict_one)  # one program for every sample (eager KM loops compile per call)
    per_sample = np.stack([one(p, z[i], u[i]) for i in range(0, 300, 37)])
    np.testing.assert_allclose(model.predict(p, z, u)[::37], per_sample, rtol=1e-5, atol=1e-6)
    lo, hi = model.predict_interval(p, z, u)
    np.testing.assert_allclose(model.predict(p, z, u), 0.5 * (lo + hi), rtol=1e-6, atol=1e-6)
    g_batch = jax.grad(lambda q: model.predict(q, z, u).sum())(p)
    g_one = jax.grad(lambda q: jax.vmap(model.predict_one, (None, 0, 0))(q, z, u).sum())(p)
    for a, b in zip(jax.tree_util.tree_leaves(g_batch), jax.tree_util.tree_leaves(g_one)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(("R", "degree"), [(4, 1), (4, 2), (1, 2), (1, 3), (8, 0)])
def test_rule_outputs_both_orders_equal_the_regressor_form(x64, R, degree):
    """Monomials contracted first (P > 2 R m) or the P q regressors formed (P <= 2 R m): both are
    ``Theta @ (poly(z) ⊗ u)``, values and gradients."""
    from fuzzyjax.polynomial import consequent_features

    p = random_params(jax.random.key(19), R=R, degree=degree)
    z, u = sample_inputs(jax.random.key(20), n=5)
    direct = lambda q, z, u: jnp.einsum("rmk,k->rm", q.theta, consequent_features(z, u, degree))
    for i in range(5):
        np.testing.assert_allclose(model.rule_outputs(p, z[i], u[i]), direct(p, z[i], u[i]), rtol=1e-12, atol=1e-12)
    g = jax.grad(lambda q: jax.vmap(model.rule_outputs, (None, 0, 0))(q, z, u).sum())(p).theta
    g_direct = jax.grad(lambda q: jax.vmap(direct, (None, 0, 0))(q, z, u).sum())(p).theta
    np.testing.assert_allclose(g, g_direct, rtol=1e-12, atol=1e-12)


def test_far_from_all_rules_is_finite():
    """Every product of memberships underflows float32 here; log-space normalisation copes."""
    p = random_params(jax.random.key(7))
    z = jnp.full((3, 3), 1e3)
    u = jnp.ones((3, 2))
    assert np.all(np.isfinite(model.predict(p, z, u)))
    lo, hi = model.predict_interval(p, z, u)
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
    g = jax.grad(lambda q: model.predict(q, z, u).sum())(p)
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree_util.tree_leaves(g))


def test_jit_vmap_grad_agree_with_plain():
    p = random_params(jax.random.key(8))
    z, u = sample_inputs(jax.random.key(9), n=16)
    plain = np.stack([model.predict_one(p, z[i], u[i]) for i in range(16)])
    np.testing.assert_allclose(jax.jit(jax.vmap(model.predict_one, (None, 0, 0)))(p, z, u), plain, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(model.predict(p, z, u), plain, rtol=1e-5, atol=1e-6)
    f = lambda q: jnp.sum(jax.vmap(model.predict_one, (None, 0, 0))(q, z, u) ** 2)
    g_jit = jax.jit(jax.grad(f))(p)
    g = jax.grad(f)(p)
    for a, b in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(g_jit)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(
    "kind,tr", [("gauss_std", "b_weighted"), ("gauss", "b_weighted"), ("gauss_mean", "b_weighted"), ("gauss_std", "km")]
)
@pytest.mark.parametrize("leaf", ["centres", "raw_sigma", "raw_uncertainty"])
def test_grad_matches_finite_differences(x64, kind, tr, leaf):
    """Through the quadratic-form firing (gauss_std, gauss), the elementwise one (gauss_mean) and
    the sort-free KM (min/max over candidate switch points)."""
    import dataclasses

    p = random_params(jax.random.key(10), kind=kind, tr=tr)
    z, u = sample_inputs(jax.random.key(11), n=8)
    f = lambda c: jnp.sum(model.predict(dataclasses.replace(p, **{leaf: c}), z, u))
    c = getattr(p, leaf)
    g = jax.grad(f)(c)
    eps = 1e-6
    for idx in [(0, 0), (1, 2), (3, 1)]:
        fd = (f(c.at[idx].add(eps)) - f(c.at[idx].add(-eps))) / (2 * eps)
        np.testing.assert_allclose(g[idx], fd, rtol=1e-5, atol=1e-8)


def _elementwise_log_firing(p, z_std):
    """The direct form: sum over dimensions of the elementwise log memberships, ``(N, R)`` each."""
    from fuzzyjax import membership

    sigma = membership.positive(p.raw_sigma)
    unc = membership.positive(p.raw_uncertainty) - membership.MIN_SPREAD
    lo, hi = membership.log_interval(p.membership, z_std[:, None, :], p.centres[None], sigma[None], unc[None])
    return lo.sum(-1), hi.sum(-1)


@pytest.mark.parametrize("kind", ["gauss_std", "gauss_mean", "gauss"])
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_log_firing_interval_matches_elementwise(kind, dtype):
    """The quadratic form ``[z^2, z, 1] @ coef`` against the elementwise sum, at random points,
    exactly at the centres (worst cancellation) and far away; the ordering contract holds."""
    with jax.enable_x64(dtype == "float64"):
        p = random_params(jax.random.key(15), R=5, d=9, kind=kind)
        p = jax.tree.map(lambda a: a.astype(dtype), p)
        z, _ = sample_inputs(jax.random.key(16), n=300, d=9, scale=1.5)
        z_std = jnp.concatenate([z.astype(dtype), p.centres, p.centres + 1e-3, jnp.full((2, 9), 1e3, dtype)])
        lo, hi = jax.vmap(model.log_firing_interval, (None, 0))(p, z_std)
        with jax.enable_x64(True):
            p64 = jax.tree.map(lambda a: a.astype("float64"), p)
            want_lo, want_hi = _elementwise_log_firing(p64, z_std.astype("float64"))
        # absolute error in the log firing = relative error of the firing strength
        atol, rtol = (1e-12, 1e-14) if dtype == "float64" else (2e-5, 1e-6)
        np.testing.assert_allclose(lo, want_lo, rtol=rtol, atol=atol)
        np.testing.assert_allclose(hi, want_hi, rtol=rtol, atol=atol)
        assert np.all(np.asarray(lo) <= np.asarray(hi)) and np.all(np.asarray(hi) <= 0)


def test_no_recompile_on_second_call():
    p = random_params(jax.random.key(12))
    z, u = sample_inputs(jax.random.key(13), n=32)
    model.predict(p, z, u)
    before = model._predict._cache_size()
    model.predict(p, z + 1.0, u)
    assert model._predict._cache_size() == before


@pytest.mark.parametrize(
    "z,u,match",
    [
        (np.zeros((5, 2)), np.zeros((5, 2)), "z: expected shape"),
        (np.zeros((5, 3)), np.zeros((4, 2)), "u: expected shape"),
        (np.full((5, 3), np.nan), np.zeros((5, 2)), "z: contains NaN"),
        (np.zeros((5, 3)), np.full((5, 2), np.inf), "u: contains NaN"),
        (np.zeros((5, 3)), None, "u: the model expects"),
    ],
)
def test_predict_bad_input(z, u, match):
    p = random_params(jax.random.key(14))
    with pytest.raises(ValueError, match=match):
        model.predict(p, z, u)


def test_init_params_rejects_unknown_names():
    with pytest.raises(ValueError, match="membership"):
        random_params(jax.random.key(0), kind="triangle")
    with pytest.raises(ValueError, match="type_reduction"):
        random_params(jax.random.key(0), tr="centroid")
