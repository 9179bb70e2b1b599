import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fuzzyjax import polynomial as poly


@pytest.mark.parametrize("d,deg", [(1, 0), (1, 3), (3, 2), (9, 1), (4, 3)])
def test_monomials_are_all_distinct_exponents_up_to_degree(d, deg):
    e = poly.monomial_exponents(d, deg)
    assert e.shape == (math.comb(d + deg, deg), d) == (poly.n_monomials(d, deg), d)
    ref = {t for t in itertools.product(range(deg + 1), repeat=d) if sum(t) <= deg}
    assert {tuple(r) for r in e} == ref
    assert tuple(e[0]) == (0,) * d  # constant first


@pytest.mark.parametrize("deg", [0, 1, 2, 3])
def test_features_match_numpy_powers(deg):
    z = np.array([0.7, -1.3, 2.1])
    e = poly.monomial_exponents(3, deg)
    ref = np.prod(z[None, :] ** e, axis=1)
    np.testing.assert_allclose(poly.poly_features(jnp.asarray(z), deg), ref, rtol=1e-5)


def test_gradient_finite_at_zero():
    g = jax.jacfwd(lambda z: poly.poly_features(z, 3))(jnp.zeros(3))
    assert np.all(np.isfinite(g))
    # d/dz0 of z0 is 1, of z0^2 is 0 at the origin
    e = poly.monomial_exponents(3, 3)
    lin = [i for i, r in enumerate(e) if tuple(r) == (1, 0, 0)][0]
    assert g[lin, 0] == 1.0


def test_consequent_features_layout():
    z = jnp.array([2.0, 3.0])
    u = jnp.array([1.0, 10.0, 100.0])
    f = poly.consequent_features(z, u, 1)  # poly = [1, z0, z1]
    np.testing.assert_allclose(f, [1, 10, 100, 2, 20, 200, 3, 30, 300])


def test_dynamics_inputs_paper_layout():
    dt = 0.01
    x = np.arange(12.0).reshape(4, 3)
    v = np.arange(12.0).reshape(4, 3) ** 2
    z, u = poly.dynamics_inputs(x, v, dt)
    assert z.shape == (3, 9) and u.shape == (3, 10)
    np.testing.assert_allclose(z[1], np.concatenate([x[1], v[1], v[2]]))
    np.testing.assert_allclose(u[1], np.concatenate([(v[2] - v[1]) / dt, v[1], x[1], [1.0]]), rtol=1e-6)


@pytest.mark.parametrize(
    "bad,match",
    [
        (dict(x=np.zeros((5, 2)), v=np.zeros((5, 3)), dt=0.1), "shapes differ"),
        (dict(x=np.zeros(5), v=np.zeros(5), dt=0.1), "2-D"),
        (dict(x=np.zeros((1, 2)), v=np.zeros((1, 2)), dt=0.1), "at least 2"),
        (dict(x=np.zeros((5, 2)), v=np.zeros((5, 2)), dt=0.0), "dt"),
    ],
)
def test_dynamics_inputs_bad_input(bad, match):
    with pytest.raises(ValueError, match=match):
        poly.dynamics_inputs(**bad)


def test_degree_out_of_range():
    with pytest.raises(ValueError, match="degree"):
        poly.monomial_indices(2, 4)
