"""Trial data sets: the ``Trials`` container and its ``.npz`` format.

Shapes (``trials`` trials, ``T`` samples each, ``n = 3`` position axes, ``m = 3`` force axes):

    x              (trials, T, n)  achieved tip position [m] (z: height above the surface)
    v              (trials, T, n)  tip velocity [m/s]
    force          (trials, T, m)  noisy F/T sensor reading [N]
    depth_level    (trials,)       int, 0 shallow / 1 medium / 2 deep
    dt             ()              sample time ΔT of the stored data [s]
    contact_force  (trials, T, m)  noise-free contact force on the tip [N]
    material       {name: (trials,)} per-trial ground-truth material parameters
    metadata       str             JSON: resolved config and fuzzyjax version

On disk (``save``/``load``) the keys are exactly ``x, v, force, depth_level, dt,
contact_force, material_<name>…, metadata``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Mapping

import numpy as np

_ARRAYS = ("x", "v", "force", "contact_force")
_MATERIAL_PREFIX = "material_"


@dataclasses.dataclass(frozen=True)
class Trials:
    """A batch of pressing trials (NumPy arrays; shapes in the module docstring)."""

    x: np.ndarray
    v: np.ndarray
    force: np.ndarray
    depth_level: np.ndarray
    dt: float
    contact_force: np.ndarray
    material: Mapping[str, np.ndarray]
    metadata: str = "{}"

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def n_trials(self) -> int:
        return self.x.shape[0]

    @property
    def n_samples(self) -> int:
        return self.x.shape[1]

    @property
    def config(self) -> dict:
        """The resolved simulator config stored in the metadata (a plain dict)."""
        return json.loads(self.metadata).get("config", {})

    def subset(self, index) -> "Trials":
        """Trials selected by an index array, boolean mask or slice over the trial axis."""
        index = np.arange(self.n_trials)[index]
        return Trials(
            x=self.x[index], v=self.v[index], force=self.force[index],
            depth_level=self.depth_level[index], dt=self.dt,
            contact_force=self.contact_force[index],
            material={k: v[index] for k, v in self.material.items()},
            metadata=self.metadata,
        )

    def save(self, path: str | Path) -> None:
        """Write an uncompressed ``.npz`` with the keys listed in the module docstring."""
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        arrays["depth_level"] = self.depth_level
        arrays["dt"] = np.asarray(self.dt, dtype=np.float64)
        arrays.update({_MATERIAL_PREFIX + k: v for k, v in self.material.items()})
        arrays["metadata"] = np.asarray(self.metadata)
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:  # a file object: np.savez would append ".npz" to a str path
            np.savez(f, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> "Trials":
        """Read a file written by ``save``; a missing key or wrong shape raises ``ValueError``."""
        with np.load(path, allow_pickle=False) as f:
            contents = {k: f[k] for k in f.files}
        for key in (*_ARRAYS, "depth_level", "dt", "metadata"):
            if key not in contents:
                raise ValueError(f"{path}: missing key {key!r}")
        material = {k[len(_MATERIAL_PREFIX):]: v for k, v in contents.items()
                    if k.startswith(_MATERIAL_PREFIX)}
        known = {*_ARRAYS, "depth_level", "dt", "metadata"}
        extra = sorted(k for k in contents if k not in known and not k.startswith(_MATERIAL_PREFIX))
        if extra:
            raise ValueError(f"{path}: unexpected key {extra[0]!r}")
        if contents["dt"].shape != ():
            raise ValueError(f"{path}: key 'dt' must be a scalar, got shape {contents['dt'].shape}")
        try:
            return cls(
                **{k: contents[k] for k in _ARRAYS}, depth_level=contents["depth_level"],
                dt=float(contents["dt"]), material=material, metadata=str(contents["metadata"]),
            )
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None


def _validate(t: Trials) -> None:
    if t.x.ndim != 3 or t.x.shape[2] != 3:
        raise ValueError(f"key 'x' must have shape (trials, T, 3), got {t.x.shape}")
    trials, samples = t.x.shape[:2]
    for key in ("v", "force", "contact_force"):
        shape = getattr(t, key).shape
        if shape != (trials, samples, 3):
            raise ValueError(f"key {key!r} must have shape {(trials, samples, 3)}, got {shape}")
    if t.depth_level.shape != (trials,) or not np.issubdtype(t.depth_level.dtype, np.integer):
        raise ValueError(f"key 'depth_level' must be ints of shape ({trials},), "
                         f"got {t.depth_level.dtype} {t.depth_level.shape}")
    if np.any((t.depth_level < 0) | (t.depth_level > 2)):
        raise ValueError("key 'depth_level' must be in {0, 1, 2}")
    if not (np.isfinite(t.dt) and t.dt > 0):
        raise ValueError(f"key 'dt' must be a positive sample time, got {t.dt}")
    for name, value in t.material.items():
        if np.shape(value) != (trials,):
            raise ValueError(f"key 'material_{name}' must have shape ({trials},), got {np.shape(value)}")
    try:
        json.loads(t.metadata)
    except json.JSONDecodeError as e:
        raise ValueError(f"key 'metadata' must be a JSON string ({e})") from None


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


def validation_masks(train_masks: np.ndarray, fraction: float) -> np.ndarray:
    """:func:`validation_split` of every point's training mask ``(P, trials)``, point ``i``
    seeded by ``10_000 + i``: the early-stopping trials of a sweep's points."""
    return np.stack([validation_split(m, fraction, 10_000 + i) for i, m in enumerate(train_masks)])


def dynamics_dataset(trials: Trials):
    """The learner's view of ``trials``: premise, signal and target per sample, by trial.

    Returns ``z: (trials, T-1, 3n)``, ``u: (trials, T-1, 3n+1)`` (see
    :func:`fuzzyjax.dynamics_inputs`) and ``y: (trials, T-1, m)`` the measured force at ``k``.
    """
    import jax

    from .polynomial import dynamics_inputs

    z, u = jax.vmap(lambda x, v: dynamics_inputs(x, v, trials.dt))(trials.x, trials.v)
    return np.asarray(z), np.asarray(u), np.asarray(trials.force[:, :-1])


def load_or_simulate(path: str | Path, simulate_config: str | Path, seed: int) -> Trials:
    """Trials from ``path``; if it does not exist, simulate them from the pressing config
    ``simulate_config`` with ``seed`` and save them there first."""
    path = Path(path)
    if path.exists():
        return Trials.load(path)
    from .sim import load_pressing_config, simulate

    config = load_pressing_config(simulate_config)
    trials = simulate(config, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    trials.save(path)
    return trials


def corrupt_forces(y: np.ndarray, seed: int, noise_std: float, outlier_fraction: float,
                   outlier_scale: float) -> np.ndarray:
    """A copy of ``y: (..., m)`` with extra white noise (``noise_std``) and a fraction of samples
    replaced by gross outliers: every axis of an outlier sample gets an offset uniform in
    ``±outlier_scale``. For the robustness study (training targets only)."""
    rng = np.random.default_rng(seed)
    out = y + noise_std * rng.standard_normal(y.shape)
    hit = rng.uniform(size=y.shape[:-1]) < outlier_fraction
    out[hit] += rng.uniform(-outlier_scale, outlier_scale, (hit.sum(), y.shape[-1]))
    return out.astype(y.dtype)
