"""The shared-control experiment: demonstrations → partner models → closed loop.

Protocol (``configs/partner.yaml``): operators A and B each demonstrate both hands
(``demos_per_operator`` randomised episodes, a stratified ``holdout_fraction`` kept out of the fit);
every partner model (IT2 PFMBL, the type-1 polynomial and T-S baselines) fits ``h_mt`` and ``h_ga`` on
the training demonstrations and is scored by its trajectory error on the held-out ones; the unseen
operator C then runs ``episodes`` randomised poses with the partner on the right hand, and the same
episodes alone. Measures (:mod:`fuzzyjax.partner.report`): success, completion time and workload, the
operator's *engaged hand-time* (summed over the hands the operator drives, each from leaving its
initial wait to entering its final idle phase, waits for the other hand included) and the hand path
over it; ``workload_reduction = 1 − mean engaged time with the partner / mean engaged time alone`` on
the same episodes (poses, C's style draws and keys shared by the two conditions).
"""

from __future__ import annotations

import logging
import time
from typing import Any

import jax
import numpy as np

from fuzzyjax.partner.config import PartnerConfig
from fuzzyjax.partner.policy import (
    PartnerModels,
    demo_dataset,
    demonstrations,
    draw_setup,
    episode_runner,
    fit_partner,
    replay,
    run_episodes,
    split_demos,
)
from fuzzyjax.sim.peg_transfer import Record, Scene, make_scene, task_outcome

logger = logging.getLogger(__name__)


def engaged(record: Record, hand: str) -> tuple[np.ndarray, np.ndarray]:
    """Per episode, a scripted hand's engaged time [s] and path length [m] over that time."""
    phase = np.asarray(getattr(record, f"phase_{hand}"))
    pos = np.asarray(getattr(record, f"p_{hand}"))
    last = phase.max(axis=1, keepdims=True)
    busy = (phase > 0) & ~((phase == last) & (last > 0))
    dt_steps = busy.sum(axis=1)
    step = np.linalg.norm(np.diff(pos, axis=1), axis=-1)
    return dt_steps.astype(float), (step * busy[:, 1:]).sum(axis=1)


def outcome_stats(record: Record, peg_target, scene: Scene) -> dict:
    """Success rate and completion-time statistics of a batch of episodes."""
    out = task_outcome(record, peg_target, scene)
    done = out.completion_s[out.success]
    stat = lambda f: float(f(done)) if done.size else float("nan")
    return {
        "success_rate": float(out.success.mean()),
        "n_episodes": int(out.success.size),
        "completion_s_median": stat(np.median),
        "completion_s_p90": stat(lambda a: np.percentile(a, 90)),
        "success": out.success,
        "completion_s": out.completion_s,
    }


def trajectory_error(models: PartnerModels, x, v, theta, mask, record: Record, scene: Scene) -> dict:
    """Held-out demonstrations: the models' velocities integrated from the demonstrated start
    on the demonstrated observations (teacher forcing), against the demonstrated commands;
    RMSE per axis [mm], opening RMSE [rad] and one-step velocity RMSE [mm/s], beside the RMS
    of the demonstrated velocity (the error of a partner that stands still)."""
    v_hat, theta_hat = replay(models, x)
    dt = scene.config.control_dt
    cmd = np.asarray(record.command_right[..., :3])
    start = np.broadcast_to(np.asarray(scene.home_right), (cmd.shape[0], 1, 3))
    estimate = start + np.cumsum(v_hat, axis=1) * dt
    pos_err = (estimate - cmd)[mask]
    return {
        "position_rmse_mm": (1e3 * np.sqrt((pos_err**2).mean(axis=0))).tolist(),
        "theta_rmse_rad": float(np.sqrt(((theta_hat - theta)[mask] ** 2).mean())),
        "velocity_rmse_mm_s": (1e3 * np.sqrt(((v_hat - v)[mask] ** 2).mean(axis=0))).tolist(),
        "velocity_rms_mm_s": (1e3 * np.sqrt((v[mask] ** 2).mean(axis=0))).tolist(),
        "estimate": estimate,
        "theta_hat": theta_hat,
    }


def run_partner(config: PartnerConfig) -> dict:
    """Run the whole protocol; returns every measure, the records and the fitted models."""
    tic = time.perf_counter()
    log = lambda msg: logger.info("partner: %s (%.0f s)", msg, time.perf_counter() - tic)
    scene = make_scene(config.scene)
    scripted = episode_runner(scene, "scripted", config)
    demos, demo_eps, who = demonstrations(config, scene, scripted)
    demo_stats = outcome_stats(demos, demo_eps.peg_target, scene)
    log(f"{who.size} demonstrations, success {demo_stats['success_rate']:.2f}")
    x, v, theta, mask = demo_dataset(demos, demo_eps, scene, config.smooth_s, config.grip_lookahead_s)
    train, test = split_demos(who, config.holdout_fraction, config.seed)
    train_mask = np.zeros_like(mask)
    train_mask[train] = mask[train]
    held_out = jax.tree.map(lambda a: a[test], demos)

    key = jax.random.fold_in(jax.random.key(config.seed), 7)
    episodes, left, right, keys = draw_setup(config, config.operators.c, key, config.episodes)
    alone = run_episodes(scripted, episodes, left, right, keys, config.chunk_size, label="operator C alone")
    target = np.asarray(episodes.peg_target)
    results: dict[str, Any] = {"demonstrations": demo_stats, "alone": outcome_stats(alone, target, scene)}
    t_l, path_l = engaged(alone, "left")
    t_r, path_r = engaged(alone, "right")
    results["alone"].update(engaged_s=(t_l + t_r) * config.scene.control_dt, path_m=path_l + path_r)
    log(f"operator alone: success {results['alone']['success_rate']:.2f}")

    partner = episode_runner(scene, "partner", config)
    models, records = {}, {"demonstrations": demos, "held_out": held_out, "alone": alone}
    for name in config.models:
        fitted = fit_partner(x, v, theta, train_mask, name, config.fit, config.seed)
        log(f"fitted {name}: {fitted.motion.n_rules} / {fitted.gripper.n_rules} rules")
        err = trajectory_error(fitted, x[test], v[test], theta[test], mask[test], held_out, scene)
        rec = run_episodes(
            partner, episodes, left, fitted, keys, config.chunk_size, label=f"operator C + {name}", right_batched=False
        )
        stats = outcome_stats(rec, target, scene)
        t_l, path_l = engaged(rec, "left")
        stats.update(engaged_s=t_l * config.scene.control_dt, path_m=path_l, trajectory=err)
        stats["workload_reduction"] = float(1.0 - stats["engaged_s"].mean() / results["alone"]["engaged_s"].mean())
        stats["path_reduction"] = float(1.0 - stats["path_m"].mean() / results["alone"]["path_m"].mean())
        results[name] = stats
        models[name], records[name] = fitted, rec
        log(
            f"{name}: success {stats['success_rate']:.2f}, median {stats['completion_s_median']:.1f} s, "
            f"workload reduction {stats['workload_reduction']:.2f}"
        )
    results["episodes"] = jax.tree.map(np.asarray, episodes)
    results["demo_split"] = {"train": train, "test": test, "operator": who}
    results["wall_s"] = time.perf_counter() - tic
    return {"results": results, "records": records, "models": models, "scene": scene}
