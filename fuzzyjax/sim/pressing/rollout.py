"""MJX finger-pressing simulator: an H-Man-like robot scanning and pressing a silicone block.

Model (``assets/pressing.xml``; contact: :mod:`fuzzyjax.sim.pressing.contact`): carriages on slide
joints x, y and a pressing axis z, each driven by a position servo (``gravcomp`` on, masses from the
config), and a finger with a spherical tip below a 6-axis F/T site; the joint coordinates are the
tip's position ``q = (x, y, h)``, ``h`` the height of its lowest point above the block surface
(z = 0), so ``pen = -h``. ``force`` is the F/T reading, the wrench the finger applies to the sensor
(contact force − finger mass · (acceleration − gravity): positive ``Fz`` when pressing, the finger
weight ``-m g`` plus inertia out of contact), with white noise, a per-trial bias and drift added after
the physics; ``contact_force`` is the exact noise-free contact force on the tip. With
``material.relaxation`` the block is viscoelastic (:mod:`fuzzyjax.sim.pressing.relaxation`): the
Prony state rides in the scan's carry beside ``mjx.Data``, from a relaxed block at each trial's
start; without terms the carry and the compiled program are the purely elastic ones. The stored ``x``,
``v`` are the tip kinematics as the encoders measure them, also modelled after the physics
(:mod:`fuzzyjax.sim.pressing.sensing`); ``x_true``, ``v_true`` the exact ones. Sample ``k`` (every
``sample_dt``) is the state at ``k·ΔT`` and the sensor values of the forward pass at that state. All
trials run through one ``jax.jit(jax.vmap(trial))`` over a ``lax.scan`` of ``mjx.step``, in chunks of
``physics.chunk_size`` trials through the same compiled function.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from typing import Literal, NamedTuple, cast

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from fuzzyjax import memory
from fuzzyjax.schema import load_config
from fuzzyjax.sim import mjx_ops
from fuzzyjax.sim.batching import run_in_chunks
from fuzzyjax.sim.pressing import contact, relaxation
from fuzzyjax.sim.pressing.config import PressingConfig
from fuzzyjax.sim.pressing.sensing import measure_kinematics, sensor_model
from fuzzyjax.sim.pressing.trials import Trials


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


# --------------------------------------------------------------------------- material


# --------------------------------------------------------------------------- trials


def sample_trials(config: PressingConfig, key: jax.Array) -> tuple[Trajectory, contact.Material]:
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
        u = lambda kk, lohi: jax.random.uniform(kk, (), minval=lohi[0], maxval=lohi[1])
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
            level=lvl,
            depth=depth,
            start=start,
            end=end,
            press_time=press_time,
            lift_time=lift_time,
            weave_amplitude=u(k[6], p.weave_amplitude),
            weave_frequency=u(k[7], p.weave_frequency),
            wobble_amplitude=u(k[8], p.wobble_amplitude),
            wobble_frequency=u(k[9], p.wobble_frequency),
        )
        m = c.material
        s_scale = jnp.exp(m.stiffness_spread * jax.random.normal(k[10], ()))
        d_scale = jnp.exp(m.damping_spread * jax.random.normal(k[11], ()))
        mat = contact.Material(
            force_ref=m.force_ref * s_scale,
            depth_ref=jnp.float32(m.depth_ref),
            exponent=jnp.float32(m.exponent),
            damping=m.damping * d_scale,
            friction=jnp.float32(m.friction),
            stiffness_scale=s_scale,
            damping_scale=d_scale,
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
    ``jax.jit(jax.vmap(rollout))`` over a leading trial axis.  ``config`` is the config it was
    built for with ideal sensors (``PressingConfig.without_sensing``): the sensor models act
    after the physics, so one simulator serves every ``sensor`` and ``encoder`` setting.
    """

    config: PressingConfig
    model: mujoco.MjModel
    calibration: contact.Calibration
    rollout: Callable[[Trajectory, contact.Material], Rollout]
    batched: Callable[[Trajectory, contact.Material], Rollout]
    trial_bytes: int  # device bytes of one trial of ``batched`` (fuzzyjax.memory.sim_trial_bytes)


