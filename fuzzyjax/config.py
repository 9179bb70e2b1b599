"""Validated configuration objects for fitting (frozen dataclasses, hashable: usable as static
arguments of ``jax.jit``), and a strict loader from nested dicts / YAML.

Dataclasses rather than a validation library: the configs are small, must be hashable for jit,
and the errors we want (the key path and the allowed values) take a few lines here.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from pathlib import Path
from typing import Any, Literal

from .lstsq import LS_MODES
from .membership import MEMBERSHIPS
from .model import TYPE_REDUCTIONS
from .polynomial import MAX_DEGREE

OPTIMIZERS = ("adam", "adamw", "sgd")
METHODS = ("hybrid", "lm", "gradient")
LOSSES = ("mse", "huber")
PARAM_GROUPS = ("centres", "spreads", "consequents", "type_reduction")
MODEL_NAMES = ("lkv", "ts", "pfmb", "it2pfmbl", "it2pfmbl_ls")  # see fuzzyjax.baselines


def _check(cond: bool, path: str, msg: str) -> None:
    if not cond:
        raise ValueError(f"{path}: {msg}")


@dataclasses.dataclass(frozen=True)
class ClusteringConfig:
    """Rule structure. ``n_rules=None``: subtractive clustering (Chiu 1994) chooses the count."""

    n_rules: int | None = None
    radius: float = 0.3  # subtractive cluster radius, in the unit hypercube of the data
    squash: float = 1.25
    accept_ratio: float = 0.5
    reject_ratio: float = 0.15
    max_rules: int = 12
    fcm_m: float = 2.0
    fcm_tol: float = 1e-4
    fcm_max_iter: int = 100
    spread_scale: float = 1.0  # Gaussian width = spread_scale * FCM membership-weighted std
    uncertainty: float = 0.2  # IT2 footprint: relative std increment / mean shift

    def validate(self, path: str = "clustering") -> None:
        _check(self.n_rules is None or 1 <= self.n_rules <= 256, f"{path}.n_rules",
               f"must be null or in 1..256, got {self.n_rules}")
        _check(0 < self.radius <= 2, f"{path}.radius", f"must be in (0, 2], got {self.radius}")
        _check(self.squash > 0, f"{path}.squash", f"must be > 0, got {self.squash}")
        _check(0 < self.reject_ratio <= self.accept_ratio <= 1, f"{path}.accept_ratio",
               f"need 0 < reject_ratio <= accept_ratio <= 1, got {self.reject_ratio}, {self.accept_ratio}")
        _check(1 <= self.max_rules <= 256, f"{path}.max_rules", f"must be in 1..256, got {self.max_rules}")
        _check(self.fcm_m > 1, f"{path}.fcm_m", f"must be > 1, got {self.fcm_m}")
        _check(self.fcm_tol > 0, f"{path}.fcm_tol", f"must be > 0, got {self.fcm_tol}")
        _check(self.fcm_max_iter >= 1, f"{path}.fcm_max_iter", f"must be >= 1, got {self.fcm_max_iter}")
        _check(self.spread_scale > 0, f"{path}.spread_scale", f"must be > 0, got {self.spread_scale}")
        _check(0 <= self.uncertainty < 1, f"{path}.uncertainty", f"must be in [0, 1), got {self.uncertainty}")


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    membership: str = "gauss_std"
    degree: int = 1
    type_reduction: str = "b_weighted"
    b_per_output: bool = False

    def validate(self, path: str = "model") -> None:
        _check(self.membership in MEMBERSHIPS, f"{path}.membership",
               f"must be one of {MEMBERSHIPS}, got {self.membership!r}")
        _check(0 <= self.degree <= MAX_DEGREE, f"{path}.degree",
               f"must be in 0..{MAX_DEGREE}, got {self.degree}")
        _check(self.type_reduction in TYPE_REDUCTIONS, f"{path}.type_reduction",
               f"must be one of {TYPE_REDUCTIONS}, got {self.type_reduction!r}")


@dataclasses.dataclass(frozen=True)
class LstsqConfig:
    """Consequent least squares: ``mode`` ``"global"`` (all rules jointly: the exact optimum the
    hybrid method needs) or ``"local"`` (each rule alone, the paper's robust per-rule fit)."""

    mode: str = "global"
    ridge: float = 1e-7  # penalty ridge * sum(w) * |theta|^2 on standardised coefficients
    degree_penalty: float = 0.0  # extra ridge per degree of a non-constant monomial: shrinks toward T-S
    huber_delta: float | None = None  # Huber IRLS in units of the MAD residual scale; 1.345: 95 % efficiency
    irls_iters: int = 3

    def validate(self, path: str = "lstsq") -> None:
        _check(self.mode in LS_MODES, f"{path}.mode", f"must be one of {LS_MODES}, got {self.mode!r}")
        _check(math.isfinite(self.ridge) and self.ridge > 0, f"{path}.ridge",
               f"must be finite and > 0 (it keeps the systems solvable), got {self.ridge}")
        _check(math.isfinite(self.degree_penalty) and self.degree_penalty >= 0, f"{path}.degree_penalty",
               f"must be finite and >= 0, got {self.degree_penalty}")
        _check(self.huber_delta is None or self.huber_delta > 0, f"{path}.huber_delta",
               f"must be null or > 0, got {self.huber_delta}")
        _check(0 <= self.irls_iters <= 50, f"{path}.irls_iters", f"must be in 0..50, got {self.irls_iters}")


@dataclasses.dataclass(frozen=True)
class FinetuneConfig:
    """Training after the LS initialisation (``epochs=0`` switches it off).

    ``method="hybrid"``: every step re-solves the consequents by the LS of ``lstsq`` and moves
    the premise parameters (centres, spreads, footprint, ``b``) along the gradient of the loss at
    that optimum (variable projection, ANFIS's hybrid rule); full batch only. ``"lm"``: the same
    projection, with the premise moved by Levenberg–Marquardt steps (optimistix; one step per
    epoch, a Jacobian of all residuals each, so for small problems; loss ``mse`` only; the
    ``optimizer`` and ``learning_rate`` are unused). ``"gradient"``: the optimiser moves every
    parameter, in full or minibatches.
    """

    method: str = "hybrid"
    epochs: int = 1000
    learning_rate: float = 1e-2
    optimizer: str = "adam"
    loss: str = "mse"
    huber_delta: float = 1.0  # in units of the output scale, for loss="huber"
    batch_size: int | None = None  # None: full batch; else minibatches drawn by sample weight
    steps_per_epoch: int | None = None  # minibatch steps per epoch; None: ceil(N / batch_size)
    val_fraction: float = 0.2  # validation split (of the groups, if given) when no val_weights are given
    patience: int = 100
    weight_decay: float = 1e-4  # decoupled decay of the consequents, optimizer "adamw" only
    freeze: tuple[str, ...] = ()

    def validate(self, path: str = "finetune") -> None:
        _check(self.method in METHODS, f"{path}.method", f"must be one of {METHODS}, got {self.method!r}")
        _check(self.epochs >= 0, f"{path}.epochs", f"must be >= 0, got {self.epochs}")
        _check(math.isfinite(self.learning_rate) and self.learning_rate > 0, f"{path}.learning_rate",
               f"must be finite and > 0, got {self.learning_rate}")
        _check(self.method == "gradient" or self.batch_size is None, f"{path}.batch_size",
               f"must be null for method {self.method!r} (the LS solve uses the full batch), got {self.batch_size}")
        _check(self.method != "lm" or self.loss == "mse", f"{path}.loss",
               f"must be 'mse' for method 'lm' (a least-squares solver), got {self.loss!r}")
        _check(math.isfinite(self.weight_decay) and self.weight_decay >= 0, f"{path}.weight_decay",
               f"must be finite and >= 0, got {self.weight_decay}")
        _check(self.optimizer in OPTIMIZERS, f"{path}.optimizer",
               f"must be one of {OPTIMIZERS}, got {self.optimizer!r}")
        _check(self.loss in LOSSES, f"{path}.loss", f"must be one of {LOSSES}, got {self.loss!r}")
        _check(self.huber_delta > 0, f"{path}.huber_delta", f"must be > 0, got {self.huber_delta}")
        _check(self.batch_size is None or self.batch_size >= 1, f"{path}.batch_size",
               f"must be null or >= 1, got {self.batch_size}")
        _check(self.steps_per_epoch is None or (self.batch_size is not None and self.steps_per_epoch >= 1),
               f"{path}.steps_per_epoch", f"must be null, or >= 1 together with batch_size, got {self.steps_per_epoch}")
        _check(0 <= self.val_fraction < 1, f"{path}.val_fraction", f"must be in [0, 1), got {self.val_fraction}")
        _check(self.patience >= 1, f"{path}.patience", f"must be >= 1, got {self.patience}")
        for g in self.freeze:
            _check(g in PARAM_GROUPS, f"{path}.freeze", f"unknown group {g!r}; allowed: {PARAM_GROUPS}")
        _check(self.method != "lm" or not {"centres", "spreads", "type_reduction"} <= set(self.freeze),
               f"{path}.freeze", "method 'lm' moves the premise: leave centres, spreads or type_reduction unfrozen")


@dataclasses.dataclass(frozen=True)
class SelectConfig:
    """Grouped K-fold cross-validation over candidate settings (:mod:`fuzzyjax.select`).

    Structures (membership x degree x rule count) run one after another; for each, every
    strength (ridge x degree penalty) and every fold is one vmapped computation, and every
    training length of ``epochs`` (capped at ``finetune.epochs``) is read off the same fits at
    that epoch. An empty ``memberships`` keeps the fit's membership; an empty ``n_rules`` takes
    the rule count from subtractive clustering with each of ``radii``. No new structure starts
    after ``max_seconds`` (the ones left are reported as skipped).
    """

    folds: int = 5
    memberships: tuple[str, ...] = ()
    degrees: tuple[int, ...] = (1,)
    radii: tuple[float, ...] = (0.3, 0.5, 1.0)
    n_rules: tuple[int, ...] = ()
    ridges: tuple[float, ...] = (1e-7, 1e-5, 1e-3, 1e-1)
    degree_penalties: tuple[float, ...] = (0.0,)
    epochs: tuple[int, ...] = (100, 300, 1000)
    max_seconds: float = 600.0

    def validate(self, path: str = "select") -> None:
        _check(2 <= self.folds <= 100, f"{path}.folds", f"must be in 2..100, got {self.folds}")
        for m in self.memberships:
            _check(m in MEMBERSHIPS, f"{path}.memberships", f"must be in {MEMBERSHIPS}, got {m!r}")
        _check(len(self.degrees) > 0, f"{path}.degrees", "must not be empty")
        for d in self.degrees:
            _check(0 <= d <= MAX_DEGREE, f"{path}.degrees", f"each must be in 0..{MAX_DEGREE}, got {d}")
        _check(len(self.radii) > 0 or len(self.n_rules) > 0, f"{path}.radii", "radii or n_rules must be given")
        for r in self.radii:
            _check(0 < r <= 2, f"{path}.radii", f"each must be in (0, 2], got {r}")
        for n in self.n_rules:
            _check(1 <= n <= 256, f"{path}.n_rules", f"each must be in 1..256, got {n}")
        for name in ("ridges", "degree_penalties"):
            values = getattr(self, name)
            _check(len(values) > 0, f"{path}.{name}", "must not be empty")
            for v in values:
                _check(math.isfinite(v) and v >= 0 and (v > 0 or name != "ridges"), f"{path}.{name}",
                       f"each must be finite and {'> 0' if name == 'ridges' else '>= 0'}, got {v}")
        _check(len(self.epochs) > 0, f"{path}.epochs", "must not be empty")
        for e in self.epochs:
            _check(e >= 0, f"{path}.epochs", f"each must be >= 0, got {e}")
        _check(math.isfinite(self.max_seconds) and self.max_seconds > 0, f"{path}.max_seconds",
               f"must be finite and > 0, got {self.max_seconds}")


@dataclasses.dataclass(frozen=True)
class FitConfig:
    """Everything :func:`fuzzyjax.fit` needs. The defaults are tuned on smooth regression and
    system-identification problems (see README, "Defaults"). ``select``: choose the model's
    settings by grouped cross-validation first (``None``: fit these settings as they are)."""

    clustering: ClusteringConfig = ClusteringConfig()
    model: ModelConfig = ModelConfig()
    lstsq: LstsqConfig = LstsqConfig()
    finetune: FinetuneConfig = FinetuneConfig()
    select: SelectConfig | None = None

    def validate(self, path: str = "") -> "FitConfig":
        prefix = f"{path}." if path else ""
        for f in dataclasses.fields(self):
            part = getattr(self, f.name)
            if part is not None:
                part.validate(prefix + f.name)
        return self


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """Where the trials come from: ``path`` if it exists, else simulated from ``simulate``
    (a pressing config) with ``seed`` and saved to ``path``."""

    path: str = "data/pressing.npz"
    simulate: str = "configs/pressing.yaml"
    seed: int = 0

    def validate(self, path: str = "data") -> None:
        _check(bool(self.path), f"{path}.path", "must not be empty")


def _check_models(models, batch_size, path: str) -> None:
    prefix = f"{path}." if path else ""
    _check(len(models) > 0, f"{prefix}models", "must not be empty")
    for m in models:
        _check(m in MODEL_NAMES, f"{prefix}models", f"unknown model {m!r}; allowed: {MODEL_NAMES}")
    check_size(batch_size, f"{prefix}batch_size")


def check_size(value, path: str, allow_none: bool = False) -> None:
    """A sweep's batch size (or prediction chunk): ``"auto"`` (from the memory model,
    :mod:`fuzzyjax.memory`) or an integer >= 1 (``None`` too where ``allow_none``)."""
    ok = value == "auto" or (isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= 1)
    none = ", None" if allow_none else ""
    _check(ok or (allow_none and value is None), path, f"must be 'auto'{none} or an integer >= 1, got {value!r}")


def _check_devices(devices, path: str) -> None:
    # only >= 1 here: the visible device count is checked when the sweep runs
    # (fuzzyjax.sweep.point_mesh), since asking JAX at load time would start its backend
    # before a multi-host job could call jax.distributed.initialize()
    _check(devices is None or devices >= 1, path, f"must be null (all visible devices) or >= 1, got {devices}")


@dataclasses.dataclass(frozen=True)
class ForceSelectConfig:
    """Per-point selection of the force protocols (:mod:`fuzzyjax.protocol_select`): ``folds``
    grouped by trial inside each point's training trials, over ``degrees`` (polynomial models
    only) x ``ridges``; ``val_trials`` of a fit's training trials stop it early."""

    folds: int = 3
    degrees: tuple[int, ...] = (0, 1)
    ridges: tuple[float, ...] = (1e-3, 1e-1)
    val_trials: float = 0.2

    def validate(self, path: str = "select") -> None:
        _check(2 <= self.folds <= 20, f"{path}.folds", f"must be in 2..20, got {self.folds}")
        _check(len(self.degrees) > 0 and all(0 <= d <= MAX_DEGREE for d in self.degrees), f"{path}.degrees",
               f"must be a non-empty list of degrees in 0..{MAX_DEGREE}, got {list(self.degrees)}")
        _check(len(self.ridges) > 0 and all(math.isfinite(r) and r > 0 for r in self.ridges), f"{path}.ridges",
               f"must be a non-empty list of finite values > 0, got {list(self.ridges)}")
        _check(0 <= self.val_trials < 1, f"{path}.val_trials", f"must be in [0, 1), got {self.val_trials}")


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """The few-shot sweep: every fraction x seed x model (see ``experiments/fewshot.py``)."""

    fractions: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 0.9)
    seeds: int = 10
    models: tuple[str, ...] = ("lkv", "ts", "pfmb", "it2pfmbl")
    # sweep points vmapped at once per device (the memory bound); "auto": the most that fit in
    # the device's free memory by the memory model (fuzzyjax.memory)
    batch_size: int | Literal["auto"] = "auto"
    devices: int | None = None  # devices the points are split over; None: all visible, 1: no sharding
    val_trials: float = 0.0  # fraction of training trials held out for early stopping; 0: sample split
    select: ForceSelectConfig | None = None  # per-point grouped CV of the settings (then val_trials is select's)
    output: str = "results/fewshot"

    def validate(self, path: str = "sweep") -> None:
        _check(len(self.fractions) > 0, f"{path}.fractions", "must not be empty")
        for f in self.fractions:
            _check(0 < f < 1, f"{path}.fractions", f"each must be in (0, 1), got {f}")
        _check(self.seeds >= 1, f"{path}.seeds", f"must be >= 1, got {self.seeds}")
        _check(0 <= self.val_trials < 1, f"{path}.val_trials", f"must be in [0, 1), got {self.val_trials}")
        _check_models(self.models, self.batch_size, path)
        _check_devices(self.devices, f"{path}.devices")
        if self.select is not None:
            self.select.validate(f"{path}.select")


