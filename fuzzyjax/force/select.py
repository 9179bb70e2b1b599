"""Per-point model selection for the force protocols: K-fold cross-validation grouped by trial
inside each sweep point's training trials, so that no test trial ever chooses a setting.

Every candidate (degree x ridge, where the model has them; x membership width for ``t1_tuned``;
x subtractive-clustering radius for the fuzzy models when ``select.radii`` is set) is fitted on
all points x folds; ridge and width are per-fit arrays of one program
(:func:`fuzzyjax.sweep.shared_config`), so the fold fits of all candidates of one degree and rule
count are one :func:`fuzzyjax.sweep.fit_many`, and their refits one ``evaluate``. Each point keeps
the candidate with the lowest pooled held-out MSE, and its test scores are those of that
candidate fitted on all its training trials (:func:`fuzzyjax.sweep.evaluate`). Folds are
stratified over the depth levels; early stopping inside a fold holds out whole trials of the
fold's training part.

With a radius, the rule count of every fit (each fold's and the refit) is the one
:func:`fuzzyjax.fit` would choose for that fit's own training samples and key: subtractive
clustering (Chiu 1994) through :func:`fuzzyjax.fit.initial_centres`, capped at
``clustering.max_rules``. The sweep's rule count is static, so the fits are grouped by count.
Subtractive clustering of a large training set runs on a seeded random subset of
``max_points = 2000`` of its samples (:func:`fuzzyjax.clustering.subtractive`, seeded from the
fit's key), which bounds its cost at O(2000²) per fit.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import time
from typing import Literal, NamedTuple

import jax
import numpy as np

from fuzzyjax.config import FitConfig
from fuzzyjax.fit import initial_centres, stage_keys
from fuzzyjax.force.config import ForceSelectConfig
from fuzzyjax.force.data import validation_masks, validation_split
from fuzzyjax.force.models import LINEAR_MODELS, ModelSpec
from fuzzyjax.sweep import evaluate, fit_many, point_ridge, predict_many, shared_config, to_host

logger = logging.getLogger(__name__)

TEST_SCORES = ("rmse", "srmse", "smae", "nrmse")  # the per-candidate test scores of the report
# XLA:CPU maps memory for every program it compiles and the jit caches keep them all: a selection
# compiles a fit and a prediction per degree and rule count (about 1000 mappings a pair for
# it2pfmbl, measured), and over radii they reach Linux's vm.max_map_count (65530) within one small
# compare, where compiling fails ("LLVM ERROR: Unable to allocate section memory"). Past this share
# of the limit the caches are dropped between calls; a later call compiles its programs again.
MAPPINGS_SHARE = 0.6


def trial_folds(train_mask: np.ndarray, levels: np.ndarray, folds: int, seed: int) -> np.ndarray:
    """Fold ``(trials,)`` of every training trial (``-1`` elsewhere): each depth level's trials
    shuffled by ``seed`` and dealt round-robin, continuing where the previous level stopped, so
    folds get the levels in proportion. ``min(folds, training trials)`` folds."""
    rng = np.random.default_rng(seed)
    out = np.full(train_mask.shape, -1)
    k = min(folds, int(train_mask.sum()))
    turn = 0
    for level in np.unique(levels):
        for t in rng.permutation(np.flatnonzero(train_mask & (levels == level))):
            out[t] = turn % k
            turn += 1
    return out


def candidates(spec: ModelSpec, sel: ForceSelectConfig) -> list[tuple[dict, ModelSpec]]:
    """``(settings, spec)`` of every candidate: the ridges for all models, the degrees too for
    the polynomial ones (T-S and the linear models are degree 0 by definition), the exponents for
    ``hunt_crossley``, the widths (``clustering.spread_scale``) for ``t1_tuned``, and the radii
    (``select.radii``, when set) for every fuzzy model, whose candidate config then has
    ``clustering.n_rules = None`` and ``clustering.radius`` (the count comes per fit, see
    :func:`rule_counts`)."""
    degrees = sel.degrees if spec.config.model.degree > 0 else (spec.config.model.degree,)
    exponents = sel.exponents if spec.name == "hunt_crossley" else (None,)
    widths = sel.widths if spec.name == "t1_tuned" else (None,)
    radii = sel.radii if sel.radii is not None and spec.name not in LINEAR_MODELS else (None,)
    rep = dataclasses.replace
    out = []
    for degree, ridge, width, radius, exponent in itertools.product(degrees, sel.ridges, widths, radii, exponents):
        clustering = spec.config.clustering
        if width is not None:
            clustering = rep(clustering, spread_scale=width)
        if radius is not None:
            clustering = rep(clustering, n_rules=None, radius=radius)
        cfg = rep(
            spec.config,
            clustering=clustering,
            model=rep(spec.config.model, degree=degree),
            lstsq=rep(spec.config.lstsq, ridge=ridge),
        )
        extra = {"width": width, "radius": radius, "exponent": exponent}
        settings = {"degree": degree, "ridge": ridge} | {k: v for k, v in extra.items() if v is not None}
        out.append((settings, rep(spec, config=cfg, exponent=spec.exponent if exponent is None else exponent)))
    return out


def rule_counts(config: FitConfig, z, weights, keys) -> np.ndarray:
    """Rule count ``(R,)`` of each of ``R`` fits of ``config`` on the premises ``z: (N, d)`` with
    training weights ``weights: (R, N)`` (early-stopping samples included, as a fit clusters them)
    and keys ``keys: (R,)`` (those :func:`fuzzyjax.sweep.fit_many` gets): ``clustering.n_rules``
    where set, else the count of :func:`fuzzyjax.fit.initial_centres` (subtractive clustering at
    ``clustering.radius`` on the fit's standardised samples, at most ``clustering.max_rules``)
    with the fit's structure key, as :func:`fuzzyjax.fit` would choose it."""
    n = config.clustering.n_rules
    if n is not None:
        return np.full(len(weights), n)
    z = jax.numpy.asarray(z)
    return np.array([initial_centres(z, w, config, stage_keys(k)[0]).shape[0] for w, k in zip(weights, keys)])


def _release_programs() -> bool:
    """Drop JAX's compiled programs (:func:`jax.clear_caches`) when this process holds more than
    :data:`MAPPINGS_SHARE` of the memory mappings Linux allows it; ``True`` if it did. Elsewhere
    (no ``/proc``) a no-op."""
    try:
        with open("/proc/self/maps") as f:
            held = sum(1 for _ in f)
        with open("/proc/sys/vm/max_map_count") as f:
            limit = int(f.read())
    except (OSError, ValueError):
        return False
    if held <= MAPPINGS_SHARE * limit:
        return False
    logger.info("select: %d of %d memory mappings held: dropping the compiled programs", held, limit)
    jax.clear_caches()
    return True


def _with_rules(config: FitConfig, n_rules: int) -> FitConfig:
    return dataclasses.replace(config, clustering=dataclasses.replace(config.clustering, n_rules=int(n_rules)))


class _Folds(NamedTuple):
    """The cross-validation's fits, one per point x fold (``R`` in all)."""

    weights: np.ndarray  # (R, trials * T) training weights
    val_weights: np.ndarray  # (R, trials * T) early-stopping weights
    held: list[tuple[int, np.ndarray]]  # per fit: (point, held-out trials (trials,))
    keys: jax.Array  # (R,)
    points: int  # P, the sweep points the fits belong to


def _cv_folds(train_masks, levels, keys, sel: ForceSelectConfig, t: int) -> _Folds:
    """The grouped, stratified folds of every point's training trials (:class:`_Folds`)."""
    rows_w, rows_v, held, row_keys = [], [], [], []
    for p, mask in enumerate(train_masks):
        fold = trial_folds(mask, levels, sel.folds, 20_000 + p)
        for f in range(fold.max() + 1):
            part = mask & (fold != f)
            val = validation_split(part, sel.val_trials, 30_000 + p * 100 + f)
            rows_w.append(np.repeat((part & ~val).astype(np.float32), t))
            rows_v.append(np.repeat(val.astype(np.float32), t))
            held.append((p, fold == f))
            row_keys.append(jax.random.fold_in(keys[p], f))
    return _Folds(np.stack(rows_w), np.stack(rows_v), held, jax.numpy.stack(row_keys), len(train_masks))


def _groups(cands: list[ModelSpec], rules: list[np.ndarray]) -> dict[ModelSpec, list[tuple[int, int]]]:
    """The fits ``(candidate, row)`` of every candidate ``cands[c]`` with ``rules[c][row]`` rules,
    grouped by the program they share: candidates that differ in ridge, width or radius only
    (:func:`fuzzyjax.sweep.shared_config`), at one rule count, are one call."""
    out: dict[ModelSpec, list[tuple[int, int]]] = {}
    for c, (cand, counts) in enumerate(zip(cands, rules)):
        for row, n_rules in enumerate(counts):
            key = dataclasses.replace(cand, config=shared_config(_with_rules(cand.config, n_rules)))
            out.setdefault(key, []).append((c, row))
    return out


def _settings(cands: list[ModelSpec], members: np.ndarray) -> dict:
    """``fit_many``'s per-fit ``ridges`` (where the configs have one strength) and ``spread_scales``
    of the candidates ``members: (R,)``."""
    configs = [cands[c].config for c in members]
    ridges = [point_ridge(cfg) for cfg in configs] if point_ridge(configs[0]) is not None else None
    return {"ridges": ridges, "spread_scales": [cfg.clustering.spread_scale for cfg in configs]}


def _cv_mse(cands: list[ModelSpec], z, u, y, folds: _Folds, rules: list[np.ndarray], batch_size, devices) -> np.ndarray:
    """Pooled held-out MSE ``(C, P)`` of every candidate at every point over ``folds``; ``rules``:
    per candidate the rule count ``(R,)`` of each fold fit. The fold fits of all candidates
    sharing a program are one call."""
    trials, t, _ = z.shape
    flat = lambda a: np.asarray(a).reshape(trials * t, -1)
    weights, val_weights, held, row_keys, points = folds
    err = np.zeros((len(cands), len(held), trials))
    groups = _groups(cands, rules)
    for g, (shared, members) in enumerate(groups.items()):
        which, rows = (np.array(a) for a in zip(*members))
        # a long selection (several radii, degrees) says where it is
        logger.info(
            "select: %s: program %d/%d (%d rules): %d fold fits of %d candidates",
            shared.name,
            g + 1,
            len(groups),
            shared.config.clustering.n_rules,
            len(rows),
            len(np.unique(which)),
        )
        signal = flat(shared.signal_of(u))
        params = fit_many(
            shared.config,
            flat(z),
            flat(y),
            signal,
            weights[rows],
            val_weights[rows],
            row_keys[rows],
            batch_size=batch_size,
            devices=devices,
            **_settings(cands, which),
        )
        pred = to_host(predict_many(shared.config, params, flat(z), signal, batch_size=batch_size, devices=devices))
        err[which, rows] = np.square(pred.reshape(len(rows), trials, t, -1) - np.asarray(y)[None]).mean(-1).sum(-1)
        _release_programs()
    sse, count = np.zeros((len(cands), points)), np.zeros(points)
    for row, (p, trial_sel) in enumerate(held):
        sse[:, p] += err[:, row, trial_sel].sum(-1)
        count[p] += trial_sel.sum() * t
    return sse / count


def _evaluate_refits(
    cands: list[ModelSpec], rules: list[np.ndarray], z, u, y_train, y_test, train_masks, keys, levels, val_masks, **kw
):
    """:func:`fuzzyjax.sweep.evaluate` of every candidate ``cands[c]`` with ``rules[c][p]`` rules
    at point ``p``: one call per shared program (:func:`_groups`), the results put back per
    candidate in point order."""
    out: list[dict[str, np.ndarray]] = [{} for _ in cands]
    for shared, members in _groups(cands, rules).items():
        which, points = (np.array(a) for a in zip(*members))
        res = evaluate(
            shared.config,
            z,
            shared.signal_of(u),
            y_train,
            y_test,
            train_masks[points],
            keys[points],
            levels,
            val_masks=val_masks[points],
            **kw,
            **_settings(cands, which),
        )
        for k, v in res.items():
            for c in np.unique(which):
                mine = which == c
                out[c].setdefault(k, np.zeros((len(rules[c]), *v.shape[1:]), v.dtype))[points[mine]] = v[mine]
        _release_programs()
    return out


def evaluate_selected(
    spec: ModelSpec,
    z,
    u,
    y_train,
    y_test,
    train_masks,
    keys,
    levels,
    sel: ForceSelectConfig,
    batch_size: int | Literal["auto"] | None = "auto",
    devices=None,
) -> tuple[dict, list[dict]]:
    """:func:`fuzzyjax.sweep.evaluate`'s scores with each point's settings chosen by grouped CV
    on its training trials (targets ``y_train``); ``z, u: (trials, T, .)``, ``train_masks: (P,
    trials)``, ``keys: (P,)``, ``levels: (trials,)``.

    Returns the chosen candidates' scores (arrays with leading axis ``P``) and, per point, a dict:
    ``chosen`` (the settings), ``n_rules`` (the rule count of the chosen candidate's refit on all
    the point's training trials) and ``cv_n_rules`` (of its fold fits), ``candidates`` (every
    candidate's settings), and parallel to it ``cv_mse`` (its CV MSE), ``candidate_n_rules`` (its
    refit's rule count) and ``test`` (``{"rmse", "srmse", "smae", "nrmse"}`` of its refit on the
    test trials). The test scores of the candidates are for reporting (e.g. learning curves per
    degree) only: the choice is by ``cv_mse`` alone, and no test target enters it.
    """
    few = np.flatnonzero(np.sum(train_masks, axis=1) < 2)
    if len(few):
        # a single trial leaves every fold fit without training data
        raise ValueError(
            f"select: grouped cross-validation needs at least 2 training trials per point; point {few[0]} "
            f"has {int(np.sum(train_masks[few[0]]))} (use a larger fraction or drop the select block)"
        )
    val_masks = validation_masks(train_masks, sel.val_trials)
    cands = candidates(spec, sel)
    trials, t, _ = np.shape(z)
    zf = np.asarray(z).reshape(trials * t, -1)
    folds = _cv_folds(train_masks, levels, keys, sel, t)
    refit_w = np.repeat(np.asarray(train_masks, np.float32), t, axis=1)
    counts: dict = {}  # radius -> (fold fits' counts (R,), refits' counts (P,)): the count reads no degree or ridge
    for settings, cand in cands:
        radius = settings.get("radius")
        if radius not in counts:
            tic = time.perf_counter()
            counts[radius] = (
                rule_counts(cand.config, zf, folds.weights + folds.val_weights, folds.keys),
                rule_counts(cand.config, zf, refit_w, keys),
            )
            if radius is not None:
                logger.info(
                    "select: %s: rule counts at radius %g in %.1f s: folds %s, refits %s",
                    spec.name,
                    radius,
                    time.perf_counter() - tic,
                    np.unique(counts[radius][0]).tolist(),
                    np.unique(counts[radius][1]).tolist(),
                )
    cv_rules = [counts[s.get("radius")][0] for s, _ in cands]
    refit_rules = [counts[s.get("radius")][1] for s, _ in cands]
    specs = [c for _, c in cands]
    cv = _cv_mse(specs, z, u, y_train, folds, cv_rules, batch_size, devices)
    scores = _evaluate_refits(
        specs,
        refit_rules,
        z,
        u,
        y_train,
        y_test,
        np.asarray(train_masks),
        keys,
        levels,
        val_masks,
        batch_size=batch_size,
        devices=devices,
    )
    pick = np.argmin(cv, axis=0)
    chosen = {k: np.stack([s[k] for s in scores])[pick, np.arange(len(pick))] for k in scores[0]}
    point_of_row = np.array([p for p, _ in folds.held])
    report = [
        {
            "chosen": cands[c][0],
            "n_rules": int(refit_rules[c][p]),
            "cv_n_rules": [int(n) for n in cv_rules[c][point_of_row == p]],
            "candidates": [s for s, _ in cands],
            "cv_mse": [float(v) for v in cv[:, p]],
            "candidate_n_rules": [int(r[p]) for r in refit_rules],
            "test": [{k: float(s[k][p]) for k in TEST_SCORES} for s in scores],
        }
        for p, c in enumerate(pick)
    ]
    return chosen, report
