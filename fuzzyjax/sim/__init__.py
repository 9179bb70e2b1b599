"""MuJoCo MJX simulators that generate the training data."""

from fuzzyjax.sim.config import PressingConfig, load_pressing_config
from fuzzyjax.sim.pressing import simulate

__all__ = ["PressingConfig", "load_pressing_config", "simulate"]
