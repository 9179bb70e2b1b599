"""The finger-pressing simulator: an H-Man-like robot pressing a silicone block (MJX)."""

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
from fuzzyjax.sim.pressing.simulate import (
    Rollout,
    Simulator,
    Trajectory,
    command,
    make_simulator,
    run_batched,
    sample_trials,
    sensor_model,
    simulate,
)
from fuzzyjax.sim.pressing.trials import Trials

__all__ = [
    "Calibration",
    "Material",
    "PressingConfig",
    "Rollout",
    "Simulator",
    "Trajectory",
    "Trials",
    "build_model",
    "calibrate",
    "command",
    "contact_solref",
    "make_simulator",
    "material_factor",
    "run_batched",
    "sample_trials",
    "sensor_model",
    "simulate",
    "static_force",
]
