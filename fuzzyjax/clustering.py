"""Rule-structure identification: subtractive clustering and fuzzy c-means.

:func:`subtractive` (S. L. Chiu, "Fuzzy model identification based on cluster estimation", J. Intelligent and
Fuzzy Systems 2(3), 1994, as MATLAB's ``subclust``) picks the rule count, eagerly in NumPy; :func:`fuzzy_cmeans`
(J. C. Bezdek, "Pattern Recognition with Fuzzy Objective Function Algorithms", Plenum, 1981) refines the centres
in jit-, vmap- and grad-friendly JAX, and :func:`cluster_spreads` gives the rules' starting Gaussian widths.
"""

from __future__ import annotations

import jax
import jax.core  # Tracer below; jax imports it too, but hides the name from type checkers
import jax.numpy as jnp
import numpy as np
from jax import lax

__all__ = [
    "subtractive",
    "fuzzy_cmeans",
    "fcm_memberships",
    "fcm_objective",
    "cluster_spreads",
]


# --------------------------------------------------------------------------- validation


def _is_traced(x) -> bool:
    return isinstance(x, jax.core.Tracer)


def _as_data(data) -> jax.Array:
    """data as a floating (N, d) array; integer input is promoted to the default float."""
    data = jnp.asarray(data)
    if not jnp.issubdtype(data.dtype, jnp.floating):
        data = data.astype(jnp.result_type(float))
    if data.ndim != 2:
        raise ValueError(f"data must be 2-D (N, d); got shape {data.shape}")
    if data.shape[0] < 1 or data.shape[1] < 1:
        raise ValueError(f"data needs at least one point and one dimension; got {data.shape}")
    if not _is_traced(data) and not bool(jnp.all(jnp.isfinite(data))):
        raise ValueError("data contains non-finite values (NaN or inf)")
    return data


def _as_weights(weights, n: int, dtype) -> jax.Array:
    """weights as an (N,) array of `dtype`; None means all ones."""
    if weights is None:
        return jnp.ones((n,), dtype)
    weights = jnp.asarray(weights, dtype)
    if weights.shape != (n,):
        raise ValueError(f"weights must have shape ({n},) to match data; got {weights.shape}")
    if not _is_traced(weights):
        if not bool(jnp.all(jnp.isfinite(weights))):
            raise ValueError("weights contain non-finite values")
        if bool(jnp.any(weights < 0)):
            raise ValueError("weights must be nonnegative")
        if not bool(jnp.any(weights > 0)):
            raise ValueError("weights are all zero: no point left to cluster")
    return weights


def _check_m(m) -> None:
    if not _is_traced(m) and not float(m) > 1.0:
        raise ValueError(f"m (fuzzifier) must be > 1; got {m}")


# --------------------------------------------------------------------------- subtractive


