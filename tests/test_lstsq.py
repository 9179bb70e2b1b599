import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fuzzyjax import lstsq


def test_ridge_solve_matches_numpy_lstsq_noiseless(x64):
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 12)) * rng.uniform(0.01, 100, 12)  # badly scaled columns
    theta = rng.normal(size=12)
    y = X @ theta
    got = lstsq.ridge_solve(jnp.asarray(X), jnp.asarray(y), jnp.ones(200), 1e-14)
    want = np.linalg.lstsq(X, y, rcond=None)[0]
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-10)


def test_floored_inverse_is_numpys_inverse_of_a_positive_definite_matrix(x64):
    rng = np.random.default_rng(3)
    X = rng.normal(size=(80, 30))
    S = X.T @ X
    got = np.asarray(lstsq.floored_inverse(jnp.asarray(S), 1e-12))
    np.testing.assert_allclose(got, np.linalg.inv(S), rtol=1e-9, atol=1e-12 * np.abs(np.linalg.inv(S)).max())


def test_floored_inverse_of_an_indefinite_matrix_inverts_s_plus_a_nonnegative_diagonal(x64):
    """Gill, Murray & Wright's modification: the result is (S + E)^{-1}, E >= 0 diagonal, finite."""
    rng = np.random.default_rng(4)
    X = rng.normal(size=(20, 12))
    S = X.T @ X - 15.0 * np.eye(12)  # some eigenvalues negative
    assert np.linalg.eigvalsh(S).min() < 0
    got = np.asarray(lstsq.floored_inverse(jnp.asarray(S), 1.0))  # pivots of at least 1: S + E well conditioned
    E = np.linalg.inv(got) - S
    np.testing.assert_allclose(E - np.diag(np.diag(E)), 0.0, atol=1e-8 * np.abs(S).max())
    assert np.all(np.diag(E) >= -1e-8) and np.diag(E).max() > 0
    assert np.linalg.eigvalsh(S + np.diag(np.diag(E))).min() > 0


def test_weighted_matches_numpy_on_sqrt_weighted_rows(x64):
    rng = np.random.default_rng(1)
    X, y, w = rng.normal(size=(100, 5)), rng.normal(size=100), rng.uniform(0, 3, 100)
    got = lstsq.ridge_solve(jnp.asarray(X), jnp.asarray(y), jnp.asarray(w), 1e-14)
    sw = np.sqrt(w)
    np.testing.assert_allclose(got, np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)[0], rtol=1e-8)


@pytest.mark.parametrize("n", [64, 100, 193])  # one chunk; chunks of 32 ending exactly at n; an overlapped last one
def test_weighted_gram_in_chunks_equals_numpy(x64, n):
    rng = np.random.default_rng(7)
    X = rng.normal(size=(n, 6))
    W = rng.uniform(0, 2, (3, n)) * (rng.uniform(size=(3, n)) > 0.3)  # three systems, zero weights included
    want = np.einsum("nk,sn,nl->skl", X, W, X)
    gram = jax.vmap(lambda w: lstsq.weighted_gram(jnp.asarray(X), w, chunk=32 if n > 64 else 64))
    np.testing.assert_allclose(jax.jit(gram)(jnp.asarray(W)), want, rtol=1e-12)
    np.testing.assert_allclose(gram(jnp.asarray(W)), want, rtol=1e-12)


def test_ridge_solve_with_chunked_gram_equals_one_chunk(x64, monkeypatch):
    rng = np.random.default_rng(8)
    X, y, w = rng.normal(size=(300, 5)), rng.normal(size=300), rng.uniform(0, 3, 300)
    whole = lstsq.ridge_solve(jnp.asarray(X), jnp.asarray(y), jnp.asarray(w), 1e-6)
    monkeypatch.setattr(lstsq, "GRAM_CHUNK", 64)  # ridge_solve reads it at call time
    np.testing.assert_allclose(
        lstsq.ridge_solve(jnp.asarray(X), jnp.asarray(y), jnp.asarray(w), 1e-6), whole, rtol=1e-12
    )


def test_ridge_matches_closed_form(x64):
    rng = np.random.default_rng(2)
    X, y = rng.normal(size=(50, 4)), rng.normal(size=50)
    lam = 0.3
    A = X.T @ X
    want = np.linalg.solve(A + lam * 50 * np.eye(4), X.T @ y)  # penalty ridge * sum(w) * |theta|^2
    np.testing.assert_allclose(lstsq.ridge_solve(jnp.asarray(X), jnp.asarray(y), jnp.ones(50), lam), want, rtol=1e-9)


def test_rank_deficient_and_too_few_samples_give_finite_fits():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(30, 3)).astype(np.float32)
    X = np.concatenate([x, x[:, :1], np.zeros((30, 1), np.float32)], 1)  # duplicate + zero column
    y = x @ np.array([1.0, -2.0, 0.5], np.float32)
    theta = lstsq.robust_lstsq(jnp.asarray(X), jnp.asarray(y), jnp.ones(30))
    assert np.all(np.isfinite(theta))
    np.testing.assert_allclose(X @ np.asarray(theta), y, atol=1e-3)
    few = lstsq.robust_lstsq(jnp.asarray(X[:2]), jnp.asarray(y[:2]), jnp.ones(2))
    assert np.all(np.isfinite(few))
    none = lstsq.robust_lstsq(jnp.asarray(X), jnp.asarray(y), jnp.zeros(30))  # a rule that never fires
    assert np.all(np.isfinite(none))


