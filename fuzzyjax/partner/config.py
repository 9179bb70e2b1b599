"""Configuration of the shared-control experiment (``configs/partner.yaml``)."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from fuzzyjax.config import FitConfig
from fuzzyjax.schema import Config, check
from fuzzyjax.sim.peg_transfer import SceneConfig
from fuzzyjax.sim.peg_transfer.operators import StyleConfig
from fuzzyjax.sim.peg_transfer.tracker import TrackerConfig

PARTNER_MODELS = ("it2pfmbl", "pfmb", "ts")
OPERATORS = ("a", "b", "c", "d")
_STYLE_FIELDS = (
    "speed",
    "curvature",
    "hesitation_prob",
    "hesitation_max",
    "tremor",
    "reaction",
    "grip_time",
    "aim",
    "handover_drift",
    "handover_patience",
)


def _style(*values: float, **others: float) -> StyleConfig:
    return StyleConfig(**dict(zip(_STYLE_FIELDS, values, strict=True)), **others)


@dataclasses.dataclass(frozen=True)
class OperatorsConfig(Config):
    """Demonstrators A and B (both hands), the validation operator D and the test operator C.

    D and C lie outside the demonstrators' styles: faster, with more tremor and aiming error, a
    hand that drifts while it waits at the hand-over, and (C) one that lets go when the partner
    is slow to take the block."""

    section: ClassVar[str] = "operators"

    # speed [m/s], curvature, hesitation_prob, hesitation_max [s], tremor [m], reaction [s], grip_time [s],
    # aim [m], handover_drift [m/s], handover_patience [s]
    a: StyleConfig = _style(0.04, 0.15, 0.2, 0.6, 1e-4, 0.5, 0.5, 1e-3, 0.0, 0.0)
    b: StyleConfig = _style(0.03, -0.1, 0.1, 0.4, 6e-5, 0.7, 0.7, 7e-4, 0.0, 0.0)
    d: StyleConfig = _style(0.055, 0.3, 0.3, 0.8, 3e-4, 0.4, 0.45, 1.5e-3, 0.002, 0.0, tremor_freq=11.0)
    c: StyleConfig = _style(0.065, -0.25, 0.35, 1.0, 5e-4, 0.3, 0.35, 2e-3, 0.003, 6.0, tremor_freq=10.0)

    def style(self, name: str) -> StyleConfig:
        """The style of operator ``name`` (one of :data:`OPERATORS`)."""
        return getattr(self, name)


@dataclasses.dataclass(frozen=True)
class TuningConfig(Config):
    """Candidates chosen per seed and model by the closed loop with the validation operator D:
    the candidate with the highest share of D's episodes completed within ``time_limit_s``, ties
    broken by the lower mean effective time. Empty lists: the settings as they are."""

    section: ClassVar[str] = "tuning"

    n_rules: tuple[int, ...] = ()  # candidates for fit.clustering.n_rules
    grip_bands: tuple[tuple[float, float], ...] = ()  # candidates for (grip_close_below, grip_open_above)

    def validate(self) -> None:
        check(all(n >= 1 for n in self.n_rules), "n_rules", f"must all be >= 1, got {list(self.n_rules)}")
        for i, (lo, hi) in enumerate(self.grip_bands):
            check(lo < hi, f"grip_bands[{i}]", f"need close_below < open_above, got {[lo, hi]}")


@dataclasses.dataclass(frozen=True)
class PartnerConfig(Config):
    """The whole experiment (``configs/partner.yaml``)."""

    scene: SceneConfig = SceneConfig()
    operators: OperatorsConfig = OperatorsConfig()
    # (left hand's operator, right hand's) of the human–human demonstrations: each operator works
    # with a different partner, as in the paper
    demo_pairs: tuple[tuple[str, str], ...] = (("a", "b"), ("b", "a"))
    demos_per_operator: int = 60  # demonstrations per pair of demo_pairs
    holdout_fraction: float = 0.2  # demonstrations kept out of the fit (trajectory error)
    episodes: int = 100  # closed-loop test episodes with operator C, per seed
    validation_episodes: int = 50  # closed-loop episodes with the validation operator D, per seed
    chunk_size: int = 100  # episodes per compiled call
    time_limit_s: float = 27.0  # an episode completed within this counts as within the limit (the paper's 27 s)
    max_speed: float = 0.08  # the partner robot's speed limit [m/s]
    smooth_s: float = 0.2  # moving-average window of the demonstrated velocities [s]
    grip_lookahead_s: float = 0.3  # h_ga learns the opening commanded this much later [s]
    grip_close_below: float = 0.4  # the partner closes its jaws when h_ga predicts less [rad]
    grip_open_above: float = 0.7  # and opens them again only when it predicts more [rad]
    perception: TrackerConfig = TrackerConfig()
    models: tuple[str, ...] = PARTNER_MODELS  # the partner's models: IT2 first, then baselines
    fit: FitConfig = FitConfig()
    tuning: TuningConfig = TuningConfig()
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)  # one fresh draw of demonstrations and episodes each
    record_episodes: int = 3  # episodes of the first seed written to the Rerun recording
    output: str = "results/partner"

    def validate(self) -> None:
        c = self.scene
        checks = [
            (self.demos_per_operator >= 2, "demos_per_operator", "must be >= 2"),
            (0 < self.holdout_fraction < 1, "holdout_fraction", "must be in (0, 1)"),
            (self.episodes >= 1, "episodes", "must be >= 1"),
            (self.validation_episodes >= 1, "validation_episodes", "must be >= 1"),
            (self.chunk_size >= 1, "chunk_size", "must be >= 1"),
            (self.time_limit_s > 0, "time_limit_s", "must be > 0"),
            (self.max_speed > 0, "max_speed", "must be > 0"),
            (self.smooth_s >= 0, "smooth_s", "must be >= 0"),
            (self.grip_lookahead_s >= 0, "grip_lookahead_s", "must be >= 0"),
            (
                c.theta_closed < self.grip_close_below < self.grip_open_above < c.theta_open,
                "grip_close_below",
                f"need scene.theta_closed < grip_close_below < grip_open_above < scene.theta_open "
                f"({c.theta_closed}, {self.grip_open_above}, {c.theta_open})",
            ),
            (
                len(self.demo_pairs) >= 1 and all(o in OPERATORS for pair in self.demo_pairs for o in pair),
                "demo_pairs",
                f"must be a non-empty list of [left, right] operators from {OPERATORS}",
            ),
            (
                len(self.models) >= 1 and all(m in PARTNER_MODELS for m in self.models),
                "models",
                f"must be a non-empty list from {PARTNER_MODELS}",
            ),
            (
                len(self.seeds) >= 1 and len(set(self.seeds)) == len(self.seeds),
                "seeds",
                "must be a non-empty list without repeats",
            ),
            (self.record_episodes >= 0, "record_episodes", "must be >= 0"),
        ]
        for ok, name, msg in checks:
            check(ok, name, f"{msg}, got {getattr(self, name)!r}")
        steps = self.perception.latency / c.control_dt
        check(
            abs(steps - round(steps)) < 1e-6,
            "perception.latency",
            f"must be a whole number of control steps (scene.control_dt {c.control_dt} s), "
            f"got {self.perception.latency}",
        )
        for i, (lo, hi) in enumerate(self.tuning.grip_bands):
            check(
                c.theta_closed < lo < hi < c.theta_open,
                f"tuning.grip_bands[{i}]",
                f"need scene.theta_closed < close_below < open_above < scene.theta_open, got {[lo, hi]}",
            )

    @property
    def grip_band(self) -> tuple[float, float]:
        """``(grip_close_below, grip_open_above)``."""
        return self.grip_close_below, self.grip_open_above