def make_simulator(config) -> Simulator:
    """Build the model, contact.calibrate it and define the (jitted, vmapped) rollout.

    Cached per config up to its sensing, so repeated ``simulate`` calls with configs that differ
    at most in ``sensor`` and ``encoder`` compile once.
    """
    return _make_simulator(load_config(PressingConfig, config).without_sensing())


@functools.lru_cache(maxsize=8)
def _make_simulator(config: PressingConfig) -> Simulator:
    model = contact.build_model(config)
    calib = contact.calibrate(model, config)
    calib_j = contact.Calibration(*(jnp.asarray(a, jnp.float32) for a in calib))
    block, i_force, i_acc = contact.model_ids(model)
    finger_mass = float(model.body_mass[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "finger")])
    mx = mjx_ops.put_model(model)
    dt, decim, n_samples = config.physics.dt, config.decimation, config.n_samples
    duration, h0 = config.trials.duration, config.pressing.approach_height
    # Without relaxation terms the state is the empty tuple and the program is the purely elastic one.
    prony = None
    if config.material.relaxation:
        coef = relaxation.prony_coefficients(config.material.relaxation, dt)
        prony = relaxation.Prony(*(jnp.asarray(a, jnp.float32) for a in coef))

    def elastic_force(d, material):
        x, y, pen = d.qpos[0], d.qpos[1], -d.qpos[2]
        return contact.elastic_force(material, contact.material_factor(config, x, y, pen), pen)

    def physics_step(d, state, t, traj, material):
        x, y, pen = d.qpos[0], d.qpos[1], -d.qpos[2]
        factor = contact.material_factor(config, x, y, pen)
        solref = contact.contact_solref(calib_j, material, factor, pen)
        if prony is not None:
            state, ratio = relaxation.relax(prony, state, contact.elastic_force(material, factor, pen))
            solref = solref * jnp.stack([ratio, jnp.float32(1.0)])
        m_t = mx.replace(geom_solref=mx.geom_solref.at[block].set(solref))
        d = d.replace(ctrl=command(traj, t, duration, h0))
        return mjx_ops.step(m_t, d), state

    def rollout(traj: Trajectory, material: contact.Material) -> Rollout:
        q0 = command(traj, 0.0, duration, h0)  # start at rest on the first command: no kick
        d0 = mjx_ops.make_data(mx).replace(qpos=q0, ctrl=q0)
        # Each trial starts from a relaxed block (above it, by the config's approach height).
        state0 = () if prony is None else relaxation.initial_state(prony, elastic_force(d0, material))

        def sample(carry, k):
            d, state = carry
            t0 = k * (decim * dt)

            def inner(carry, j):
                dd, ss, record = carry
                stepped, ss = physics_step(dd, ss, t0 + j * dt, traj, material)
                # ``stepped.sensordata`` is the forward pass at ``dd``'s state: record them
                # together, at the first step of the sample interval.  A select, not a second
                # copy of the step, keeps a single mjx.step in the compiled program.
                ft_site = stepped.sensordata[i_force : i_force + 3]
                acc = stepped.sensordata[i_acc : i_acc + 3]
                now = (dd.qpos, dd.qvel, -ft_site, finger_mass * acc - ft_site)
                record = jax.tree.map(lambda a, b: jnp.where(j == 0, a, b), now, record)
                return (stepped, ss, record), None

            empty = (d.qpos, d.qvel, jnp.zeros(3), jnp.zeros(3))
            (d_next, s_next, record), _ = jax.lax.scan(inner, (d, state, empty), jnp.arange(decim))
            return (d_next, s_next), record

        _, (x, v, ft, contact) = jax.lax.scan(sample, (d0, state0), jnp.arange(n_samples))
        return Rollout(x=x, v=v, ft=ft, contact=contact)

    state = jax.eval_shape(mjx_ops.make_data, mx)
    data_bytes = sum(leaf.size * leaf.dtype.itemsize for leaf in jax.tree.leaves(state))
    trial_bytes = memory.sim_trial_bytes(data_bytes, n_samples)
    full = _full_precision(rollout)
    return Simulator(config, model, calib, full, jax.jit(jax.vmap(full)), trial_bytes)


