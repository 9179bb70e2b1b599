"""Tests of the MJX finger-pressing simulator against closed-form laws and C MuJoCo.

All batched runs use 12 trials (the small config's chunk size), so the vmapped rollout is
compiled once for the module, and once more with relaxation; the single-trial rollout is
compiled once more.
"""

import hashlib
import os
from importlib.metadata import version
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pressing_probes
import pytest
import scipy.optimize

from fuzzyjax import cli, memory
from fuzzyjax.schema import load_config
from fuzzyjax.sim import PressingConfig, pressing, simulate
from fuzzyjax.sim.pressing.trials import Trials

SMALL = Path(__file__).parents[1] / "configs" / "pressing_small.yaml"
SMALL_CLEAN = Path(__file__).parents[1] / "configs" / "pressing_small_clean.yaml"
PAPER = Path(__file__).parents[1] / "configs" / "pressing.yaml"
BATCH = 12
HOLD = slice(88, 112)  # samples in the middle of a 0.8 s press / 0.8 s lift probe (2 s trial)
# Prony terms (g_i, τ_i [s]) of the relaxation tests, g_∞ = 0.75: short enough that a 2 s probe
# shows the whole decay.
RELAXATION = np.array([[0.15, 0.1], [0.1, 0.5]])
# SHA-256 of the small set's arrays (seed 7) as the purely elastic simulator (the code before the
# relaxation state existed) gave them on this project's CPU with these library versions.
ELASTIC_VERSIONS = ("0.10.2", "4.0.1", "3.17.0", "cpu")
# per XLA:CPU LLVM optimisation level (the suite runs at 0: conftest.py), which changes the bits; the
# level-0 digests were recorded from the same program whose default-level digests still matched
ELASTIC_DIGESTS = {
    "default": {
        "x_true": "52781aa094f3b3259a262700b84fae5e6d9ef73f4cdd6a6fcb92729669c582fa",
        "v_true": "3df2cfa7574f884a79fbce2198a45dd4914b2d3d9c2fa4b29a927ab2dfab3229",
        "contact_force": "ee142a374089139219eb597021a15ad3e44e506c7c10d614744157633b04ae7a",
        "force": "2c4cdf250e29598423c921594f431b8c36ffee197effcb1fbde65f69bdb48b8d",
    },
    "0": {
        "x_true": "1e55bc2ec2ebbabcfbeb9cfa037159c585a717471f40da434d6590824f2df6d1",
        "v_true": "406fe178a01574352521bd54413f5e6c2282b963d14b3b17ce61036c179113d6",
        "contact_force": "47d2e261a4d3cd07d5d51d3e87a8a9bdd0e88302c1c1cec0406936763963eb07",
        "force": "ba4eda23029706db39c22b2f5214b8d6bba16cbbca7fbad27224797ec6f9b51e",
    },
}


@pytest.fixture(scope="module")
def config() -> PressingConfig:
    c = load_config(PressingConfig, SMALL)
    assert c.n_trials == BATCH and c.physics.chunk_size == BATCH
    return c


@pytest.fixture(scope="module")
def sim(config):
    return pressing.make_simulator(config)


@pytest.fixture(scope="module")
def dataset(config, sim) -> Trials:
    return simulate(config, 7, simulator=sim)


@pytest.fixture(scope="module")
def relaxed_sim(config):
    return pressing.make_simulator(load_config(PressingConfig, config, [f"material.relaxation={RELAXATION.tolist()}"]))


def probe(sim, points, depths, damping=None, press=0.8, lift=0.8):
    """Run vertical presses (padded to BATCH trials) with the nominal material."""
    points, depths = np.broadcast_arrays(np.asarray(points, float), np.asarray(depths, float)[..., None])
    n = depths.shape[0]
    assert n <= BATCH
    pad = lambda a: np.concatenate([a, np.repeat(a[-1:], BATCH - n, 0)])
    traj = pressing_probes.vertical_press(pad(points), pad(depths[:, 0]), press, lift)
    mat = pressing_probes.nominal_material(sim.config, (BATCH,))
    if damping is not None:
        mat = mat._replace(damping=jnp.full((BATCH,), damping, jnp.float32))
    out = pressing.run_batched(sim, traj, mat)
    return jax.tree.map(lambda a: a[:n], out)


