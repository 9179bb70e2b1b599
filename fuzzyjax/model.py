"""The IT2 polynomial fuzzy model: parameters, firing intervals, type reductions, prediction.

Paper eqs. (2)-(4): rule ``l`` fires in ``[w_lower_l, w_upper_l]`` (products of lower / upper
memberships over the premise dimensions) and the output is ``sum_l w~_l y_l / sum_l w~_l`` with
``w~_l = w_lower_l b_l + w_upper_l (1 - b_l)``, normalised in log space (a softmax over rules) so
that it does not underflow when every rule fires weakly. Functions named ``*_one`` handle one
sample; :func:`predict` / :func:`predict_interval` are the checked, jitted batch entry points.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import jax
import jax.core  # Tracer below; jax imports it too, but hides the name from type checkers
import jax.numpy as jnp

from fuzzyjax import membership
from fuzzyjax.polynomial import consequent_features, n_monomials, poly_features
from fuzzyjax.type_reduction import REDUCERS, TYPE_REDUCTIONS, karnik_mendel, mixing_weights, rescaled


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Scaler:
    """Fixed affine maps to standardised units (never trained).

    ``z_std = (z - z_mean) / z_scale``; ``u_std = u / u_scale``; ``y = y_std * y_scale``. Only
    scaling (no shift) is applied to ``u`` and ``y`` so that the model class is unchanged.
    """

    z_mean: jax.Array  # (d,)
    z_scale: jax.Array  # (d,)
    u_scale: jax.Array  # (q,)
    y_scale: jax.Array  # (m,)


@dataclasses.dataclass(frozen=True)
class Params:
    """Parameters of an IT2 polynomial fuzzy model with ``R`` rules (a pytree).

    Array leaves (trainable unless frozen): ``centres (R, d)`` and the raw (unconstrained)
    spreads ``raw_sigma (R, d)``, ``raw_uncertainty (R, d)`` in standardised premise units;
    ``theta (R, m, P*q)`` consequent coefficients in standardised units; ``raw_b (R, m_b)`` the
    logit of ``b_lower`` (``m_b`` is 1 or ``m``). Static: ``membership``, ``degree``,
    ``type_reduction``. ``conformity (n_cal, m)``: the sorted conformity scores that
    :func:`fuzzyjax.calibrate` sets after fitting (never trained); ``None`` (the default) is no
    child of the pytree at all: an uncalibrated model's structure, leaves and checkpoints do not
    depend on the field.
    """

    centres: jax.Array
    raw_sigma: jax.Array
    raw_uncertainty: jax.Array
    theta: jax.Array
    raw_b: jax.Array
    scaler: Scaler
    membership: str = dataclasses.field(default="gauss_std", metadata={"static": True})
    degree: int = dataclasses.field(default=1, metadata={"static": True})
    type_reduction: str = dataclasses.field(default="b_weighted", metadata={"static": True})
    conformity: jax.Array | None = None

    @property
    def n_rules(self) -> int:
        return self.centres.shape[0]

    @property
    def n_premise(self) -> int:
        return self.centres.shape[1]

    @property
    def n_signal(self) -> int:
        return self.scaler.u_scale.shape[0]

    @property
    def n_outputs(self) -> int:
        return self.theta.shape[1]


_STATIC = tuple(f.name for f in dataclasses.fields(Params) if f.metadata.get("static"))
_CHILDREN = tuple(f.name for f in dataclasses.fields(Params) if not f.metadata.get("static"))  # conformity last


def _child_names(params: Params) -> tuple[str, ...]:
    # a tree unflattened from a calibrated one keeps the slot even where its leaf became None
    # (orbax's and equinox's tree_map to None), so that it flattens back to the same structure
    calibrated = params.conformity is not None or params.__dict__.get("_conformity_slot", False)
    return _CHILDREN if calibrated else _CHILDREN[:-1]


def _unflatten_params(static: tuple, children) -> Params:
    children = tuple(children)
    params = Params(**dict(zip(_CHILDREN, children)), **dict(zip(_STATIC, static)))
    if len(children) == len(_CHILDREN):
        object.__setattr__(params, "_conformity_slot", True)  # not a field: dataclasses.replace drops it
    return params


# register_dataclass would make an absent conformity a None child, which changes the tree
# structure (and what checkpoints record) of every uncalibrated model; here it is no child at all
jax.tree_util.register_pytree_with_keys(
    Params,
    lambda p: (
        [(jax.tree_util.GetAttrKey(n), getattr(p, n)) for n in _child_names(p)],
        tuple(getattr(p, n) for n in _STATIC),
    ),
    _unflatten_params,
    lambda p: ([getattr(p, n) for n in _child_names(p)], tuple(getattr(p, n) for n in _STATIC)),
)


def log_firing_interval(params: Params, z_std: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Log firing interval of every rule for one standardised premise ``z_std: (d,)``.

    Returns ``(log_w_lower, log_w_upper)``, each ``(R,)`` (eq. 2, products as sums of logs), with
    ``log_w_lower <= log_w_upper <= 0``.

    For the kinds in :data:`fuzzyjax.membership.QUADRATIC` both bounds of all rules are one
    ``[z^2, z, 1] @ (2d+1, 2R)`` product (:func:`_quadratic_coefficients`; no ``(N, R, d)`` temporary under
    ``vmap``), exact up to ``~eps (|z| + |c|)^2 a`` of cancellation near a centre (docs/performance.md);
    ``gauss_mean`` uses the elementwise form.
    """
    sigma = membership.positive(params.raw_sigma)
    unc = membership.positive(params.raw_uncertainty) - membership.MIN_SPREAD
    if params.membership not in membership.QUADRATIC:
        lo, hi = membership.log_interval(params.membership, z_std[None, :], params.centres, sigma, unc)
        return lo.sum(-1), hi.sum(-1)
    coef = _quadratic_coefficients(params, sigma, unc)
    feats = jnp.concatenate([jnp.square(z_std), z_std, jnp.ones_like(z_std[:1])])
    # full float32 products: the GPU default (TF32, a 10-bit mantissa) would break the float32 contract
    quad = jnp.matmul(feats, coef, precision=jax.lax.Precision.HIGHEST)
    n_rules = params.n_rules
    # the rounding of the expansion can leave a slightly negative form or swap nearly equal
    # bounds; clamping restores 0 >= log_w_upper >= log_w_lower exactly, as the direct form has it
    quad_hi = jnp.maximum(quad[-n_rules:], 0.0)
    quad_lo = jnp.maximum(quad[:n_rules], quad_hi)
    return -0.5 * quad_lo, -0.5 * quad_hi


