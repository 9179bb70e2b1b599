"""MJX finger-pressing simulator: an H-Man-like robot scanning and pressing a silicone block.

Model (``assets/pressing.xml``): carriages on slide joints x, y and a pressing axis z, each
driven by a position servo (``gravcomp`` on, masses from the config); a finger with a
spherical tip below a 6-axis F/T site.  The joint coordinates are the tip's position
``q = (x, y, h)`` with ``h`` the height of the tip's lowest point above the block surface
(z = 0), so the penetration is ``pen = -h``.

Contact model — MuJoCo soft contact, calibrated (not a force law of our own):
the tip–block contact is MuJoCo's soft constraint with a rising impedance (block ``solimp``
``d0=0.3 → dw=0.9`` over twice the deepest press: soft onset, depth-scaled damping) and a
direct ``solref = (-S, -B)``.  In quasi-static pressing MuJoCo's normal force is linear in
``S`` and ``B``:

    F(pen, ṗen) = S · a(pen) + B · ṗen · b(pen),

where ``a`` and ``b`` depend on the impedance *and on the moving mass* (the soft contact works
in acceleration units).  ``calibrate`` measures ``a`` and ``b`` on a grid of depths with MuJoCo's
own inverse dynamics (``mj_inverse`` at rest / at a small velocity on the actual compiled
model), and each physics step rewrites the block's ``geom_solref`` from the tip's position so
that the static curve is the physical law of the config, a Hunt–Crossley-type contact:

    F = s(x, y, pen) · [F_ref · (pen/d_ref)^p + c · (pen/d_ref)^p · ṗen],

with ``s`` the smooth stiffness field times a stiff inclusion that is felt only over its
footprint and below its depth (``material_factor``).  We chose this over a least-squares fit of
``solimp`` alone because MuJoCo's impedance gives ``F ∝ pen · d(pen)²/(1 - d)``, which cannot
follow ``pen^p`` for 1 < p < 3 better than about 20 % at shallow depths (measured); the
per-step ``solref`` rewrite is continuous, costs nothing (mjx-facts) and makes the static
curve exact, while contact detection, friction cone, constraint solving and the sensor
reading stay MuJoCo's.  The tip has ``solmix=0``, a positive ``solref`` and zero friction,
so only the block's parameters count (MuJoCo mixes solref by element-wise minimum for the
direct format and friction by maximum).

Sensor: ``force`` is the F/T reading, the wrench the finger applies to the sensor,
``-(parent→finger force)`` = contact force − finger mass · (acceleration − gravity): pressing
gives positive ``Fz``, and out of contact it reads the finger weight ``-m g`` plus inertia.
``contact_force`` is the exact noise-free contact force on the tip, recovered from the same
sensor and the site's accelerometer.  White noise, a per-trial bias and drift are added after
the physics.  Samples are taken every ``sample_dt``; sample ``k`` is the state at ``k·ΔT`` and
the sensor values of the forward pass at that state.

Everything runs in one ``jax.jit(jax.vmap(trial))`` over a ``lax.scan`` of ``mjx.step``, in
chunks of ``physics.chunk_size`` trials through the same compiled function.
"""

from __future__ import annotations

import copy
import functools
import json
import io
import xml.etree.ElementTree as ET
from contextlib import redirect_stdout
from importlib import resources
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from fuzzyjax.data import Trials
from fuzzyjax.sim.config import PressingConfig, load_pressing_config
from fuzzyjax.sim.sharding import run_in_chunks

with redirect_stdout(io.StringIO()):
    # mjx prints "Failed to import warp" on stdout; the JAX implementation is used either way.
    from mujoco import mjx

