"""Type-1 and interval type-2 Gaussian membership functions.

Computed in log space, where a rule's product of memberships over many premise dimensions does not
underflow; each function handles one scalar or broadcasts element-wise. The IT2 functions return
``(log_lower, log_upper)`` with ``log_lower <= log_upper <= 0`` for *any* parameter values (spreads
enter through their absolute value, floored at ``MIN_SPREAD``), so a gradient step on raw parameters
can never break ``0 <= lower <= upper <= 1``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

MIN_SPREAD = 1e-3  # in standardised units: keeps 1/sigma finite


def positive(raw: jax.Array) -> jax.Array:
    """Map an unconstrained parameter to a spread ``> MIN_SPREAD`` (softplus)."""
    return jax.nn.softplus(raw) + MIN_SPREAD


def positive_inverse(value: jax.Array) -> jax.Array:
    """Inverse of :func:`positive`; ``value`` must exceed ``MIN_SPREAD``."""
    s = jnp.maximum(value - MIN_SPREAD, 1e-12)
    # log(expm1(s)) written so that it does not overflow for large s
    return s + jnp.log(-jnp.expm1(-s))


def _spread(sigma: jax.Array) -> jax.Array:
    # identity on spreads produced by `positive`; guards hand-written or negative values
    return jnp.maximum(jnp.abs(sigma), MIN_SPREAD)


def log_gaussian(x: jax.Array, mean: jax.Array, sigma: jax.Array) -> jax.Array:
    """Log of the type-1 Gaussian membership ``exp(-(x-mean)^2 / (2 sigma^2))``."""
    return -0.5 * jnp.square((x - mean) / _spread(sigma))


def log_it2_gaussian_std(x, mean, sigma, delta):
    """IT2 Gaussian with uncertain standard deviation, in log space.

    Lower membership: std ``|sigma|``; upper: std ``|sigma| + |delta|`` (Mendel 2017, Sec. 3.3).
    Returns ``(log_lower, log_upper)``, each broadcast over the inputs.
    """
    s_lo = _spread(sigma)
    s_hi = s_lo + jnp.abs(delta)
    d2 = jnp.square(x - mean)
    return -0.5 * d2 / jnp.square(s_lo), -0.5 * d2 / jnp.square(s_hi)


def log_it2_gaussian_mean(x, mean, half_width, sigma):
    """IT2 Gaussian with uncertain mean in ``[mean - |h|, mean + |h|]``, in log space.

    Upper membership: 1 inside the interval, the nearer Gaussian outside; lower: the farther one.
    Returns ``(log_lower, log_upper)``.
    """
    s = _spread(sigma)
    h = jnp.abs(half_width)
    dist = jnp.abs(x - mean)
    return -0.5 * jnp.square((dist + h) / s), -0.5 * jnp.square(jax.nn.relu(dist - h) / s)


def gaussian(x, mean, sigma):
    """Type-1 Gaussian membership in ``[0, 1]``."""
    return jnp.exp(log_gaussian(x, mean, sigma))


def it2_gaussian_std(x, mean, sigma, delta):
    """IT2 Gaussian with uncertain std: ``(lower, upper)`` with ``0 <= lower <= upper <= 1``."""
    lo, hi = log_it2_gaussian_std(x, mean, sigma, delta)
    return jnp.exp(lo), jnp.exp(hi)


def it2_gaussian_mean(x, mean, half_width, sigma):
    """IT2 Gaussian with uncertain mean: ``(lower, upper)`` with ``0 <= lower <= upper <= 1``."""
    lo, hi = log_it2_gaussian_mean(x, mean, half_width, sigma)
    return jnp.exp(lo), jnp.exp(hi)


def _log_type1(x, mean, sigma, uncertainty):
    lg = log_gaussian(x, mean, sigma)
    return lg, lg


# kind -> (x, mean, sigma, uncertainty) -> (log_lower, log_upper); ``uncertainty`` is the std
# increment of "gauss_std", the mean half-width of "gauss_mean", unused by the type-1 "gauss"
LOG_INTERVALS = {
    "gauss_std": log_it2_gaussian_std,
    "gauss_mean": lambda x, mean, sigma, uncertainty: log_it2_gaussian_mean(x, mean, uncertainty, sigma),
    "gauss": _log_type1,
}
MEMBERSHIPS = tuple(LOG_INTERVALS)


def log_interval(kind: str, x, mean, sigma, uncertainty):
    """``(log_lower, log_upper)`` memberships of ``kind`` (see :data:`LOG_INTERVALS`)."""
    if kind not in LOG_INTERVALS:
        raise ValueError(f"membership: unknown kind {kind!r}; allowed: {MEMBERSHIPS}")
    return LOG_INTERVALS[kind](x, mean, sigma, uncertainty)


def interval_precisions(kind: str, sigma, uncertainty):
    """Inverse variances ``(a_lower, a_upper)`` of the kinds in :data:`QUADRATIC`.

    For these the log memberships are ``-0.5 (x - mean)^2 a_lower`` and ``-0.5 (x - mean)^2
    a_upper`` (same arguments as :func:`log_interval`, same spreads), i.e. quadratic in ``x``, which
    lets :func:`fuzzyjax.model.log_firing_interval` sum them over dimensions as one matrix product.
    ``a_lower >= a_upper > 0``; each is broadcast over ``sigma`` and ``uncertainty``.
    """
    if kind == "gauss_std":
        s_lo = _spread(sigma)
        return 1.0 / jnp.square(s_lo), 1.0 / jnp.square(s_lo + jnp.abs(uncertainty))
    if kind == "gauss":
        a = 1.0 / jnp.square(_spread(sigma))
        return a, a
    raise ValueError(f"membership: {kind!r} is not quadratic in x; quadratic kinds: {QUADRATIC}")


# kinds whose log membership is -0.5 (x - mean)^2 / s^2 with a fixed mean (gauss_mean has |.| and relu)
QUADRATIC = ("gauss_std", "gauss")