def _quadratic_coefficients(params: Params, sigma: jax.Array, unc: jax.Array) -> jax.Array:
    """Coefficients ``(2d+1, B R)`` of the quadratic firing form, ``B = 2`` bounds (lower rules
    first, then upper) for ``gauss_std``, ``B = 1`` for the type-1 ``gauss`` (lower = upper).

    Depends on the parameters only, so under ``vmap`` over samples it is computed once.
    """
    a_lo, a_hi = membership.interval_precisions(params.membership, sigma, unc)  # (R, d) each
    a = a_lo[None] if params.membership == "gauss" else jnp.stack([a_lo, a_hi])  # (B, R, d)
    c = params.centres[None]  # (1, R, d): the same centres for every bound
    coef = jnp.concatenate([a, -2.0 * c * a, jnp.sum(c * c * a, -1, keepdims=True)], -1)  # (B, R, 2d+1)
    return coef.reshape(-1, coef.shape[-1]).T


def b_lower(params: Params) -> jax.Array:
    """Type-reduction weight ``b_lower`` per rule (and output), ``(R, m_b)`` in ``(0, 1)``."""
    return jax.nn.sigmoid(params.raw_b)


def _lead(a: jax.Array, like: jax.Array) -> jax.Array:
    """``a`` with leading axes of size 1 up to the rank of ``like``: a per-feature vector spelt
    out against a sample array of any batch shape."""
    return jnp.expand_dims(a, tuple(range(like.ndim - a.ndim)))


