"""MuJoCo MJX simulators that generate the experiments' data: ``pressing`` and ``peg_transfer``."""

from fuzzyjax.sim.pressing import PressingConfig, Trials, simulate

__all__ = ["PressingConfig", "Trials", "simulate"]
