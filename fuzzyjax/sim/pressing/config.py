"""Validated configuration of the finger-pressing simulator (``configs/pressing*.yaml``).

Every quantity is in SI units (m, s, kg, N).  ``fuzzyjax.schema.load_config(PressingConfig,
source)`` turns a YAML file or a nested dict into a frozen ``PressingConfig``; it refuses unknown
keys, wrong types and out-of-range values with an error that names the key path, e.g.
``"material.damping: must be >= 0, got -1"``, and the cross-field conditions (depths inside the
block, stable time step, ...) are checked when the config is built, before anything is simulated.
Missing keys take the defaults below, which are the paper-size set.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Literal

from fuzzyjax.config import check_size
from fuzzyjax.schema import Config, ConfigError, bounded, check


@dataclasses.dataclass(frozen=True)
class TrialsConfig(Config):
    per_level: int = bounded(50, 1, doc="trials per depth level (3 levels)")
    duration: float = bounded(2.0, 0.5, 60.0, doc="length of one trial [s]")


@dataclasses.dataclass(frozen=True)
class PhysicsConfig(Config):
    dt: float = bounded(0.001, 0.0, 0.01, lo_open=True, doc="physics time step [s]")
    sample_dt: float = bounded(0.01, 0.0, 1.0, lo_open=True, doc="stored sample time ΔT [s]")
    solver_iterations: int = bounded(8, 1, 100, doc="Newton iterations per step")
    # trials per compiled call; "auto": as many as fit the device's free memory (fuzzyjax.sim.pressing.auto_chunk_size)
    chunk_size: int | Literal["auto"] = "auto"

    def validate(self) -> None:
        check_size(self.chunk_size, "chunk_size")


@dataclasses.dataclass(frozen=True)
class RobotConfig(Config):
    mass_x: float = bounded(2.0, 0.0, lo_open=True, doc="x carriage [kg]")
    mass_y: float = bounded(1.0, 0.0, lo_open=True, doc="y carriage [kg]")
    mass_z: float = bounded(0.5, 0.0, lo_open=True, doc="pressing stage [kg]")
    finger_mass: float = bounded(0.02, 0.0, lo_open=True, doc="finger below the F/T sensor [kg]")
    tip_radius: float = bounded(0.008, 0.0005, 0.05, doc="spherical tip radius [m]")
    sensor_offset: float = bounded(0.03, 0.0, 0.2, doc="F/T site height above the tip centre [m]")
    kp_xy: float = bounded(2.0e4, 0.0, lo_open=True, doc="planar servo stiffness [N/m]")
    kp_z: float = bounded(1.0e5, 0.0, lo_open=True, doc="pressing servo stiffness [N/m]")
    damping_ratio: float = bounded(0.7, 0.0, 5.0, doc="servo damping ratio (joint damping)")


@dataclasses.dataclass(frozen=True)
class BlockConfig(Config):
    size_x: float = bounded(0.12, 0.0, 1.0, lo_open=True, doc="block length along x [m]")
    size_y: float = bounded(0.08, 0.0, 1.0, lo_open=True, doc="block width along y [m]")
    thickness: float = bounded(0.02, 0.0, 0.5, lo_open=True, doc="block thickness [m]")
    scan_margin: float = bounded(0.01, 0.0, doc="keep the tip this far from the block edges [m]")


@dataclasses.dataclass(frozen=True)
class MaterialConfig(Config):
    force_ref: float = bounded(8.0, 0.0, lo_open=True, doc="static force at depth_ref [N]")
    depth_ref: float = bounded(0.003, 0.0, lo_open=True, doc="reference depth [m]")
    exponent: float = bounded(1.6, 1.0, 4.0, doc="stiffening exponent p: F ∝ depth^p")
    damping: float = bounded(200.0, 0.0, doc="viscous coefficient at depth_ref [N s/m]")
    # Silicone rubber is grippy (μ ≈ 0.6–1.5).  Below 0.6 the pyramidal soft contact with the
    # per-step solref rewrite chatters in a steady press.
    friction: float = bounded(1.0, 0.6, 2.0, doc="Coulomb friction coefficient")
    stiffness_spread: float = bounded(0.05, 0.0, 1.0, doc="per-trial log-normal σ of stiffness")
    damping_spread: float = bounded(0.1, 0.0, 1.0, doc="per-trial log-normal σ of damping")
    # Prony terms [(g_i, τ_i [s]), ...] of the elastic part's relaxation function
    # G(t) = 1 − Σ g_i + Σ g_i exp(−t/τ_i) (fuzzyjax.sim.pressing.relaxation); () is purely elastic.
    relaxation: tuple[tuple[float, float], ...] = ()

    def validate(self) -> None:
        for i, (g, tau) in enumerate(self.relaxation):
            check(0 < g < 1, f"relaxation[{i}]", f"g must be in (0, 1), got {g:g}")
            check(tau > 0, f"relaxation[{i}]", f"tau must be > 0 [s], got {tau:g}")
        total = sum(g for g, _ in self.relaxation)
        check(total < 1, "relaxation", f"the g must sum to < 1 (long-term fraction 1 − Σ g > 0), got {total:g}")


@dataclasses.dataclass(frozen=True)
class FieldConfig(Config):
    """Smooth stiffness field s(x, y) = 1 + amplitude · sin(kx x + φx) · cos(ky y + φy)."""

    amplitude: float = bounded(0.3, 0.0, 0.9, doc="relative stiffness variation")
    wavelength_x: float = bounded(0.10, 0.0, lo_open=True, doc="[m]")
    wavelength_y: float = bounded(0.12, 0.0, lo_open=True, doc="[m]")
    phase_x: float = bounded(0.3, doc="[rad]")
    phase_y: float = bounded(-0.4, doc="[rad]")


@dataclasses.dataclass(frozen=True)
class InclusionConfig(Config):
    """A stiff inclusion below the surface: felt where the tip is over it and deeper than ``depth``."""

    center: tuple[float, float] = (0.03, -0.01)
    radius: float = bounded(0.012, 0.0, doc="[m]")
    edge: float = bounded(0.002, 0.0, lo_open=True, doc="lateral blur of the rim [m]")
    depth: float = bounded(0.0025, 0.0, doc="depth at which it starts to be felt [m]")
    transition: float = bounded(0.0008, 0.0, lo_open=True, doc="depth blur [m]")
    gain: float = bounded(1.5, 0.0, 10.0, doc="extra relative stiffness when fully felt")


@dataclasses.dataclass(frozen=True)
class PressingTrajectoryConfig(Config):
    """Commanded trajectory: approach, press, scan while pressed (with a depth wobble), lift."""

    depths: tuple[float, float, float] = (0.0015, 0.003, 0.0045)
    depth_jitter: float = bounded(0.1, 0.0, 0.5, doc="relative uniform jitter of the depth")
    approach_height: float = bounded(0.003, 0.0, lo_open=True, doc="start/end height above surface [m]")
    press_time: tuple[float, float] = (0.3, 0.5)
    lift_time: tuple[float, float] = (0.3, 0.5)
    scan_speed: tuple[float, float] = (0.005, 0.04)
    weave_amplitude: tuple[float, float] = (0.0, 0.006)
    weave_frequency: tuple[float, float] = (0.5, 2.0)
    wobble_amplitude: tuple[float, float] = (0.0, 0.25)
    wobble_frequency: tuple[float, float] = (1.0, 3.0)


@dataclasses.dataclass(frozen=True)
class SensorConfig(Config):
    """The F/T reading; the defaults and their sources: :mod:`fuzzyjax.sim.pressing.sensing`."""

    section: ClassVar[str] = "sensor"
    noise_std: float = bounded(0.05, 0.0, doc="white noise per sample and axis [N]")
    bias_std: float = bounded(0.2, 0.0, doc="per-trial constant offset [N]")
    drift_std: float = bounded(0.01, 0.0, doc="per-trial linear drift [N/s]")


@dataclasses.dataclass(frozen=True)
class EncoderConfig(Config):
    """The measured tip kinematics; the model, the defaults and their sources:
    :mod:`fuzzyjax.sim.pressing.sensing`."""

    section: ClassVar[str] = "encoder"
    noise_std: float = bounded(5e-6, 0.0, doc="white position noise per sample and axis [m]")
    resolution: float = bounded(1e-5, 0.0, doc="position quantisation step, linear-equivalent [m] (0: none)")
    # "difference": backward difference of the measured position, low-passed at ``cutoff``;
    # "exact": the simulated velocity (ideal sensing).
    velocity: Literal["difference", "exact"] = "difference"
    cutoff: float | None = 30.0  # 1st-order Butterworth low-pass of the differenced velocity [Hz] (null or 0: none)

    def validate(self) -> None:
        if self.cutoff is not None:
            check(self.cutoff >= 0, "cutoff", f"must be null or >= 0, got {self.cutoff:g}")


#: Ideal sensors: exact kinematics and an F/T reading without noise, bias or drift.
IDEAL_ENCODER = EncoderConfig(noise_std=0.0, resolution=0.0, velocity="exact", cutoff=None)
IDEAL_SENSOR = SensorConfig(noise_std=0.0, bias_std=0.0, drift_std=0.0)


@dataclasses.dataclass(frozen=True)
class PressingConfig(Config):
    """The whole simulator configuration; see ``configs/pressing.yaml`` for a commented example."""

    trials: TrialsConfig = TrialsConfig()
    physics: PhysicsConfig = PhysicsConfig()
    robot: RobotConfig = RobotConfig()
    block: BlockConfig = BlockConfig()
    material: MaterialConfig = MaterialConfig()
    field: FieldConfig = FieldConfig()
    inclusion: InclusionConfig = InclusionConfig()
    pressing: PressingTrajectoryConfig = PressingTrajectoryConfig()
    sensor: SensorConfig = SensorConfig()
    encoder: EncoderConfig = EncoderConfig()

    @property
    def n_trials(self) -> int:
        return 3 * self.trials.per_level

    @property
    def decimation(self) -> int:
        """Physics steps per stored sample."""
        return round(self.physics.sample_dt / self.physics.dt)

    @property
    def n_samples(self) -> int:
        """Stored samples per trial, T."""
        return round(self.trials.duration / self.physics.sample_dt)

    @property
    def max_depth(self) -> float:
        """Deepest commanded penetration including jitter and wobble [m]."""
        p = self.pressing
        return p.depths[2] * (1.0 + p.depth_jitter) * (1.0 + p.wobble_amplitude[1])

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def without_sensing(self) -> PressingConfig:
        """This config with ideal sensors: what the compiled physics depends on (the sensor
        models are applied after it, so one simulator serves every ``sensor``/``encoder`` setting)."""
        return dataclasses.replace(self, sensor=IDEAL_SENSOR, encoder=IDEAL_ENCODER)

    def validate(self) -> None:
        """Cross-field checks, all before any model is built or simulated."""
        c = self
        p, ph, b, r = c.pressing, c.physics, c.block, c.robot
        if not 0 < p.depths[0] < p.depths[1] < p.depths[2]:
            raise ConfigError("pressing.depths", f"must be positive and increasing, got {list(p.depths)}")
        # Half the block must stay below the deepest press: deeper than that the "block" is not a
        # thick elastic layer and the tip would approach the rigid support.
        if c.max_depth > 0.5 * b.thickness:
            raise ConfigError(
                "pressing.depths",
                f"deepest press {c.max_depth * 1e3:.2f} mm (with jitter and wobble) exceeds half "
                f"the block thickness {b.thickness * 1e3:.2f} mm",
            )
        if c.max_depth > r.tip_radius:
            raise ConfigError(
                "pressing.depths",
                f"deepest press {c.max_depth * 1e3:.2f} mm exceeds the tip radius "
                f"{r.tip_radius * 1e3:.2f} mm (the shaft would enter the block)",
            )
        for name in (
            "press_time",
            "lift_time",
            "scan_speed",
            "weave_amplitude",
            "weave_frequency",
            "wobble_amplitude",
            "wobble_frequency",
        ):
            _check_interval(getattr(p, name), f"pressing.{name}")
        if p.wobble_amplitude[1] >= 1.0:
            raise ConfigError("pressing.wobble_amplitude", "must stay below 1 (fraction of the depth)")
        if p.press_time[0] <= 0 or p.lift_time[0] <= 0:
            raise ConfigError("pressing.press_time", "press and lift times must be > 0")
        if p.press_time[1] + p.lift_time[1] > 0.8 * c.trials.duration:
            raise ConfigError("trials.duration", "too short for the press and lift times (+20 % scan)")
        room_x = b.size_x / 2 - b.scan_margin - p.weave_amplitude[1]
        room_y = b.size_y / 2 - b.scan_margin - p.weave_amplitude[1]
        if min(room_x, room_y) <= 0:
            raise ConfigError("block.scan_margin", "no room to scan: margin + weave exceed the half-size")
        ratio = ph.sample_dt / ph.dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError("physics.sample_dt", f"must be a whole multiple of physics.dt, got {ratio:g}")
        ratio = c.trials.duration / ph.sample_dt
        if abs(ratio - round(ratio)) > 1e-6:
            raise ConfigError("trials.duration", "must be a whole multiple of physics.sample_dt")
        nyquist = 0.5 / ph.sample_dt
        if c.encoder.cutoff is not None and c.encoder.cutoff >= nyquist:
            raise ConfigError(
                "encoder.cutoff",
                f"must be below the Nyquist frequency 1/(2 physics.sample_dt) = {nyquist:g} Hz, "
                f"got {c.encoder.cutoff:g}",
            )
        # Stability of the semi-implicit Euler step: ω·dt must stay well below 2 for the stiffest
        # mode, the pressing axis with servo + contact stiffness at the deepest press over the
        # inclusion.  The margin (ω·dt <= 0.8) also keeps the contact force accurate to < 1 %.
        m = c.material
        s_max = (1.0 + c.field.amplitude) * (1.0 + c.inclusion.gain) * math.exp(3 * m.stiffness_spread)
        k_contact = s_max * m.exponent * m.force_ref / m.depth_ref * (c.max_depth / m.depth_ref) ** (m.exponent - 1)
        omega_z = math.sqrt((r.kp_z + k_contact) / (r.mass_z + r.finger_mass))
        omega_xy = math.sqrt(r.kp_xy / (r.mass_y + r.mass_z + r.finger_mass))
        omega = max(omega_z, omega_xy)
        if omega * ph.dt > 0.8:
            raise ConfigError(
                "physics.dt",
                f"unstable time step: {ph.dt:g} s with stiffest mode ω = {omega:.0f} rad/s "
                f"(ω·dt = {omega * ph.dt:.2f} > 0.8); use dt <= {0.8 / omega:.2e} s",
            )


def _check_interval(pair: tuple[float, float], key: str, lo: float = 0.0) -> None:
    check(lo <= pair[0] <= pair[1], key, f"must be an interval [a, b] with {lo:g} <= a <= b, got {list(pair)}")