GRAVITY = 9.81
# Block impedance: d rises from IMP_D0 at first touch to IMP_DW at IMP_WIDTH_FACTOR × the
# deepest press (power-2 sigmoid, midpoint 0.5), i.e. to about 0.6 at the deepest press.
IMP_D0, IMP_DW, IMP_WIDTH_FACTOR = 0.3, 0.9, 2.0
# Calibration grid: depths up to 1.5 × the deepest press; velocity for the damping probe.
CAL_POINTS, CAL_RANGE, CAL_VELOCITY = 96, 1.5, 1e-3


class Calibration(NamedTuple):
    """MuJoCo's quasi-static contact response per unit solref, on a depth grid.

    ``pen: (G,)`` depths [m]; ``spring: (G,)`` normal force per unit stiffness S, divided by
    ``pen`` (finite at 0); ``damper: (G,)`` normal force per unit damping B per unit
    penetration velocity.  ``F = S·pen·spring(pen) + B·ṗen·damper(pen)``.
    """

    pen: np.ndarray
    spring: np.ndarray
    damper: np.ndarray


class Material(NamedTuple):
    """Physical material parameters (per trial when batched: each leaf gets a leading axis)."""

    force_ref: jax.Array  # static force at depth_ref [N]
    depth_ref: jax.Array  # [m]
    exponent: jax.Array  # p
    damping: jax.Array  # viscous coefficient at depth_ref [N s/m]
    friction: jax.Array
    stiffness_scale: jax.Array  # per-trial multiplier already folded into force_ref
    damping_scale: jax.Array  # per-trial multiplier already folded into damping


class Trajectory(NamedTuple):
    """Per-trial commanded trajectory parameters (leaves get a leading trial axis)."""

    level: jax.Array  # int, 0 shallow / 1 medium / 2 deep
    depth: jax.Array  # commanded depth [m]
    start: jax.Array  # (2,) press point [m]
    end: jax.Array  # (2,) end of the scan [m]
    press_time: jax.Array  # [s]
    lift_time: jax.Array  # [s]
    weave_amplitude: jax.Array  # [m], perpendicular to the scan line
    weave_frequency: jax.Array  # [Hz]
    wobble_amplitude: jax.Array  # fraction of the depth
    wobble_frequency: jax.Array  # [Hz]


class Rollout(NamedTuple):
    """Noise-free output of one trial, ``T`` samples: tip position, velocity, F/T, contact."""

    x: jax.Array  # (T, 3)
    v: jax.Array  # (T, 3)
    ft: jax.Array  # (T, 3) F/T force reading without sensor noise
    contact: jax.Array  # (T, 3)


# --------------------------------------------------------------------------- model


def _set(el: ET.Element | None, **attrs) -> None:
    assert el is not None, "template element missing"
    for k, v in attrs.items():
        el.set(k, " ".join(f"{x:.9g}" for x in np.atleast_1d(v)))