def test_huber_resists_gross_outliers_where_plain_ls_does_not():
    rng = np.random.default_rng(4)
    n = 400
    X = np.c_[np.ones(n), rng.uniform(-1, 1, (n, 2))].astype(np.float32)
    theta = np.array([0.5, 2.0, -1.0], np.float32)
    y = X @ theta + 0.01 * rng.normal(size=n).astype(np.float32)
    bad = rng.choice(n, n // 10, replace=False)
    y[bad] += rng.uniform(5, 20, bad.size).astype(np.float32)  # 10 % one-sided gross outliers
    Xj, yj, w = jnp.asarray(X), jnp.asarray(y), jnp.ones(n)
    plain = lstsq.robust_lstsq(Xj, yj, w, huber_delta=None)
    robust = lstsq.robust_lstsq(Xj, yj, w, huber_delta=1.345, iters=10)
    err_plain = np.abs(np.asarray(plain) - theta).max()
    err_robust = np.abs(np.asarray(robust) - theta).max()
    assert err_plain > 0.5
    assert err_robust < 0.05


def test_weighted_median_matches_numpy():
    rng = np.random.default_rng(5)
    x = rng.normal(size=101)
    assert float(lstsq.weighted_median(jnp.asarray(x), jnp.ones(101))) == pytest.approx(np.median(x), rel=1e-6)
    w = np.zeros(101)
    w[:11] = 1.0  # only the first 11 count
    assert float(lstsq.weighted_median(jnp.asarray(x), jnp.asarray(w))) == pytest.approx(np.median(x[:11]), rel=1e-6)


def _numpy_weighted_median(x, w):
    order = np.argsort(x, kind="stable")
    cw = np.cumsum(w[order])
    return x[order][min(np.searchsorted(cw, 0.5 * cw[-1]), len(x) - 1)]


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_weighted_median_bisection_matches_sort(dtype):
    """Negative and positive values, -0.0, ties, zero weights, all-zero weights, under vmap."""
    rng = np.random.default_rng(7)
    with jax.enable_x64(dtype == "float64"):
        x = rng.normal(scale=3.0, size=(40, 257)).astype(dtype)
        x[:, :20] = np.round(x[:, :20])  # ties
        x[:, 20] = -0.0
        w = (rng.uniform(size=x.shape) * (rng.uniform(size=x.shape) < 0.3)).astype(dtype)
        w[0] = 0.0
        w[1] = 0.0
        w[1, 5] = 1.0  # a single weighted sample
        want = np.array([_numpy_weighted_median(a, b) for a, b in zip(x, w)])
        got = jax.jit(jax.vmap(lstsq.weighted_median))(jnp.asarray(x), jnp.asarray(w))
        assert got.dtype == dtype
        np.testing.assert_array_equal(np.asarray(got), want)
        assert float(got[1]) == x[1, 5] and float(got[0]) == x[0].min()


def test_local_and_global_modes_match_numpy(x64):
    rng = np.random.default_rng(6)
    n, k, r, m = 300, 4, 3, 2
    F = rng.normal(size=(n, k))
    firing = rng.dirichlet(np.ones(r), size=n)
    w = rng.uniform(0.5, 1.0, n)
    Y = rng.normal(size=(n, m))
    kw = dict(ridge=1e-14, huber_delta=None)
    local = lstsq.fit_rule_coefficients(
        jnp.asarray(F), jnp.asarray(Y), jnp.asarray(firing), jnp.asarray(w), mode="local", **kw
    )
    for rule in range(r):
        sw = np.sqrt(w * firing[:, rule])
        want = np.linalg.lstsq(F * sw[:, None], Y * sw[:, None], rcond=None)[0].T
        np.testing.assert_allclose(local[rule], want, rtol=1e-7, atol=1e-9)
    glob = lstsq.fit_rule_coefficients(
        jnp.asarray(F), jnp.asarray(Y), jnp.asarray(firing), jnp.asarray(w), mode="global", **kw
    )
    Xg = (firing[:, :, None] * F[:, None, :]).reshape(n, r * k)
    sw = np.sqrt(w)
    want = np.linalg.lstsq(Xg * sw[:, None], Y * sw[:, None], rcond=None)[0]  # (r*k, m)
    np.testing.assert_allclose(glob, want.T.reshape(m, r, k).transpose(1, 0, 2), rtol=1e-7, atol=1e-9)


def test_unknown_mode():
    with pytest.raises(ValueError, match="lstsq.mode"):
        lstsq.fit_rule_coefficients(jnp.ones((3, 2)), jnp.ones((3, 1)), jnp.ones((3, 1)), jnp.ones(3), mode="joint")