def subtractive(
    data,
    radius=0.5,
    *,
    squash: float = 1.25,
    accept_ratio: float = 0.5,
    reject_ratio: float = 0.15,
    max_clusters: int | None = None,
    weights=None,
    max_points: int = 2000,
    seed: int = 0,
) -> np.ndarray:
    """Subtractive clustering (Chiu 1994), following MATLAB's ``subclust``.

    Runs eagerly in NumPy (it decides the number of rules, a static quantity).

    Args:
      data: (N, d) points.
      radius: r_a, a centre's range of influence, in units of the data scaled to [0, 1] per dimension by the
        bounds of the points of weight > 0; a scalar or (d,).
      squash: r_b / r_a, the neighbourhood whose potential a new centre removes.
      accept_ratio, reject_ratio: ε̄ and ε: a candidate above ε̄·P*_1 (the first centre's potential) is always
        accepted; below ε·P*_1 the search stops.
      max_clusters: at most this many centres (None: no limit).
      weights: (N,) nonnegative sample weights; a point of weight 0 adds no potential and is never a centre.
      max_points, seed: above ``max_points`` points of weight > 0, a random subset of that size
        (``np.random.default_rng(seed)``) is clustered, so the cost stays O(max_points²).

    Returns:
      (C, d) centres in the original units, each a data point; float32 unless x64 is on and the input is float64.
    """
    x = np.asarray(data)
    if not np.issubdtype(x.dtype, np.floating):
        x = x.astype(np.float64)
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise ValueError(f"data must be 2-D (N, d) with N, d >= 1; got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("data contains non-finite values (NaN or inf)")
    n, d = x.shape
    out_dtype = jax.dtypes.canonicalize_dtype(x.dtype)

    radii = np.asarray(radius, np.float64)
    if radii.ndim > 1 or (radii.ndim == 1 and radii.shape != (d,)):
        raise ValueError(f"radius must be a scalar or shape ({d},); got shape {radii.shape}")
    if not (np.all(np.isfinite(radii)) and np.all(radii > 0)):
        raise ValueError(f"radius must be finite and > 0; got {radius}")
    if not (np.isfinite(squash) and squash > 0):
        raise ValueError(f"squash must be > 0; got {squash}")
    if not 0.0 <= reject_ratio <= accept_ratio <= 1.0:
        raise ValueError(
            f"need 0 <= reject_ratio <= accept_ratio <= 1; got accept_ratio={accept_ratio}, reject_ratio={reject_ratio}"
        )
    if max_clusters is not None and (int(max_clusters) != max_clusters or max_clusters < 1):
        raise ValueError(f"max_clusters must be a positive integer or None; got {max_clusters}")
    if int(max_points) != max_points or max_points < 1:
        raise ValueError(f"max_points must be a positive integer; got {max_points}")

    if weights is None:
        w = np.ones(n)
    else:
        w = np.asarray(weights, np.float64)
        if w.shape != (n,):
            raise ValueError(f"weights must have shape ({n},) to match data; got {w.shape}")
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and nonnegative")
        if not np.any(w > 0):
            raise ValueError("weights are all zero: no point left to cluster")

    # Excluded points are dropped outright, so weights=mask is the same as data[mask].
    keep = np.flatnonzero(w > 0)
    pts, w = x[keep], w[keep]
    # Bounds from all included points (O(N)), before any subsampling.
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)  # a constant dimension adds no distance
    if len(pts) > max_points:
        rng = np.random.default_rng(seed)
        sub = np.sort(rng.choice(len(pts), size=max_points, replace=False))
        pts, w = pts[sub], w[sub]

    # Measuring in units of r_a makes α = 4 (Chiu 1994, eq. 1: α = 4/r_a²); in those units
    # r_b = squash·r_a gives β = 4/squash².
    z = (pts.astype(np.float64) - lo) / span / radii
    # (M, M) ‖·‖² in r_a units; the Gram form avoids an (M, M, d) temporary, and float64 on
    # data scaled to [0, 1/r_a] keeps its cancellation error negligible.
    zz = np.sum(z * z, axis=1)
    sq = np.maximum(zz[:, None] + zz[None, :] - 2.0 * (z @ z.T), 0.0)
    potential = np.exp(-4.0 * sq) @ w  # P_i = Σ_j w_j exp(-α‖x_i − x_j‖²)
    beta = 4.0 / squash**2

    centres: list[int] = []
    first = potential.max()
    while max_clusters is None or len(centres) < max_clusters:
        k = int(np.argmax(potential))
        pk = potential[k]
        ratio = pk / first
        # The first centre is the reference P*_1 and is always kept.
        if centres and (pk <= 0 or ratio <= reject_ratio):
            break
        if centres and ratio <= accept_ratio:
            # Grey zone (Chiu 1994, §3): accept only if far enough from the existing centres
            # relative to its potential; otherwise discard this point and try the next one.
            d_min = np.sqrt(np.min(sq[k, centres]))  # already d_min / r_a
            if d_min + ratio < 1.0:
                potential[k] = 0.0
                continue
        centres.append(k)
        # Revise potentials (Chiu 1994, eq. 2); clipped at 0 as subclust does.
        potential = np.maximum(potential - pk * np.exp(-beta * sq[k]), 0.0)

    return pts[centres].astype(out_dtype)


# --------------------------------------------------------------------------- fuzzy c-means


def _sq_dists(data: jax.Array, centres: jax.Array) -> jax.Array:
    """(N, C) squared distances, as a sum of squared differences: exact 0 on a centre and a
    zero (not NaN) gradient there, unlike ‖x‖² − 2x·c + ‖c‖² or a sqrt."""
    return jnp.sum((data[:, None, :] - centres[None, :, :]) ** 2, axis=-1)