def build_model(config: PressingConfig) -> mujoco.MjModel:
    """Compile the MJCF template with the sizes, masses, gains and time step of ``config``."""
    c, r, b = config, config.robot, config.block
    root = ET.parse(resources.files("fuzzyjax.sim").joinpath("assets/pressing.xml").open()).getroot()
    find = lambda path: root.find(path)  # noqa: E731
    _set(find("option"), timestep=c.physics.dt, iterations=c.physics.solver_iterations)
    width = IMP_WIDTH_FACTOR * c.max_depth
    _set(
        find(".//geom[@name='block']"),
        size=(b.size_x / 2, b.size_y / 2, b.thickness / 2),
        pos=(0.0, 0.0, -b.thickness / 2),
        friction=(c.material.friction, 0.005, 0.0001),
        solimp=(IMP_D0, IMP_DW, width, 0.5, 2.0),
    )
    _set(find(".//body[@name='finger']"), pos=(0.0, 0.0, r.tip_radius))
    _set(find(".//body[@name='finger']/inertial"), mass=r.finger_mass,
         pos=(0.0, 0.0, r.sensor_offset / 2))
    _set(find(".//geom[@name='tip']"), size=r.tip_radius)
    _set(find(".//geom[@name='finger_shaft']"), fromto=(0, 0, 0.5 * r.tip_radius, 0, 0, r.sensor_offset),
         size=0.4 * r.tip_radius)
    _set(find(".//site[@name='ft']"), pos=(0.0, 0.0, r.sensor_offset))
    for body, mass in (("carriage_x", r.mass_x), ("carriage_y", r.mass_y), ("z_stage", r.mass_z)):
        _set(find(f".//body[@name='{body}']/inertial"), mass=mass)
    # Servo damping as (implicitly integrated) joint damping, ζ of the moved mass per axis.
    moved = {"x": r.mass_x + r.mass_y + r.mass_z + r.finger_mass,
             "y": r.mass_y + r.mass_z + r.finger_mass, "z": r.mass_z + r.finger_mass}
    for axis, kp in (("x", r.kp_xy), ("y", r.kp_xy), ("z", r.kp_z)):
        _set(find(f".//joint[@name='{axis}']"), damping=2 * r.damping_ratio * np.sqrt(kp * moved[axis]))
        _set(find(f".//actuator/position[@name='{axis}']"), kp=kp)
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def _ids(model: mujoco.MjModel) -> tuple[int, int, int]:
    """Block geom id, finger body id and the F/T force / accelerometer sensor addresses."""
    block = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "block")
    force = model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")]
    acc = model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "ft_acc")]
    return block, int(force), int(acc)


def calibrate(model: mujoco.MjModel, config: PressingConfig) -> Calibration:
    """Measure MuJoCo's contact force per unit solref on the actual model (see module doc).

    Uses ``mj_inverse`` with ``qacc = 0`` (the static equilibrium) at depths up to 1.5× the
    deepest press, once with ``solref = (-1, 0)`` at rest and once with ``(0, -1)`` moving
    into the block, so the result includes the moving mass, the friction pyramid and the
    impedance exactly as the forward simulation sees them.
    """
    block, _, _ = _ids(model)
    m = copy.deepcopy(model)  # the probe rewrites solref; leave the caller's model alone
    d = mujoco.MjData(m)
    pen = np.linspace(0.0, CAL_RANGE * config.max_depth, CAL_POINTS + 1)[1:]
    m.geom_solref[block] = (-1.0, -1.0)

    def normal_force(p: float, vel: float) -> float:
        d.qpos[:] = (0.0, 0.0, -p)
        d.qvel[:] = (0.0, 0.0, -vel)
        d.qacc[:] = 0.0
        mujoco.mj_inverse(m, d)
        wrench = np.zeros(6)
        mujoco.mj_contactForce(m, d, 0, wrench)
        return wrench[0]

    at_rest = np.array([normal_force(p, 0.0) for p in pen])
    moving = np.array([normal_force(p, CAL_VELOCITY) for p in pen])
    return Calibration(pen=pen, spring=at_rest / pen, damper=(moving - at_rest) / CAL_VELOCITY)


# --------------------------------------------------------------------------- material


def material_factor(config: PressingConfig, x, y, pen, xp=jnp):
    """Relative stiffness s(x, y, pen) of the block at tip position (x, y) and depth ``pen``.

    The smooth field ``1 + A sin(2πx/λx + φx) cos(2πy/λy + φy)`` times the stiff inclusion
    ``1 + gain · disc(x, y) · σ((pen − depth)/transition)``: a blurred disc that is felt only
    when pressing deeper than its depth.  ``xp`` is ``jax.numpy`` (in the scan) or ``numpy``
    (C reference and analysis); inputs broadcast.
    """
    f, inc = config.field, config.inclusion
    field = 1.0 + f.amplitude * xp.sin(2 * np.pi * x / f.wavelength_x + f.phase_x) * xp.cos(
        2 * np.pi * y / f.wavelength_y + f.phase_y)
    r = xp.sqrt((x - inc.center[0]) ** 2 + (y - inc.center[1]) ** 2)
    disc = 1.0 / (1.0 + xp.exp((r - inc.radius) / inc.edge))
    felt = 1.0 / (1.0 + xp.exp(-(pen - inc.depth) / inc.transition))
    return field * (1.0 + inc.gain * disc * felt)