def standardise(params: Params, z: jax.Array, u: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Map raw ``z: (..., d)``, ``u: (..., q)`` to standardised units."""
    s = params.scaler
    return (z - _lead(s.z_mean, z)) / _lead(s.z_scale, z), u / _lead(s.u_scale, u)


def rule_outputs(params: Params, z_std: jax.Array, u_std: jax.Array) -> jax.Array:
    """Consequent of every rule for one standardised sample: ``(R, m)`` in standardised units.

    ``Theta (poly(z) ⊗ u)`` in whichever order has the smaller temporary (the same products):
    the ``P q`` regressors when there are at most ``2 R m`` monomials, else the monomials
    contracted first, ``R m q`` per sample (degree 3 in 9 variables, 16 rules, ``m = 3``, ``q = 10``:
    480 instead of 2200). The factor 2: XLA:CPU keeps about two ``R m q`` buffers per sample
    (docs/performance.md).
    """
    # full float32 products: the GPU default (TF32) loses three digits against the references
    hi = jax.lax.Precision.HIGHEST
    n_rules, n_out, _ = params.theta.shape
    n_mono = n_monomials(z_std.shape[-1], params.degree)
    if n_mono <= 2 * n_rules * n_out:
        return jnp.matmul(params.theta, consequent_features(z_std, u_std, params.degree), precision=hi)
    theta = params.theta.reshape(n_rules, n_out, n_mono, u_std.shape[-1])
    mono = poly_features(z_std, params.degree)
    return jnp.matmul(jnp.einsum("rmpq,p->rmq", theta, mono, precision=hi), u_std, precision=hi)


def predict_one(params: Params, z: jax.Array, u: jax.Array) -> jax.Array:
    """Model output for one raw sample ``z: (d,)``, ``u: (q,)``: ``(m,)`` in output units."""
    z_std, u_std = standardise(params, z, u)
    log_lo, log_hi = log_firing_interval(params, z_std)
    y = REDUCERS[params.type_reduction](params, log_lo, log_hi, rule_outputs(params, z_std, u_std))
    return y * params.scaler.y_scale


def _km_inputs_one(params: Params, z: jax.Array, u: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Karnik–Mendel's inputs for one raw sample: rescaled firing bounds ``(R,)`` each and the
    rule outputs ``(m, R)`` in standardised units."""
    z_std, u_std = standardise(params, z, u)
    w_lo, w_hi = rescaled(*log_firing_interval(params, z_std))
    return w_lo, w_hi, rule_outputs(params, z_std, u_std).T


def normalized_firing_one(params: Params, z: jax.Array) -> jax.Array:
    """Normalised firing ``(R,)`` of one raw premise with ``b = 1/2`` (Nie–Tan), summing to 1."""
    z_std = (z - params.scaler.z_mean) / params.scaler.z_scale
    log_lo, log_hi = log_firing_interval(params, z_std)
    return mixing_weights(log_lo, log_hi)[0]


def rule_weights_one(params: Params, z_std: jax.Array, u_std: jax.Array) -> jax.Array:
    """Normalised weights ``(R, m_w)`` with which the type reduction mixes the rule outputs of
    one standardised sample: the model output is ``sum_l w_l y_l``, linear in ``theta``.

    ``m_w`` is ``raw_b``'s last size for ``"b_weighted"``, 1 for ``"nie_tan"`` and ``m`` for
    ``"km"``, whose weights are the mean of the two KM centroids' weights at the switch points
    of the current consequents (held fixed: piecewise the same function, as in KM's JVP).
    """
    log_lo, log_hi = log_firing_interval(params, z_std)
    if params.type_reduction == "b_weighted":
        return mixing_weights(log_lo, log_hi, params.raw_b).T
    if params.type_reduction == "nie_tan":
        return mixing_weights(log_lo, log_hi).T
    y = jax.lax.stop_gradient(rule_outputs(params, z_std, u_std)).T  # (m, R)
    w_lo, w_hi = rescaled(log_lo, log_hi)
    t_l, t_r = jax.lax.stop_gradient(karnik_mendel(w_lo[None, :], w_hi[None, :], y))
    w_l = jnp.where(y <= t_l[:, None], w_hi, w_lo)
    w_r = jnp.where(y >= t_r[:, None], w_hi, w_lo)
    norm = lambda w: w / (w.sum(-1, keepdims=True) + 1e-30)
    return (0.5 * (norm(w_l) + norm(w_r))).T


def check_inputs(params: Params, z, u=None, name_z: str = "z", name_u: str = "u"):
    """Validate and convert ``z: (N, d)`` and ``u: (N, q)`` (``None`` means ``u = 1``) for ``params``."""
    z = jnp.asarray(z)
    dtype = params.centres.dtype
    if z.ndim != 2 or z.shape[1] != params.n_premise:
        raise ValueError(f"{name_z}: expected shape (N, {params.n_premise}), got {z.shape}")
    if u is None:
        if params.n_signal != 1:
            raise ValueError(f"{name_u}: the model expects a signal vector of size {params.n_signal}")
        u = jnp.ones((z.shape[0], 1), dtype)
    u = jnp.asarray(u)
    if u.ndim != 2 or u.shape != (z.shape[0], params.n_signal):
        raise ValueError(f"{name_u}: expected shape ({z.shape[0]}, {params.n_signal}), got {u.shape}")
    for name, a in ((name_z, z), (name_u, u)):
        if not isinstance(a, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(a))):
            raise ValueError(f"{name}: contains NaN or inf")
    return z.astype(dtype), u.astype(dtype)