def _log_memberships(data: jax.Array, centres: jax.Array, m) -> jax.Array:
    """(N, C) log u_ij.

    Bezdek (1981): u_ij = 1 / Σ_k (d_ij / d_ik)^{2/(m−1)}, which is a softmax over j of
    −log(d_ij²) / (m − 1). Squared distances are floored at a tiny eps so that a point on a
    centre gets membership 1 there (and ~0 elsewhere) instead of 0/0.
    """
    eps = jnp.finfo(data.dtype).tiny
    log_d2 = jnp.log(jnp.maximum(_sq_dists(data, centres), eps))
    return jax.nn.log_softmax(-log_d2 / (m - 1.0), axis=-1)


def _weighted_means(data: jax.Array, um_w: jax.Array) -> jax.Array:
    """(C, d) centres c_j = Σ_i a_ij x_i / Σ_i a_ij for a = w_i u_ij^m of shape (N, C)."""
    total = jnp.sum(um_w, axis=0)
    # A cluster no point belongs to would give 0/0; the tiny floor keeps it finite.
    # full float32 products: the GPU default (TF32) would move FCM's centres by 1e-3 relative
    means = jnp.matmul(um_w.T, data, precision=jax.lax.Precision.HIGHEST)
    return means / jnp.maximum(total, jnp.finfo(data.dtype).tiny)[:, None]


def fcm_memberships(data, centres, m=2.0) -> jax.Array:
    """Fuzzy c-means memberships (Bezdek 1981) of points to fixed centres.

    Args:
      data: (N, d). centres: (C, d). m: fuzzifier > 1.

    Returns:
      (N, C) memberships; rows sum to 1; a point on a centre has membership 1 there.
    """
    data = _as_data(data)
    centres = jnp.asarray(centres, data.dtype)
    if centres.ndim != 2 or centres.shape[1] != data.shape[1]:
        raise ValueError(f"centres must have shape (C, {data.shape[1]}); got {centres.shape}")
    _check_m(m)
    return jnp.exp(_log_memberships(data, centres, m))


def fuzzy_cmeans(
    data,
    n_clusters: int,
    m=2.0,
    *,
    tol=1e-5,
    max_iter: int = 300,
    init=None,
    weights=None,
    key=None,
) -> tuple[jax.Array, jax.Array]:
    """(Weighted) fuzzy c-means (Bezdek 1981) in pure JAX.

    Alternates u = memberships(c) and c_j = Σ_i w_i u_ij^m x_i / Σ_i w_i u_ij^m until max |Δc| < ``tol`` or
    ``max_iter`` updates; jit-able (the other arguments may be traced) and vmap-able, e.g. over weight vectors.

    Args:
      data: (N, d) points. n_clusters: C (static). m: fuzzifier > 1.
      tol: tolerance on the largest absolute change of a centre coordinate. max_iter: most updates, static.
      init: (C, d) initial centres (e.g. from :func:`subtractive`); None: weighted means under random memberships
        drawn with ``key`` (then required).
      weights: (N,) nonnegative sample weights (None: all ones); weight 0 does not move the centres, integer
        weights equal duplicated rows.

    Returns:
      centres (C, d) and the memberships (N, C) of every point (weight 0 included), rows summing to 1.
    """
    data = _as_data(data)
    n, d = data.shape
    dtype = data.dtype
    if int(n_clusters) != n_clusters or n_clusters < 1:
        raise ValueError(f"n_clusters must be a positive integer; got {n_clusters}")
    if int(max_iter) != max_iter or max_iter < 0:
        raise ValueError(f"max_iter must be a nonnegative integer; got {max_iter}")
    _check_m(m)
    if not _is_traced(tol) and not float(tol) >= 0:
        raise ValueError(f"tol must be >= 0; got {tol}")
    w = _as_weights(weights, n, dtype)
    n_points = n if (weights is None or _is_traced(w)) else int(jnp.sum(w > 0))
    if n_clusters > n_points:
        raise ValueError(f"n_clusters={n_clusters} exceeds the number of points with nonzero weight ({n_points})")

    if init is None:
        if key is None:
            raise ValueError("fuzzy_cmeans needs `init` centres or a PRNG `key` to draw them")
        u0 = jax.random.uniform(key, (n, n_clusters), dtype)
        u0 = u0 / jnp.sum(u0, axis=1, keepdims=True)
        centres0 = _weighted_means(data, w[:, None] * u0**m)
    else:
        centres0 = jnp.asarray(init, dtype)
        if centres0.shape != (n_clusters, d):
            raise ValueError(f"init must have shape ({n_clusters}, {d}); got {centres0.shape}")
        if not _is_traced(centres0) and not bool(jnp.all(jnp.isfinite(centres0))):
            raise ValueError("init contains non-finite values")

    def update(centres):
        # u_ij^m = exp(m log u_ij): stays in log space so tiny memberships do not underflow early.
        um_w = w[:, None] * jnp.exp(m * _log_memberships(data, centres, m))
        return _weighted_means(data, um_w)

    def cond(state):
        it, _, delta = state
        return (it < max_iter) & (delta >= tol)

    def body(state):
        it, centres, _ = state
        new = update(centres)
        return it + 1, new, jnp.max(jnp.abs(new - centres))

    state0 = (jnp.asarray(0, jnp.int32), centres0, jnp.asarray(jnp.inf, dtype))
    _, centres, _ = lax.while_loop(cond, body, state0)
    return centres, jnp.exp(_log_memberships(data, centres, m))