@dataclasses.dataclass(frozen=True)
class RobustnessConfig:
    """Corruption of the *training* forces for the robustness column of the comparison."""

    noise_std: float = 0.5  # [N] extra white noise
    outlier_fraction: float = 0.05
    outlier_scale: float = 10.0  # [N] outliers are uniform in +-outlier_scale

    def validate(self, path: str = "robustness") -> None:
        _check(self.noise_std >= 0, f"{path}.noise_std", f"must be >= 0, got {self.noise_std}")
        _check(0 <= self.outlier_fraction < 1, f"{path}.outlier_fraction",
               f"must be in [0, 1), got {self.outlier_fraction}")
        _check(self.outlier_scale >= 0, f"{path}.outlier_scale", f"must be >= 0, got {self.outlier_scale}")


@dataclasses.dataclass(frozen=True)
class FewshotConfig:
    data: DataConfig = DataConfig()
    sweep: SweepConfig = SweepConfig()
    fit: FitConfig = FitConfig()

    def validate(self, path: str = "") -> "FewshotConfig":
        for f in dataclasses.fields(self):
            getattr(self, f.name).validate(f.name)
        _check(self.fit.clustering.n_rules is not None, "fit.clustering.n_rules",
               "a sweep needs a fixed rule count")
        return self


@dataclasses.dataclass(frozen=True)
class CompareConfig:
    data: DataConfig = DataConfig()
    fraction: float = 0.1
    seeds: int = 10
    models: tuple[str, ...] = ("lkv", "ts", "pfmb", "it2pfmbl_ls", "it2pfmbl")
    batch_size: int | Literal["auto"] = "auto"  # as SweepConfig.batch_size
    devices: int | None = None  # as SweepConfig.devices
    robustness: RobustnessConfig = RobustnessConfig()
    select: ForceSelectConfig | None = None  # per-point grouped CV of the settings
    output: str = "results/compare"
    fit: FitConfig = FitConfig()

    def validate(self, path: str = "") -> "CompareConfig":
        _check(0 < self.fraction < 1, "fraction", f"must be in (0, 1), got {self.fraction}")
        _check(self.seeds >= 1, "seeds", f"must be >= 1, got {self.seeds}")
        _check_models(self.models, self.batch_size, "")
        _check_devices(self.devices, "devices")
        for name in ("data", "robustness", "fit", "select"):
            if getattr(self, name) is not None:
                getattr(self, name).validate(name)
        _check(self.fit.clustering.n_rules is not None, "fit.clustering.n_rules",
               "a sweep needs a fixed rule count")
        return self