def test_zero_force_out_of_contact(dataset, config):
    height = dataset.x[..., 2]
    free = height > 1e-4
    assert free.sum() > 0.1 * free.size  # approach and lift phases exist
    # exactly zero up to float32 round-off of m·a − F_site (~1e-8 N)
    assert np.abs(dataset.contact_force[free]).max() < 1e-6
    # The noisy reading is the finger weight plus bias/drift/noise, not a contact force.
    weight = config.robot.finger_mass * 9.81
    fz = dataset.force[..., 2][free]
    assert abs(np.median(fz) + weight) < 0.1
    pressed = dataset.contact_force[height < -5e-4][:, 2]
    assert np.mean(pressed > 0) > 0.99 and np.median(pressed) > 1.0


def test_static_force_depth_curve_matches_law(sim, config):
    """Quasi-static N-vs-mm at three depths equals F_ref (pen/d_ref)^p s(x, y, pen) within 0.5 %."""
    depths = np.array([0.001, 0.002, 0.003, 0.004, 0.0045])
    out = probe(sim, [0.0, 0.0], depths, damping=0.0)
    pen = -out.x[:, HOLD, 2].mean(1)
    force = out.contact[:, HOLD, 2].mean(1)
    law = pressing.static_force(config, 0.0, 0.0, pen)
    np.testing.assert_allclose(force, law, rtol=5e-3)
    assert np.all(np.diff(force) > 0)
    # The numbers of the physical spec, independent of the code: 8 N at 3 mm, p = 1.6.
    m = config.material
    s0 = pressing.material_factor(config, 0.0, 0.0, 0.0, np)
    np.testing.assert_allclose(force / s0, m.force_ref * (pen / m.depth_ref) ** m.exponent, rtol=5e-3)
    assert 1.0 < force[0] < 2.5 and 15.0 < force[-1] < 25.0


def test_force_monotone_and_clearly_nonlinear(sim, config):
    static = probe(sim, [0.0, 0.0], [0.0045], damping=0.0)
    pen, rate, fz = -static.x[0, :, 2], -static.v[0, :, 2], static.contact[0, :, 2]
    loading = (pen > 0) & (rate > 1e-4)
    assert np.all(np.diff(fz[loading]) > 0) and np.all(np.diff(pen[loading]) > 0)  # monotone in depth
    out = probe(sim, [0.0, 0.0], [0.0045])
    pen, rate, fz = -out.x[0, :, 2], -out.v[0, :, 2], out.contact[0, :, 2]
    touch = pen > 0
    design = np.stack([pen[touch], rate[touch], np.ones(touch.sum())], 1)
    coef, *_ = np.linalg.lstsq(design, fz[touch], rcond=None)
    residual = fz[touch] - design @ coef
    peak = fz.max()
    # A linear Kelvin–Voigt fit misses by > 4 % RMS of the peak (measured 5.6 %) ...
    assert np.sqrt(np.mean(residual**2)) > 0.04 * peak
    # ... with structure, not noise: the residual is smooth in time (lag-1 autocorrelation
    # near 1) and convex in depth (the law stiffens; a linear spring cannot).
    lag1 = np.corrcoef(residual[:-1], residual[1:])[0, 1]
    assert lag1 > 0.9 and np.polyfit(pen[touch], residual, 2)[0] > 0
    # The configured law (static + Hunt–Crossley damping) leaves < 1 % of the peak.
    m = config.material
    s = pressing.material_factor(config, 0.0, 0.0, pen[touch], np)
    law = s * (m.force_ref + m.damping * rate[touch]) * (pen[touch] / m.depth_ref) ** m.exponent
    assert np.sqrt(np.mean((fz[touch] - law) ** 2)) < 0.01 * peak


def test_loading_differs_from_unloading(sim):
    out = probe(sim, [0.0, 0.0], [0.003], press=0.4, lift=0.4)
    pen, rate, fz = -out.x[0, :, 2], -out.v[0, :, 2], out.contact[0, :, 2]
    probe_depth = 0.0015
    load = (rate > 1e-3) & (pen > 0)
    unload = (rate < -1e-3) & (pen > 0)
    f_load = np.interp(probe_depth, pen[load], fz[load])
    order = np.argsort(pen[unload])
    f_unload = np.interp(probe_depth, pen[unload][order], fz[unload][order])
    assert f_load > 1.3 * f_unload  # measured ≈ 1.9× at ±10 mm/s
    # With zero damping the two branches coincide (the loop is viscous, not numerical).
    out0 = probe(sim, [0.0, 0.0], [0.003], damping=0.0, press=0.4, lift=0.4)
    pen0, rate0, f0 = -out0.x[0, :, 2], -out0.v[0, :, 2], out0.contact[0, :, 2]
    l0, u0 = (rate0 > 1e-3) & (pen0 > 0), (rate0 < -1e-3) & (pen0 > 0)
    o0 = np.argsort(pen0[u0])
    assert abs(np.interp(probe_depth, pen0[l0], f0[l0]) / np.interp(probe_depth, pen0[u0][o0], f0[u0][o0]) - 1) < 0.03


