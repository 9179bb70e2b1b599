"""Type reductions of the IT2 firing interval: the b-weighted mean (paper eq. 4), Nie–Tan and
exact Karnik–Mendel, selected by name through :data:`REDUCERS`.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import jax
import jax.numpy as jnp


def mixing_weights(log_lo: jax.Array, log_hi: jax.Array, raw_b: jax.Array | None = None) -> jax.Array:
    """Normalised rule weights ``(m_b, R)`` of eq. (4), ``w_l ∝ b_l w_lower,l + (1 - b_l) w_upper,l``,
    from one sample's log firing bounds ``(R,)`` each and ``raw_b: (R, m_b)`` (``b = sigmoid(raw_b)``;
    ``None``: ``b = 1/2``, Nie & Tan 2008).

    The rules are the last axis: under ``vmap`` over samples the sums over rules then run along
    contiguous memory; XLA:CPU runs the sums over an ``(N, R, 1)`` layout 10x slower (docs/performance.md).
    """
    if raw_b is None:  # b = 1/2 scales both terms alike, which the normalisation cancels
        a, c = log_lo[None], log_hi[None]
    else:
        a, c = log_lo[None] + jax.nn.log_sigmoid(raw_b).T, log_hi[None] + jax.nn.log_sigmoid(-raw_b).T
    # shifted by the largest term, the sum is >= 1 (no eps) and no exp overflows; the ratio does not
    # depend on the shift, so it carries no gradient
    shift = jax.lax.stop_gradient(jnp.maximum(a.max(-1, keepdims=True), c.max(-1, keepdims=True)))
    w = jnp.exp(a - shift) + jnp.exp(c - shift)
    return w / jnp.sum(w, -1, keepdims=True)


def _mix(w: jax.Array, y_rules: jax.Array) -> jax.Array:
    # output j mixes the rules with weights w[j] (or w[0] for all outputs): (m_w, R), (R, m) -> (m,)
    # full float32 products: the GPU default (TF32) would break the float32 contract
    w = jnp.broadcast_to(w, (y_rules.shape[1], w.shape[1]))
    return jnp.einsum("jr,rj->j", w, y_rules, precision=jax.lax.Precision.HIGHEST)


def _b_weighted(params, log_lo, log_hi, y_rules):
    return _mix(mixing_weights(log_lo, log_hi, params.raw_b), y_rules)


def _nie_tan(params, log_lo, log_hi, y_rules):
    return _mix(mixing_weights(log_lo, log_hi), y_rules)


def _km_centre(params, log_lo, log_hi, y_rules):
    y_l, y_r = _km_one(log_lo, log_hi, y_rules)
    return 0.5 * (y_l + y_r)


REDUCERS: dict[str, Callable] = {"b_weighted": _b_weighted, "nie_tan": _nie_tan, "km": _km_centre}
TYPE_REDUCTIONS = tuple(REDUCERS)


_KM_LANES = 8  # rules per lane block of the masked sums (one AVX2 vector of float32)


_KM_CHUNK_VALUES = 16384  # rule values per CPU chunk: 64 KiB per float32 array, the chunk's arrays stay in L2


def karnik_mendel(w_lower: jax.Array, w_upper: jax.Array, y: jax.Array, eps: float = 1e-30):
    """Exact Karnik–Mendel type reduction: the output interval ``[y_l, y_r]``.

    The KM iteration (Mendel 2017, Sec. 7.3) per sample: ``t <- centroid(w(t))``, Newton's method on the
    decreasing piecewise-linear ``g(t) = sum_i w_i(t) (y_i - t)`` (``w_upper`` for ``y_i <= t``, else ``w_lower``;
    upwards likewise for ``y_r``) from the centroid of ``(w_lower + w_upper) / 2``, exact after at most ``R + 1``
    improving steps of ``O(R)``, without a sort; on CPU in cache-sized chunks of ``_KM_CHUNK_VALUES`` rule values
    (docs/performance.md). Gradients: a custom JVP with the final switch sets held fixed.

    Args:
      w_lower, w_upper, y: (..., R), any leading batch dims, with ``0 <= w_lower <= w_upper``.
      eps: added to the centroids' denominators.

    Returns:
      ``(y_l, y_r)``, each ``(...)``.
    """
    dtype = jnp.result_type(w_lower, w_upper, y)
    w_lower, w_upper, y = (a.astype(dtype) for a in jnp.broadcast_arrays(w_lower, w_upper, y))
    return _km_interval(w_lower, w_upper, y, eps)


def _km_sums(upper_l, upper_r, w_lower, w_upper, y):
    # numerator and denominator of both ends: [y_i <= t_l] / [y_i >= t_r] -> w_upper
    lo_y, hi_y = w_lower * y, w_upper * y
    return (
        jnp.where(upper_l, hi_y, lo_y).sum(-1),
        jnp.where(upper_l, w_upper, w_lower).sum(-1),
        jnp.where(upper_r, hi_y, lo_y).sum(-1),
        jnp.where(upper_r, w_upper, w_lower).sum(-1),
    )


@partial(jax.custom_jvp, nondiff_argnums=(3,))
def _km_interval(w_lower, w_upper, y, eps):
    batch, n_rules = y.shape[:-1], y.shape[-1]
    flat = [a.reshape(-1, n_rules) for a in (w_lower, w_upper, y)]
    # CPU: cache-sized chunks one after another; GPU: all samples in one loop (a loop over
    # small chunks would run them one at a time on the device)
    t_l, t_r = jax.lax.platform_dependent(*flat, cpu=partial(_km_chunked, eps=eps), default=partial(_km_whole, eps=eps))
    return t_l.reshape(batch), t_r.reshape(batch)


def _lane_blocks(a):
    # (n, R) -> (n, ceil(R / lanes), lanes); zero-weight padding rules add 0 to every sum
    # (no -1 in the shape: it cannot be inferred for zero samples)
    blocks = -(-a.shape[1] // _KM_LANES)
    return jnp.pad(a, ((0, 0), (0, -a.shape[1] % _KM_LANES))).reshape(a.shape[0], blocks, _KM_LANES)


def _km_whole(lo, hi, y, eps):
    # pyright cannot count the arrays a map unpacks into: three here
    return _km_loop(*map(_lane_blocks, (lo, hi, y)), y.shape[1], eps)  # pyright: ignore[reportCallIssue]


def _km_chunked(lo, hi, y, eps):
    n, n_rules = y.shape
    chunk = min(n, max(1, _KM_CHUNK_VALUES // (-(-n_rules // _KM_LANES) * _KM_LANES)))

    def body(i, out):
        # the last chunk is shifted back to end at n (its overlap is computed twice, to the
        # same values): the inputs are sliced in place, where padding the sample axis would copy
        # them all
        start = jnp.minimum(i * chunk, n - chunk)
        # the generator gives lo, hi, y (as in _km_whole)
        ends = _km_whole(*(jax.lax.dynamic_slice_in_dim(a, start, chunk) for a in (lo, hi, y)), eps)  # pyright: ignore[reportCallIssue]
        return tuple(jax.lax.dynamic_update_slice_in_dim(o, t, start, 0) for o, t in zip(out, ends))

    empty = jnp.zeros(n, y.dtype)
    return jax.lax.fori_loop(0, -(-n // chunk), body, (empty, empty)) if n else (empty, empty)


def _km_loop(lo, hi, y, n_rules, eps):
    # lo, hi, y: (chunk, R / lanes, lanes)
    zero = jnp.zeros((), y.dtype)
    lo_y, hi_y = lo * y, hi * y

    def add(a, b):
        return tuple(p + q for p, q in zip(a, b))

    def step(t_l, t_r):
        up_l, up_r = y <= t_l[:, None, None], y >= t_r[:, None, None]
        sums = (
            jnp.where(up_l, hi_y, lo_y),
            jnp.where(up_l, hi, lo),
            jnp.where(up_r, hi_y, lo_y),
            jnp.where(up_r, hi, lo),
        )
        # over the blocks first (8 lanes kept: vectorised), then over the lanes; one variadic
        # reduce each, so that no (chunk, R) selection is stored
        sums = jax.lax.reduce(sums, (zero,) * 4, add, (1,))
        num_l, den_l, num_r, den_r = jax.lax.reduce(sums, (zero,) * 4, add, (1,))
        return num_l / (den_l + eps), num_r / (den_r + eps)

    def cond(state):
        it, _, _, done = state
        return (it < n_rules + 2) & ~jnp.all(done)

    def body(state):
        it, t_l, t_r, _ = state
        new_l, new_r = step(t_l, t_r)
        lower, higher = new_l < t_l, new_r > t_r  # False for NaN: the loop ends
        return it + 1, jnp.where(lower, new_l, t_l), jnp.where(higher, new_r, t_r), ~(lower | higher)

    mid = lo + hi
    t0 = (mid * y).sum((1, 2)) / (mid.sum((1, 2)) + eps)
    _, t_l, t_r, _ = jax.lax.while_loop(cond, body, (0, t0, t0, jnp.zeros(t0.shape, bool)))
    return t_l, t_r


@_km_interval.defjvp
def _km_interval_jvp(eps, primals, tangents):
    w_lower, w_upper, y = primals
    t_l, t_r = _km_interval(w_lower, w_upper, y, eps)
    up_l, up_r = y <= t_l[..., None], y >= t_r[..., None]

    def centroids(lo, hi, yy):
        num_l, den_l, num_r, den_r = _km_sums(up_l, up_r, lo, hi, yy)
        return num_l / (den_l + eps), num_r / (den_r + eps)

    _, d_out = jax.jvp(centroids, primals, tangents)
    return (t_l, t_r), d_out


def rescaled(log_lo, log_hi):
    # rescale by the strongest upper firing so that exp() cannot underflow to all zeros
    shift = jax.lax.stop_gradient(log_hi.max(axis=-1, keepdims=True))
    return jnp.exp(log_lo - shift), jnp.exp(log_hi - shift)


def _km_one(log_lo, log_hi, y_rules):
    w_lo, w_hi = rescaled(log_lo, log_hi)
    # y_rules: (R, m) -> interval per output
    return karnik_mendel(w_lo[None, :], w_hi[None, :], y_rules.T)
