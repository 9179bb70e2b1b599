"""The Robotic Partner: learning from demonstrations and the vectorised closed loop."""

import json

import jax
import numpy as np
import pytest
import rerun as rr
from conftest import EXPERIMENT_LSTSQ

from fuzzyjax.config import ClusteringConfig, FinetuneConfig, FitConfig
from fuzzyjax.partner.config import PartnerConfig
from fuzzyjax.partner.policy import (
    draw_setup,
    episode_runner,
    fit_partner,
    moving_average,
    partner_controller,
    run_episodes,
)
from fuzzyjax.partner.protocol import run_partner
from fuzzyjax.partner.report import HEADLINE, write_partner
from fuzzyjax.sim.peg_transfer import SceneConfig, make_rollout, make_scene

TINY = PartnerConfig(
    scene=SceneConfig(duration=24.0),
    demos_per_operator=6,
    holdout_fraction=0.17,
    episodes=2,
    chunk_size=6,
    models=("it2pfmbl",),
    record_episodes=1,
    fit=FitConfig(
        clustering=ClusteringConfig(n_rules=4),
        lstsq=EXPERIMENT_LSTSQ,
        finetune=FinetuneConfig(method="gradient", epochs=20, batch_size=512, steps_per_epoch=4, patience=5),
    ),
)


@pytest.fixture(scope="module")
def tiny_run():
    return run_partner(TINY)


def test_moving_average_matches_numpy():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(2, 30, 3))
    got = moving_average(a, 5)
    # interior: plain 5-point mean; edges: mean over the samples that exist
    np.testing.assert_allclose(got[:, 2:-2], np.stack([a[:, i - 2 : i + 3].mean(1) for i in range(2, 28)], 1))
    np.testing.assert_allclose(got[:, 0], a[:, :3].mean(1))


@pytest.mark.slow
def test_tiny_end_to_end(tiny_run, tmp_path):
    res = tiny_run["results"]
    assert res["demonstrations"]["success_rate"] == 1.0
    # the fitted models explain the held-out demonstrated velocities better than standing still
    traj = res["it2pfmbl"]["trajectory"]
    err, scale = np.linalg.norm(traj["velocity_rmse_mm_s"]), np.linalg.norm(traj["velocity_rms_mm_s"])
    assert err < 0.8 * scale, (traj["velocity_rmse_mm_s"], traj["velocity_rms_mm_s"])
    stats = res["it2pfmbl"]
    assert stats["n_episodes"] == 2 and 0.0 <= stats["success_rate"] <= 1.0
    # with the partner the operator drives one hand, so the engaged time must drop
    assert stats["workload_reduction"] > 0.2

    files = write_partner(tmp_path, tiny_run, TINY)
    summary = json.loads(files["summary"].read_text())
    assert set(HEADLINE) <= set(summary) and summary["n_episodes"] == 2
    assert all(p.stat().st_size > 0 for p in files["plots"])
    entities = {c.entity_path for c in rr.chunk.RrdReader(files["recording"]).stream()}
    assert {"/episodes/0/right/position", "/episodes/0/theta/left", "/episodes/0/block/path"} <= entities


@pytest.mark.slow
def test_vectorised_closed_loop_equals_single_episode(tiny_run):
    scene = make_scene(TINY.scene)
    models = tiny_run["models"]["it2pfmbl"]
    episodes, left, _, keys = draw_setup(TINY, TINY.operators.c, jax.random.key(5), 2)
    batched = run_episodes(episode_runner(scene, "partner", TINY), episodes, left, models, keys, 2, right_batched=False)
    single = jax.jit(make_rollout(scene, partner_controller(scene, TINY.max_speed)))
    one = jax.tree.map(lambda a: a[1], (episodes, left, keys))
    rec = single(one[0], one[1], models, one[2])
    np.testing.assert_allclose(np.asarray(rec.p_right), batched.p_right[1], atol=2e-5)
    np.testing.assert_allclose(np.asarray(rec.block), batched.block[1], atol=2e-5)
    np.testing.assert_array_equal(np.asarray(rec.held_right), batched.held_right[1])


def test_fit_partner_refuses_unknown_model():
    x = np.zeros((1, 4, 8), np.float32)
    with pytest.raises(ValueError, match="model"):
        fit_partner(x, np.zeros((1, 4, 3)), np.zeros((1, 4)), np.ones((1, 4), bool), "kelvin", FitConfig(), 0)