def test_stiffness_differs_over_surface(sim, config):
    soft, stiff, inclusion = (-0.03, 0.008), (0.015, 0.004), tuple(config.inclusion.center)
    outside = (0.0, 0.0)
    points = np.array([soft, stiff, soft, stiff, outside, inclusion, outside, inclusion])
    depths = np.array([0.002, 0.002, 0.004, 0.004, 0.0015, 0.0015, 0.0045, 0.0045])
    out = probe(sim, points, depths, damping=0.0)
    pen = -out.x[:, HOLD, 2].mean(1)
    force = out.contact[:, HOLD, 2].mean(1)
    law = pressing.static_force(config, points[:, 0], points[:, 1], pen)
    np.testing.assert_allclose(force, law, rtol=5e-3)
    # Force per unit law-at-nominal stiffness = the local stiffness s(x, y, pen).
    m = config.material
    s = force / (m.force_ref * (pen / m.depth_ref) ** m.exponent)
    assert s[1] / s[0] > 1.5 and s[3] / s[2] > 1.5  # field: soft vs stiff region
    # The inclusion is felt only deep: shallow ≈ field only, deep ≈ (1 + gain) more.
    field = pressing.material_factor(config, points[:, 0], points[:, 1], 0.0, np)
    shallow, deep = s[5] / field[5], s[7] / field[7]
    assert shallow < 1.3 and deep > 1 + 0.7 * config.inclusion.gain and deep - shallow > 0.8
    assert abs(s[6] / field[6] - 1) < 0.01


def test_depth_levels_distinct(dataset, config):
    pen = -dataset.x[..., 2]
    hold = pen.max(1)  # deepest achieved penetration per trial
    level = dataset.depth_level
    np.testing.assert_array_equal(level, np.repeat([0, 1, 2], config.trials.per_level))
    for lo, hi in ((0, 1), (1, 2)):
        assert hold[level == lo].max() < hold[level == hi].min()
    peak = dataset.contact_force[..., 2].max(1)
    medians = [np.median(peak[level == k]) for k in range(3)]
    assert medians[0] < medians[1] < medians[2]
    assert 1.0 < medians[0] and medians[2] < 60.0  # a fingertip F/T range: up to tens of N


def test_friction_bounded_by_block_coefficient(dataset, config):
    fz = dataset.contact_force[..., 2]
    pressed = fz > 1.0
    ratio = np.abs(dataset.contact_force[..., :2])[pressed].max(-1) / fz[pressed]
    mu = config.material.friction
    # The pyramidal cone bounds each tangential axis by μ·Fn (the block's μ, not the tip's).
    assert ratio.max() <= mu * 1.01 and np.median(ratio) > 0.2 * mu  # scanning drags


def test_vmapped_equals_single_trial(sim, config):
    """Equal up to float32 re-association between the two compiled programs (measured 3e-3 N)."""
    traj, mat = pressing.sample_trials(config, jax.random.key(3))
    batched = sim.batched(traj, mat)
    single = jax.jit(sim.rollout)
    for i in (0, 5, 11):
        one = single(*jax.tree.map(lambda a: a[i], (traj, mat)))
        np.testing.assert_allclose(batched.x[i], one.x, atol=1e-6)
        np.testing.assert_allclose(batched.v[i], one.v, atol=1e-4)
        for name in ("ft", "contact"):
            peak = np.abs(getattr(one, name)).max()
            np.testing.assert_allclose(
                getattr(batched, name)[i], getattr(one, name), atol=0.01 + 1e-3 * peak, err_msg=name
            )


def test_mjx_matches_c_mujoco(sim, config):
    """Tolerance: position 1e-6 m, velocity 1e-4 m/s, forces 0.02 N + 0.2 % of the peak."""
    assert_mjx_matches_c(sim, config)


