"""Tests for fuzzyjax.clustering: subtractive clustering and (weighted) fuzzy c-means.

References: scikit-fuzzy's `cmeans` for FCM, and a loop-by-loop NumPy transcription of
MATLAB's `subclust` (Chiu 1994) written below for subtractive clustering.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
import skfuzzy

from fuzzyjax import clustering

# ----------------------------------------------------------------------------- helpers


def blobs(centres, n_per, std, seed):
    """(K·n_per, d) Gaussian blobs around `centres` (K, d), float64."""
    rng = np.random.default_rng(seed)
    centres = np.asarray(centres, np.float64)
    return np.concatenate([rng.normal(c, std, (n_per, centres.shape[1])) for c in centres])


def lex_order(c):
    """Row order that sorts centres lexicographically (first column first)."""
    c = np.asarray(c)
    return np.lexsort(c.T[::-1])


def np_objective(x, c, u, m, w=None):
    """J_m in float64 NumPy: Σ w_i u_ij^m ‖x_i − c_j‖², with u of shape (N, C)."""
    x, c, u = (np.asarray(a, np.float64) for a in (x, c, u))
    w = np.ones(len(x)) if w is None else np.asarray(w, np.float64)
    d2 = ((x[:, None, :] - c[None]) ** 2).sum(-1)
    return float(np.sum(w[:, None] * u**m * d2))


def np_memberships(x, c, m):
    """Bezdek memberships in float64 NumPy, (N, C); no point may sit on a centre."""
    d = np.sqrt(((x[:, None, :] - c[None]) ** 2).sum(-1))
    return 1.0 / ((d[:, :, None] / d[:, None, :]) ** (2.0 / (m - 1.0))).sum(-1)


def subclust_reference(x, ra, squash=1.25, accept=0.5, reject=0.15):
    """Straightforward transcription of MATLAB's subclust (Chiu 1994), one point at a time.

    Returns (centres, number of grey-zone rejections) so tests can check that branch ran.
    """
    x = np.asarray(x, np.float64)
    n = len(x)
    lo, hi = x.min(0), x.max(0)
    xn = (x - lo) / (hi - lo)
    alpha, beta = 4.0 / ra**2, 4.0 / (squash * ra) ** 2
    pot = np.array([sum(np.exp(-alpha * np.sum((xn[i] - xn[j]) ** 2)) for j in range(n)) for i in range(n)])
    ref = pot.max()
    centres, rejected = [], 0
    while True:
        k = int(np.argmax(pot))
        ratio = pot[k] / ref
        if ratio > accept:
            accept_it = True
        elif ratio > reject:
            dmin = min(np.sqrt(np.sum((xn[k] - xn[c]) ** 2)) for c in centres)
            accept_it = dmin / ra + ratio >= 1.0
            if not accept_it:
                pot[k] = 0.0
                rejected += 1
                continue
        else:
            break
        centres.append(k)
        pk = pot[k]
        for i in range(n):
            pot[i] = max(pot[i] - pk * np.exp(-beta * np.sum((xn[i] - xn[k]) ** 2)), 0.0)
    return x[centres], rejected


TRUE_2D = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]])
TRUE_3D = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 1.0], [0.0, 3.0, 2.0], [3.0, 3.0, 3.0]])

fcm_jit = jax.jit(clustering.fuzzy_cmeans, static_argnames=("n_clusters", "max_iter"))


# ----------------------------------------------------------------------------- FCM vs skfuzzy


@pytest.mark.parametrize(
    "true, n_per, std, m",
    [(TRUE_2D[:3], 60, 0.5, 2.0), (TRUE_3D, 50, 0.6, 2.0), (TRUE_2D, 40, 0.6, 1.6)],
)
def test_fcm_matches_skfuzzy(true, n_per, std, m):
    x = blobs(true, n_per, std, seed=1)
    c_init = true + 0.7  # same start for both; converges to the same optimum
    c, u = clustering.fuzzy_cmeans(x, len(true), m, tol=1e-6, max_iter=500, init=c_init)
    u0 = np_memberships(x, c_init, m).T  # skfuzzy starts from memberships (C, N)
    c_sk, u_sk, *_ = skfuzzy.cluster.cmeans(x.T, len(true), m, error=1e-9, maxiter=2000, init=u0)
    u_sk = u_sk.T

    i, j = lex_order(c), lex_order(c_sk)
    np.testing.assert_allclose(np.asarray(c)[i], c_sk[j], atol=1e-3)
    np.testing.assert_allclose(np.asarray(u)[:, i], u_sk[:, j], atol=1e-3)
    np.testing.assert_allclose(np.asarray(u).sum(1), 1.0, atol=1e-5)
    j_ours = float(clustering.fcm_objective(x, c, u, m))
    j_sk = np_objective(x, c_sk, u_sk, m)
    assert abs(j_ours - j_sk) / j_sk < 1e-2
    # our objective function agrees with the NumPy formula on the same inputs
    np.testing.assert_allclose(j_ours, np_objective(x, c, u, m), rtol=1e-4)


def test_fcm_random_init_finds_skfuzzy_optimum():
    x = blobs(TRUE_3D, 50, 0.5, seed=2)
    c, u = clustering.fuzzy_cmeans(x, 4, key=jax.random.key(0), max_iter=500, tol=1e-6)
    c_sk, u_sk, *_ = skfuzzy.cluster.cmeans(x.T, 4, 2.0, error=1e-9, maxiter=2000, seed=0)
    np.testing.assert_allclose(np.asarray(c)[lex_order(c)], c_sk[lex_order(c_sk)], atol=1e-3)
    j_ours, j_sk = np_objective(x, c, u, 2.0), np_objective(x, c_sk, u_sk.T, 2.0)
    assert abs(j_ours - j_sk) / j_sk < 1e-2
    np.testing.assert_allclose(np.asarray(u).sum(1), 1.0, atol=1e-5)


def test_fcm_centres_near_true_blob_centres():
    x = blobs(TRUE_2D, 50, 0.3, seed=3)
    c, _ = clustering.fuzzy_cmeans(x, 4, init=clustering.subtractive(x))
    # match by assignment: lexicographic order is ambiguous where first coordinates nearly tie
    dist = np.linalg.norm(np.asarray(c)[:, None] - TRUE_2D[None], axis=-1)
    rows, cols = scipy.optimize.linear_sum_assignment(dist)
    assert dist[rows, cols].max() < 0.15


# ----------------------------------------------------------------------------- weighted FCM


def test_integer_weights_equal_duplicated_rows():
    x = blobs(TRUE_2D[:3], 30, 0.6, seed=4)
    w = np.random.default_rng(5).integers(0, 4, len(x))
    c_init = TRUE_2D[:3] + 0.5
    c_w, u_w = clustering.fuzzy_cmeans(x, 3, init=c_init, weights=w, tol=1e-7, max_iter=500)
    rows = np.repeat(np.arange(len(x)), w)
    c_d, u_d = clustering.fuzzy_cmeans(x[rows], 3, init=c_init, tol=1e-7, max_iter=500)
    np.testing.assert_allclose(c_w, c_d, atol=1e-5)
    np.testing.assert_allclose(np.asarray(u_w)[rows], u_d, atol=1e-5)
    np.testing.assert_allclose(
        clustering.fcm_objective(x, c_w, u_w, weights=w),
        clustering.fcm_objective(x[rows], c_d, u_d),
        rtol=1e-5,
    )
    np.testing.assert_allclose(
        clustering.cluster_spreads(x, c_w, u_w, weights=w),
        clustering.cluster_spreads(x[rows], c_d, u_d),
        rtol=1e-5,
    )


def test_cluster_spreads_matches_numpy_and_floor():
    x = blobs(5 * TRUE_3D, 40, [0.2, 0.5, 0.8], seed=6)  # far apart: FCM tails stay small
    c, u = clustering.fuzzy_cmeans(x, 4, init=5 * TRUE_3D)
    s = np.asarray(clustering.cluster_spreads(x, c, u))
    a = np.asarray(u, np.float64) ** 2
    c64 = np.asarray(c, np.float64)
    ref = np.sqrt(np.einsum("nc,ncd->cd", a, (x[:, None] - c64[None]) ** 2) / a.sum(0)[:, None])
    np.testing.assert_allclose(s, ref, rtol=1e-4)
    # the per-dimension blob stds 0.2 / 0.5 / 0.8 are recovered (FCM tails inflate them a bit)
    np.testing.assert_allclose(s.mean(0), [0.2, 0.5, 0.8], rtol=0.2)
    # a constant dimension gives exactly the floor
    x_flat = np.c_[x[:, :2], np.ones(len(x))]
    s_flat = clustering.cluster_spreads(x_flat, np.c_[c64[:, :2], np.ones(4)], u, min_spread=0.01)
    np.testing.assert_allclose(np.asarray(s_flat)[:, 2], 0.01, rtol=1e-6)


# ----------------------------------------------------------------------------- subtractive


@pytest.mark.parametrize(
    "true, std",
    [
        (TRUE_2D[[0, 3]], 0.3),
        (TRUE_3D[:3], 0.3),
        (np.r_[TRUE_2D, [[2.0, 2.0]]], 0.25),  # 5 blobs: corners and middle of a square
    ],
)
def test_subtractive_finds_blobs(true, std):
    x = blobs(true, 40, std, seed=7)
    c = clustering.subtractive(x)
    assert c.shape == true.shape
    dist = np.linalg.norm(c[:, None] - true[None], axis=-1)
    # each found centre is near a distinct true centre
    assert sorted(dist.argmin(1).tolist()) == list(range(len(true)))
    assert dist.min(1).max() < 3 * std
    # centres are data points (subclust picks among the data)
    assert all(np.any(np.all(np.isclose(x, ci, atol=1e-6), axis=1)) for ci in c)


def test_subtractive_zero_weight_blob_disappears():
    true = np.r_[TRUE_2D, [[2.0, 2.0], [12.0, 12.0]]]
    x = blobs(true, 40, 0.25, seed=8)
    # with the far blob the bounds stretch and radius 0.5 merges the others; excluded points
    # must not enter the bounds either
    assert len(clustering.subtractive(x)) < 4
    w = np.ones(len(x))
    w[4 * 40 :] = 0.0  # the middle blob and the far one
    c = clustering.subtractive(x, weights=w)
    assert len(c) == 4
    assert np.linalg.norm(c - [2.0, 2.0], axis=1).min() > 1.0
    assert np.all(c < 6.0)
    # weight 0 is the same as deleting the rows
    np.testing.assert_array_equal(c, clustering.subtractive(x[w > 0]))


@pytest.mark.parametrize("radius", [0.3, 0.5, 0.8])
def test_subtractive_matches_reference(radius):
    rng = np.random.default_rng(9)
    x = np.r_[rng.uniform(0, 1, (40, 2)), blobs([[0.2, 0.8], [0.7, 0.3]], 10, 0.05, 10)]
    with jax.enable_x64(True):  # compare in float64, exactly
        c = clustering.subtractive(x, radius)
    c_ref, _ = subclust_reference(x, radius)
    np.testing.assert_array_equal(c, c_ref)


def test_reference_exercises_grey_zone():
    # guards the test above: without grey-zone rejections it would not cover that branch
    rng = np.random.default_rng(9)
    x = np.r_[rng.uniform(0, 1, (40, 2)), blobs([[0.2, 0.8], [0.7, 0.3]], 10, 0.05, 10)]
    assert sum(subclust_reference(x, r)[1] for r in (0.3, 0.5, 0.8)) > 0


def test_subtractive_integer_weights_equal_duplicates():
    x = blobs(TRUE_3D, 15, 0.4, seed=11)
    w = np.random.default_rng(12).integers(1, 4, len(x))
    rows = np.repeat(np.arange(len(x)), w)
    np.testing.assert_allclose(
        clustering.subtractive(x, 0.4, weights=w), clustering.subtractive(x[rows], 0.4), atol=1e-6
    )


def test_subtractive_max_clusters_and_subsampling():
    x = blobs(np.r_[TRUE_2D, [[2.0, 2.0]]], 400, 0.25, seed=13)  # N = 2000
    assert len(clustering.subtractive(x, max_clusters=3)) == 3
    c1 = clustering.subtractive(x, max_points=300, seed=1)
    np.testing.assert_array_equal(c1, clustering.subtractive(x, max_points=300, seed=1))
    assert len(c1) == 5
    assert not np.array_equal(c1, clustering.subtractive(x, max_points=300, seed=2))


# ----------------------------------------------------------------------------- jit / vmap


def test_jit_and_vmap_agree_with_plain_call():
    x = blobs(TRUE_2D[:3], 30, 0.6, seed=14)
    c_init = TRUE_2D[:3] + 0.5
    c, u = clustering.fuzzy_cmeans(x, 3, init=c_init)
    c_j, u_j = fcm_jit(x, n_clusters=3, init=c_init)
    np.testing.assert_allclose(c_j, c, atol=1e-5)
    np.testing.assert_allclose(u_j, u, atol=1e-5)

    ws = jax.random.uniform(jax.random.key(1), (4, len(x)))
    batched = jax.vmap(lambda w: clustering.fuzzy_cmeans(x, 3, init=c_init, weights=w))
    c_b, u_b = batched(ws)
    for k in range(len(ws)):
        c_k, u_k = clustering.fuzzy_cmeans(x, 3, init=c_init, weights=ws[k])
        np.testing.assert_allclose(c_b[k], c_k, atol=1e-5)
        np.testing.assert_allclose(u_b[k], u_k, atol=1e-5)
    # different weights must give different centres, or the vmap check above proves little
    assert float(jnp.max(jnp.abs(c_b[0] - c_b[1]))) > 1e-3


def test_no_recompile_for_same_shapes():
    traces = []

    def fit(x, w, key):
        traces.append(1)  # Python side effect: runs only when traced
        return clustering.fuzzy_cmeans(x, 3, weights=w, key=key)

    f = jax.jit(fit)
    x1 = blobs(TRUE_2D[:3], 20, 0.5, seed=15)
    x2 = blobs(TRUE_2D[:3], 20, 0.5, seed=16)
    f(x1, jnp.ones(60), jax.random.key(0))
    f(x2, jnp.full(60, 2.0, jnp.float32), jax.random.key(1))  # dtype given: not weakly typed
    assert len(traces) == 1
    assert f._cache_size() == 1

    fcm_jit._clear_cache()
    fcm_jit(x1, n_clusters=3, init=TRUE_2D[:3])
    fcm_jit(x2, n_clusters=3, init=TRUE_2D[:3] + 1.0)
    assert fcm_jit._cache_size() == 1


def test_shape_checks_still_run_under_jit():
    x = blobs(TRUE_2D[:3], 10, 0.5, seed=17)
    with pytest.raises(ValueError, match="init"):
        jax.jit(lambda x: clustering.fuzzy_cmeans(x, 3, init=jnp.zeros((2, 2))))(x)
    with pytest.raises(ValueError, match="weights"):
        jax.jit(lambda w: clustering.fuzzy_cmeans(x, 3, init=TRUE_2D[:3], weights=w))(jnp.ones(5))


# ----------------------------------------------------------------------------- stability, grad


def test_point_on_centre_no_nan():
    x = blobs(TRUE_2D[:3], 10, 0.5, seed=18)
    centres = x[[0, 12, 25]]  # three data points are exactly centres
    u = np.asarray(clustering.fcm_memberships(x, centres))
    assert np.all(np.isfinite(u))
    np.testing.assert_allclose(u[[0, 12, 25]], np.eye(3), atol=1e-6)
    c, u = clustering.fuzzy_cmeans(x, 3, init=centres, max_iter=0)
    np.testing.assert_array_equal(c, centres.astype(np.float32))
    assert np.all(np.isfinite(u))
    # also a degenerate data set in which every point coincides with a centre
    x_dup = np.repeat(x[[0, 12, 25]], 5, axis=0)
    c, u = clustering.fuzzy_cmeans(x_dup, 3, init=x_dup[[0, 5, 10]])
    assert np.all(np.isfinite(c)) and np.all(np.isfinite(u))
    np.testing.assert_allclose(np.asarray(u).sum(1), 1.0, atol=1e-6)


def test_objective_gradients_finite_and_match_finite_differences():
    with jax.enable_x64(True):
        x = jnp.asarray(blobs(TRUE_2D[:3], 8, 0.5, seed=19))
        centres = x[jnp.array([0, 9, 17])]  # points exactly on centres

        def j_fixed_u(x, u):
            return clustering.fcm_objective(x, centres, u)

        def j_through_u(x):
            return clustering.fcm_objective(x, centres, clustering.fcm_memberships(x, centres))

        u = clustering.fcm_memberships(x, centres)
        for f in (lambda x: j_fixed_u(x, u), j_through_u):
            g = jax.grad(f)(x)
            assert bool(jnp.all(jnp.isfinite(g)))
            # central finite differences on a coordinate away from the centres
            h = 1e-6
            e = jnp.zeros_like(x).at[3, 1].set(h)
            fd = (f(x + e) - f(x - e)) / (2 * h)
            np.testing.assert_allclose(g[3, 1], fd, rtol=1e-6)

        g_s = jax.grad(lambda x: clustering.cluster_spreads(x, centres, u).sum())(x)
        assert bool(jnp.all(jnp.isfinite(g_s)))


# ----------------------------------------------------------------------------- dtype


def test_dtype_follows_input():
    x = blobs(TRUE_2D[:3], 10, 0.5, seed=20)
    c, u = clustering.fuzzy_cmeans(x, 3, init=TRUE_2D[:3])
    assert c.dtype == u.dtype == jnp.float32
    assert clustering.subtractive(x).dtype == np.float32
    with jax.enable_x64(True):
        c, u = clustering.fuzzy_cmeans(x, 3, init=TRUE_2D[:3])
        assert c.dtype == u.dtype == jnp.float64
        assert clustering.fcm_objective(x, c, u).dtype == jnp.float64
        assert clustering.cluster_spreads(x, c, u).dtype == jnp.float64
        assert clustering.subtractive(x).dtype == np.float64
        c, _ = clustering.fuzzy_cmeans(x.astype(np.float32), 3, init=TRUE_2D[:3])
        assert c.dtype == jnp.float32


# ----------------------------------------------------------------------------- bad input

_X = blobs(TRUE_2D[:3], 5, 0.5, seed=21)  # (15, 2)
_U = np.full((15, 3), 1.0 / 3.0)
_C = TRUE_2D[:3]
_NAN = np.where(np.arange(30).reshape(15, 2) == 7, np.nan, _X)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: clustering.fuzzy_cmeans(_X[:, 0], 3, init=_C[:, :1]), "data"),
        (lambda: clustering.fuzzy_cmeans(_NAN, 3, init=_C), "data"),
        (lambda: clustering.fuzzy_cmeans(_X, 0, key=jax.random.key(0)), "n_clusters"),
        (lambda: clustering.fuzzy_cmeans(_X, 16, key=jax.random.key(0)), "n_clusters"),
        (
            lambda: clustering.fuzzy_cmeans(_X, 3, init=_C, weights=np.r_[1.0, 1.0, np.zeros(13)]),
            "n_clusters",
        ),
        (lambda: clustering.fuzzy_cmeans(_X, 3, 1.0, init=_C), "m"),
        (lambda: clustering.fuzzy_cmeans(_X, 3, init=_C, weights=np.ones(14)), "weights"),
        (lambda: clustering.fuzzy_cmeans(_X, 3, init=_C, weights=-np.ones(15)), "weights"),
        (lambda: clustering.fuzzy_cmeans(_X, 3, init=_C, weights=np.zeros(15)), "weights"),
        (lambda: clustering.fuzzy_cmeans(_X, 3, init=_C[:2]), "init"),
        (lambda: clustering.fuzzy_cmeans(_X, 3, init=np.ones((3, 3))), "init"),
        (lambda: clustering.fuzzy_cmeans(_X, 3), "key"),
        (lambda: clustering.subtractive(_X[None]), "data"),
        (lambda: clustering.subtractive(np.where(_X > 3.5, np.inf, _X)), "data"),
        (lambda: clustering.subtractive(_X, 0.0), "radius"),
        (lambda: clustering.subtractive(_X, -0.5), "radius"),
        (lambda: clustering.subtractive(_X, weights=np.ones(3)), "weights"),
        (lambda: clustering.subtractive(_X, weights=-np.ones(15)), "weights"),
        (lambda: clustering.subtractive(_X, weights=np.zeros(15)), "weights"),
        (lambda: clustering.subtractive(_X, max_clusters=0), "max_clusters"),
        (lambda: clustering.fcm_objective(_X, _C, _U, m=0.5), "m"),
        (lambda: clustering.fcm_objective(_X, _C, _U[:4]), "memberships"),
        (lambda: clustering.fcm_objective(_X, _C, _U, weights=np.ones(2)), "weights"),
        (lambda: clustering.cluster_spreads(_X, _C, _U.T), "memberships"),
        (lambda: clustering.cluster_spreads(_NAN, _C, _U), "data"),
        (lambda: clustering.cluster_spreads(_X, _C[:, :1], _U), "centres"),
        (lambda: clustering.fcm_memberships(_X, _C, m=1.0), "m"),
    ],
)
def test_bad_input_raises(call, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        call()
