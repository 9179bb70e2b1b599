"""The shared-control experiment: demonstrations → partner models → closed loop (``docs/partner.md``).

For every seed of ``seeds`` (fresh demonstrations, episodes and fits each):

1. human–human demonstrations, ``demos_per_operator`` per pair of ``demo_pairs`` (A's left hand with
   B's right and B's left with A's right), a stratified ``holdout_fraction`` kept out of the fit;
2. every partner model (IT2 PFMBL, the type-1 polynomial and T-S baselines) fits ``h_mt`` and ``h_ga``
   for every candidate of ``tuning`` and is scored by its trajectory error on the held-out
   demonstrations;
3. **validation**: the validation operator D runs ``validation_episodes`` episodes alone and with every
   candidate partner; per model the candidate with the most episodes within ``time_limit_s`` (ties:
   the lower mean effective time) is chosen — D is the only operator any setting is chosen on;
4. **test**: the test operator C runs ``episodes`` episodes alone and, once, with each model's chosen
   partner, on the same episodes (poses, C's style draws and keys shared by the conditions).

Per-episode measures: :mod:`fuzzyjax.partner.measures`; their statistics over seeds:
:mod:`fuzzyjax.partner.report`. Each finished seed is kept in ``output/partial/`` (:mod:`fuzzyjax.partial`),
so that the same command after an interruption picks up at the seed it was working on.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from fuzzyjax.partial import Partial, device, fingerprint
from fuzzyjax.partner.config import PartnerConfig
from fuzzyjax.partner.measures import episode_measures
from fuzzyjax.partner.policy import (
    PartnerModels,
    demo_dataset,
    demonstrations,
    draw_setup,
    episode_runner,
    fit_partner,
    make_policy,
    replay,
    run_episodes,
    split_demos,
)
from fuzzyjax.schema import to_dict
from fuzzyjax.sim.peg_transfer import Record, Scene, make_scene, task_outcome

logger = logging.getLogger(__name__)

# fold_in tags of a seed's key: the demonstrations use the pair index (0, 1, ...)
_TEST_TAG, _VALIDATION_TAG, _TRACKER_TAG = 7, 100, 200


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


def tuning_score(measures: dict) -> tuple[float, float]:
    """The validation criterion, larger is better: (share within the limit, − mean effective time)."""
    return float(np.mean(measures["within_limit"])), -float(np.mean(measures["effective_time_s"]))


def _candidates(config: PartnerConfig) -> list[tuple[int | None, tuple[float, float]]]:
    rules = config.tuning.n_rules or (config.fit.clustering.n_rules,)
    bands = config.tuning.grip_bands or (config.grip_band,)
    return list(itertools.product(rules, bands))


def run_seed(config: PartnerConfig, scene: Scene, seed: int, keep_figure: bool) -> dict:
    """One seed of the protocol (module docstring): per-episode measures of every condition
    (``"validation"``, ``"test"``), the tuning table, trajectory errors; with ``keep_figure`` also
    ``"figure"``, what the plots and the recording show (:func:`_figure_data`)."""
    tic = time.perf_counter()
    log = lambda msg: logger.info("partner seed %d: %s (%.0f s)", seed, msg, time.perf_counter() - tic)
    scripted = episode_runner(scene, "scripted", config)
    partner = episode_runner(scene, "partner", config)
    key = jax.random.key(seed)

    demos, demo_eps, who = demonstrations(config, scene, scripted, seed)
    demo_out = task_outcome(demos, demo_eps.peg_target, scene)
    log(f"{who.size} demonstrations, success {demo_out.success.mean():.2f}")
    x, v, theta, mask = demo_dataset(
        demos,
        demo_eps,
        scene,
        config.smooth_s,
        config.grip_lookahead_s,
        config.perception if config.perception.in_demonstrations else None,
        jax.random.fold_in(key, _TRACKER_TAG),
    )
    train, test = split_demos(who, config.holdout_fraction, seed)
    train_mask = np.zeros_like(mask)
    train_mask[train] = mask[train]
    held_out = jax.tree.map(lambda a: a[test], demos)

    def setup(operator: str, tag: int, n: int):
        style = config.operators.style(operator)
        return draw_setup(config, style, style, jax.random.fold_in(key, tag), n)

    def alone(ep, label: str):
        episodes, left, right, keys = ep
        rec = run_episodes(scripted, episodes, left, right, keys, config.chunk_size, label=label)
        target = np.asarray(episodes.peg_target)
        return episode_measures(rec, target, scene, partner=False, time_limit_s=config.time_limit_s)

    def with_partner(ep, policy, alone_measures, label: str):
        episodes, left, _, keys = ep
        rec = run_episodes(partner, episodes, left, policy, keys, config.chunk_size, label=label, right_batched=False)
        target = np.asarray(episodes.peg_target)
        m = episode_measures(rec, target, scene, partner=True, time_limit_s=config.time_limit_s, alone=alone_measures)
        return rec, m

    val_ep, test_ep = setup("d", _VALIDATION_TAG, config.validation_episodes), setup("c", _TEST_TAG, config.episodes)
    val_alone, test_alone = alone(val_ep, "operator D alone"), alone(test_ep, "operator C alone")
    log(f"alone: success D {val_alone['success'].mean():.2f}, C {test_alone['success'].mean():.2f}")

    validation: dict[str, dict] = {"alone": val_alone}
    tests: dict[str, dict] = {"alone": test_alone}
    tuning, trajectory, first_loop = {}, {}, None
    for name in config.models:
        fitted, rows, best = {}, [], None
        for n_rules, band in _candidates(config):
            if n_rules not in fitted:
                fit_cfg = dataclasses.replace(
                    config.fit, clustering=dataclasses.replace(config.fit.clustering, n_rules=n_rules)
                )
                fitted[n_rules] = fit_partner(x, v, theta, train_mask, name, fit_cfg, seed)
            policy = make_policy(fitted[n_rules], band)
            _, m = with_partner(val_ep, policy, val_alone, f"operator D + {name}")
            score = tuning_score(m)
            rows.append(
                {"n_rules": n_rules, "grip_band": list(band), "within_limit": score[0], "mean_effective_s": -score[1]}
            )
            if best is None or score > best[0]:
                best = (score, len(rows) - 1, policy, m)
        assert best is not None
        _, chosen, policy, validation[name] = best
        tuning[name] = {"candidates": rows, "chosen": chosen}
        err = trajectory_error(policy.models, x[test], v[test], theta[test], mask[test], held_out, scene)
        trajectory[name] = err
        rec, tests[name] = with_partner(test_ep, policy, test_alone, f"operator C + {name}")
        first_loop = rec if first_loop is None else first_loop
        log(
            f"{name} ({rows[chosen]}): C success {tests[name]['success'].mean():.2f}, "
            f"within {config.time_limit_s:g} s {tests[name]['within_limit'].mean():.2f}"
        )
    out: dict[str, Any] = {
        "seed": seed,
        "demonstrations": {"success_rate": float(demo_out.success.mean()), "n": int(who.size)},
        "validation": validation,
        "test": tests,
        "tuning": tuning,
        "trajectory": {k: {n: e[n] for n in e if n not in ("estimate", "theta_hat")} for k, e in trajectory.items()},
        "wall_s": time.perf_counter() - tic,
    }
    if keep_figure:
        assert first_loop is not None  # config.models is never empty
        out["figure"] = _figure_data(trajectory[config.models[0]], held_out, first_loop, config)
    return out


_LOOP_FIELDS = ("p_left", "p_right", "block", "theta_left", "theta_right")


def _figure_data(trajectory: dict, held_out: Record, loop: Record, config: PartnerConfig) -> dict[str, np.ndarray]:
    """The first held-out demonstration's commands ``held_out_command_right (1, T, 4)`` with the first
    model's estimate ``estimate (1, T, 3)`` and ``theta_hat (1, T)``, and the first
    ``max(1, record_episodes)`` closed-loop test episodes of that model: ``p_left, p_right, block (n, T, 3)``,
    ``theta_left, theta_right (n, T)``."""
    n = max(1, config.record_episodes)
    out = {
        "held_out_command_right": np.asarray(held_out.command_right[:1]),
        "estimate": np.asarray(trajectory["estimate"][:1]),
        "theta_hat": np.asarray(trajectory["theta_hat"][:1]),
    }
    out.update({k: np.asarray(getattr(loop, k)[:n]) for k in _LOOP_FIELDS})
    return out


_PHASES = ("validation", "test")


def _save_seed(store: Partial, out: dict) -> None:
    arrays = {
        f"{phase}/{c}/{k}": np.asarray(a) for phase in _PHASES for c, m in out[phase].items() for k, a in m.items()
    }
    arrays.update({f"figure/{k}": a for k, a in out.get("figure", {}).items()})
    meta = {k: out[k] for k in ("seed", "demonstrations", "tuning", "trajectory", "wall_s")}
    store.save(f"seed_{out['seed']}", arrays, {**meta, "device": device()})


def _load_seed(store: Partial, seed: int, keep_figure: bool) -> dict | None:
    """Seed ``seed``'s output from an earlier try, ``None`` when there is none (or it lacks the
    figure data ``keep_figure`` asks for)."""
    kept = store.load(f"seed_{seed}")
    if kept is None:
        return None
    arrays, meta = kept
    out: dict[str, Any] = {**meta, **{phase: {} for phase in _PHASES}}
    for key, a in arrays.items():
        part, _, rest = key.partition("/")
        if part == "figure":
            out.setdefault("figure", {})[rest] = a
        else:
            condition, _, measure = rest.partition("/")
            out[part].setdefault(condition, {})[measure] = a
    return out if "figure" in out or not keep_figure else None


def _store(config: PartnerConfig) -> Partial:
    """The run's store of finished seeds, keyed by the config without its output folder and seed
    list (a seed's results depend on neither)."""
    plain = to_dict(config)
    for key in ("output", "seeds"):
        plain.pop(key)
    return Partial(Path(config.output), fingerprint(plain))


def run_partner(config: PartnerConfig) -> dict:
    """Run the protocol over every seed of ``config.seeds``: ``{"seeds": [run_seed(...) ...],
    "scene", "wall_s", "reused"}``; the first seed keeps its figure data (plots, recording).
    Seeds an interrupted earlier try finished are read back from ``output/partial/``;
    ``reused`` maps each (``"seed_<s>"``) to ``{"seconds", "device"}`` of that try, and ``wall_s``
    leaves their time out."""
    tic = time.perf_counter()
    scene = make_scene(config.scene)
    store = _store(config)
    seeds, reused = [], {}
    for i, seed in enumerate(config.seeds):
        out = _load_seed(store, seed, keep_figure=(i == 0))
        if out is None:
            out = run_seed(config, scene, seed, keep_figure=(i == 0))
            _save_seed(store, out)
        else:
            logger.info("partner seed %d: finished by an earlier try, read back", seed)
            reused[f"seed_{seed}"] = {"seconds": out["wall_s"], "device": out.pop("device")}
        seeds.append(out)
    return {"seeds": seeds, "scene": scene, "wall_s": time.perf_counter() - tic, "reused": reused}