def test_mjx_matches_c_mujoco_with_relaxation(relaxed_sim, config):
    """The same with the Prony state: C MuJoCo with the recurrence written out in NumPy float64."""
    assert_mjx_matches_c(relaxed_sim, config)


def assert_mjx_matches_c(sim, config):
    traj, mat = pressing.sample_trials(config, jax.random.key(11))
    mjx_out = sim.batched(traj, mat)
    for i in (0, 6, 11):  # one trial per depth level
        ref = pressing_probes.rollout_c(sim, *jax.tree.map(lambda a: a[i], (traj, mat)))
        np.testing.assert_allclose(mjx_out.x[i], ref.x, atol=1e-6)
        np.testing.assert_allclose(mjx_out.v[i], ref.v, atol=1e-4)
        for name in ("ft", "contact"):
            peak = np.abs(getattr(ref, name)).max()
            np.testing.assert_allclose(
                getattr(mjx_out, name)[i], getattr(ref, name), atol=0.02 + 2e-3 * peak, err_msg=name
            )
        assert np.abs(ref.contact[:, 2]).max() > 1.0  # the comparison covers real contact


def hereditary_integral(t, f_static, terms):
    """``∫_0^t G(t − u) dF_s(u)`` on the sample grid by the midpoint rule (NumPy), from rest."""
    g, tau = terms[:, 0], terms[:, 1]
    relaxation_function = lambda s: (1 - g.sum()) + (g * np.exp(-s[..., None] / tau)).sum(-1)
    lag = t[:, None] - 0.5 * (t[1:] + t[:-1])[None, :]  # (T, T-1): sample time − step midpoint
    weights = np.where(lag > 0, relaxation_function(np.maximum(lag, 0.0)), 0.0)
    return weights @ np.diff(f_static)


@pytest.mark.slow
def test_relaxation_ramp_and_hold(relaxed_sim, config):
    """Press in 0.3 s and hold 1.4 s (no damping): the measured normal force follows the
    hereditary integral of the static law over the hold within 0.01 N + 0.2 % of the peak, and
    decays towards g_∞ × the static force with the Prony time constants."""
    points = np.array([(0.0, 0.0), (0.0, 0.0), (0.0, 0.0), config.inclusion.center])
    depths = np.array([0.0015, 0.003, 0.0045, 0.0045])
    press, lift = 0.3, 0.3
    out = probe(relaxed_sim, points, depths, damping=0.0, press=press, lift=lift)
    t = np.arange(config.n_samples) * config.physics.sample_dt
    hold = (t >= press + 0.05) & (t <= config.trials.duration - lift)
    g_inf = 1 - RELAXATION[:, 0].sum()
    for x, fz in zip(out.x, out.contact[..., 2]):
        # the law at the achieved position: the servo lets the tip sink a little as the force relaxes
        f_static = pressing.static_force(config, x[:, 0], x[:, 1], -x[:, 2])
        expected = hereditary_integral(t, f_static, RELAXATION)
        peak = fz.max()
        np.testing.assert_allclose(fz[hold], expected[hold], rtol=0, atol=0.01 + 2e-3 * peak)
        assert fz[hold][-1] < 0.8 * f_static[hold][-1]  # far from the elastic force: a real test
        # Fit c0 + c1 e^{-s/τ1} + c2 e^{-s/τ2} to F/F_s over the hold (s from the end of the ramp),
        # from a start away from the truth: c0 is g_∞ and the τ are the configured ones.
        s, ratio = t[hold] - press, fz[hold] / f_static[hold]
        model = lambda p: p[0] + p[1] * np.exp(-s / p[2]) + p[3] * np.exp(-s / p[4]) - ratio
        fit = scipy.optimize.least_squares(model, [0.9, 0.05, 0.05, 0.05, 1.0], bounds=(0, np.inf)).x
        order = np.argsort(fit[[2, 4]])
        np.testing.assert_allclose(fit[[2, 4]][order], RELAXATION[:, 1], rtol=0.03)
        assert abs(fit[0] - g_inf) < 0.005