def static_force(config: PressingConfig, x, y, pen, stiffness_scale=1.0, xp=np):
    """Ground-truth quasi-static normal force [N] of the configured law at (x, y, pen)."""
    m = config.material
    pos = xp.maximum(pen, 0.0)
    return stiffness_scale * material_factor(config, x, y, pos, xp) * m.force_ref * (pos / m.depth_ref) ** m.exponent


def contact_solref(calib: Calibration, material: Material, factor, pen, xp=jnp):
    """Block ``solref = (-S, -B)`` that realises the physical law at depth ``pen`` (module doc).

    ``factor`` is ``material_factor`` at the tip; ``material`` holds one trial's parameters.
    Out of contact (pen <= 0) the values are irrelevant and kept finite.
    """
    p = xp.clip(pen, calib.pen[0], calib.pen[-1])
    # F_ref (p/d_ref)^e / (p · spring(p)) written to stay finite as p → 0.
    shape = (p / material.depth_ref) ** (material.exponent - 1.0) / material.depth_ref
    stiffness = factor * material.force_ref * shape / xp.interp(p, calib.pen, calib.spring)
    damping = factor * material.damping * (p / material.depth_ref) ** material.exponent / xp.interp(
        p, calib.pen, calib.damper)
    return xp.stack([-stiffness, -damping])


# --------------------------------------------------------------------------- trials


def sample_trials(config: PressingConfig, key: jax.Array) -> tuple[Trajectory, Material]:
    """Per-trial trajectory and material parameters, leaves of shape ``(trials, ...)``.

    Trials are ordered by level: ``per_level`` shallow, then medium, then deep.  Each trial
    draws from its own key ``fold_in(key, i)``, so trial ``i`` is the same whatever the
    chunking.
    """
    c, p, b = config, config.pressing, config.block
    n = c.n_trials
    level = jnp.repeat(jnp.arange(3), c.trials.per_level)
    half = jnp.array([b.size_x / 2, b.size_y / 2]) - b.scan_margin - p.weave_amplitude[1]

    def one(i, lvl):
        k = jax.random.split(jax.random.fold_in(key, i), 12)
        u = lambda kk, lohi: jax.random.uniform(kk, (), minval=lohi[0], maxval=lohi[1])  # noqa: E731
        depth = jnp.asarray(p.depths)[lvl] * (1.0 + p.depth_jitter * jax.random.uniform(k[0], (), minval=-1, maxval=1))
        start = jax.random.uniform(k[1], (2,), minval=-half, maxval=half)
        press_time, lift_time = u(k[2], p.press_time), u(k[3], p.lift_time)
        angle = jax.random.uniform(k[4], (), maxval=2 * jnp.pi)
        direction = jnp.stack([jnp.cos(angle), jnp.sin(angle)])
        length = u(k[5], p.scan_speed) * (c.trials.duration - press_time - lift_time)
        # Turn back along an axis that would leave the scan area; clip what is still outside.
        end = start + length * direction
        direction = jnp.where(jnp.abs(end) > half, -direction, direction)
        end = jnp.clip(start + length * direction, -half, half)
        traj = Trajectory(
            level=lvl, depth=depth, start=start, end=end, press_time=press_time, lift_time=lift_time,
            weave_amplitude=u(k[6], p.weave_amplitude), weave_frequency=u(k[7], p.weave_frequency),
            wobble_amplitude=u(k[8], p.wobble_amplitude), wobble_frequency=u(k[9], p.wobble_frequency),
        )
        m = c.material
        s_scale = jnp.exp(m.stiffness_spread * jax.random.normal(k[10], ()))
        d_scale = jnp.exp(m.damping_spread * jax.random.normal(k[11], ()))
        mat = Material(
            force_ref=m.force_ref * s_scale, depth_ref=jnp.float32(m.depth_ref),
            exponent=jnp.float32(m.exponent), damping=m.damping * d_scale,
            friction=jnp.float32(m.friction), stiffness_scale=s_scale, damping_scale=d_scale,
        )
        return traj, mat

    return jax.vmap(one)(jnp.arange(n), level)


