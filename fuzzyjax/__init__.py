"""fuzzyjax: differentiable interval type-2 polynomial fuzzy models (IT2 PFMBL) in JAX.

The public API: ``fit(z, y, u, key=0)`` (clustering, robust LS, fine-tuning; with
``config=FitConfig(select=SelectConfig())`` and ``groups`` it first chooses the settings by grouped
cross-validation), ``predict`` ``(N, m)`` and ``predict_interval`` (the Karnik–Mendel band),
``dynamics_inputs(x, v, dt)`` (the paper's premise and signal vectors), ``save_model`` / ``load_model``,
``simulate`` (the MJX pressing data set) and ``fit_rules``, the jit- and vmap-able core of ``fit`` for
many fits at once. The library logs through ``logging.getLogger("fuzzyjax")`` (progress at INFO) and
prints nothing itself.
"""

import logging
from importlib.metadata import PackageNotFoundError, version

from fuzzyjax.config import ClusteringConfig, FinetuneConfig, FitConfig, LstsqConfig, ModelConfig, SelectConfig
from fuzzyjax.fit import FitInfo, fit, fit_rules, initial_centres
from fuzzyjax.model import Params, predict, predict_interval
from fuzzyjax.polynomial import dynamics_inputs
from fuzzyjax.schema import ConfigError, load_config

try:
    __version__ = version("fuzzyjax")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

logging.getLogger("fuzzyjax").addHandler(logging.NullHandler())

# loaded when first used: fitting needs neither MuJoCo nor orbax
_LAZY = {
    "PressingConfig": "fuzzyjax.sim",
    "Trials": "fuzzyjax.sim",
    "simulate": "fuzzyjax.sim",
    "save_model": "fuzzyjax.checkpoint",
    "load_model": "fuzzyjax.checkpoint",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'fuzzyjax' has no attribute {name!r}")


__all__ = [
    "ClusteringConfig",
    "ConfigError",
    "FinetuneConfig",
    "FitConfig",
    "FitInfo",
    "LstsqConfig",
    "ModelConfig",
    "Params",
    "PressingConfig",
    "SelectConfig",
    "Trials",
    "__version__",
    "dynamics_inputs",
    "fit",
    "fit_rules",
    "initial_centres",
    "load_config",
    "load_model",
    "predict",
    "predict_interval",
    "save_model",
    "simulate",
]
