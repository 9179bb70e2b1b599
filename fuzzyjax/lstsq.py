"""Robust, ridge-regularised weighted least squares for the rule consequents.

The systems are solved through the normal equations after Jacobi (column) scaling, with a ridge
penalty and floored eigenvalues, so rank deficiency, rounding or too few samples give a
regularised answer, never NaN. Robustness: Huber loss by
iteratively reweighted least squares (IRLS), the residual scale re-estimated each iteration by
the weighted median absolute residual (MAD).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

LS_MODES = ("local", "global")
_MAD_TO_SIGMA = 1.4826  # MAD of a standard normal is 1/1.4826


def ridge_solve(X: jax.Array, y: jax.Array, w: jax.Array, ridge: float, refine: int = 2) -> jax.Array:
    """Minimise ``sum_i w_i (y_i - X_i theta)^2 + ridge * sum_i w_i * |theta|^2``.

    ``X: (N, K)`` (standardised regressors), ``y: (N,)``, ``w: (N,)`` nonnegative. Returns
    ``theta: (K,)``. The penalty is absolute, not relative to each column's norm: a regressor
    that barely varies in the training data (a cross term of two axes that moved together in a
    few trials) gets a small coefficient instead of a huge one that explodes off the training
    distribution. The system is Jacobi-scaled and solved by a symmetric eigendecomposition with
    eigenvalues floored (rounding can make a nearly singular float32 matrix indefinite, where
    Cholesky returns NaN); ``refine`` steps of iterative refinement recompute the gradient from
    ``X`` itself, since forming ``X^T W X`` squares the condition number.
    """
    mm = functools.partial(jnp.matmul, precision=jax.lax.Precision.HIGHEST)  # no TF32 on GPUs
    Xw = X * w[:, None]
    A = mm(X.T, Xw)
    lam = ridge * jnp.sum(w)
    d = jnp.sqrt(jnp.clip(jnp.diag(A), 0.0) + lam) + jnp.finfo(X.dtype).tiny ** 0.25
    Xs, Xws = X / d, Xw / d
    pen = lam / jnp.square(d)  # the penalty in scaled coordinates, (K,)
    evals, evecs = jnp.linalg.eigh(A / (d[:, None] * d[None, :]) + jnp.diag(pen))
    floor = jnp.finfo(X.dtype).eps * X.shape[1] * jnp.max(evals) + jnp.finfo(X.dtype).tiny
    inv = 1.0 / jnp.maximum(evals, floor)
    solve = lambda b: mm(evecs, inv * mm(evecs.T, b))  # noqa: E731
    theta_s = solve(mm(Xws.T, y))
    for _ in range(refine):
        grad = mm(Xws.T, y - mm(Xs, theta_s)) - pen * theta_s
        theta_s = theta_s + solve(grad)
    return theta_s / d


def weighted_median(x: jax.Array, w: jax.Array) -> jax.Array:
    """Weighted median of ``x: (N,)`` with weights ``w: (N,) >= 0`` (lower median)."""
    order = jnp.argsort(x)
    cw = jnp.cumsum(w[order])
    k = jnp.searchsorted(cw, 0.5 * cw[-1])
    return x[order][jnp.minimum(k, x.shape[0] - 1)]


def huber_weights(r: jax.Array, scale: jax.Array, delta: float) -> jax.Array:
    """IRLS weights of the Huber loss: 1 for ``|r| <= delta*scale``, ``delta*scale/|r|`` beyond."""
    a = jnp.abs(r) / scale
    return jnp.where(a <= delta, 1.0, delta / jnp.maximum(a, delta))


def robust_lstsq(X, y, w, *, ridge: float = 1e-6, huber_delta: float | None = 1.345, iters: int = 3):
    """Huber-robust ridge regression by IRLS, one output.

    ``X: (N, K)``, ``y: (N,)``, ``w: (N,)``. ``huber_delta=None`` or ``iters=0`` gives plain
    weighted ridge least squares. ``delta`` is in units of the robust residual scale (1.345 gives
    95 % efficiency under Gaussian noise). Returns ``theta: (K,)``.
    """
    theta = ridge_solve(X, y, w, ridge)
    if huber_delta is None:
        return theta

    def step(theta, _):
        r = y - jnp.matmul(X, theta, precision=jax.lax.Precision.HIGHEST)
        scale = _MAD_TO_SIGMA * weighted_median(jnp.abs(r), w)
        # a perfect fit (scale 0) must not divide by zero: fall back to a tiny scale
        scale = jnp.maximum(scale, jnp.finfo(X.dtype).eps * (1.0 + jnp.max(jnp.abs(y))))
        return ridge_solve(X, y, w * huber_weights(r, scale, huber_delta), ridge), None

    theta, _ = jax.lax.scan(step, theta, None, length=iters)
    return theta


def robust_lstsq_multi(X, Y, w, **kw):
    """:func:`robust_lstsq` for every column of ``Y: (N, m)``; returns ``(m, K)``."""
    return jax.vmap(lambda y: robust_lstsq(X, y, w, **kw), in_axes=1)(Y)


def fit_rule_coefficients(features, y, firing, weights, *, mode: str = "local", **kw):
    """Consequent coefficients of every rule.

    ``features: (N, K)`` regressors ``poly(z) ⊗ u``; ``y: (N, m)``; ``firing: (N, R)`` normalised
    firing strengths; ``weights: (N,)`` sample weights. ``mode="local"`` fits each rule alone,
    weighted by its firing (the paper's per-rule robust LS); ``"global"`` fits all rules jointly
    on the firing-weighted regressors of the whole model. Returns ``theta: (R, m, K)``.
    """
    if mode == "local":
        return jax.vmap(lambda f: robust_lstsq_multi(features, y, weights * f, **kw), in_axes=1)(firing)
    if mode == "global":
        n, k = features.shape
        r = firing.shape[1]
        Xg = (firing[:, :, None] * features[:, None, :]).reshape(n, r * k)
        theta = robust_lstsq_multi(Xg, y, weights, **kw)  # (m, R*K)
        return theta.reshape(-1, r, k).transpose(1, 0, 2)
    raise ValueError(f"lstsq.mode: unknown {mode!r}; allowed: {LS_MODES}")


def effective_samples(firing: jax.Array, weights: jax.Array) -> jax.Array:
    """Firing-weighted sample count per rule, ``(R,)``: ``sum_i w_i f_il``."""
    return weights @ firing