def _ramp(tau, xp):
    """Smooth 0 → 1 on tau ∈ [0, 1] with zero slope at both ends."""
    return 0.5 - 0.5 * xp.cos(np.pi * xp.clip(tau, 0.0, 1.0))


def command(traj: Trajectory, t, duration: float, approach_height: float, xp=jnp):
    """Commanded tip position (3,) at time ``t`` for one trial.

    Approach from ``approach_height`` above the start point down to the depth over
    ``press_time``; scan to ``end`` (smooth speed profile, sinusoidal weave across the line,
    depth wobble) while pressed; lift back over ``lift_time``.
    """
    h0 = approach_height
    scan_start, scan_end = traj.press_time, duration - traj.lift_time
    tau = xp.clip((t - scan_start) / (scan_end - scan_start), 0.0, 1.0)
    envelope = xp.sin(np.pi * tau)  # weave and wobble fade in and out with the scan
    phase = 2 * np.pi * (t - scan_start)
    depth = traj.depth * (1.0 + traj.wobble_amplitude * envelope * xp.sin(phase * traj.wobble_frequency))
    pressed = _ramp(t / traj.press_time, xp) - _ramp((t - scan_end) / traj.lift_time, xp)
    z = h0 - (h0 + depth) * pressed
    line = traj.end - traj.start
    normal = xp.stack([-line[1], line[0]]) / (xp.sqrt(line[0] ** 2 + line[1] ** 2) + 1e-9)
    weave = traj.weave_amplitude * envelope * xp.sin(phase * traj.weave_frequency)
    xy = traj.start + line * _ramp(tau, xp) + normal * weave
    return xp.concatenate([xy, xp.atleast_1d(z)])


# --------------------------------------------------------------------------- rollout


class Simulator(NamedTuple):
    """Everything compiled once per config: the MuJoCo model, its MJX copy and the rollout.

    ``rollout(traj, material) -> Rollout`` takes one trial's parameters; ``batched`` is
    ``jax.jit(jax.vmap(rollout))`` over a leading trial axis.
    """

    config: PressingConfig
    model: mujoco.MjModel
    calibration: Calibration
    rollout: Callable[[Trajectory, Material], Rollout]
    batched: Callable[[Trajectory, Material], Rollout]


def make_simulator(config) -> Simulator:
    """Build the model, calibrate it and define the (jitted, vmapped) rollout.

    Cached per config, so repeated ``simulate`` calls with one config compile once.
    """
    return _make_simulator(load_pressing_config(config))