def test_without_relaxation_the_program_is_the_elastic_one(dataset, config, sim):
    """``relaxation: []`` (the default) is today's config and compiled program, and its trials are
    bit for bit those of the purely elastic simulator (stored digests, where the versions match)."""
    assert config.material.relaxation == ()
    explicit = load_config(PressingConfig, config, ["material.relaxation=[]"])
    assert explicit == config and pressing.make_simulator(explicit) is sim
    here = (jax.__version__, mujoco.__version__, version("mujoco-mjx"), jax.default_backend())
    if here != ELASTIC_VERSIONS:
        pytest.skip(f"digests recorded with jax, mujoco, mujoco-mjx, backend = {ELASTIC_VERSIONS}, not {here}")
    level = "0" if "--xla_backend_optimization_level=0" in os.environ.get("XLA_FLAGS", "") else "default"
    for name, digest in ELASTIC_DIGESTS[level].items():
        data = np.ascontiguousarray(getattr(dataset, name))
        assert hashlib.sha256(data.tobytes()).hexdigest() == digest, name


def test_deterministic_from_seed(dataset, config, sim):
    again = simulate(config, 7, simulator=sim)
    for name in ("x", "v", "force", "contact_force"):
        np.testing.assert_array_equal(getattr(again, name), getattr(dataset, name))
    other = simulate(config, 8, simulator=sim)
    assert not np.allclose(other.x, dataset.x)


@pytest.mark.slow
def test_chunking_gives_same_trials(dataset, config, sim):
    traj, mat = pressing.sample_trials(config, jax.random.split(jax.random.key(7))[0])
    whole = pressing.run_batched(sim, traj, mat)
    np.testing.assert_array_equal(whole.x, dataset.x_true)
    # the chunk size is how the trials run, not what they are (data files are compared without it)
    for got, want in zip(pressing.run_batched(sim, traj, mat, chunk_size=5), whole):
        np.testing.assert_array_equal(got, want)
    # A trial's parameters depend only on its index, not on the batch it is drawn with.
    bigger = load_config(PressingConfig, {**config.to_dict(), "trials": {"per_level": 6, "duration": 2.0}})
    t2, _ = pressing.sample_trials(bigger, jax.random.key(0))
    t1, _ = pressing.sample_trials(config, jax.random.key(0))
    np.testing.assert_array_equal(t1.start[:4], t2.start[:4])


def test_the_trial_memory_model_matches_the_compiled_program(dataset, config, sim):
    traj, mat = pressing.sample_trials(config, jax.random.key(0))
    compiled = sim.batched.lower(traj, mat).compile().memory_analysis()  # the module's program: cached
    per_trial = (compiled.temp_size_in_bytes + compiled.output_size_in_bytes) / BATCH
    assert 1 / memory.STATED_FACTOR <= sim.trial_bytes / per_trial <= memory.STATED_FACTOR
    assert pressing.auto_chunk_size(sim, BATCH) == BATCH  # a few trials fit any device at once


def test_sensor_model(dataset, config):
    noise = dataset.force - dataset.contact_force
    # Residual = −m(a − g) + bias + drift·t + white noise: detrend per trial, compare to σ.
    t = np.arange(dataset.n_samples) * dataset.dt
    free = dataset.x[..., 2] > 1e-3  # resting above the block: no inertia, no contact
    resid = []
    for i in range(dataset.n_trials):
        r = noise[i, free[i], 0]
        resid.append(r - np.polyval(np.polyfit(t[free[i]], r, 1), t[free[i]]))
    std = np.std(np.concatenate(resid))
    assert abs(std - config.sensor.noise_std) < 0.2 * config.sensor.noise_std
    bias = noise[:, :5, 0].mean(1)
    assert np.std(bias) > 0.3 * config.sensor.bias_std  # per-trial offsets differ


def test_clean_preset_reproduces_the_exact_kinematics(config, sim, dataset):
    clean = load_config(PressingConfig, SMALL_CLEAN)
    assert clean.without_sensing() == config.without_sensing()
    assert pressing.make_simulator(clean) is sim  # sensing acts after the physics: one program
    data = simulate(clean, 7, simulator=sim)
    # the pipeline without kinematic sensing: the physics, then the F/T sensor model
    k_trials, k_sensor = jax.random.split(jax.random.key(7))
    out = pressing.run_batched(sim, *pressing.sample_trials(clean, k_trials))
    for name, ref in (("x", out.x), ("v", out.v), ("x_true", out.x), ("v_true", out.v)):
        np.testing.assert_array_equal(getattr(data, name), ref, err_msg=name)
    np.testing.assert_array_equal(data.force, np.asarray(pressing.sensor_model(clean, out.ft, k_sensor)))
    np.testing.assert_array_equal(data.contact_force, out.contact)
    # the realistic preset: the same trials and F/T noise (the encoder's key is its own)
    np.testing.assert_array_equal(dataset.x_true, data.x)
    np.testing.assert_array_equal(dataset.v_true, data.v)
    np.testing.assert_array_equal(dataset.force, data.force)


