"""Robust, ridge-regularised weighted least squares for the rule consequents.

Jacobi-scaled normal equations with a ridge penalty, inverted by floored-pivot Gauss-Jordan elimination in plain
``jnp`` (:func:`floored_inverse`, no LAPACK kernel), so rank deficiency, rounding or too few samples give a regularised
answer, never NaN; Huber robustness by IRLS with the residual scale from the weighted median absolute residual.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

LS_MODES = ("local", "global")
_MAD_TO_SIGMA = 1.4826  # MAD of a standard normal is 1/1.4826
GRAM_CHUNK = 8192  # rows of X^T W X summed at a time: bounds the (rows, K) temporary of every system


def _mm(a, b):
    # full float32 products: the GPU default (TF32) loses three digits against the references
    return jnp.matmul(a, b, precision=jax.lax.Precision.HIGHEST)


def floored_inverse(S: jax.Array, floor: jax.Array) -> jax.Array:
    """``(S + E)^{-1}: (K, K)`` of a symmetric ``S: (K, K)``, ``E >= 0`` diagonal from floored pivots.

    Symmetric Gauss-Jordan elimination (Goodnight's sweep operator, 1979): a ``lax.fori_loop`` over the columns
    in plain ``jnp``, not ``jnp.linalg``, whose batched LAPACK kernels deadlock XLA:CPU with forced host devices
    (``docs/performance.md``); one pass gives the inverse, where a Cholesky factor needs a second to be inverted.
    Before column ``j`` is swept the unswept block is the Schur complement of the columns before it, so its pivots
    are a Cholesky factorisation's squared pivots, floored as in Gill, Murray & Wright's modified Cholesky:
    ``d_j = max(rest_jj, floor, max_i rest_ij^2 / beta^2)``, ``beta^2 = max(diag S)`` (the floor alone lets an
    indefinite Schur complement grow until it overflows). ``E`` is zero for a positive definite ``S`` whose
    pivots stay above ``floor``; never NaN.
    """
    k = S.shape[-1]
    rows = jnp.arange(k)
    beta2 = jnp.max(jnp.diag(S))

    def sweep(j, A):  # A: -(swept block)^{-1}, its products with the rest, and the Schur complement
        below = jnp.where(rows > j, A[:, j], 0.0)
        d = jnp.maximum(jnp.maximum(A[j, j], floor), jnp.max(jnp.square(below)) / beta2)
        col = jnp.where(rows == j, 0.0, A[:, j])
        A = A - col[:, None] * (col[None, :] / d)
        A = A.at[j].set(col / d).at[:, j].set(col / d)
        return A.at[j, j].set(-1.0 / d)

    return -jax.lax.fori_loop(0, k, sweep, S)


def weighted_gram(X: jax.Array, w: jax.Array, chunk: int) -> jax.Array:
    """``X^T diag(w) X: (K, K)`` of ``X: (N, K)``, ``w: (N,)``, summed ``chunk`` rows at a time.

    The weighted copy ``X w`` is the only ``(rows, K)`` temporary of a least-squares system,
    and a vmapped fit holds one per system (rules x outputs x sweep points), so it is formed one
    chunk at a time. The last chunk ends at row ``N`` and overlaps the one before it; the
    overlapped rows get weight 0 there (no padded copy of ``X``).
    """
    n = X.shape[0]
    if n <= chunk:
        return _mm(X.T, X * w[:, None])
    rows = jnp.arange(chunk)

    def add(i, A):
        start = jnp.minimum(i * chunk, n - chunk)
        Xc = jax.lax.dynamic_slice_in_dim(X, start, chunk)
        wc = jnp.where(start + rows >= i * chunk, jax.lax.dynamic_slice_in_dim(w, start, chunk), 0.0)
        return A + _mm(Xc.T, Xc * wc[:, None])

    return jax.lax.fori_loop(0, -(-n // chunk), add, jnp.zeros((X.shape[1],) * 2, X.dtype))


def ridge_solve(X: jax.Array, y: jax.Array, w: jax.Array, ridge, refine: int = 2) -> jax.Array:
    """Minimise ``sum_i w_i (y_i - X_i theta)^2 + sum_i w_i * sum_k ridge_k theta_k^2``.

    The penalty is absolute, not relative to column norms, so a regressor that barely varies in the training
    data gets a small coefficient rather than one that explodes off the training distribution. The Jacobi-scaled
    normal equations are inverted by :func:`floored_inverse` (pivot floor ``eps * K * max(diag) + tiny``, also
    the least scaled ridge), then ``refine`` refinement steps from ``X`` itself remove the floor's perturbation
    wherever the system is not singular to working precision; never NaN.

    Args:
      X: (N, K) standardised regressors. y: (N,). w: (N,) nonnegative weights.
      ridge: a scalar or (K,) per coefficient (:func:`fuzzyjax.fit.coefficient_penalty`). refine: steps.

    Returns:
      theta: (K,).
    """
    A = weighted_gram(X, w, GRAM_CHUNK)  # the scaled X is never formed
    lam = jnp.broadcast_to(ridge * jnp.sum(w), X.shape[1:])
    d = jnp.sqrt(jnp.clip(jnp.diag(A), 0.0) + lam) + jnp.finfo(X.dtype).tiny ** 0.25
    scaled = A / (d[:, None] * d[None, :])
    floor = jnp.finfo(X.dtype).eps * X.shape[1] * jnp.max(jnp.diag(scaled)) + jnp.finfo(X.dtype).tiny
    # the penalty in scaled coordinates, (K,), at least the rounding floor: a smaller ridge cannot
    # be resolved at this precision, and below it refinement diverges (the floored inverse is of a
    # matrix further from S than S is from singular)
    pen = jnp.maximum(lam / jnp.square(d), floor)
    S = scaled + jnp.diag(pen)
    S_inv = floored_inverse(S, floor)
    solve = lambda b: _mm(S_inv, b)
    # (X / d)^T W r = (X^T (w r)) / d and (X / d) theta_s = X (theta_s / d): (N,) temporaries
    scaled_gradient = lambda r: _mm(X.T, w * r) / d
    theta_s = solve(scaled_gradient(y))
    for _ in range(refine):
        theta_s = theta_s + solve(scaled_gradient(y - _mm(X, theta_s / d)) - pen * theta_s)
    return theta_s / d


def _sortable_bits(x: jax.Array) -> jax.Array:
    # floats -> unsigned ints of the same order: flip every bit of a negative, the sign bit of the rest
    bits = {4: jnp.uint32, 8: jnp.uint64}[x.dtype.itemsize]
    u = jax.lax.bitcast_convert_type(x, bits)
    sign = jnp.array(1, bits) << (8 * x.dtype.itemsize - 1)
    return jnp.where(u & sign, ~u, u | sign)


def weighted_median(x: jax.Array, w: jax.Array) -> jax.Array:
    """Weighted median of ``x: (N,)`` with weights ``w: (N,) >= 0`` (lower median): the smallest
    ``x_i`` whose weight together with that of all smaller values reaches half the total.

    Found by bisection on the floats' bit patterns (32 masked sums in float32, 64 in float64),
    exact, without a sort, which XLA:CPU runs with a scalar comparator (``docs/performance.md``).
    """
    key = _sortable_bits(x)
    half = 0.5 * jnp.sum(w)

    def step(_, bounds):  # the answer's key stays in [lo, hi]
        lo, hi = bounds
        mid = lo + (hi - lo) // 2
        enough = jnp.sum(jnp.where(key <= mid, w, 0.0)) >= half
        return jnp.where(enough, lo, mid + 1), jnp.where(enough, mid, hi)

    _, hi = jax.lax.fori_loop(0, 8 * x.dtype.itemsize, step, (key.min(), key.max()))
    return jnp.max(jnp.where(key <= hi, x, -jnp.inf))


def huber_weights(r: jax.Array, scale: jax.Array, delta: float) -> jax.Array:
    """IRLS weights of the Huber loss: 1 for ``|r| <= delta*scale``, ``delta*scale/|r|`` beyond."""
    a = jnp.abs(r) / scale
    return jnp.where(a <= delta, 1.0, delta / jnp.maximum(a, delta))


def robust_lstsq(X, y, w, *, ridge: float | jax.Array = 1e-6, huber_delta: float | None = 1.345, iters: int = 3):
    """Huber-robust ridge regression by IRLS, one output.

    ``X: (N, K)``, ``y: (N,)``, ``w: (N,)``, ``ridge`` scalar or ``(K,)``. ``huber_delta=None``
    or ``iters=0`` gives plain weighted ridge least squares. ``delta`` is in units of the robust residual scale
    (1.345 gives 95 % efficiency under Gaussian noise). Returns ``theta: (K,)``.
    """
    if huber_delta is None or iters == 0:
        return ridge_solve(X, y, w, ridge)

    def step(theta, first):
        r = y - jnp.matmul(X, theta, precision=jax.lax.Precision.HIGHEST)
        scale = _MAD_TO_SIGMA * weighted_median(jnp.abs(r), w)
        # a perfect fit (scale 0) must not divide by zero: fall back to a tiny scale
        scale = jnp.maximum(scale, jnp.finfo(X.dtype).eps * (1.0 + jnp.max(jnp.abs(y))))
        # the first pass is the plain fit: one ridge_solve in the program, not one before the loop as well
        robust = jnp.where(first, 1.0, huber_weights(r, scale, huber_delta))
        return ridge_solve(X, y, w * robust, ridge), None

    theta, _ = jax.lax.scan(step, jnp.zeros(X.shape[1:], X.dtype), jnp.arange(iters + 1) == 0)
    return theta


def robust_lstsq_multi(X, Y, w, **kw):
    """:func:`robust_lstsq` for every column of ``Y: (N, m)``; returns ``(m, K)``."""
    return jax.vmap(lambda y: robust_lstsq(X, y, w, **kw), in_axes=1)(Y)


def fit_rule_coefficients(features, y, firing, weights, *, mode: str = "local", ridge: float | jax.Array = 1e-6, **kw):
    """Consequent coefficients of every rule.

    ``features: (N, K)`` regressors ``poly(z) ⊗ u``; ``y: (N, m)``; ``firing: (N, R)``
    normalised firing strengths shared by the outputs, or ``(N, R, m)`` one set per output (a
    per-output ``b`` or Karnik–Mendel's switch points); ``weights: (N,)`` sample weights;
    ``ridge`` scalar or ``(K,)`` per coefficient. ``mode="local"`` fits each rule alone,
    weighted by its firing (the paper's per-rule robust LS); ``"global"`` fits all rules jointly
    on the firing-weighted regressors of the whole model. Returns ``theta: (R, m, K)``.
    """
    if mode not in LS_MODES:
        raise ValueError(f"lstsq.mode: unknown {mode!r}; allowed: {LS_MODES}")
    if firing.ndim == 3:
        per_output = lambda f, yo: fit_rule_coefficients(
            features, yo[:, None], f, weights, mode=mode, ridge=ridge, **kw
        )[:, 0]
        return jax.vmap(per_output, in_axes=(2, 1), out_axes=1)(firing, y)
    if mode == "local":
        return jax.vmap(lambda f: robust_lstsq_multi(features, y, weights * f, ridge=ridge, **kw), in_axes=1)(firing)
    n, k = features.shape
    r = firing.shape[1]
    Xg = (firing[:, :, None] * features[:, None, :]).reshape(n, r * k)
    theta = robust_lstsq_multi(Xg, y, weights, ridge=jnp.tile(jnp.broadcast_to(ridge, (k,)), r), **kw)  # (m, R*K)
    return theta.reshape(-1, r, k).transpose(1, 0, 2)


def consequent_output(features: jax.Array, firing: jax.Array, theta: jax.Array) -> jax.Array:
    """The model output ``(N, m)`` of consequents ``theta: (R, m, K)`` on ``features: (N, K)``
    under fixed normalised firing ``(N, R)`` or ``(N, R, m)``: what the LS of
    :func:`fit_rule_coefficients` fits."""
    spec = "nr,nk,rmk->nm" if firing.ndim == 2 else "nrm,nk,rmk->nm"
    return jnp.einsum(spec, firing, features, theta, precision=jax.lax.Precision.HIGHEST)


def cross_validated_penalty(features, y, firing, weights, folds, penalties, n_folds: int, ls) -> jax.Array:
    """K-fold cross-validation of the consequent LS over candidate penalties (premise fixed).

    ``features: (N, K)``, ``y: (N, m)``, ``firing`` and ``weights`` as in :func:`fit_consequents`;
    ``folds: (N,)`` integer fold of every sample in ``0..n_folds-1`` (static ``n_folds``);
    ``penalties: (S, K)`` candidate per-coefficient ridges. Returns ``(S,)`` the pooled held-out
    weighted MSE per output of each candidate (``inf`` where non-finite). The ``F x S`` solves
    are one ``vmap``; the Gram matrices depend on the fold only, so ``F`` of them are formed.
    """

    def held_out_error(f, pen):
        held = folds == f
        theta = fit_consequents(features, y, firing, jnp.where(held, 0.0, weights), pen, ls)
        r = consequent_output(features, firing, theta) - y
        return jnp.sum(jnp.where(held, weights, 0.0)[:, None] * jnp.square(r))

    per_pen = jax.vmap(held_out_error, in_axes=(None, 0))
    sse = jax.vmap(per_pen, in_axes=(0, None))(jnp.arange(n_folds), penalties).sum(0)
    cv = sse / (jnp.sum(weights) * y.shape[1])
    return jnp.where(jnp.isfinite(cv), cv, jnp.inf)


def effective_samples(firing: jax.Array, weights: jax.Array) -> jax.Array:
    """Firing-weighted sample count per rule, ``(R,)``: ``sum_i w_i f_il``."""
    return _mm(weights, firing)


def fit_consequents(features, y, firing, weights, ridge, ls) -> jax.Array:
    """:func:`fit_rule_coefficients` with the mode and robust IRLS of ``ls``, a
    :class:`fuzzyjax.LstsqConfig` (``mode``, ``huber_delta``, ``irls_iters``); same shapes."""
    return fit_rule_coefficients(
        features, y, firing, weights, mode=ls.mode, ridge=ridge, huber_delta=ls.huber_delta, iters=ls.irls_iters
    )