@functools.lru_cache(maxsize=8)
def _make_simulator(config: PressingConfig) -> Simulator:
    model = build_model(config)
    calib = calibrate(model, config)
    calib_j = Calibration(*(jnp.asarray(a, jnp.float32) for a in calib))
    block, i_force, i_acc = _ids(model)
    finger_mass = float(model.body_mass[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "finger")])
    mx = mjx.put_model(model)
    dt, decim, n_samples = config.physics.dt, config.decimation, config.n_samples
    duration, h0 = config.trials.duration, config.pressing.approach_height

    def physics_step(d, t, traj, material):
        x, y, pen = d.qpos[0], d.qpos[1], -d.qpos[2]
        solref = contact_solref(calib_j, material, material_factor(config, x, y, pen), pen)
        m_t = mx.replace(geom_solref=mx.geom_solref.at[block].set(solref))
        d = d.replace(ctrl=command(traj, t, duration, h0))
        return mjx.step(m_t, d)

    def rollout(traj: Trajectory, material: Material) -> Rollout:
        q0 = command(traj, 0.0, duration, h0)  # start at rest on the first command: no kick
        d0 = mjx.make_data(mx).replace(qpos=q0, ctrl=q0)

        def sample(d, k):
            t0 = k * (decim * dt)

            def inner(carry, j):
                dd, record = carry
                stepped = physics_step(dd, t0 + j * dt, traj, material)
                # ``stepped.sensordata`` is the forward pass at ``dd``'s state: record them
                # together, at the first step of the sample interval.  A select, not a second
                # copy of the step, keeps a single mjx.step in the compiled program.
                ft_site = stepped.sensordata[i_force:i_force + 3]
                acc = stepped.sensordata[i_acc:i_acc + 3]
                now = (dd.qpos, dd.qvel, -ft_site, finger_mass * acc - ft_site)
                record = jax.tree.map(lambda a, b: jnp.where(j == 0, a, b), now, record)
                return (stepped, record), None

            empty = (d.qpos, d.qvel, jnp.zeros(3), jnp.zeros(3))
            (d_next, record), _ = jax.lax.scan(inner, (d, empty), jnp.arange(decim))
            return d_next, record

        _, (x, v, ft, contact) = jax.lax.scan(sample, d0, jnp.arange(n_samples))
        return Rollout(x=x, v=v, ft=ft, contact=contact)

    return Simulator(config, model, calib, rollout, jax.jit(jax.vmap(rollout)))


def sensor_model(config: PressingConfig, ft: jax.Array, key: jax.Array) -> jax.Array:
    """Noisy F/T reading (trials, T, 3): white noise + per-trial bias + per-trial linear drift.

    Trial ``i`` uses ``fold_in(key, i)``, independent of chunking.
    """
    s = config.sensor
    trials, samples, _ = ft.shape
    t = jnp.arange(samples) * config.physics.sample_dt

    def one(i, f):
        k1, k2, k3 = jax.random.split(jax.random.fold_in(key, i), 3)
        bias = s.bias_std * jax.random.normal(k1, (3,))
        drift = s.drift_std * jax.random.normal(k2, (3,))
        noise = s.noise_std * jax.random.normal(k3, f.shape)
        return f + bias + drift * t[:, None] + noise

    return jax.vmap(one)(jnp.arange(trials), ft)


def run_batched(sim: Simulator, traj: Trajectory, material: Material, chunk_size: int | None = None,
                progress: bool = True) -> Rollout:
    """Run all trials through ``sim.batched`` in chunks of equal size (one compilation).

    Each chunk is split over the local devices when its size allows; the last one is padded
    (:func:`fuzzyjax.sim.sharding.run_in_chunks`).  Returns NumPy arrays of shape (trials, T, 3).
    """
    return run_in_chunks(sim.batched, (traj, material), chunk_size or sim.config.physics.chunk_size,
                         label="simulate", unit="trials", progress=progress)


def simulate(config, key: jax.Array | int = 0, *, simulator: Simulator | None = None,
             progress: bool = True) -> Trials:
    """Simulate the pressing data set of ``config`` (path, dict or ``PressingConfig``).

    Returns ``Trials`` with ``x, v, force, contact_force: (trials, T, 3)``, ``depth_level``,
    ``dt = sample_dt`` and per-trial ground-truth ``material_*``.  Same key → same data.
    Pass a ``simulator`` from ``make_simulator`` to reuse its compiled function.
    """
    from fuzzyjax import __version__

    config = load_pressing_config(config)
    sim = simulator if simulator is not None else make_simulator(config)
    if sim.config != config:
        raise ValueError("simulator was built for a different config")
    key = jax.random.key(key) if isinstance(key, int) else key
    k_trials, k_sensor = jax.random.split(key)
    traj, material = sample_trials(config, k_trials)
    out = run_batched(sim, traj, material, progress=progress)
    force = np.asarray(sensor_model(config, jnp.asarray(out.ft), k_sensor))
    materials = {name: np.asarray(getattr(material, name)) for name in Material._fields}
    metadata = json.dumps({"config": config.to_dict(), "fuzzyjax_version": __version__,
                           "calibration": {"solimp": [IMP_D0, IMP_DW, IMP_WIDTH_FACTOR * config.max_depth, 0.5, 2.0]}})
    return Trials(x=out.x, v=out.v, force=force, depth_level=np.asarray(traj.level, np.int32),
                  dt=config.physics.sample_dt, contact_force=out.contact, material=materials,
                  metadata=metadata)


