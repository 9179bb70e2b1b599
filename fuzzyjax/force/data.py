"""The force experiment's data: trials loaded or simulated, stratified splits by trial, the
dynamics data set ``z, u, y`` of the paper's model, and corrupted training forces."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from fuzzyjax.schema import ConfigError
from fuzzyjax.sim.pressing.trials import Trials

log = logging.getLogger(__name__)

PREMISES = ("paper", "causal")


def stratified_split(levels: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """Training mask ``(trials,)`` bool: ``round(fraction * trials)`` trials (at least 1, at most
    ``trials - 1``), allocated over the depth levels in proportion to their sizes (largest
    remainder, ties broken at random), drawn from ``seed``. The rest is the test set."""
    levels = np.asarray(levels)
    n = levels.size
    if not 0 < fraction < 1:
        raise ValueError(f"fraction: must be in (0, 1), got {fraction}")
    if n < 2:
        raise ValueError(f"levels: need at least 2 trials to split, got {n}")
    rng = np.random.default_rng(seed)
    n_train = min(max(1, round(fraction * n)), n - 1)
    groups = np.unique(levels)
    sizes = np.array([(levels == g).sum() for g in groups])
    share = n_train * sizes / n
    alloc = np.floor(share).astype(int)
    order = np.lexsort((rng.permutation(groups.size), -(share - alloc)))
    alloc[order[: n_train - alloc.sum()]] += 1
    mask = np.zeros(n, bool)
    for g, k in zip(groups, alloc):
        mask[rng.choice(np.flatnonzero(levels == g), size=k, replace=False)] = True
    return mask


def validation_split(train_mask: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """Validation mask ``(trials,)``: ``round(fraction * n_train)`` of the training trials, drawn
    from ``seed`` (none when that rounds to 0, e.g. with fewer than 3 training trials)."""
    train = np.flatnonzero(train_mask)
    k = min(round(fraction * train.size), train.size - 1)
    mask = np.zeros(np.shape(train_mask), bool)
    if k > 0:
        mask[np.random.default_rng(seed).choice(train, size=k, replace=False)] = True
    return mask


MIN_CALIBRATION_TRIALS = 2  # a split-conformal band from one trial would rest on one draw of its noise


def calibration_split(train_mask: np.ndarray, fraction: float, seed: int, key: str) -> np.ndarray:
    """Calibration mask ``(trials,)``: :func:`validation_split` of the training trials, held out of
    the fit; at least :data:`MIN_CALIBRATION_TRIALS` (and one trial left to fit), else a
    :class:`~fuzzyjax.schema.ConfigError` under the config ``key`` of ``fraction``."""
    mask = validation_split(train_mask, fraction, seed)
    n_train, n_cal = int(np.sum(train_mask)), int(mask.sum())
    if n_cal < MIN_CALIBRATION_TRIALS:
        raise ConfigError(
            key,
            f"{fraction} of {n_train} training trials gives {n_cal} calibration trials; split-conformal "
            f"calibration needs at least {MIN_CALIBRATION_TRIALS} (use a larger fraction or more training data)",
        )
    return mask


def validation_masks(train_masks: np.ndarray, fraction: float) -> np.ndarray:
    """:func:`validation_split` of every point's training mask ``(P, trials)``, point ``i``
    seeded by ``10_000 + i``: the early-stopping trials of a sweep's points."""
    return np.stack([validation_split(m, fraction, 10_000 + i) for i, m in enumerate(train_masks)])


def sweep_points(levels, fractions, seeds: int, val_trials: float):
    """Training / validation masks ``(P, trials)`` and the (fraction, seed) of each point."""
    grid = [(f, s) for f in fractions for s in range(seeds)]
    train = np.stack([stratified_split(levels, f, s) for f, s in grid])
    return train, validation_masks(train, val_trials), grid


def take_by_level(levels: np.ndarray, mask: np.ndarray, n: int) -> list[int]:
    """Up to ``n`` indices of ``mask``'s trials, taken in turn from each depth level of ``levels``
    (lowest level and index first): with ``n`` = the level count, the first trial of each level."""
    queues = [list(np.flatnonzero(mask & (levels == k))) for k in np.unique(levels)]
    picked = []
    while len(picked) < n and any(queues):
        picked += [q.pop(0) for q in queues if q][: n - len(picked)]
    return [int(i) for i in picked]


