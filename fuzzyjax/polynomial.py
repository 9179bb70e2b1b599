"""Monomial feature maps for polynomial consequents, and the paper's dynamics inputs.

A rule's consequent is ``y = Theta_l @ (poly(z) ⊗ u)``: every coefficient of the "signal"
vector ``u`` is a polynomial in the premise ``z``. With ``u = [(v(k+1)-v(k))/dT, v, x, 1]`` this is
the paper's ``M(z) a + C(z) v + K(z) x + f(z)`` (eq. 1); with ``u = [1]`` it is ordinary
polynomial-consequent fuzzy regression.
"""

from __future__ import annotations

import functools
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np

MAX_DEGREE = 3


def n_monomials(n_vars: int, degree: int) -> int:
    """Number of monomials in ``n_vars`` variables of total degree ``<= degree``."""
    return math.comb(n_vars + degree, degree)


@functools.cache
def monomial_indices(n_vars: int, degree: int) -> np.ndarray:
    """Monomials as index tuples, ``(P, degree)`` ints; index ``n_vars`` stands for the factor 1.

    Graded order: the constant first, then the linear terms ``z_0 .. z_{n-1}``, then degree 2, ...
    Products of gathered factors (instead of ``z ** exponent``) keep gradients finite at ``z = 0``.
    """
    if not 0 <= degree <= MAX_DEGREE:
        raise ValueError(f"degree: must be in 0..{MAX_DEGREE}, got {degree}")
    if n_vars < 1:
        raise ValueError(f"n_vars: must be >= 1, got {n_vars}")
    rows = [
        combo + (n_vars,) * (degree - k)
        for k in range(degree + 1)
        for combo in itertools.combinations_with_replacement(range(n_vars), k)
    ]
    out = np.asarray(rows, dtype=np.int32).reshape(len(rows), degree)
    out.setflags(write=False)
    return out


def monomial_exponents(n_vars: int, degree: int) -> np.ndarray:
    """Exponent matrix ``(P, n_vars)`` of the monomials, in the order of :func:`monomial_indices`."""
    idx = monomial_indices(n_vars, degree)
    exps = np.zeros((idx.shape[0], n_vars + 1), dtype=np.int32)
    for row, factors in enumerate(idx):
        np.add.at(exps[row], factors, 1)
    return exps[:, :n_vars]


def poly_features(z: jax.Array, degree: int) -> jax.Array:
    """All monomials of ``z: (d,)`` up to ``degree``: ``(P,)`` with ``P = comb(d + degree, degree)``."""
    idx = monomial_indices(z.shape[-1], degree)
    if degree == 0:
        return jnp.ones((1,), z.dtype)
    z1 = jnp.concatenate([z, jnp.ones((1,), z.dtype)])
    return jnp.prod(z1[idx], axis=-1)


def consequent_features(z: jax.Array, u: jax.Array, degree: int) -> jax.Array:
    """Regressor of one sample: ``poly(z) ⊗ u`` flattened, ``(P * q,)`` for ``z: (d,)``, ``u: (q,)``.

    The layout is ``[p_0 u_0, p_0 u_1, ..., p_1 u_0, ...]``: coefficient ``(j, c)`` multiplies
    monomial ``j`` of ``z`` times signal component ``c``.
    """
    return (poly_features(z, degree)[:, None] * u[None, :]).reshape(-1)


def dynamics_inputs(x: jax.Array, v: jax.Array, dt: float) -> tuple[jax.Array, jax.Array]:
    """The paper's premise and signal vectors from one trajectory (eq. 1).

    ``x, v: (T, n)`` position and velocity sampled every ``dt``. Returns, for ``k = 0 .. T-2``,
    ``z: (T-1, 3n) = [x(k), v(k), v(k+1)]`` and
    ``u: (T-1, 3n+1) = [(v(k+1) - v(k)) / dt, v(k), x(k), 1]``. Pair them with ``y[:-1]``.
    Batch over trials with ``jax.vmap``.
    """
    x = jnp.asarray(x)
    v = jnp.asarray(v)
    if x.ndim != 2 or v.ndim != 2:
        raise ValueError(f"x, v: must be 2-D (T, n), got shapes {x.shape} and {v.shape}")
    if x.shape != v.shape:
        raise ValueError(f"x, v: shapes differ: {x.shape} vs {v.shape}")
    if x.shape[0] < 2:
        raise ValueError(f"x: needs at least 2 time steps, got {x.shape[0]}")
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt: must be a positive finite sample time, got {dt}")
    xk, vk, vk1 = x[:-1], v[:-1], v[1:]
    z = jnp.concatenate([xk, vk, vk1], axis=-1)
    ones = jnp.ones((xk.shape[0], 1), xk.dtype)
    u = jnp.concatenate([(vk1 - vk) / dt, vk, xk, ones], axis=-1)
    return z, u