def test_measured_kinematics_of_the_realistic_preset(dataset, config):
    enc = config.encoder
    err = dataset.x.astype(np.float64) - dataset.x_true
    # noise ⊕ uniform rounding error (noise of about a count makes the two independent)
    assert abs(err.std() / np.hypot(enc.noise_std, enc.resolution / np.sqrt(12)) - 1) < 0.1
    assert np.abs(err).max() < 6 * enc.noise_std + enc.resolution
    counts = dataset.x.astype(np.float64) / enc.resolution
    np.testing.assert_allclose(counts, np.rint(counts), rtol=0, atol=1e-2)
    # The estimate is the true velocity delayed by ΔT/2 + ΔT/(2K) (8.6 ms) plus noise: the best
    # delay on a 1 ms grid is within 2 ms of it, and what is left is small.
    t = np.arange(dataset.n_samples) * dataset.dt
    rms = lambda a: np.sqrt(np.mean(a**2))

    def delayed(lag):
        return np.stack([[np.interp(t - lag, t, v) for v in trial.T] for trial in dataset.v_true]).transpose(0, 2, 1)

    lags = np.arange(0.0, 0.0201, 0.001)
    misfit = [rms(dataset.v - delayed(lag)) for lag in lags]
    assert enc.cutoff is not None
    predicted = dataset.dt / 2 + dataset.dt / (2 * np.tan(np.pi * enc.cutoff * dataset.dt))
    assert abs(lags[np.argmin(misfit)] - predicted) <= 0.002
    assert min(misfit) < 0.05 * rms(dataset.v_true) and min(misfit) < 0.7 * rms(dataset.v - dataset.v_true)


@pytest.mark.parametrize(
    "override, key",
    [
        ({"pressing": {"depths": [-0.001, 0.002, 0.003]}}, "pressing.depths"),
        ({"pressing": {"depths": [0.002, 0.004, 0.015]}}, "pressing.depths"),
        ({"physics": {"dt": 0.005}}, "physics.dt"),
        ({"material": {"damping": -1}}, "material.damping"),
        ({"material": {"dampingg": 1}}, r"material: unknown key\(s\) \['dampingg'\]"),
        ({"robot": {"kp_z": "stiff"}}, "robot.kp_z"),
        ({"trials": {"per_level": 2.5}}, "trials.per_level"),
        ({"physics": {"sample_dt": 0.0015}}, "physics.sample_dt"),
        ({"sensor": 3}, "sensor"),
        ({"physics": {"chunk_size": 0}}, r"physics\.chunk_size: must be 'auto' or an integer >= 1, got 0"),
    ],
)
def test_bad_config_refused(override, key):
    with pytest.raises(ValueError, match=f"^{key}"):
        load_config(PressingConfig, override)


def test_bad_config_message_and_block_thickness():
    with pytest.raises(ValueError, match=r"^material\.damping: must be >= 0, got -1$"):
        load_config(PressingConfig, {"material": {"damping": -1}})
    with pytest.raises(ValueError, match="block thickness"):
        load_config(PressingConfig, {"block": {"thickness": 0.008}})
    assert load_config(PressingConfig, PAPER).n_trials == 150
    assert load_config(PressingConfig, PAPER) == PressingConfig()  # the YAML spells out the defaults


def test_cli_simulate(tmp_path, dataset, capsys):
    out = tmp_path / "small.npz"
    assert cli.main(["simulate", str(SMALL), "--out", str(out), "--seed", "7"]) == 0
    loaded = Trials.load(out)
    np.testing.assert_array_equal(loaded.force, dataset.force)
    assert loaded.config["trials"]["per_level"] == 4
    bad = tmp_path / "bad.yaml"
    bad.write_text("physics:\n  dt: 0.005\n")
    assert cli.main(["simulate", str(bad), "--out", str(out)]) == 2
    assert cli.main(["simulate", str(tmp_path / "missing.yaml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "physics.dt: unstable time step" in err and "Traceback" not in err
