"""Validated configuration of the finger-pressing simulator (``configs/pressing*.yaml``).

Every quantity is in SI units (m, s, kg, N).  ``load_pressing_config`` turns a YAML file or a
nested dict into a frozen ``PressingConfig``; it refuses unknown keys, wrong types and
out-of-range values with a ``ValueError`` that names the key path, e.g.
``"material.damping: must be >= 0, got -1"``, and it checks the cross-field conditions
(depths inside the block, stable time step, ...) before anything is simulated.
Missing keys take the defaults below, which are the paper-size set.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any, Mapping

import yaml

_INF = math.inf


def _f(default, lo=-_INF, hi=_INF, *, lo_open=False, doc=""):
    """A dataclass field with an allowed range [lo, hi] (or (lo, hi] with ``lo_open``)."""
    return dataclasses.field(
        default=default, metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "doc": doc}
    )


@dataclasses.dataclass(frozen=True)
class TrialsConfig:
    per_level: int = _f(50, 1, doc="trials per depth level (3 levels)")
    duration: float = _f(2.0, 0.5, 60.0, doc="length of one trial [s]")


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    dt: float = _f(0.001, 0.0, 0.01, lo_open=True, doc="physics time step [s]")
    sample_dt: float = _f(0.01, 0.0, 1.0, lo_open=True, doc="stored sample time ΔT [s]")
    solver_iterations: int = _f(8, 1, 100, doc="Newton iterations per step")
    chunk_size: int = _f(1024, 1, doc="trials per compiled call (memory bound)")


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    mass_x: float = _f(2.0, 0.0, lo_open=True, doc="x carriage [kg]")
    mass_y: float = _f(1.0, 0.0, lo_open=True, doc="y carriage [kg]")
    mass_z: float = _f(0.5, 0.0, lo_open=True, doc="pressing stage [kg]")
    finger_mass: float = _f(0.02, 0.0, lo_open=True, doc="finger below the F/T sensor [kg]")
    tip_radius: float = _f(0.008, 0.0005, 0.05, doc="spherical tip radius [m]")
    sensor_offset: float = _f(0.03, 0.0, 0.2, doc="F/T site height above the tip centre [m]")
    kp_xy: float = _f(2.0e4, 0.0, lo_open=True, doc="planar servo stiffness [N/m]")
    kp_z: float = _f(1.0e5, 0.0, lo_open=True, doc="pressing servo stiffness [N/m]")
    damping_ratio: float = _f(0.7, 0.0, 5.0, doc="servo damping ratio (joint damping)")


@dataclasses.dataclass(frozen=True)
class BlockConfig:
    size_x: float = _f(0.12, 0.0, 1.0, lo_open=True, doc="block length along x [m]")
    size_y: float = _f(0.08, 0.0, 1.0, lo_open=True, doc="block width along y [m]")
    thickness: float = _f(0.02, 0.0, 0.5, lo_open=True, doc="block thickness [m]")
    scan_margin: float = _f(0.01, 0.0, doc="keep the tip this far from the block edges [m]")


@dataclasses.dataclass(frozen=True)
class MaterialConfig:
    force_ref: float = _f(8.0, 0.0, lo_open=True, doc="static force at depth_ref [N]")
    depth_ref: float = _f(0.003, 0.0, lo_open=True, doc="reference depth [m]")
    exponent: float = _f(1.6, 1.0, 4.0, doc="stiffening exponent p: F ∝ depth^p")
    damping: float = _f(200.0, 0.0, doc="viscous coefficient at depth_ref [N s/m]")
    # Silicone rubber is grippy (μ ≈ 0.6–1.5).  Below 0.6 the pyramidal soft contact with the
    # per-step solref rewrite chatters in a steady press (measured: 0.3 N rms at μ = 0.3).
    friction: float = _f(1.0, 0.6, 2.0, doc="Coulomb friction coefficient")
    stiffness_spread: float = _f(0.05, 0.0, 1.0, doc="per-trial log-normal σ of stiffness")
    damping_spread: float = _f(0.1, 0.0, 1.0, doc="per-trial log-normal σ of damping")


@dataclasses.dataclass(frozen=True)
class FieldConfig:
    """Smooth stiffness field s(x, y) = 1 + amplitude · sin(kx x + φx) · cos(ky y + φy)."""

    amplitude: float = _f(0.3, 0.0, 0.9, doc="relative stiffness variation")
    wavelength_x: float = _f(0.10, 0.0, lo_open=True, doc="[m]")
    wavelength_y: float = _f(0.12, 0.0, lo_open=True, doc="[m]")
    phase_x: float = _f(0.3, doc="[rad]")
    phase_y: float = _f(-0.4, doc="[rad]")


@dataclasses.dataclass(frozen=True)
class InclusionConfig:
    """A stiff inclusion below the surface: felt where the tip is over it and deeper than ``depth``."""

    center: tuple[float, float] = (0.03, -0.01)
    radius: float = _f(0.012, 0.0, doc="[m]")
    edge: float = _f(0.002, 0.0, lo_open=True, doc="lateral blur of the rim [m]")
    depth: float = _f(0.0025, 0.0, doc="depth at which it starts to be felt [m]")
    transition: float = _f(0.0008, 0.0, lo_open=True, doc="depth blur [m]")
    gain: float = _f(1.5, 0.0, 10.0, doc="extra relative stiffness when fully felt")


@dataclasses.dataclass(frozen=True)
class PressingTrajectoryConfig:
    """Commanded trajectory: approach, press, scan while pressed (with a depth wobble), lift."""

    depths: tuple[float, float, float] = (0.0015, 0.003, 0.0045)
    depth_jitter: float = _f(0.1, 0.0, 0.5, doc="relative uniform jitter of the depth")
    approach_height: float = _f(0.003, 0.0, lo_open=True, doc="start/end height above surface [m]")
    press_time: tuple[float, float] = (0.3, 0.5)
    lift_time: tuple[float, float] = (0.3, 0.5)
    scan_speed: tuple[float, float] = (0.005, 0.04)
    weave_amplitude: tuple[float, float] = (0.0, 0.006)
    weave_frequency: tuple[float, float] = (0.5, 2.0)
    wobble_amplitude: tuple[float, float] = (0.0, 0.25)
    wobble_frequency: tuple[float, float] = (1.0, 3.0)


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    noise_std: float = _f(0.05, 0.0, doc="white noise per sample and axis [N]")
    bias_std: float = _f(0.2, 0.0, doc="per-trial constant offset [N]")
    drift_std: float = _f(0.0, 0.0, doc="per-trial linear drift [N/s]")


@dataclasses.dataclass(frozen=True)
class PressingConfig:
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


def _err(path: str, msg: str) -> ValueError:
    return ValueError(f"{path}: {msg}")


def _number(value: Any, path: str, kind: type) -> float | int:
    # bool is an int subclass; a YAML "yes" must not pass as 1.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _err(path, f"must be a {kind.__name__}, got {type(value).__name__} {value!r}")
    if kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise _err(path, f"must be an int, got {value!r}")
        return int(value)
    if not math.isfinite(value):
        raise _err(path, f"must be finite, got {value!r}")
    return float(value)


def _check_range(value: float, meta: Mapping, path: str) -> None:
    lo, hi = meta.get("lo", -_INF), meta.get("hi", _INF)
    if meta.get("lo_open") and not value > lo:
        raise _err(path, f"must be > {lo:g}, got {value:g}")
    if not meta.get("lo_open") and value < lo:
        raise _err(path, f"must be >= {lo:g}, got {value:g}")
    if value > hi:
        raise _err(path, f"must be <= {hi:g}, got {value:g}")


def _tuple(value: Any, path: str, length: int) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise _err(path, f"must be a list of {length} numbers, got {value!r}")
    return tuple(_number(v, f"{path}[{i}]", float) for i, v in enumerate(value))


def _build(cls: type, raw: Any, path: str):
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise _err(path or "config", f"must be a mapping, got {type(raw).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        where = f"{path}.{unknown[0]}" if path else str(unknown[0])
        raise _err(where, f"unknown key (allowed: {', '.join(fields)})")
    values = {}
    for name, field in fields.items():
        key = f"{path}.{name}" if path else name
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            values[name] = _build(hint, raw.get(name), key)
            continue
        if name not in raw:
            continue
        if typing.get_origin(hint) is tuple:
            value = _tuple(raw[name], key, len(typing.get_args(hint)))
        else:
            value = _number(raw[name], key, hint)
            _check_range(value, field.metadata, key)
        values[name] = value
    return cls(**values)


def _check_interval(pair: tuple[float, float], path: str, lo: float = 0.0) -> None:
    if not lo <= pair[0] <= pair[1]:
        raise _err(path, f"must be an interval [a, b] with {lo:g} <= a <= b, got {list(pair)}")


def _validate(c: PressingConfig) -> None:
    """Cross-field checks, all before any model is built or simulated."""
    p, ph, b, r = c.pressing, c.physics, c.block, c.robot
    if not 0 < p.depths[0] < p.depths[1] < p.depths[2]:
        raise _err("pressing.depths", f"must be positive and increasing, got {list(p.depths)}")
    # Half the block must stay below the deepest press: deeper than that the "block" is no
    # longer a thick elastic layer and the tip would approach the rigid support.
    if c.max_depth > 0.5 * b.thickness:
        raise _err(
            "pressing.depths",
            f"deepest press {c.max_depth * 1e3:.2f} mm (with jitter and wobble) exceeds half "
            f"the block thickness {b.thickness * 1e3:.2f} mm",
        )
    if c.max_depth > r.tip_radius:
        raise _err(
            "pressing.depths",
            f"deepest press {c.max_depth * 1e3:.2f} mm exceeds the tip radius "
            f"{r.tip_radius * 1e3:.2f} mm (the shaft would enter the block)",
        )
    for name in ("press_time", "lift_time", "scan_speed", "weave_amplitude",
                 "weave_frequency", "wobble_amplitude", "wobble_frequency"):
        _check_interval(getattr(p, name), f"pressing.{name}")
    if p.wobble_amplitude[1] >= 1.0:
        raise _err("pressing.wobble_amplitude", "must stay below 1 (fraction of the depth)")
    if p.press_time[0] <= 0 or p.lift_time[0] <= 0:
        raise _err("pressing.press_time", "press and lift times must be > 0")
    if p.press_time[1] + p.lift_time[1] > 0.8 * c.trials.duration:
        raise _err("trials.duration", "too short for the press and lift times (+20 % scan)")
    room_x = b.size_x / 2 - b.scan_margin - p.weave_amplitude[1]
    room_y = b.size_y / 2 - b.scan_margin - p.weave_amplitude[1]
    if min(room_x, room_y) <= 0:
        raise _err("block.scan_margin", "no room to scan: margin + weave exceed the half-size")
    ratio = ph.sample_dt / ph.dt
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise _err("physics.sample_dt", f"must be a whole multiple of physics.dt, got {ratio:g}")
    ratio = c.trials.duration / ph.sample_dt
    if abs(ratio - round(ratio)) > 1e-6:
        raise _err("trials.duration", "must be a whole multiple of physics.sample_dt")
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
        raise _err(
            "physics.dt",
            f"unstable time step: {ph.dt:g} s with stiffest mode ω = {omega:.0f} rad/s "
            f"(ω·dt = {omega * ph.dt:.2f} > 0.8); use dt <= {0.8 / omega:.2e} s",
        )


def load_pressing_config(source: str | Path | Mapping | PressingConfig | None = None) -> PressingConfig:
    """Load and validate a config from a YAML path, a nested dict, or pass a config through.

    Raises ``ValueError`` naming the offending key path; ``FileNotFoundError`` for a missing file.
    """
    if isinstance(source, PressingConfig):
        _validate(source)
        return source
    if isinstance(source, (str, Path)):
        text = Path(source).read_text()
        try:
            raw = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise ValueError(f"{source}: not valid YAML ({e})") from None
    else:
        raw = source
    config = _build(PressingConfig, raw, "")
    _validate(config)
    return config
