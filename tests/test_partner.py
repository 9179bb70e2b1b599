"""The Robotic Partner: measures on constructed records, the jaw hysteresis, the statistics over
seeds, learning from demonstrations and the vectorised closed loop."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml
from conftest import EXPERIMENT_LSTSQ

from fuzzyjax.config import ClusteringConfig, FinetuneConfig, FitConfig
from fuzzyjax.force.docs import TABLES
from fuzzyjax.partner import measures, protocol, report, study, tables
from fuzzyjax.partner.config import OperatorsConfig, PartnerConfig
from fuzzyjax.partner.policy import (
    demo_dataset,
    demonstrations,
    draw_setup,
    episode_runner,
    fit_partner,
    jaw_hysteresis,
    make_policy,
    moving_average,
    partner_controller,
    run_episodes,
)
from fuzzyjax.partner.protocol import run_partner
from fuzzyjax.partner.report import HEADLINE, write_partner
from fuzzyjax.schema import from_dict, to_dict
from fuzzyjax.sim.peg_transfer import Record, SceneConfig, make_rollout, make_scene
from fuzzyjax.sim.peg_transfer.operators import LEFT_PHASES, StyleConfig
from fuzzyjax.stats import paired_difference

SCENE = SceneConfig(duration=24.0)
TINY = PartnerConfig(
    scene=SCENE,
    demos_per_operator=6,
    holdout_fraction=0.17,
    episodes=2,
    validation_episodes=2,
    chunk_size=6,
    models=("it2pfmbl",),
    seeds=(0, 1),
    record_episodes=1,
    fit=FitConfig(
        clustering=ClusteringConfig(n_rules=4),
        lstsq=EXPERIMENT_LSTSQ,
        finetune=FinetuneConfig(method="gradient", epochs=20, batch_size=512, steps_per_epoch=4, patience=5),
    ),
)
DT = SCENE.control_dt
T = 50  # steps of a constructed record
TARGET = np.array([[0.06, 0.0], [0.06, 0.0]])


@pytest.fixture(scope="module")
def scene():
    return make_scene(SCENE)


def _record(scene, phase_left, phase_right, block, held_left, held_right, theta_cmd_right) -> Record:
    """A NumPy Record of 2 episodes × T steps with the given fields, the rest zero."""
    e = len(phase_left)
    z3, z4 = np.zeros((e, T, 3)), np.zeros((e, T, 4))
    cmd_right = z4.copy()
    cmd_right[..., 3] = theta_cmd_right
    rec = Record(
        p_left=z3,
        p_right=z3,
        theta_left=np.zeros((e, T)),
        theta_right=np.zeros((e, T)),
        command_left=z4,
        command_right=cmd_right,
        block=block,
        block_quat=z4,
        held_left=held_left,
        held_right=held_right,
        phase_left=phase_left,
        phase_right=phase_right,
    )
    return jax.tree.map(np.asarray, rec)


def _constructed(scene):
    """Episode 0: the partner takes the block, places it at step 40 and the left goes idle at step
    30. Episode 1: the partner never takes it; the left waits at the hand-over from step 10 on."""
    idle_l, wait = len(LEFT_PHASES) - 1, LEFT_PHASES.index("handover_wait")
    phase = np.zeros((2, T), int)
    phase[0, 2:10], phase[0, 10:20], phase[0, 20:30], phase[0, 30:] = 3, wait, 7, idle_l
    phase[1, 2:10], phase[1, 10:] = 3, wait
    g = scene.geometry
    block = np.zeros((2, T, 3))
    block[..., 2] = g.rest_z + 0.03  # in the air
    block[0, 40:] = [0.06 + 0.002, 0.0, g.rest_z]  # placed 2 mm off the peg
    block[0, 39] = [0.06 + 0.003, 0.0, g.rest_z + 0.01]  # released 3 mm off the peg, just above it
    held_r = np.zeros((2, T), bool)
    held_r[0, 18:40] = True
    held_l = np.zeros((2, T), bool)
    held_l[0, 5:20], held_l[1, 5:] = True, True
    theta = np.full((2, T), SCENE.theta_open)
    theta[0, 16:40] = SCENE.theta_closed  # one closing, one opening
    # episode 1: the jaws chatter around the old midpoint, three closings that hold nothing
    for s in (12, 16, 20):
        theta[1, s : s + 2] = SCENE.theta_closed
    return _record(scene, phase, np.full((2, T), -1), block, held_l, held_r, theta)


def test_engaged_counts_the_wait_of_an_episode_the_partner_never_takes(scene):
    rec = _constructed(scene)
    left_s, _ = measures.engaged(rec, "left", DT)
    # episode 0: busy from step 2 until idle at step 30; episode 1: busy from step 2 to the end,
    # its hand-over wait included (the highest phase it reached is not its idle phase)
    np.testing.assert_allclose(left_s, [28 * DT, 48 * DT])


def test_episode_measures_on_a_constructed_record(scene):
    rec = _constructed(scene)
    alone = {
        "success": np.array([True, False]),
        "completion_s": np.array([1.2, np.nan]),
        "operator_hand_s": np.array([1.5, 1.9]),
    }
    m = measures.episode_measures(rec, TARGET, scene, partner=True, time_limit_s=1.7, alone=alone)
    duration = SCENE.n_steps * DT  # the scene's episode length, not the constructed record's
    np.testing.assert_array_equal(m["success"], [True, False])
    np.testing.assert_allclose(m["completion_s"], [40 * DT, np.nan])
    np.testing.assert_array_equal(m["within_limit"], [40 * DT <= 1.7, False])
    # a failure is recovered alone: the episode length plus the alone run's time (its length when
    # the operator alone failed too), and the alone run's hand-time
    np.testing.assert_allclose(m["effective_time_s"], [40 * DT, duration + duration])
    np.testing.assert_allclose(m["operator_hand_s"], [28 * DT, 48 * DT])
    np.testing.assert_allclose(m["operator_right_s"], [0.0, 0.0])
    np.testing.assert_allclose(m["operator_effort_s"], [28 * DT, 48 * DT + 1.9])
    np.testing.assert_allclose(m["handover_wait_s"], [10 * DT, 40 * DT])
    np.testing.assert_allclose(m["placement_error_mm"][0], 2.0, atol=1e-9)
    np.testing.assert_allclose(m["placement_error_mm"][1], 60.0, atol=1e-9)
    np.testing.assert_allclose(m["release_error_mm"][0], 3.0, atol=1e-9)
    assert np.isnan(m["release_error_mm"][1])
    np.testing.assert_array_equal(m["jaw_switches"], [2, 6])
    np.testing.assert_array_equal(m["jaw_chatter"], [0, 4])
    np.testing.assert_array_equal(m["grasp_retries"], [0, 3])
    assert set(m) == set(measures.DEFINITIONS)

    # alone, a failed episode is its own recovery; the left and right hands both count
    ops = measures.episode_measures(rec, TARGET, scene, partner=False, time_limit_s=27.0)
    np.testing.assert_allclose(ops["effective_time_s"], [40 * DT, 2 * duration])
    hand = ops["operator_hand_s"]
    np.testing.assert_allclose(ops["operator_effort_s"], [hand[0], 2 * hand[1]])


def test_switches_count_state_changes_with_a_dead_band():
    theta = np.array([[1.0, 0.5, 0.2, 0.5, 0.2, 0.9, 0.5, 0.2], [1.0, 0.45, 0.55, 0.45, 0.55, 0.45, 0.55, 1.0]])
    n, closed = measures.switches(theta, 0.3, 0.65)
    # row 0: closed at 2 (0.5 between the thresholds keeps it), open at 5, closed at 7
    np.testing.assert_array_equal(n, [3, 0])
    np.testing.assert_array_equal(closed[0], [0, 0, 1, 1, 1, 0, 0, 1])
    assert not closed[1].any()


def test_jaw_hysteresis_removes_chatter_on_a_scripted_prediction():
    """A predicted opening that closes slowly with a ripple around the midpoint (what h_ga gives
    near the grasp), then opens: one threshold switches on every ripple, the hysteresis once
    each way."""
    t = np.arange(200) * DT
    lo, hi = SCENE.theta_closed, SCENE.theta_open
    mid = 0.5 * (lo + hi)
    ramp = np.clip(1.0 - (t - 1.0) / 5.0, 0.0, 1.0) * (hi - lo) + lo
    ramp[150:] = hi
    opening = ramp + 0.1 * np.sin(2 * np.pi * 3.0 * t)

    def run(close_below, open_above):
        def body(closed, o):
            closed = jaw_hysteresis(closed, o, close_below, open_above)
            return closed, jnp.where(closed, lo, hi)

        _, theta = jax.lax.scan(body, jnp.bool_(False), jnp.asarray(opening, jnp.float32))
        return np.asarray(theta)[None]

    one = run(mid, mid)
    two = run(TINY.grip_close_below, TINY.grip_open_above)
    n_one, _ = measures.switches(one, SCENE.theta_grasp, 0.5 * (SCENE.theta_grasp + hi))
    n_two, _ = measures.switches(two, SCENE.theta_grasp, 0.5 * (SCENE.theta_grasp + hi))
    assert n_one[0] >= 6
    assert n_two[0] == 2


def _fake_seed(rng, shift):
    n = 5
    succ = rng.random(n) < 0.7 + shift
    return {
        name: (
            succ if name == "success" else rng.random(n) < 0.5 if name == "within_limit" else rng.normal(size=n) + shift
        )
        for name in measures.MEASURES
    }


def test_statistics_over_seeds_match_their_definitions():
    rng = np.random.default_rng(0)
    alone = [_fake_seed(rng, 0.0) for _ in range(4)]
    partner = [_fake_seed(rng, 0.2) for _ in range(4)]
    partner[1]["release_error_mm"][:] = np.nan  # a seed with no release: left out of that measure
    got = report.condition_summary(partner)
    eff = np.array([p["effective_time_s"].mean() for p in partner])
    row = got["effective_time_s"]
    ref = paired_difference(eff, np.zeros(4))
    assert row["mean"] == pytest.approx(eff.mean()) and row["n_seeds"] == 4
    assert (row["ci_low"], row["boot_high"]) == pytest.approx((ref["ci_low"], ref["boot_high"]))
    assert row["pooled_median"] == pytest.approx(np.median(np.concatenate([p["effective_time_s"] for p in partner])))
    assert got["release_error_mm"]["n_seeds"] == 3

    cmp = report.comparison(partner, alone)
    d = cmp["differences"]["operator_effort_s"]
    a = np.array([p["operator_effort_s"].mean() for p in partner])
    b = np.array([p["operator_effort_s"].mean() for p in alone])
    assert d["mean_diff"] == pytest.approx((a - b).mean()) and d["n"] == 4
    pooled = lambda runs: np.concatenate([r["success"] for r in runs])
    mc = cmp["mcnemar"]["success"]
    assert mc["a_only"] == int(np.sum(pooled(partner) & ~pooled(alone)))
    assert mc["n"] == 20

    alloc = report.hand_allocation(partner, alone)
    ratio = [p["operator_hand_s"].mean() / q["operator_hand_s"].mean() for p, q in zip(partner, alone, strict=True)]
    np.testing.assert_allclose(alloc["per_seed"], 1 - np.array(ratio))


def test_tables_show_the_summary_numbers():
    rng = np.random.default_rng(1)
    seeds = [
        {"alone": _fake_seed(rng, 0.0), "it2pfmbl": _fake_seed(rng, 0.5), "pfmb": _fake_seed(rng, 0.3)}
        for _ in range(3)
    ]
    phase = report._plain(report.phase_summary([{"test": s} for s in seeds], "test", ("it2pfmbl", "pfmb")))
    text = tables.conditions_markdown(phase, "c", 27.0)
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ") for line in text.splitlines() if line.startswith("| ")}
    assert set(rows) == {"condition", "---", "alone", "it2pfmbl", "pfmb"}
    # the operator-effort column: the mean over seeds of the per-seed means, then its bootstrap interval
    effort = np.mean([s["it2pfmbl"]["operator_effort_s"].mean() for s in seeds])
    col = [c for _, c, *_ in tables.COLUMNS].index("operator effort [s]") + 1
    assert rows["it2pfmbl"][col].startswith(f"{effort:.1f} [")
    paired = tables.paired_markdown(phase)
    line = next(x for x in paired.splitlines() if x.startswith("| it2pfmbl vs alone | success |"))
    a = np.concatenate([s["it2pfmbl"]["success"] for s in seeds])
    b = np.concatenate([s["alone"]["success"] for s in seeds])
    assert f"only a {int(np.sum(a & ~b))}, only b {int(np.sum(~a & b))}" in line
    assert any(x.startswith("| it2pfmbl vs pfmb | jaw chatter |") for x in paired.splitlines())


def test_demonstrations_cross_pair_the_operators(scene):
    """Pair (A, B) puts A's style on the left hand and B's on the right (a stub runner returns
    the styles it was given instead of running the scene)."""
    a, b = StyleConfig(speed=0.01, spread=0.0), StyleConfig(speed=0.5, spread=0.0)
    cfg = PartnerConfig(scene=SCENE, demos_per_operator=3, chunk_size=3, operators=OperatorsConfig(a=a, b=b))
    stub = lambda e, left, right, k: {"left": left.speed, "right": right.speed}
    got, _, who = demonstrations(cfg, scene, stub, seed=0)
    np.testing.assert_allclose(got["left"], [0.01] * 3 + [0.5] * 3, rtol=1e-6)
    np.testing.assert_allclose(got["right"], [0.5] * 3 + [0.01] * 3, rtol=1e-6)
    assert who.tolist() == [0, 0, 0, 1, 1, 1]


def test_moving_average_matches_numpy():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(2, 30, 3))
    got = moving_average(a, 5)
    # interior: plain 5-point mean; edges: mean over the samples that exist
    np.testing.assert_allclose(got[:, 2:-2], np.stack([a[:, i - 2 : i + 3].mean(1) for i in range(2, 28)], 1))
    np.testing.assert_allclose(got[:, 0], a[:, :3].mean(1))


def test_config_errors_name_the_key():
    with pytest.raises(ValueError, match=r"^demo_pairs"):
        from_dict(PartnerConfig, {"demo_pairs": [["a", "z"]]})
    with pytest.raises(ValueError, match=r"^grip_close_below"):
        from_dict(PartnerConfig, {"grip_close_below": 0.8, "grip_open_above": 0.7})
    with pytest.raises(ValueError, match=r"^seeds"):
        from_dict(PartnerConfig, {"seeds": [1, 1]})
    with pytest.raises(ValueError, match=r"^perception\.drop_prob"):
        from_dict(PartnerConfig, {"perception": {"drop_prob": 1.0}})
    with pytest.raises(ValueError, match=r"^tuning\.grip_bands\[0\]"):
        from_dict(PartnerConfig, {"tuning": {"grip_bands": [[0.05, 0.7]]}})
    with pytest.raises(ValueError, match=r"^operators\.d\.handover_drift"):
        from_dict(PartnerConfig, {"operators": {"d": {"handover_drift": -0.01}}})
    with pytest.raises(ValueError, match=r"^perception\.block_noise: must be >= 0"):
        from_dict(PartnerConfig, {"perception": {"block_noise": -0.001}})
    with pytest.raises(ValueError, match=r"^perception\.latency: must be a whole number of control steps"):
        from_dict(PartnerConfig, {"perception": {"latency": 0.05}})
    with pytest.raises(ValueError, match=r"^demos_per_operator: must be >= 2"):
        from_dict(PartnerConfig, {"demos_per_operator": 0})
    assert from_dict(PartnerConfig, {"perception": {"latency": 0.12}}).perception.delay_steps(0.04) == 3


def test_fit_partner_refuses_unknown_model():
    x = np.zeros((1, 4, 8), np.float32)
    with pytest.raises(ValueError, match="model"):
        fit_partner(x, np.zeros((1, 4, 3)), np.zeros((1, 4)), np.ones((1, 4), bool), "kelvin", FitConfig(), 0)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    return run_partner(dataclasses.replace(TINY, output=str(tmp_path_factory.mktemp("tiny"))))


def _seed_output(figure: bool) -> dict:
    rng = np.random.default_rng(0)
    measures_of = lambda: {"success": rng.random(3) < 0.5, "completion_s": np.array([12.0, np.nan, 14.5])}
    out = {
        "seed": 3,
        "demonstrations": {"success_rate": 1.0, "n": 12},
        "validation": {"alone": measures_of(), "it2pfmbl": measures_of()},
        "test": {"alone": measures_of(), "it2pfmbl": measures_of()},
        "tuning": {"it2pfmbl": {"candidates": [{"n_rules": 8, "grip_band": [0.4, 0.7]}], "chosen": 0}},
        "trajectory": {"it2pfmbl": {"theta_rmse_rad": 0.1, "position_rmse_mm": [1.0, 2.0, 3.0]}},
        "wall_s": 2.5,
    }
    if figure:
        out["figure"] = {"estimate": rng.random((1, 5, 3)).astype(np.float32), "theta_left": rng.random((2, 5))}
    return out


def test_a_finished_seed_is_read_back_as_it_was(tmp_path):
    store = protocol._store(dataclasses.replace(TINY, output=str(tmp_path)))
    for figure in (True, False):
        out = _seed_output(figure)
        protocol._save_seed(store, out)
        back = protocol._load_seed(store, 3, keep_figure=figure)
        assert back is not None and back.pop("device") == "cpu (cpu)"
        records = lambda d: {k: d[k] for k in d if k not in ("validation", "test", "figure")}
        assert back.keys() == out.keys() and records(back) == records(out)
        for part in ("validation", "test", "figure")[: 3 if figure else 2]:
            assert back[part].keys() == out[part].keys()
            for k, v in out[part].items():
                for a, b in zip(jax.tree.leaves(back[part][k]), jax.tree.leaves(v)):
                    assert a.dtype == np.asarray(b).dtype and np.array_equal(a, b, equal_nan=True)
    # the figure data the first seed needs is not there: run it again
    assert protocol._load_seed(store, 3, keep_figure=True) is None and protocol._load_seed(store, 4, False) is None
    # the output folder and the seed list do not change a seed's results; any other setting does
    same = protocol._store(dataclasses.replace(TINY, output=str(tmp_path), seeds=(3,)))
    assert same.load("seed_3") is not None
    other = protocol._store(dataclasses.replace(TINY, output=str(tmp_path), episodes=4))
    assert other.load("seed_3") is None


@pytest.mark.slow
def test_an_interrupted_run_resumes_at_its_seed_and_matches_an_uninterrupted_one(tiny_run, tmp_path, monkeypatch):
    cfg = dataclasses.replace(TINY, output=str(tmp_path))
    real, ran = protocol.run_seed, []

    def run_seed(config, scene, seed, keep_figure):
        if seed == 1 and not ran[1:]:
            ran.append("interrupted")
            raise KeyboardInterrupt
        ran.append(seed)
        return real(config, scene, seed, keep_figure)

    monkeypatch.setattr(protocol, "run_seed", run_seed)
    with pytest.raises(KeyboardInterrupt):
        run_partner(cfg)
    resumed = run_partner(cfg)
    assert ran == [0, "interrupted", 1] and set(resumed["reused"]) == {"seed_0"}
    plain = lambda run: {k: v for k, v in report.summary(run, TINY).items() if k != "wall_s"}
    assert json.dumps(plain(resumed)) == json.dumps(plain(tiny_run))
    files = write_partner(tmp_path, resumed, cfg)
    assert not (tmp_path / "partial").exists()
    assert json.loads(files["run"].read_text())["reused_s"].keys() == {"seed_0"}


@pytest.mark.slow
def test_tiny_end_to_end(tiny_run, tmp_path):
    first = tiny_run["seeds"][0]
    assert first["demonstrations"]["success_rate"] == 1.0
    # the fitted models explain the held-out demonstrated velocities better than standing still
    traj = first["trajectory"]["it2pfmbl"]
    err, scale = np.linalg.norm(traj["velocity_rmse_mm_s"]), np.linalg.norm(traj["velocity_rms_mm_s"])
    assert err < 0.8 * scale, (traj["velocity_rmse_mm_s"], traj["velocity_rms_mm_s"])
    # the alone run drives both hands, the partner run only the left
    assert (first["test"]["alone"]["operator_right_s"] > 0).all()
    assert (first["test"]["it2pfmbl"]["operator_right_s"] == 0).all()

    files = write_partner(tmp_path, tiny_run, TINY)
    summary = json.loads(files["summary"].read_text())
    assert set(HEADLINE) <= set(summary) and summary["n_episodes"] == 4 and summary["n_seeds"] == 2
    rows = summary["test"]["conditions"]["it2pfmbl"]
    assert set(measures.MEASURES) <= set(rows) and {"ci_low", "boot_high"} <= set(rows["operator_effort_s"])
    assert set(summary["validation"]["vs_alone"]["it2pfmbl"]["mcnemar"]) == {"success", "within_limit"}
    assert all(p.stat().st_size > 0 for p in files["plots"])
    run = json.loads(files["run"].read_text())
    assert run["tables"] == list(TABLES["partner"]) and all(
        (tmp_path / "tables" / f"{t}.md").is_file() for t in run["tables"]
    )
    rr = pytest.importorskip("rerun")
    entities = {c.entity_path for c in rr.chunk.RrdReader(files["recording"]).stream()}
    assert {"/episodes/0/right/position", "/episodes/0/theta/left", "/episodes/0/block/path"} <= entities


@pytest.mark.slow
def test_tiny_study_runs_and_reads_back(tmp_path, monkeypatch):
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump(to_dict(TINY)))
    # an axis that changes no shape: the points share the programs compiled for tiny_run
    cfg = study.StudyConfig(
        base=str(base), set=("seeds=[0]",), grid=("time_limit_s=[20.0, 27.0]",), output=str(tmp_path / "s")
    )
    first = study.run_study(cfg)
    assert [p for p, _ in first["points"]] == [{"time_limit_s": 20.0}, {"time_limit_s": 27.0}]
    run = json.loads(first["files"]["run"].read_text())
    assert run["protocol"] == "partner_study" and run["tables"] == ["study", "study_paired", "study_points"]
    # a second try runs nothing: every point is read back from its folder
    monkeypatch.setattr("fuzzyjax.partner.protocol.run_partner", lambda config: pytest.fail("ran a finished point"))
    again = study.run_study(cfg)
    assert [s for _, s in again["points"]] == [s for _, s in first["points"]]


@pytest.mark.slow
def test_batched_closed_loop_equals_single_episode(scene):
    demos, eps, _ = demonstrations(TINY, scene, episode_runner(scene, "scripted", TINY), 0)
    x, v, theta, mask = demo_dataset(demos, eps, scene, TINY.smooth_s, TINY.grip_lookahead_s)
    policy = make_policy(fit_partner(x, v, theta, mask, "it2pfmbl", TINY.fit, 0), TINY.grip_band)
    c = TINY.operators.c
    episodes, left, _, keys = draw_setup(TINY, c, c, jax.random.key(5), 2)
    batched = run_episodes(episode_runner(scene, "partner", TINY), episodes, left, policy, keys, 6, right_batched=False)
    single = jax.jit(make_rollout(scene, partner_controller(scene, TINY.max_speed, TINY.perception)))
    one = jax.tree.map(lambda a: a[1], (episodes, left, keys))
    rec = single(one[0], one[1], policy, one[2])
    np.testing.assert_allclose(np.asarray(rec.p_right), batched.p_right[1], atol=2e-5)
    np.testing.assert_allclose(np.asarray(rec.block), batched.block[1], atol=2e-5)
    np.testing.assert_array_equal(np.asarray(rec.held_right), batched.held_right[1])