def rollout_c(sim: Simulator, traj: Trajectory, material: Material) -> Rollout:
    """One trial with the MuJoCo C library (``mj_step``, float64): the reference for MJX.

    Same model, the same per-step ``solref`` rewrite and the same sampling as ``rollout``;
    ``traj`` and ``material`` hold one trial's parameters (no trial axis).
    """
    c = sim.config
    traj, material = jax.tree.map(lambda a: np.asarray(a, np.float64), (traj, material))
    m = copy.deepcopy(sim.model)
    d = mujoco.MjData(m)
    block, i_force, i_acc = _ids(m)
    finger_mass = m.body_mass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "finger")]
    args = (c.trials.duration, c.pressing.approach_height, np)
    d.qpos[:] = command(traj, 0.0, *args)
    out = {k: np.empty((c.n_samples, 3)) for k in Rollout._fields}
    for step in range(c.n_samples * c.decimation):
        pen = -d.qpos[2]
        factor = material_factor(c, d.qpos[0], d.qpos[1], pen, np)
        m.geom_solref[block] = contact_solref(sim.calibration, material, factor, pen, np)
        d.ctrl[:] = command(traj, step * c.physics.dt, *args)
        k, first = divmod(step, c.decimation)
        if first == 0:
            out["x"][k], out["v"][k] = d.qpos, d.qvel
        mujoco.mj_step(m, d)
        if first == 0:  # mj_step's sensors belong to the state before its integration
            ft_site, acc = d.sensordata[i_force:i_force + 3], d.sensordata[i_acc:i_acc + 3]
            out["ft"][k], out["contact"][k] = -ft_site, finger_mass * acc - ft_site
    return Rollout(**out)


def vertical_press(point, depth, press_time: float, lift_time: float) -> Trajectory:
    """Trajectories of presses straight down at ``point`` (…, 2) to ``depth`` (…,), no scan.

    Leading axes broadcast to a trial axis.  Used to probe the material (force–depth curve,
    hysteresis, surface map) with the same compiled rollout.
    """
    point = jnp.asarray(point, jnp.float32)
    depth = jnp.asarray(depth, jnp.float32)
    shape = jnp.broadcast_shapes(point.shape[:-1], depth.shape)
    point = jnp.broadcast_to(point, (*shape, 2))
    full = lambda v: jnp.full(shape, v, jnp.float32)  # noqa: E731
    return Trajectory(
        level=jnp.zeros(shape, jnp.int32), depth=jnp.broadcast_to(depth, shape), start=point,
        end=point, press_time=full(press_time), lift_time=full(lift_time),
        weave_amplitude=full(0.0), weave_frequency=full(1.0), wobble_amplitude=full(0.0),
        wobble_frequency=full(1.0),
    )


def nominal_material(config: PressingConfig, shape=()) -> Material:
    """The config's material without per-trial spread, broadcast to ``shape``."""
    m = config.material
    full = lambda v: jnp.full(shape, v, jnp.float32)  # noqa: E731
    return Material(force_ref=full(m.force_ref), depth_ref=full(m.depth_ref), exponent=full(m.exponent),
                    damping=full(m.damping), friction=full(m.friction), stiffness_scale=full(1.0),
                    damping_scale=full(1.0))