def press_points(trials: Trials) -> np.ndarray:
    """Where each trial presses the block: ``(trials, 2)`` tip ``(x, y)`` [m] at its first sample in
    contact (height below the surface ``z = 0``), the first sample's for a trial never in contact.

    The simulator presses straight down at its trajectory's start point and scans from there
    (:func:`fuzzyjax.sim.pressing.rollout.sample_trials`); that point is not stored, but the tip
    holds it until contact. The exact kinematics ``x_true`` are used when recorded, else the
    measured ``x``.
    """
    x = trials.x if trials.x_true is None else trials.x_true
    first = np.argmax(x[..., 2] < 0, axis=1)  # 0 where no sample is in contact
    return np.asarray(x[np.arange(x.shape[0]), first, :2], np.float64)


def dynamics_dataset(trials: Trials, premise: str = "paper"):
    """The learner's view of ``trials``: premise, signal and target per sample, by trial.

    ``premise="paper"``: sample ``k = 0 .. T-2`` has ``z = [x(k), v(k), v(k+1)]`` and
    ``u = [a, v(k), x(k), 1]`` with ``a = (v(k+1) - v(k)) / dT`` (:func:`fuzzyjax.dynamics_inputs`,
    the paper's model; it reads one sample ahead). ``"causal"``: sample ``k = 1 .. T-1`` has
    ``z = [x(k), v(k)]`` and ``a = (v(k) - v(k-1)) / dT``, nothing after ``k`` (an online
    estimator). Returns ``z: (trials, T-1, 3n | 2n)``, ``u: (trials, T-1, 3n+1)`` and
    ``y: (trials, T-1, m)`` the measured force at ``k``.
    """
    import jax

    from fuzzyjax.polynomial import dynamics_inputs

    if premise not in PREMISES:
        raise ValueError(f"data.premise: must be one of {PREMISES}, got {premise!r}")
    if premise == "paper":
        z, u = jax.vmap(lambda x, v: dynamics_inputs(x, v, trials.dt))(trials.x, trials.v)
        return np.asarray(z), np.asarray(u), np.asarray(trials.force[:, :-1])
    x, v = trials.x[:, 1:], trials.v[:, 1:]
    a = (trials.v[:, 1:] - trials.v[:, :-1]) / trials.dt
    ones = np.ones((*x.shape[:2], 1), x.dtype)
    z = np.concatenate([x, v], -1)
    u = np.concatenate([a, v, x, ones], -1).astype(x.dtype)
    return z, u, np.asarray(trials.force[:, 1:])


def _what_is_simulated(config: dict) -> dict:
    """A pressing config's dict without ``physics.chunk_size``: how many trials run at once does not
    change the data."""
    return {**config, "physics": {k: v for k, v in config.get("physics", {}).items() if k != "chunk_size"}}


def load_or_simulate(path: str | Path, simulate_config: str | Path, seed: int, save: bool = True) -> Trials:
    """Trials at ``path``, or simulated from the pressing config ``simulate_config`` with ``seed``
    and saved there (unless not ``save``) when it does not exist. A file that records another
    simulation (its metadata's config, or seed where recorded, differs) is a stale cache: simulated
    again, with a warning. A file without a simulation record (measured data) is used as it is."""
    from fuzzyjax.schema import load_config
    from fuzzyjax.sim import PressingConfig, simulate

    path = Path(path)
    cached = Trials.load(path) if path.exists() else None
    saved = {} if cached is None else json.loads(cached.metadata)
    if cached is not None and "config" not in saved:
        return cached
    config = load_config(PressingConfig, simulate_config)
    if cached is not None:
        wanted = _what_is_simulated(json.loads(json.dumps(config.to_dict())))  # tuples as the file's lists
        if _what_is_simulated(saved["config"]) == wanted and saved.get("seed", seed) == seed:
            return cached
        log.warning("data.path: %s was simulated from another config or seed; simulating it again", path)
    trials = simulate(config, seed)
    if save:
        path.parent.mkdir(parents=True, exist_ok=True)
        trials.save(path)
    return trials


def corrupt_forces(
    y: np.ndarray, seed: int, noise_std: float, outlier_fraction: float, outlier_scale: float
) -> np.ndarray:
    """A copy of ``y: (..., m)`` with extra white noise (``noise_std``) and a fraction of samples
    replaced by gross outliers: every axis of an outlier sample gets an offset uniform in
    ``±outlier_scale``. For the robustness study (training targets only)."""
    rng = np.random.default_rng(seed)
    out = y + noise_std * rng.standard_normal(y.shape)
    hit = rng.uniform(size=y.shape[:-1]) < outlier_fraction
    out[hit] += rng.uniform(-outlier_scale, outlier_scale, (hit.sum(), y.shape[-1]))
    return out.astype(y.dtype)
