"""Synthetic inputs of the benchmarks, shaped like the paper's force-estimation problem.

The premise is ``z = [x, v, v(k+1)]`` of ``n = 3`` axes (``d = 9``), the signal
``u = [a, v, x, 1]`` (``q = 10``), ``m = 3`` force outputs; trials are 199 samples long as in
the simulated data set (2 s at ΔT = 10 ms). The fit workload uses a plain regression problem
instead (:func:`sincos`). Everything is seeded, so every run times the same numbers.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

import fuzzyjax
from fuzzyjax.model import Scaler, init_params
from fuzzyjax.polynomial import n_monomials
from fuzzyjax.sim.pressing.trials import Trials

N_AXES, N_OUTPUTS, DT = 3, 3, 0.01
SAMPLES_PER_TRIAL = 199  # the simulated data set: 200 samples per trial, 199 (z, u) pairs


def _motion(n_trials: int, n_steps: int, seed: int):
    """Positions ``x`` and exact velocities ``v``, each ``(n_trials, n_steps, 3)``: sums of sines."""
    rng = np.random.default_rng(seed)
    t = DT * np.arange(n_steps)[None, :, None, None]
    amp = rng.uniform(0.02, 0.1, (n_trials, 1, N_AXES, 4))
    freq = 2 * np.pi * rng.uniform(0.1, 2.0, (n_trials, 1, N_AXES, 4))
    phase = rng.uniform(0, 2 * np.pi, (n_trials, 1, N_AXES, 4))
    x = (amp * np.sin(freq * t + phase)).sum(-1)
    v = (amp * freq * np.cos(freq * t + phase)).sum(-1)
    return x.astype(np.float32), v.astype(np.float32)


def _force(u):
    # a nonlinear spring-damper with gravity: M a + c v + c3 v^3 + k x + k3 x^3 + M g per axis
    a, v, x = u[..., :N_AXES], u[..., N_AXES : 2 * N_AXES], u[..., 2 * N_AXES : 3 * N_AXES]
    gravity = np.asarray([0.0, 0.0, 9.81], np.float32)
    gravity = np.expand_dims(gravity, tuple(range(a.ndim - 1)))  # per axis, the same for every sample
    return 0.5 * (a + gravity) + 2.0 * v + 40.0 * v**3 + 50.0 * x + 5e3 * x**3


def spring_damper(n: int, seed: int = 0):
    """``n`` samples of one long 3-axis trajectory: ``z (n, 9)``, ``u (n, 10)``, ``y (n, 3)`` (jax arrays)."""
    x, v = _motion(1, n + 1, seed)
    z, u = fuzzyjax.dynamics_inputs(jnp.asarray(x[0]), jnp.asarray(v[0]), DT)
    return z, u, _force(u)


def spring_damper_trials(n_trials: int, seed: int = 0) -> Trials:
    """``n_trials`` trials of ``SAMPLES_PER_TRIAL + 1`` samples as a :class:`fuzzyjax.sim.pressing.trials.Trials`
    (noise-free force; depth levels 0, 1, 2 in turn), for the sweep workload where no simulated
    data set is at hand."""
    x, v = _motion(n_trials, SAMPLES_PER_TRIAL + 1, seed)
    u_a = np.diff(v, axis=1, append=v[:, -1:]) / DT
    force = _force(np.concatenate([u_a, v, x], -1)).astype(np.float32)
    level = (np.arange(n_trials) % 3).astype(np.int32)
    return Trials(x=x, v=v, force=force, depth_level=level, dt=DT, contact_force=force, material={})


def sincos(n: int, seed: int = 0):
    """``n`` samples of ``sin(x0) cos(x1)`` on ``[-3, 3]^2`` (one of the problems the defaults of
    :class:`fuzzyjax.FitConfig` were tuned on): ``z (n, 2)``, ``y (n,)`` with 2 % Gaussian noise
    (of the target's standard deviation), and the noise-free ``y_true (n,)``; float32 NumPy."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(-3.0, 3.0, (n, 2))
    y_true = np.sin(z[:, 0]) * np.cos(z[:, 1])
    y = y_true + 0.02 * y_true.std() * rng.normal(size=n)
    return tuple(a.astype(np.float32) for a in (z, y, y_true))


def tsk4(n: int, seed: int = 0):
    """``n`` samples of a smooth 4-input function on ``[-1, 1]^4`` (the hybrid-epoch peer's data,
    :mod:`benchmarks.anfis_peer`): ``z (n, 4)``, ``y (n,)`` with Gaussian noise of 0.05; float32."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(-1.0, 1.0, (n, 4))
    y = np.sin(np.pi * z[:, 0]) * np.cos(0.5 * np.pi * z[:, 1]) + 0.5 * z[:, 2] ** 2 - 0.3 * z[:, 3]
    y = y + 0.05 * rng.normal(size=n)
    return z.astype(np.float32), y.astype(np.float32)


def random_params(z, u, n_rules: int, degree: int, seed: int = 0) -> fuzzyjax.Params:
    """A random ``n_rules`` IT2 model (uncertain std) whose scaler standardises ``z``, ``u``.

    ``z: (N, d)``, ``u: (N, q)``; centres are standard normal in standardised units and the
    spreads 0.8-1.6, so rules overlap as fitted ones do; ``b`` is random per rule.
    """
    rng = np.random.default_rng(seed)
    d, q = z.shape[1], u.shape[1]
    dtype = z.dtype
    scaler = Scaler(
        z_mean=jnp.mean(z, 0),
        z_scale=jnp.std(z, 0),
        u_scale=jnp.sqrt(jnp.mean(u**2, 0)),
        y_scale=jnp.ones(N_OUTPUTS, dtype),
    )
    sigma = rng.uniform(0.8, 1.6, (n_rules, d))
    theta = rng.normal(0, 0.3, (n_rules, N_OUTPUTS, n_monomials(d, degree) * q))
    params = init_params(
        jnp.asarray(rng.normal(0, 1, (n_rules, d)), dtype),
        jnp.asarray(sigma, dtype),
        jnp.asarray(0.2 * sigma, dtype),
        jnp.asarray(theta, dtype),
        scaler,
        degree=degree,
    )
    return dataclasses.replace(params, raw_b=jnp.asarray(rng.normal(0, 1, params.raw_b.shape), dtype))


def random_intervals(n: int, n_rules: int, seed: int = 0):
    """Firing intervals and rule outputs for type reduction alone: ``w_lower, w_upper, y``, each
    ``(n, n_rules)`` float32 NumPy, with ``0 < w_lower <= w_upper <= 1``."""
    rng = np.random.default_rng(seed)
    w_upper = rng.uniform(0.05, 1.0, (n, n_rules))
    w_lower = w_upper * rng.uniform(0.2, 1.0, (n, n_rules))
    y = rng.normal(0.0, 1.0, (n, n_rules))
    return tuple(a.astype(np.float32) for a in (w_lower, w_upper, y))
