"""Configuration of the shared-control experiment (``configs/partner.yaml``)."""

from __future__ import annotations

import dataclasses

from fuzzyjax.config import FitConfig
from fuzzyjax.schema import Config, check
from fuzzyjax.sim.peg_transfer import SceneConfig
from fuzzyjax.sim.peg_transfer.operators import StyleConfig

PARTNER_MODELS = ("it2pfmbl", "pfmb", "ts")
_STYLE_FIELDS = ("speed", "curvature", "hesitation_prob", "hesitation_max", "tremor", "reaction", "grip_time", "aim")


def _style(*values: float, **others: float) -> StyleConfig:
    return StyleConfig(**dict(zip(_STYLE_FIELDS, values, strict=True)), **others)


@dataclasses.dataclass(frozen=True)
class OperatorsConfig(Config):
    """Demonstrators A and B (both hands) and the unseen test operator C."""

    # speed [m/s], curvature, hesitation_prob, hesitation_max [s], tremor [m], reaction [s], grip_time [s], aim [m]
    a: StyleConfig = _style(0.04, 0.15, 0.2, 0.6, 1e-4, 0.5, 0.5, 1e-3)
    b: StyleConfig = _style(0.03, -0.1, 0.1, 0.4, 6e-5, 0.7, 0.7, 7e-4)
    c: StyleConfig = _style(0.05, 0.25, 0.35, 1.0, 1.5e-4, 0.35, 0.4, 1.5e-3, tremor_freq=10.0)


@dataclasses.dataclass(frozen=True)
class PartnerConfig(Config):
    """The whole experiment (``configs/partner.yaml``)."""

    scene: SceneConfig = SceneConfig()
    operators: OperatorsConfig = OperatorsConfig()
    demos_per_operator: int = 60  # human–human demonstrations each by A and B
    holdout_fraction: float = 0.2  # demonstrations kept out of the fit (trajectory error)
    episodes: int = 100  # closed-loop test episodes with operator C
    chunk_size: int = 100  # episodes per compiled call
    max_speed: float = 0.08  # the partner robot's speed limit [m/s]
    smooth_s: float = 0.2  # moving-average window of the demonstrated velocities [s]
    grip_lookahead_s: float = 0.3  # h_ga learns the opening commanded this much later [s]
    models: tuple[str, ...] = PARTNER_MODELS  # the partner's models: IT2 first, then baselines
    fit: FitConfig = FitConfig()
    seed: int = 0
    record_episodes: int = 3  # episodes written to the Rerun recording
    output: str = "results/partner"

    def validate(self) -> None:
        checks = [
            (self.demos_per_operator >= 2, "demos_per_operator", "must be >= 2"),
            (0 < self.holdout_fraction < 1, "holdout_fraction", "must be in (0, 1)"),
            (self.episodes >= 1, "episodes", "must be >= 1"),
            (self.chunk_size >= 1, "chunk_size", "must be >= 1"),
            (self.max_speed > 0, "max_speed", "must be > 0"),
            (self.smooth_s >= 0, "smooth_s", "must be >= 0"),
            (self.grip_lookahead_s >= 0, "grip_lookahead_s", "must be >= 0"),
            (
                len(self.models) >= 1 and all(m in PARTNER_MODELS for m in self.models),
                "models",
                f"must be a non-empty list from {PARTNER_MODELS}",
            ),
            (self.record_episodes >= 0, "record_episodes", "must be >= 0"),
        ]
        for ok, name, msg in checks:
            check(ok, name, f"{msg}, got {getattr(self, name)!r}")
