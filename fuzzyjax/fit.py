"""The public fit: rule structure -> robust LS initialisation -> gradient fine-tuning.

:func:`fit_rules` is the jit boundary and is pure in every array argument, so a sweep over data
sets, training fractions and seeds with equal shapes is one ``jax.vmap`` of it over ``weights``,
``val_weights`` and ``key`` (see :mod:`fuzzyjax.sweep`). Only the choice of the rule count
(subtractive clustering, :func:`initial_centres`) runs outside jit.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import Any, Literal, NamedTuple, TypedDict, Unpack, overload

import jax
import jax.numpy as jnp
import numpy as np

from fuzzyjax import clustering, lstsq
from fuzzyjax.config import FinetuneConfig, FitConfig
from fuzzyjax.model import Params, Scaler, init_params, normalized_firing_one
from fuzzyjax.polynomial import consequent_features, monomial_exponents, n_monomials
from fuzzyjax.schema import FuzzyjaxWarning
from fuzzyjax.train import Batch, TrainState, finetune, stopping_weights


class Penalty(NamedTuple):
    """Consequent penalty strengths as arrays (so a selection vmaps over them): ``ridge`` on
    every coefficient, plus ``degree_penalty`` times the degree of its monomial."""

    ridge: jax.Array
    degree_penalty: jax.Array


def coefficient_penalty(n_premise: int, degree: int, n_signal: int, penalty: Penalty) -> jax.Array:
    """Ridge of each consequent coefficient, ``(P * q,)`` in the layout of
    :func:`fuzzyjax.polynomial.consequent_features`: ``ridge + degree_penalty * deg(monomial)``.

    The constant monomial keeps the plain ridge, so a growing ``degree_penalty`` shrinks a
    polynomial model toward the T-S model with the same signal ``u`` (hierarchical shrinkage).
    """
    deg = monomial_exponents(n_premise, degree).sum(1)
    per_monomial = penalty.ridge + penalty.degree_penalty * jnp.asarray(deg, jnp.result_type(penalty.ridge))
    return jnp.repeat(per_monomial, n_signal)


def penalty_grid(config: FitConfig, dtype=None) -> Penalty:
    """The candidate strengths of ``config.lstsq`` (:meth:`fuzzyjax.LstsqConfig.strengths`)
    as a :class:`Penalty` of ``(S,)`` arrays."""
    dtype = dtype or jnp.result_type(float)
    pairs = config.lstsq.strengths(config.model.degree)
    return Penalty(*(jnp.asarray([p[i] for p in pairs], dtype) for i in (0, 1)))


CV_TIE = 1e-3  # relative CV-MSE differences below this are ties: far below a K-fold estimate's resolution


def weakest_near_best(cv: jax.Array, grid: Penalty) -> jax.Array:
    """Index of the weakest candidate (least ``ridge + degree_penalty``) whose CV MSE ``(S,)`` is
    within :data:`CV_TIE` of the best: the CV cannot tell such candidates apart, and the weaker
    penalty constrains the fine-tuning that follows less."""
    near = cv <= jnp.min(cv) * (1 + CV_TIE)
    return jnp.argmin(jnp.where(near, grid.ridge + grid.degree_penalty, jnp.inf))


def random_folds(key, n: int, n_folds: int) -> jax.Array:
    """Balanced random folds ``(N,)`` in ``0..n_folds-1``, one per sample. Jit- and vmap-able."""
    return jnp.zeros(n, jnp.int32).at[jax.random.permutation(key, n)].set(jnp.arange(n, dtype=jnp.int32) % n_folds)


class FitInfo(NamedTuple):
    """Diagnostics of one fit: ``effective_samples (R,)`` firing-weighted training samples per
    rule, ``n_coefficients`` per rule and output, the final :class:`TrainState` (loss history,
    best validation loss) or ``None`` without fine-tuning, the LS-only parameters, and the
    :class:`fuzzyjax.select.Selection` when ``config.select`` chose the settings; ``penalty``:
    the consequent strengths trained with, ``penalty_cv (S,)``: the LS cross-validation MSE of
    every candidate of :func:`penalty_grid` (standardised output units; ``None`` for one candidate
    or a given ``penalty``)."""

    effective_samples: jax.Array
    n_coefficients: int
    train_state: TrainState | None
    ls_params: Params
    penalty: Penalty | None = None
    penalty_cv: jax.Array | None = None
    selection: object = None


def _overflow_safe(stat, a, w):
    """``stat(a, w)`` per column of ``a (N, k)``, for a statistic of degree one in ``a`` (mean, RMS).

    Where the direct computation overflows (squares or sums of values beyond ~1e19 in float32),
    it is computed on the column divided by its largest magnitude and scaled back: the same value,
    without the overflow. Elsewhere the direct value is kept, so ordinary data fit bit for bit as
    before."""
    direct = stat(a, w)
    peak = jnp.max(jnp.abs(a), 0)
    peak = jnp.where(peak > 0, peak, 1.0)
    return jnp.where(jnp.isfinite(direct), direct, peak * stat(a / peak[None], w))


def _mean(a, w):
    return jnp.sum(w[:, None] * a, 0) / jnp.sum(w)


def _rms(a, w):
    return jnp.sqrt(jnp.sum(w[:, None] * jnp.square(a), 0) / jnp.sum(w))


def _weighted_rms(a, w):
    return _overflow_safe(_rms, a, w)


def _safe_scale(s, ref):
    # a constant column carries no information: leave it unscaled instead of dividing by ~0
    tiny = 1e-6 * (1.0 + ref)
    return jnp.where(s > tiny, s, 1.0)


def fit_scaler(z, u, y, w) -> Scaler:
    """Weighted standardisation of ``z (N, d)`` (mean/std) and RMS scaling of ``u (N, q)`` and
    ``y (N, m)``, with weights ``w (N,)``; exact for data of any finite magnitude (no overflow)."""
    mean = _overflow_safe(_mean, z, w)
    std = _weighted_rms(z - mean[None], w)
    u_rms, y_rms = _weighted_rms(u, w), _weighted_rms(y, w)
    return Scaler(
        z_mean=mean,
        z_scale=_safe_scale(std, jnp.abs(mean)),
        u_scale=_safe_scale(u_rms, 0.0),
        y_scale=_safe_scale(y_rms, 0.0),
    )


def sample_centres(z, weights, n_rules: int, key) -> jax.Array:
    """``n_rules`` distinct training samples, drawn with probability ``weights``, as initial
    centres ``(n_rules, d)`` in standardised premise units. Jit- and vmap-able (sweeps)."""
    scaler = fit_scaler(z, z[:, :1], z[:, :1], weights)
    idx = jax.random.choice(key, z.shape[0], (n_rules,), replace=False, p=weights / jnp.sum(weights))
    return ((z - scaler.z_mean[None]) / scaler.z_scale[None])[idx]


def initial_centres(z, weights, config: FitConfig, key) -> jax.Array:
    """Initial rule centres ``(R, d)`` in standardised premise units (runs outside jit).

    With ``clustering.n_rules`` unset, subtractive clustering picks the count (capped at
    ``max_rules``); otherwise :func:`sample_centres` draws ``n_rules`` of the data, which fuzzy
    c-means then refines inside :func:`fit_rules`.
    """
    c = config.clustering
    z = jnp.asarray(z)
    w = jnp.asarray(weights, z.dtype)
    if c.n_rules is not None:
        return sample_centres(z, w, c.n_rules, key)
    scaler = fit_scaler(z, z[:, :1], z[:, :1], w)
    z_std = np.asarray((z - scaler.z_mean[None]) / scaler.z_scale[None])
    seed = int(jax.random.randint(key, (), 0, 2**31 - 1))
    return jnp.asarray(
        clustering.subtractive(
            z_std,
            c.radius,
            squash=c.squash,
            accept_ratio=c.accept_ratio,
            reject_ratio=c.reject_ratio,
            max_clusters=c.max_rules,
            weights=np.asarray(w),
            seed=seed,
        ),
        z.dtype,
    )


def split_validation(weights, val_weights, key, cfg: FinetuneConfig):
    """Training and early-stopping weights ``(N,)``: ``val_weights`` if any is nonzero, else a
    random ``cfg.val_fraction`` of the training weight drawn with ``key`` (none without
    fine-tuning). Jit- and vmap-able."""
    if cfg.epochs == 0 or cfg.val_fraction == 0:
        return weights, val_weights
    held = jax.random.uniform(key, weights.shape) < cfg.val_fraction
    use_split = jnp.sum(val_weights) == 0
    return (jnp.where(use_split & held, 0.0, weights), jnp.where(use_split, jnp.where(held, weights, 0.0), val_weights))


def fit_weights(weights, val_weights, key, config: FitConfig) -> tuple[jax.Array, jax.Array]:
    """The training and validation weights ``(N,)`` that :func:`fit_rules` with the same
    ``key`` fine-tunes on and stops early by (:func:`split_validation` with its key)."""
    return split_validation(weights, val_weights, jax.random.split(key)[0], config.finetune)


def initial_model(
    z,
    y,
    u,
    weights,
    val_weights,
    centres0,
    key,
    config: FitConfig,
    stop_rows=None,
    penalty=None,
    folds=None,
    spread_scale=None,
):
    """The LS-initialised model and its training data, the stages of :func:`fit_rules` before
    fine-tuning (same arguments). Returns ``(ls_params, batch, train_key, info)``: the model
    after clustering and the LS of the consequents, the :class:`fuzzyjax.train.Batch` that
    fine-tuning runs on, its key, and the :class:`FitInfo` fields known at that point."""
    c, mc, lc = config.clustering, config.model, config.lstsq
    k_train = jax.random.split(key)[1]
    all_w = weights + val_weights
    scaler = fit_scaler(z, u, y, all_w)
    z_std = (z - scaler.z_mean[None]) / scaler.z_scale[None]

    centres, memb = clustering.fuzzy_cmeans(
        z_std, centres0.shape[0], c.fcm_m, tol=c.fcm_tol, max_iter=c.fcm_max_iter, init=centres0, weights=all_w
    )
    scale = c.spread_scale if spread_scale is None else spread_scale
    spread = scale * clustering.cluster_spreads(z_std, centres, memb, c.fcm_m, weights=all_w)
    if mc.membership == "gauss_std":
        sigma, unc = spread * (1.0 - c.uncertainty), 2.0 * c.uncertainty * spread
    else:
        sigma, unc = spread, c.uncertainty * spread

    train_w, val_w = fit_weights(weights, val_weights, key, config)
    k = n_monomials(z.shape[1], mc.degree) * u.shape[1]
    theta0 = jnp.zeros((centres.shape[0], y.shape[1], k), z.dtype)
    params = init_params(
        centres,
        sigma,
        unc,
        theta0,
        scaler,
        membership_kind=mc.membership,
        degree=mc.degree,
        type_reduction=mc.type_reduction,
        b_per_output=mc.b_per_output,
    )
    firing = jax.vmap(normalized_firing_one, in_axes=(None, 0))(params, z)
    u_std = u / scaler.u_scale[None]
    feats = jax.vmap(consequent_features, in_axes=(0, 0, None))(z_std, u_std, mc.degree)
    y_std = y / scaler.y_scale[None]
    grid = penalty_grid(config, z.dtype) if penalty is None else jax.tree.map(lambda a: jnp.asarray(a)[None], penalty)
    candidates = jax.vmap(lambda p: coefficient_penalty(z.shape[1], mc.degree, u.shape[1], p))(grid).astype(z.dtype)
    cv = None
    if candidates.shape[0] > 1:
        if folds is None:
            folds = random_folds(jax.random.fold_in(key, 2), z.shape[0], lc.cv_folds)
        cv = lstsq.cross_validated_penalty(feats, y_std, firing, train_w, folds, candidates, lc.cv_folds, lc)
    best = 0 if cv is None else weakest_near_best(cv, grid)
    pen = candidates[best]
    theta = lstsq.fit_consequents(feats, y_std, firing, train_w, pen, lc)
    ls_params = dataclasses.replace(params, theta=theta)
    info: dict[str, Any] = dict(
        effective_samples=lstsq.effective_samples(firing, train_w),
        n_coefficients=k,
        ls_params=ls_params,
        penalty=jax.tree.map(lambda a: a[best], grid),
        penalty_cv=cv,
    )
    batch = Batch(z, u, y, train_w, val_w, penalty=pen)
    if stop_rows is not None:
        batch = batch._replace(
            stop_rows=jnp.nonzero(stopping_weights(train_w, val_w) > 0, size=stop_rows, fill_value=z.shape[0])[0]
        )
    return ls_params, batch, k_train, info


@functools.partial(jax.jit, static_argnames=("config", "stop_rows"))
def fit_rules(
    z,
    y,
    u,
    weights,
    val_weights,
    centres0,
    key,
    config: FitConfig,
    stop_rows: int | None = None,
    penalty: Penalty | None = None,
    folds=None,
    spread_scale=None,
) -> tuple[Params, FitInfo]:
    """Fit a model with ``R = centres0.shape[0]`` rules (jit-able, vmap-able core of :func:`fit`).

    Args:
      z, y, u: (N, d) premises, (N, m) targets, (N, q) signals.
      weights, val_weights: (N,) training and validation weights (all-zero ``val_weights``: a random
        ``finetune.val_fraction`` of the training weight is held out).
      centres0: (R, d) standardised initial centres (:func:`initial_centres`).
      stop_rows: static; at least the count of nonzero :func:`fuzzyjax.train.stopping_weights` of
        :func:`fit_weights`, the rows early stopping's loss gathers (a sweep's points share one bound); ``None``: all.
      penalty: consequent penalty strengths of the LS and the training objective (``None``: ``config.lstsq``'s,
        cross-validated when it lists several).
      folds: (N,) integer folds ``0..lstsq.cv_folds-1`` of that cross-validation (``None``: random, per sample).
      spread_scale: scalar Gaussian width factor (``None``: ``clustering.spread_scale``); an array, so that
        fits differing only in width share one compiled program.

    Returns:
      ``(params, info)``: the :class:`Params` and their :class:`FitInfo`.
    """
    ls_params, batch, k_train, info = initial_model(
        z, y, u, weights, val_weights, centres0, key, config, stop_rows, penalty, folds, spread_scale
    )
    if config.finetune.epochs == 0:
        return ls_params, FitInfo(train_state=None, **info)
    state = finetune(ls_params, batch, k_train, config.finetune, config.lstsq)
    return state.best_params, FitInfo(train_state=state, **info)


def stage_keys(key) -> jax.Array:
    """``(k_struct, k_fit)`` of a fit's ``key``: the initial centres' key and :func:`fit_rules`'
    key. Every fit derives its keys this way (:func:`fit`, :func:`start_fit`, :func:`fit_point`),
    so a seed gives the same model through the API, the CLI and a sweep."""
    return jax.random.split(key)


def fit_point(
    z, y, u, weights, val_weights, key, config: FitConfig, stop_rows: int | None = None, penalty=None, spread_scale=None
):
    """:func:`fit`'s stages for a fixed ``clustering.n_rules``, jit- and vmap-able (a sweep point).
    Same arguments as :func:`fit_rules`, with ``key`` in place of the centres; returns its
    ``(params, info)``."""
    k_struct, k_fit = stage_keys(key)
    assert config.clustering.n_rules is not None, "a sweep point has a fixed clustering.n_rules"
    centres0 = sample_centres(z, weights + val_weights, config.clustering.n_rules, k_struct)
    return fit_rules(
        z, y, u, weights, val_weights, centres0, k_fit, config, stop_rows, penalty, spread_scale=spread_scale
    )


_initial_model = jax.jit(initial_model, static_argnames=("config", "stop_rows"))


def start_fit(z, y, u, weights, val_weights, key, config: FitConfig):
    """:func:`fit`'s stages before fine-tuning: ``(ls_params, batch, train_key, info)`` of
    :func:`initial_model`, for a caller that fine-tunes in pieces (the CLI runner's
    checkpoints). Fine-tuning ``ls_params`` on ``batch`` with ``train_key`` gives :func:`fit`'s
    model for the same ``key``."""
    k_struct, k_fit = stage_keys(key)
    centres0 = initial_centres(z, weights + val_weights, config, k_struct)
    data = dict(z=z, y=y, u=u)
    _check_centres(centres0, data)
    ls_params, batch, k_train, info = _initial_model(z, y, u, weights, val_weights, centres0, k_fit, config)
    check_finite_fit(ls_params, data)
    return ls_params, batch, k_train, info


def _check_centres(centres0: jax.Array, data: dict[str, jax.Array]) -> None:
    if not bool(jnp.all(jnp.isfinite(centres0))):
        # the initial centres are drawn in standardised units: a broken scale shows here first
        stage = "standardisation" if float(jnp.max(jnp.abs(data["z"]))) > 0 else "clustering"
        raise ValueError(f"fit: the {stage} gave NaN or inf (initial rule centres); {_likely_cause(stage, data)}")


def _as_key(key):
    if isinstance(key, (int, np.integer)):
        return jax.random.key(int(key))
    return key


def check_data(z, y, u=None, weights=None, val_weights=None, dtype=None):
    """Validate the arrays of :func:`fit`; returns them as JAX arrays ``(z, y, u, w, val_w)``.

    ``y`` may be ``(N,)`` (one output) or ``(N, m)``; ``u=None`` means ``u = 1``.
    """
    dtype = dtype or jnp.result_type(float)
    raw = dict(z=z, y=y, u=u, weights=weights, val_weights=val_weights)
    with np.errstate(over="ignore"):  # a value too large for dtype is reported below, by name
        z, y = jnp.asarray(z, dtype), jnp.asarray(y, dtype)
        u = None if u is None else jnp.asarray(u, dtype)
        weights = None if weights is None else jnp.asarray(weights, dtype)
        val_weights = None if val_weights is None else jnp.asarray(val_weights, dtype)
    if z.ndim != 2 or z.shape[0] == 0 or z.shape[1] == 0:
        raise ValueError(f"z: must be a non-empty 2-D array (N, d), got shape {z.shape}")
    n = z.shape[0]
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2 or y.shape[0] != n:
        raise ValueError(f"y: must be (N,) or (N, m) with N = {n} (rows of z), got shape {y.shape}")
    u = jnp.ones((n, 1), dtype) if u is None else u
    if u.ndim != 2 or u.shape[0] != n:
        raise ValueError(f"u: must be (N, q) with N = {n} (rows of z), got shape {u.shape}")
    ws = []
    for name, w in (("weights", weights), ("val_weights", val_weights)):
        if w is None:
            w = jnp.ones(n, dtype) if name == "weights" else jnp.zeros(n, dtype)
        if w.shape != (n,):
            raise ValueError(f"{name}: must have shape ({n},), got {w.shape}")
        ws.append(w)
    for name, a in (("z", z), ("y", y), ("u", u), ("weights", ws[0]), ("val_weights", ws[1])):
        if not bool(jnp.all(jnp.isfinite(a))):
            given = raw[name]
            if given is not None and np.all(np.isfinite(np.asarray(given, np.float64))):
                peak = float(np.max(np.abs(np.asarray(given, np.float64))))
                raise ValueError(
                    f"{name}: values of magnitude up to {peak:.3g} do not fit {np.dtype(dtype)} "
                    f"(largest {float(jnp.finfo(dtype).max):.3g}); rescale {name}, or enable float64 (jax_enable_x64)"
                )
            raise ValueError(f"{name}: contains NaN or inf")
    for name, w in zip(("weights", "val_weights"), ws):
        if bool(jnp.any(w < 0)):
            raise ValueError(f"{name}: must be nonnegative")
    if not bool(jnp.any(ws[0] > 0)):
        raise ValueError("weights: the selection is empty (all training weights are zero)")
    return z, y, u, ws[0], ws[1]


_STAGE_CAUSES = {  # stages in the order the fit runs them, each with its usual cause
    "standardisation": "a column of z, u or y is too large to standardise",
    "clustering": "the premises may be degenerate (repeated samples, too few per rule); try fewer rules",
    "least squares": "the consequents' systems may be singular; raise lstsq.ridge or use fewer rules",
    "fine-tuning": "training diverged; lower finetune.learning_rate",
}
# the stage that sets each field of Params
_FIELD_STAGES = {"scaler": "standardisation", "centres": "clustering", "raw_sigma": "clustering"}
_FIELD_STAGES |= {"raw_uncertainty": "clustering", "theta": "least squares"}


def _likely_cause(stage: str, data: dict[str, jax.Array]) -> str:
    """Why a stage of the fit gave NaN or inf, as far as the data tell: values so large that the
    fit's arithmetic on them overflows the dtype, else the stage's usual cause."""
    dtype = next(iter(data.values())).dtype
    fmax = float(jnp.finfo(dtype).max)
    peaks = {name: float(jnp.max(jnp.abs(a))) for name, a in data.items()}
    name, peak = max(peaks.items(), key=lambda kv: kv[1])
    if peak > np.sqrt(fmax):  # beyond this, squares overflow; the standardisation avoids them, not all else
        what = {"z": "premises", "y": "targets", "u": "signals"}.get(name, name)
        return (
            f"{what} ({name}) of magnitude {peak:.0e} overflow {dtype} (largest {fmax:.1e}) in the fit's "
            f"arithmetic: rescale {name}, or enable float64 (jax_enable_x64)"
        )
    return _STAGE_CAUSES[stage]


def check_finite_fit(params: Params, data: dict[str, jax.Array], *, stage: str | None = None) -> None:
    """Raise ``ValueError`` if ``params`` hold NaN or inf, naming the stage of the fit that gave
    them and the likely cause. The stage is ``stage`` or, by default, the earliest that set a
    non-finite field: the scaler (standardisation), the rule premises (clustering), the
    consequents (least squares). ``data``: the fit's arrays by name (``z (N, d)``, ``y (N, m)``,
    ``u (N, q)``), to tell data too large for the dtype. Runs on the host (outside jit)."""
    bad = [
        jax.tree_util.keystr(p)
        for p, leaf in jax.tree_util.tree_flatten_with_path(params)[0]
        if not bool(jnp.all(jnp.isfinite(leaf)))
    ]
    if not bad:
        return
    order = list(_STAGE_CAUSES)
    first = min(bad, key=lambda name: order.index(_FIELD_STAGES.get(name.split(".")[1], "fine-tuning")))
    where = stage or _FIELD_STAGES.get(first.split(".")[1], "fine-tuning")
    raise ValueError(f"fit: the {where} gave NaN or inf (params{first}); {_likely_cause(where, data)}")


class _FitOptions(TypedDict, total=False):
    config: FitConfig | None
    weights: Any
    val_weights: Any
    groups: Any
    key: Any


@overload
def fit(z, y, u=None, *, return_info: Literal[False] = False, **options: Unpack[_FitOptions]) -> Params: ...
@overload
def fit(z, y, u=None, *, return_info: Literal[True], **options: Unpack[_FitOptions]) -> tuple[Params, FitInfo]: ...
@overload
def fit(z, y, u=None, *, return_info: bool, **options: Unpack[_FitOptions]) -> Params | tuple[Params, FitInfo]: ...
def fit(
    z,
    y,
    u=None,
    *,
    config: FitConfig | None = None,
    weights=None,
    val_weights=None,
    groups=None,
    key=0,
    return_info: bool = False,
) -> Params | tuple[Params, FitInfo]:
    """Fit an IT2 polynomial fuzzy model: clustering, robust LS initialisation, training.

    Args:
      z, y: (N, d) premises; (N,) or (N, m) targets.
      u: (N, q) signals (``None``: ``u = 1``, polynomial fuzzy regression; :func:`dynamics_inputs`: the paper's).
      weights: (N,) training weights (0 excludes); val_weights: (N,) an explicit early-stopping set.
      groups: (N,) labels of correlated samples (e.g. trial ids; default: every sample its own group), held out
        whole by early stopping and by ``config.select``'s folds; not with ``val_weights``. key: PRNG key or int.

    Returns:
      :class:`Params`, with ``return_info`` also its :class:`FitInfo` (``info.selection``: every candidate's
      score). Raises ``ValueError`` on invalid input; warns when samples are too few for the consequents.
    """
    from fuzzyjax import select

    config = config or FitConfig()
    z, y, u, w, vw = check_data(z, y, u, weights, val_weights)
    key = _as_key(key)
    codes = None if groups is None else select.group_codes(groups, z.shape[0])
    if groups is not None and bool(jnp.any(vw > 0)):
        raise ValueError("groups: give either groups (a grouped validation split) or val_weights, not both")
    selection = None
    if config.select is not None:
        k_select, key = jax.random.split(key)
        selection = select.cross_validate(
            z, y, u, w, np.arange(z.shape[0]) if codes is None else codes, config, k_select
        )
        config = selection.config
    if codes is not None and config.finetune.epochs > 0 and config.finetune.val_fraction > 0:
        seed = int(jax.random.randint(jax.random.fold_in(key, 1), (), 0, 2**31 - 1))
        held = jnp.asarray(select.held_out_groups(codes, np.asarray(w), config.finetune.val_fraction, seed))
        w, vw = jnp.where(held, 0.0, w), jnp.where(held, w, 0.0)
    n_active = int(jnp.sum((w + vw) > 0))
    n_rules = config.clustering.n_rules
    if n_rules is not None and n_rules > n_active:
        raise ValueError(f"clustering.n_rules: {n_rules} rules need at least as many selected samples, got {n_active}")
    folds = None
    if codes is not None and len(config.lstsq.strengths(config.model.degree)) > 1:
        seed = int(jax.random.randint(jax.random.fold_in(key, 2), (), 0, 2**31 - 1))
        folds = jnp.asarray(
            np.maximum(select.group_kfold(codes, np.asarray(w), config.lstsq.cv_folds, seed, "lstsq.cv_folds"), 0)
        )
    k_struct, k_fit = stage_keys(key)
    centres0 = initial_centres(z, w + vw, config, k_struct)
    data = dict(z=z, y=y, u=u)
    _check_centres(centres0, data)
    params, info = fit_rules(z, y, u, w, vw, centres0, k_fit, config, folds=folds)
    # finite input never gives a NaN model: name the first stage that broke down instead
    check_finite_fit(info.ls_params, data)
    check_finite_fit(params, data, stage="fine-tuning")
    info = info._replace(selection=selection)
    few = np.asarray(info.effective_samples)
    need = info.n_coefficients * (1 if config.lstsq.mode == "local" else params.n_rules)
    have = few.min() if config.lstsq.mode == "local" else few.sum()
    if have < need:
        warnings.warn(
            f"too few training samples for the consequents: {have:.1f} (firing-weighted) against "
            f"{need} coefficients per output; the ridge term (lstsq.ridge, info.penalty) decides the solution. "
            "Use fewer rules, a lower degree or more data.",
            FuzzyjaxWarning,
            stacklevel=2,
        )
    return (params, info) if return_info else params