def _as_partition(data, centres, memberships, m):
    """Checked ``(data (N, d), centres (C, d), memberships (N, C))`` in the data dtype."""
    data = _as_data(data)
    n, d = data.shape
    centres = jnp.asarray(centres, data.dtype)
    if centres.ndim != 2 or centres.shape[1] != d:
        raise ValueError(f"centres must have shape (C, {d}); got {centres.shape}")
    u = jnp.asarray(memberships, data.dtype)
    if u.shape != (n, centres.shape[0]):
        raise ValueError(f"memberships must have shape ({n}, {centres.shape[0]}); got {u.shape}")
    _check_m(m)
    return data, centres, u


def fcm_objective(data, centres, memberships, m=2.0, weights=None) -> jax.Array:
    """Fuzzy c-means objective J_m = Σ_i Σ_j w_i u_ij^m ‖x_i − c_j‖² (Bezdek 1981).

    Args:
      data: (N, d). centres: (C, d). memberships: (N, C). m: fuzzifier > 1.
      weights: (N,) nonnegative sample weights (None: all ones).

    Returns:
      scalar J_m, of the data dtype.
    """
    data, centres, u = _as_partition(data, centres, memberships, m)
    n = data.shape[0]
    w = _as_weights(weights, n, data.dtype)
    return jnp.sum(w[:, None] * u**m * _sq_dists(data, centres))


def cluster_spreads(data, centres, memberships, m=2.0, weights=None, min_spread=1e-3) -> jax.Array:
    """Per-cluster, per-dimension membership-weighted standard deviations.

    σ_jd = sqrt(Σ_i w_i u_ij^m (x_id − c_jd)² / Σ_i w_i u_ij^m), the rules' starting Gaussian widths, floored at
    the absolute ``min_spread`` (for standardised data) so that a collapsed cluster or a constant dimension keeps
    a nonzero width.

    Args:
      data: (N, d). centres: (C, d). memberships: (N, C). m: fuzzifier > 1.
      weights: (N,) nonnegative sample weights (None: all ones).

    Returns:
      (C, d) spreads, of the data dtype.
    """
    data, centres, u = _as_partition(data, centres, memberships, m)
    n = data.shape[0]
    if not _is_traced(min_spread) and not float(min_spread) >= 0:
        raise ValueError(f"min_spread must be >= 0; got {min_spread}")
    w = _as_weights(weights, n, data.dtype)
    a = w[:, None] * u**m  # (N, C)
    sq_dev = (data[:, None, :] - centres[None, :, :]) ** 2  # (N, C, d)
    total = jnp.maximum(jnp.sum(a, axis=0), jnp.finfo(data.dtype).tiny)  # (C,)
    var = jnp.einsum("nc,ncd->cd", a, sq_dev, precision=jax.lax.Precision.HIGHEST) / total[:, None]
    # Floor the variance, not σ, so the sqrt never sees 0 (finite gradient).
    return jnp.sqrt(jnp.maximum(var, jnp.square(jnp.asarray(min_spread, data.dtype))))
