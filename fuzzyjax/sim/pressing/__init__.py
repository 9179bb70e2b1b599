"""The finger-pressing simulator: an H-Man-like robot pressing a silicone block (MJX)."""

from typing import TYPE_CHECKING

from fuzzyjax.sim.pressing.config import PressingConfig
from fuzzyjax.sim.pressing.contact import (
    Calibration,
    Material,
    build_model,
    calibrate,
    contact_solref,
    material_factor,
    static_force,
)
from fuzzyjax.sim.pressing.sensing import estimate_velocity, measure_kinematics, sensor_model
from fuzzyjax.sim.pressing.trials import Trials

if TYPE_CHECKING:  # served by __getattr__ below; imported here only so type checkers see them
    from fuzzyjax.sim.pressing.rollout import (
        Rollout,
        Simulator,
        Trajectory,
        auto_chunk_size,
        command,
        make_simulator,
        run_batched,
        sample_trials,
        simulate,
    )

# loaded when first used: MJX takes ~1 s to import, and reading trials files needs none of it
_ROLLOUT = (
    "Rollout",
    "Simulator",
    "Trajectory",
    "auto_chunk_size",
    "command",
    "make_simulator",
    "run_batched",
    "sample_trials",
    "simulate",
)


def __getattr__(name: str):
    if name not in _ROLLOUT:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    module = importlib.import_module("fuzzyjax.sim.pressing.rollout")
    globals().update({n: getattr(module, n) for n in _ROLLOUT})
    return globals()[name]


__all__ = [
    "Calibration",
    "Material",
    "PressingConfig",
    "Rollout",
    "Simulator",
    "Trajectory",
    "Trials",
    "auto_chunk_size",
    "build_model",
    "calibrate",
    "command",
    "contact_solref",
    "estimate_velocity",
    "make_simulator",
    "material_factor",
    "measure_kinematics",
    "run_batched",
    "sample_trials",
    "sensor_model",
    "simulate",
    "static_force",
]
