import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fuzzyjax import membership as mf


def np_gauss(x, c, s):
    return np.exp(-((x - c) ** 2) / (2 * s**2))


def test_type1_gaussian_matches_numpy():
    x = np.linspace(-4, 4, 101)
    np.testing.assert_allclose(mf.gaussian(x, 0.5, 1.3), np_gauss(x, 0.5, 1.3), rtol=1e-6, atol=1e-7)


def test_uncertain_std_matches_numpy():
    x = np.linspace(-4, 4, 101)
    lo, hi = mf.it2_gaussian_std(x, -0.2, 0.7, 0.4)
    np.testing.assert_allclose(lo, np_gauss(x, -0.2, 0.7), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(hi, np_gauss(x, -0.2, 1.1), rtol=1e-5, atol=1e-7)


def test_uncertain_mean_matches_numpy():
    x = np.linspace(-4, 4, 101)
    c, h, s = 0.3, 0.5, 0.8
    lo, hi = mf.it2_gaussian_mean(x, c, h, s)
    g1, g2 = np_gauss(x, c - h, s), np_gauss(x, c + h, s)
    ref_hi = np.where(x < c - h, g1, np.where(x > c + h, g2, 1.0))
    np.testing.assert_allclose(lo, np.minimum(g1, g2), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(hi, ref_hi, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("kind", mf.MEMBERSHIPS)
def test_ordering_holds_for_any_parameters(kind):
    key = jax.random.key(0)
    x, c, s, u = (jax.random.normal(k, (4000,)) * 5 for k in jax.random.split(key, 4))
    lo, hi = mf.log_interval(kind, x, c, s, u)
    lo, hi = np.exp(lo), np.exp(hi)
    assert np.all(lo >= 0) and np.all(hi <= 1) and np.all(lo <= hi + 1e-7)


def test_positive_roundtrip_and_floor():
    v = jnp.array([2e-3, 0.1, 1.0, 50.0])
    np.testing.assert_allclose(mf.positive(mf.positive_inverse(v)), v, rtol=1e-4)
    assert float(mf.positive(jnp.array(-1e4))) >= mf.MIN_SPREAD


@pytest.mark.parametrize("kind", mf.MEMBERSHIPS)
def test_gradients_finite_for_extreme_inputs(kind):
    def f(params, x):
        lo, hi = mf.log_interval(kind, x, *params)
        return jnp.sum(lo + hi)

    x = jnp.array([0.0, 1e-8, 1e4, -1e4, 0.3])
    params = (jnp.array(0.3), jnp.array(1e-6), jnp.array(0.0))
    g = jax.grad(f)(params, x)
    gx = jax.grad(f, argnums=1)(params, x)
    assert all(np.all(np.isfinite(np.asarray(a))) for a in (*g, gx))


def test_gradient_matches_finite_differences(x64):
    def f(p):
        lo, hi = mf.log_it2_gaussian_std(jnp.array([0.4, -1.2]), p[0], p[1], p[2])
        return jnp.sum(jnp.exp(lo)) + 2 * jnp.sum(jnp.exp(hi))

    p = jnp.array([0.1, 0.9, 0.3])
    g = jax.grad(f)(p)
    eps = 1e-6
    fd = [(f(p.at[i].add(eps)) - f(p.at[i].add(-eps))) / (2 * eps) for i in range(3)]
    np.testing.assert_allclose(g, fd, rtol=1e-6)


def test_unknown_kind_names_field():
    with pytest.raises(ValueError, match="membership"):
        mf.log_interval("triangle", 0.0, 0.0, 1.0, 0.1)


@pytest.mark.parametrize("kind", mf.QUADRATIC)
def test_interval_precisions_reproduce_log_interval(kind):
    key = jax.random.key(1)
    x, c, s, u = (jax.random.normal(k, (1000,)) * 2 for k in jax.random.split(key, 4))
    a_lo, a_hi = mf.interval_precisions(kind, s, u)
    lo, hi = mf.log_interval(kind, x, c, s, u)
    np.testing.assert_allclose(-0.5 * (x - c) ** 2 * a_lo, lo, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(-0.5 * (x - c) ** 2 * a_hi, hi, rtol=1e-5, atol=1e-6)
    assert np.all(a_lo >= a_hi) and np.all(a_hi > 0)


def test_interval_precisions_rejects_uncertain_mean():
    with pytest.raises(ValueError, match="not quadratic"):
        mf.interval_precisions("gauss_mean", 1.0, 0.1)