def _full_precision(fn: Callable) -> Callable:
    """``fn`` traced with float32 matrix products: MJX's own products follow JAX's default, TF32
    on a GPU, where ``m a - F_site`` out of contact would be 1e-4 N instead of ~1e-8 N."""

    def traced(*args):
        with jax.default_matmul_precision("highest"):
            return fn(*args)

    return traced


def run_batched(
    sim: Simulator, traj: Trajectory, material: contact.Material, chunk_size: int | Literal["auto"] | None = None
) -> Rollout:
    """Run all trials through ``sim.batched`` in chunks of equal size (one compilation).

    ``chunk_size`` (default: the config's ``physics.chunk_size``) trials per chunk; ``"auto"``: as
    many as fit the free memory of the local devices (:func:`auto_chunk_size`).
    Each chunk is split over the local devices when its size allows; the last one is padded
    (:func:`fuzzyjax.sim.batching.run_in_chunks`).  Returns NumPy arrays of shape (trials, T, 3).
    """
    size = chunk_size or sim.config.physics.chunk_size
    if size == "auto":
        size = auto_chunk_size(sim, traj.start.shape[0])
    return run_in_chunks(sim.batched, (traj, material), size, label="simulate", unit="trials")


def auto_chunk_size(sim: Simulator, n_trials: int) -> int:
    """Trials per chunk of ``sim.batched`` that fit the free memory of the local devices together,
    evened out over the chunks (:func:`fuzzyjax.memory.batch_size`)."""
    devices = jax.local_devices()
    free = memory.free_bytes(devices[0], sharing=len(devices)) * len(devices)
    return memory.batch_size(sim.trial_bytes, n_trials, free)


def simulate(config, key: jax.Array | int = 0, *, simulator: Simulator | None = None) -> Trials:
    """Simulate the pressing data set of ``config`` (path, dict or ``PressingConfig``).

    Returns ``Trials`` with ``x, v, force, contact_force, x_true, v_true: (trials, T, 3)``,
    ``depth_level``, ``dt = sample_dt`` and per-trial ground-truth ``material_*``.  Same key → same
    data.  Pass a ``simulator`` from ``make_simulator`` to reuse its compiled function (built for
    any config that differs from this one at most in ``sensor`` and ``encoder``).
    """
    from fuzzyjax.version import __version__

    config = load_config(PressingConfig, config)
    sim = simulator if simulator is not None else make_simulator(config)
    if sim.config != config.without_sensing():
        raise ValueError("simulator was built for a different config")
    seed = key if isinstance(key, int) else None
    key = jax.random.key(key) if isinstance(key, int) else key
    k_trials, k_sensor = jax.random.split(key)
    # The encoder's own stream, leaving split's two keys as they are: 2, as fold_in(key, 0) and
    # fold_in(key, 1) are those two keys under JAX's partitionable threefry.
    k_encoder = jax.random.fold_in(key, 2)
    traj, material = sample_trials(config, k_trials)
    out = run_batched(sim, traj, material)
    force = np.asarray(sensor_model(config, jnp.asarray(out.ft), k_sensor))
    x, v = measure_kinematics(
        jnp.asarray(out.x), jnp.asarray(out.v), config.physics.sample_dt, config.encoder, k_encoder
    )
    materials = {name: np.asarray(getattr(material, name)) for name in contact.Material._fields}
    metadata = json.dumps(
        {
            "config": config.to_dict(),
            "seed": seed,
            "fuzzyjax_version": __version__,
            "calibration": {
                "solimp": [contact.IMP_D0, contact.IMP_DW, contact.IMP_WIDTH_FACTOR * config.max_depth, 0.5, 2.0]
            },
        }
    )
    # run_batched returns the Rollout's leaves as NumPy arrays
    return Trials(
        x=np.asarray(x),
        v=np.asarray(v),
        force=force,
        depth_level=np.asarray(traj.level, np.int32),
        dt=config.physics.sample_dt,
        contact_force=cast(np.ndarray, out.contact),
        material=materials,
        metadata=metadata,
        x_true=cast(np.ndarray, out.x),
        v_true=cast(np.ndarray, out.v),
    )
