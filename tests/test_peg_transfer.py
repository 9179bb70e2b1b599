"""The peg-transfer scene and the scripted operators: physics sanity, grasp rule, determinism."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fuzzyjax.partner.config import PartnerConfig
from fuzzyjax.partner.policy import demonstrations, draw_setup, episode_runner, run_episodes
from fuzzyjax.schema import from_dict
from fuzzyjax.sim import mjx_ops
from fuzzyjax.sim.peg_transfer import (
    SceneConfig,
    grasp_update,
    make_scene,
    task_outcome,
)
from fuzzyjax.sim.peg_transfer.operators import StyleConfig

SCENE = SceneConfig(duration=24.0)
STEADY = StyleConfig(
    speed=0.05, curvature=0.0, hesitation_prob=0.0, tremor=0.0, reaction=0.2, grip_time=0.3, aim=0.0, spread=0.0
)


@pytest.fixture(scope="module")
def scene():
    return make_scene(SCENE)


def _settle(scene, block_xyz, seconds=0.6):
    """Block released at rest at ``block_xyz`` with no grasp; its position after ``seconds``."""
    mx = mjx_ops.put_model(scene.model)
    d = mjx_ops.make_data(mx)
    d = d.replace(qpos=d.qpos.at[0:3].set(jnp.asarray(block_xyz, jnp.float32)))
    n = round(seconds / scene.config.dt)
    d = jax.jit(lambda d: jax.lax.fori_loop(0, n, lambda _, dd: mjx_ops.step(mx, dd), d))(d)
    return np.asarray(d.qpos[0:3])


@pytest.mark.slow
def test_block_rests_on_its_peg_and_falls_when_released(scene):
    start = np.array([*SCENE.peg_start, scene.geometry.rest_z])  # the pegs' nominal places
    np.testing.assert_allclose(_settle(scene, start), start, atol=2e-4)
    # released in the air beside the pegs: it falls to the board
    fallen = _settle(scene, [0.0, 0.05, 0.06])
    assert abs(fallen[2] - scene.geometry.rest_z) < 1e-3 and abs(fallen[1] - 0.05) < 5e-3
    # released over the target peg within the hole's clearance: it slides down around the peg
    target = np.array(SCENE.peg_target)
    placed = _settle(scene, [target[0] + 0.003, target[1], 0.05])
    assert abs(placed[2] - scene.geometry.rest_z) < 1e-3
    assert np.linalg.norm(placed[:2] - target) < scene.place_tolerance
    # released with the hole wide of the peg: it lands on the peg top and tips off, not placed
    missed = _settle(scene, [target[0] + 0.012, target[1], 0.05], seconds=1.0)
    assert np.linalg.norm(missed[:2] - target) > scene.place_tolerance


def test_grasp_rule():
    c = SCENE
    block = jnp.zeros(3)
    near, far = jnp.array([0.004, 0.0, 0.0]), jnp.array([0.02, 0.0, 0.0])
    # closing within reach starts a grasp; closing away from the block does not
    assert bool(grasp_update(False, 0.5, 0.2, near, block, c))
    assert not bool(grasp_update(False, 0.5, 0.2, far, block, c))
    # jaws already closed (no closing event) do not pick up a block they are moved onto
    assert not bool(grasp_update(False, 0.2, 0.2, near, block, c))
    # a held block stays held while closed, even when it lags behind, and is let go on opening
    assert bool(grasp_update(True, 0.2, 0.2, far, block, c))
    assert not bool(grasp_update(True, 0.2, 0.5, near, block, c))


def _config(**kw):
    base = {
        "scene": SCENE,
        "demos_per_operator": 2,
        "episodes": 2,
        "chunk_size": 2,
        "operators": dataclasses.replace(PartnerConfig().operators, a=STEADY, b=STEADY),
    }
    return PartnerConfig(**{**base, **kw})


def test_scripted_perfect_transfer_succeeds(scene):
    cfg = _config()
    runner = episode_runner(scene, "scripted", cfg)
    episodes, left, right, keys = draw_setup(cfg, STEADY, jax.random.key(3), 3)
    rec = run_episodes(runner, episodes, left, right, keys, 3)
    out = task_outcome(rec, np.asarray(episodes.peg_target), scene)
    assert out.success.all(), out
    assert np.all(out.completion_s < SCENE.duration - 2.0)
    # the hand-over happened: both hands held the block at some step, and at the same time
    assert (rec.held_left & rec.held_right).any(axis=1).all()


@pytest.mark.slow
def test_demonstrations_reproducible_from_seed(scene):
    cfg = _config(operators=PartnerConfig().operators)
    runner = episode_runner(scene, "scripted", cfg)
    a, eps_a, who = demonstrations(cfg, scene, runner)
    b, eps_b, _ = demonstrations(cfg, scene, runner)
    np.testing.assert_array_equal(a.command_right, b.command_right)
    np.testing.assert_array_equal(a.block, b.block)
    np.testing.assert_array_equal(eps_a.peg_target, eps_b.peg_target)
    assert who.tolist() == [0, 0, 1, 1]
    c, _, _ = demonstrations(dataclasses.replace(cfg, seed=1), scene, runner)
    assert not np.array_equal(a.command_right, c.command_right)


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match=r"scene\.control_dt"):
        from_dict(PartnerConfig, {"scene": {"control_dt": 0.005}})
    with pytest.raises(ValueError, match=r"operators\.c\.speed"):
        from_dict(PartnerConfig, {"operators": {"c": {"speed": 0.0}}})
    with pytest.raises(ValueError, match="models"):
        from_dict(PartnerConfig, {"models": ["kelvin"]})
    with pytest.raises(ValueError, match="unknown key"):
        from_dict(PartnerConfig, {"episode": 3})