def _convert(tp: Any, value: Any, path: str) -> Any:
    """Check/convert one YAML value against a dataclass field type, naming ``path`` on error."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None:
            _check(type(None) in args, path, "must not be null")
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _convert(inner[0], value, path)
        for alt in inner:  # the first alternative that accepts the value (int | "auto")
            try:
                return _convert(alt, value, path)
            except ValueError:
                pass
        names = [" or ".join(map(repr, typing.get_args(a))) if typing.get_origin(a) is typing.Literal else a.__name__
                 for a in inner]
        _check(False, path, f"must be {' or '.join(names)}, got {value!r}")
    if origin is typing.Literal:
        _check(value in typing.get_args(tp), path, f"must be one of {list(typing.get_args(tp))}, got {value!r}")
        return value
    if origin is tuple:
        _check(isinstance(value, (list, tuple)), path, f"must be a list, got {type(value).__name__}")
        (item,) = {a for a in typing.get_args(tp) if a is not Ellipsis}
        return tuple(_convert(item, v, f"{path}[{i}]") for i, v in enumerate(value))
    if tp is float:
        _check(isinstance(value, (int, float)) and not isinstance(value, bool), path,
               f"must be a number, got {value!r}")
        return float(value)
    if tp is int or tp is bool or tp is str:
        ok = isinstance(value, tp) and (tp is bool or not isinstance(value, bool))
        _check(ok, path, f"must be {tp.__name__}, got {value!r}")
        return value
    raise TypeError(f"{path}: unsupported field type {tp!r}")


def from_dict(cls, data: Any, path: str = ""):
    """Build the dataclass ``cls`` from a nested dict, refusing unknown keys and wrong types.

    Every error is a ``ValueError`` whose message starts with the dotted key path.
    """
    where = path or "<root>"
    if data is None:
        data = {}
    _check(isinstance(data, dict), where, f"must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    _check(not unknown, where, f"unknown key(s) {unknown}; allowed: {sorted(names)}")
    kwargs = {k: _convert(hints[k], v, f"{path}.{k}" if path else k) for k, v in data.items()}
    obj = cls(**kwargs)
    if hasattr(obj, "validate"):
        obj.validate(path) if path else obj.validate()
    return obj


def to_dict(obj) -> dict:
    """Plain nested dict of a config dataclass (tuples as lists), for YAML/JSON output."""
    def plain(v):
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return [plain(x) for x in v] if isinstance(v, (tuple, list)) else v
    return plain(dataclasses.asdict(obj))


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``key.path=value`` overrides (values parsed as YAML) to a nested dict, in place."""
    import yaml

    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set {item!r}: expected key.path=value")
        node = data
        *parents, leaf = key.split(".")
        for i, part in enumerate(parents):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"--set {item!r}: {'.'.join(parents[:i + 1])} is not a mapping")
        node[leaf] = yaml.safe_load(raw)
    return data


def load_config(cls, path: str | Path, overrides: list[str] = ()):
    """Load YAML ``path``, apply ``overrides`` and validate into the dataclass ``cls``."""
    return from_dict(cls, apply_overrides(load_yaml(path), list(overrides)))


def load_yaml(path: str | Path) -> dict:
    """Read a YAML mapping; a missing file or a syntax error is a ``ValueError`` naming the file."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: config file not found")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"{p}: not valid YAML ({err})") from None
    return {} if data is None else data