def predict_batch(params: Params, z: jax.Array, u: jax.Array) -> jax.Array:
    """Model output for raw ``z: (N, d)``, ``u: (N, q)``, unchecked and traceable: ``(N, m)``.

    What :func:`predict`, the training loss and the sweep evaluate. The ``"km"`` reducer runs KM
    once over the batch (:func:`interval_batch`) instead of per sample under ``vmap``.
    """
    if params.type_reduction == "km":
        lower, upper = interval_batch(params, z, u)
        return 0.5 * (lower + upper)
    return jax.vmap(predict_one, in_axes=(None, 0, 0))(params, z, u)


def interval_batch(params: Params, z: jax.Array, u: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Karnik–Mendel interval ``(lower, upper)``, each ``(N, m)``, unchecked and traceable."""
    # KM once over the whole batch rather than vmapped per sample: on CPU its while loop then stops
    # per cache-sized chunk of samples (type_reduction._KM_CHUNK_VALUES rule values) instead of
    # running every sample until the slowest of all N has converged; the results are the same
    w_lo, w_hi, y = jax.vmap(_km_inputs_one, in_axes=(None, 0, 0))(params, z, u)
    y_l, y_r = karnik_mendel(w_lo[:, None], w_hi[:, None], y)
    # a negative output scale cannot occur (scales are positive), so the order is kept
    return y_l * params.scaler.y_scale[None], y_r * params.scaler.y_scale[None]


def calibrated_batch(params: Params, z: jax.Array, u: jax.Array, rank: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Split-conformal band, each ``(N, m)``: the KM interval widened by ``q``, the ``rank``-th
    smallest (1-based) of ``params.conformity`` per output; unchecked and traceable.

    A negative ``q`` (the KM interval wider than needed) narrows it, to its midpoint at most: there
    the band is one point rather than inverted, which only adds coverage.
    """
    assert params.conformity is not None, "a calibrated band needs fuzzyjax.calibrate's scores"
    lower, upper = interval_batch(params, z, u)
    q = jax.lax.dynamic_index_in_dim(params.conformity, rank - 1, keepdims=False)[None]  # (1, m)
    return conformal_band(lower, upper, q)


def conformal_band(lower: jax.Array, upper: jax.Array, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``[lower - q, upper + q]`` for an interval ``lower, upper`` and a margin ``q`` broadcast
    to their shape; a negative ``q`` narrows the band to its midpoint at most (one point, never
    inverted)."""
    band_lower = jnp.minimum(lower - q, 0.5 * (lower + upper))
    # materialised once: XLA:CPU may recompute an operand inside another fusion with other roundings
    # (fused multiply-adds); a midpoint computed twice left clipped bands inverted by an ulp
    band_lower = jax.lax.optimization_barrier(band_lower)
    return band_lower, jnp.maximum(upper + q, band_lower)


def conformal_rank(params: Params, coverage) -> int:
    """The rank ``k = ceil((n_cal + 1) coverage)`` of the score that gives the split-conformal band
    at least ``coverage`` (Vovk et al. 2005, Lei et al. 2018), checked against ``params``."""
    if isinstance(coverage, bool) or not isinstance(coverage, numbers.Real) or not 0 < float(coverage) < 1:
        raise ValueError(f"coverage: must be a number in (0, 1), got {coverage!r}")
    if params.conformity is None:
        raise ValueError("params: not calibrated; call fuzzyjax.calibrate(params, z_cal, y_cal) first")
    c, n_cal = float(coverage), params.conformity.shape[0]
    rank = math.ceil((n_cal + 1) * c)
    if rank > n_cal:
        need = min_calibration_samples(c)
        raise ValueError(f"coverage: {coverage} needs at least {need} calibration samples, the model has {n_cal}")
    return rank


def min_calibration_samples(coverage: float) -> int:
    """The fewest calibration samples ``n`` whose band reaches ``coverage`` in ``(0, 1)``: the
    smallest ``n`` with ``ceil((n + 1) coverage) <= n`` (:func:`conformal_rank`'s rule)."""
    c = float(coverage)
    need = max(1, math.floor(c / (1 - c)) - 1)
    while math.ceil((need + 1) * c) > need:  # the same float rule as rank, not c / (1 - c)
        need += 1
    return need


_predict = jax.jit(predict_batch)
_predict_interval = jax.jit(interval_batch)
_calibrated_interval = jax.jit(calibrated_batch)


def predict(params: Params, z, u=None) -> jax.Array:
    """Predict ``(N, m)`` from premises ``z: (N, d)`` and signals ``u: (N, q)`` (``None``: ``u = 1``)."""
    z, u = check_inputs(params, z, u)
    return _predict(params, z, u)


def predict_interval(params: Params, z, u=None, coverage=None) -> tuple[jax.Array, jax.Array]:
    """Output interval ``(lower, upper)``, each ``(N, m)``, for ``z: (N, d)``, ``u: (N, q)``.

    ``coverage=None``: the Karnik–Mendel interval, the IT2 uncertainty band (no nominal coverage).
    ``coverage`` in ``(0, 1)``, for ``params`` from :func:`fuzzyjax.calibrate`: the split-conformal
    band ``[lower - q, upper + q]`` (:func:`calibrated_batch`; a negative ``q`` narrows it, at most to
    its midpoint), which holds a new sample's output with probability at least ``coverage`` per output
    when it and the calibration samples are exchangeable.
    """
    rank = None if coverage is None else conformal_rank(params, coverage)
    z, u = check_inputs(params, z, u)
    if rank is None:
        # the scores play no part in the KM interval: one compilation for calibrated models and others
        return _predict_interval(dataclasses.replace(params, conformity=None), z, u)
    return _calibrated_interval(params, z, u, jnp.asarray(rank, jnp.int32))


def init_params(
    centres,
    sigma,
    uncertainty,
    theta,
    scaler: Scaler,
    *,
    membership_kind="gauss_std",
    degree=1,
    type_reduction="b_weighted",
    b_per_output=False,
) -> Params:
    """Build :class:`Params` from constrained values (spreads ``> MIN_SPREAD``), ``b = 1/2``."""
    if membership_kind not in membership.MEMBERSHIPS:
        raise ValueError(f"membership: unknown kind {membership_kind!r}; allowed: {membership.MEMBERSHIPS}")
    if type_reduction not in TYPE_REDUCTIONS:
        raise ValueError(f"type_reduction: unknown {type_reduction!r}; allowed: {TYPE_REDUCTIONS}")
    n_rules, n_out = theta.shape[0], theta.shape[1]
    expected = n_monomials(centres.shape[1], degree) * scaler.u_scale.shape[0]
    if theta.shape[2] != expected:
        raise ValueError(f"theta: last dimension must be P*q = {expected}, got {theta.shape[2]}")
    return Params(
        centres=centres,
        raw_sigma=membership.positive_inverse(sigma),
        raw_uncertainty=membership.positive_inverse(uncertainty + membership.MIN_SPREAD),
        theta=theta,
        raw_b=jnp.zeros((n_rules, n_out if b_per_output else 1), centres.dtype),
        scaler=scaler,
        membership=membership_kind,
        degree=degree,
        type_reduction=type_reduction,
    )
