"""Outputs of the shared-control experiment: ``summary.json``, Fig. 4-like plots, a Rerun file.

``summary.json`` (:func:`summary`) holds the headline of the first model of ``models`` with the test
operator C at the top level (:data:`HEADLINE`), and under ``"test"`` (operator C) and ``"validation"``
(operator D) per condition (``alone`` and each model) every measure of
:data:`fuzzyjax.partner.measures.DEFINITIONS`: its mean over all episodes of all seeds (``pooled``;
``pooled_median`` for times) and the mean over seeds of the per-seed means (``mean``; per-seed medians
for times in ``median``) with a 95 % t interval (``ci_low``, ``ci_high``) and a percentile-bootstrap one
(``boot_low``, ``boot_high``) over the seeds (:func:`fuzzyjax.stats.paired_difference`); ``vs_alone`` and
``between`` hold the paired differences of the per-seed values, ``mcnemar`` McNemar's exact test of
success and of completion within the limit on the pooled episodes (:func:`fuzzyjax.stats.mcnemar`) and
``hand_allocation`` ``1 − operator hand-time with the partner / alone`` per seed. Also: the tuning table
per seed, the held-out trajectory errors, the definitions, the config, and under ``"per_episode"``
the seeds and, per test condition, the per-seed lists of the episodes' :data:`PER_EPISODE`
measures (what a study pairs between its points: :mod:`fuzzyjax.partner.study`).

The Rerun file holds per episode of the first seed ``episodes/<i>/{left,right,block}/path`` (static
3-D trajectories), ``episodes/<i>/{left,right,block}/position`` (moving points on ``"time"``) and
``episodes/<i>/theta/{left,right}`` (jaw openings on ``"time"``).
"""

from __future__ import annotations

import json
import math
import os
import uuid
from pathlib import Path

import numpy as np

from fuzzyjax.partial import clear as clear_partial
from fuzzyjax.partner.config import PartnerConfig
from fuzzyjax.partner.measures import DEFINITIONS, MEASURES
from fuzzyjax.partner.tables import partner_tables
from fuzzyjax.provenance import run_record, write_run, write_tables
from fuzzyjax.schema import to_dict
from fuzzyjax.stats import mcnemar, paired_difference

HEADLINE = (
    "success_rate",
    "within_limit_rate",
    "effective_time_s_median",
    "operator_effort_change_s",
    "hand_allocation",
    "n_episodes",
    "n_seeds",
)
TIMES = ("completion_s", "effective_time_s")  # also summarised by medians
BINARY = ("success", "within_limit")  # McNemar
_INTERVAL = ("ci_low", "ci_high", "boot_low", "boot_high")
PER_EPISODE = ("success", "within_limit", "operator_effort_s")  # kept per episode in summary.json


def seed_values(per_seed: list[dict], name: str, stat=np.nanmean) -> np.ndarray:
    """``stat`` of measure ``name`` over each seed's episodes: ``(S,)`` (NaN where a seed has
    no finite value)."""
    out = []
    for m in per_seed:
        x = np.asarray(m[name], float)
        out.append(float(stat(x)) if np.isfinite(x).any() else math.nan)
    return np.array(out)


def interval(values: np.ndarray) -> dict:
    """Mean over the finite per-seed ``values (S,)`` with its t and bootstrap intervals (NaN
    for fewer than two seeds)."""
    x = values[np.isfinite(values)]
    if x.size == 0:
        return {"mean": math.nan, **dict.fromkeys(_INTERVAL, math.nan), "n_seeds": 0}
    d = paired_difference(x, np.zeros_like(x))
    return {"mean": d["mean_diff"], **{k: d[k] for k in _INTERVAL}, "n_seeds": d["n"]}


def condition_summary(per_seed: list[dict]) -> dict:
    """Every measure of one condition over seeds (module docstring)."""
    out = {}
    for name in MEASURES:
        pooled = np.concatenate([np.asarray(m[name], float) for m in per_seed])
        finite = pooled[np.isfinite(pooled)]
        row = {"pooled": float(finite.mean()) if finite.size else math.nan, "n_episodes": int(pooled.size)}
        row.update(interval(seed_values(per_seed, name)))
        if name in TIMES:
            row["pooled_median"] = float(np.median(finite)) if finite.size else math.nan
            row["median"] = interval(seed_values(per_seed, name, np.nanmedian))
        out[name] = row
    return out


def comparison(a: list[dict], b: list[dict], measures=MEASURES, binary=BINARY) -> dict:
    """Condition ``a`` against ``b`` on the same episodes: per measure of ``measures`` the paired
    difference of the per-seed means (``a − b``; seeds where either is not finite left out), and
    McNemar's test of the ``binary`` measures on the pooled episodes."""
    diffs = {}
    for name in measures:
        va, vb = seed_values(a, name), seed_values(b, name)
        ok = np.isfinite(va) & np.isfinite(vb)
        diffs[name] = paired_difference(va[ok], vb[ok]) if ok.any() else None
    pooled = lambda runs, name: np.concatenate([np.asarray(m[name], bool) for m in runs])
    tests = {name: mcnemar(pooled(a, name), pooled(b, name)) for name in binary}
    return {"differences": diffs, "mcnemar": tests}


def hand_allocation(partner: list[dict], alone: list[dict]) -> dict:
    """``1 − mean operator hand-time with the partner / alone`` per seed, with its interval: how
    the hands are shared out (about 1/2 for any partner that takes the block), not effort."""
    ratio = seed_values(partner, "operator_hand_s") / seed_values(alone, "operator_hand_s")
    return {**interval(1.0 - ratio), "per_seed": (1.0 - ratio).tolist()}


def phase_summary(seeds: list[dict], phase: str, models: tuple[str, ...]) -> dict:
    """``phase`` ("test" or "validation") over seeds: conditions, comparisons, hand allocation."""
    runs = {c: [s[phase][c] for s in seeds] for c in ("alone", *models)}
    return {
        "conditions": {c: condition_summary(r) for c, r in runs.items()},
        "vs_alone": {m: comparison(runs[m], runs["alone"]) for m in models},
        "between": {f"{a}_vs_{b}": comparison(runs[a], runs[b]) for i, a in enumerate(models) for b in models[i + 1 :]},
        "hand_allocation": {m: hand_allocation(runs[m], runs["alone"]) for m in models},
    }


def _trajectory(seeds: list[dict], name: str) -> dict:
    rows = [s["trajectory"][name] for s in seeds]
    norm = lambda key: np.array([float(np.linalg.norm(r[key])) for r in rows])
    return {
        "theta_rmse_rad": interval(np.array([r["theta_rmse_rad"] for r in rows])),
        "velocity_rmse_mm_s_norm": interval(norm("velocity_rmse_mm_s")),
        "velocity_rms_mm_s_norm": interval(norm("velocity_rms_mm_s")),
        "position_rmse_mm_norm": interval(norm("position_rmse_mm")),
        "per_seed": rows,
    }


def _plain(x):
    """JSON-ready: NumPy scalars as Python numbers, NaN as null."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def summary(run: dict, config: PartnerConfig) -> dict:
    """The machine-readable summary (module docstring)."""
    seeds, main = run["seeds"], config.models[0]
    test = phase_summary(seeds, "test", config.models)
    cond = test["conditions"][main]
    effort = test["vs_alone"][main]["differences"]["operator_effort_s"]
    headline = {
        "success_rate": cond["success"]["pooled"],
        "within_limit_rate": cond["within_limit"]["pooled"],
        "effective_time_s_median": cond["effective_time_s"]["pooled_median"],
        "operator_effort_change_s": effort["mean_diff"] if effort else math.nan,
        "hand_allocation": test["hand_allocation"][main]["mean"],
        "n_episodes": cond["success"]["n_episodes"],
        "n_seeds": len(seeds),
    }
    out = _plain(
        {
            **headline,
            "partner_model": main,
            "test_operator": "c",
            "validation_operator": "d",
            "time_limit_s": config.time_limit_s,
            "test": test,
            "validation": phase_summary(seeds, "validation", config.models),
            "tuning": [{"seed": s["seed"], **s["tuning"]} for s in seeds],
            "demonstrations": [{"seed": s["seed"], **s["demonstrations"]} for s in seeds],
            "trajectory": {m: _trajectory(seeds, m) for m in config.models},
            "definitions": {
                **DEFINITIONS,
                "hand_allocation": "1 - mean operator_hand_s with the partner / alone, per seed",
                "operator_effort_change_s": f"{main} minus alone: mean over seeds of per-seed mean operator_effort_s",
            },
            "per_episode": {
                "seeds": [s["seed"] for s in seeds],
                "test": {
                    c: {m: [np.asarray(s["test"][c][m]).tolist() for s in seeds] for m in PER_EPISODE}
                    for c in ("alone", *config.models)
                },
            },
            "wall_s": run["wall_s"],
            "config": to_dict(config),
        }
    )
    assert isinstance(out, dict)
    return out


def write_summary(path: Path, content: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps(content, indent=2, allow_nan=False))
    os.replace(partial, path)
    return path


def plot_figure4(out_dir: Path, figure: dict[str, np.ndarray], config: PartnerConfig) -> list[Path]:
    """``fig4ab_demonstration.png``: a held-out demonstration vs the first model's estimate
    (x, y, z and θ); ``fig4cd_closed_loop.png``: operator C and the partner in one episode;
    ``figure``: the first seed's figure data (:func:`fuzzyjax.partner.protocol.run_seed`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = config.scene.control_dt
    name = config.models[0]
    demo = figure["held_out_command_right"]
    t = np.arange(demo.shape[1]) * dt
    paths = []
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.5))
    for j, axis in enumerate("xyz"):
        axes[j].plot(t, demo[0, :, j], "k", label="demonstrated")
        axes[j].plot(t, figure["estimate"][0, :, j], "C0--", label=f"{name} estimate")
        axes[j].set(xlabel="time [s]", ylabel=f"{axis} [m]")
    axes[3].plot(t, demo[0, :, 3], "k", label="demonstrated")
    axes[3].plot(t, figure["theta_hat"][0], "C0--", label=f"{name} (θ, {config.grip_lookahead_s:g} s ahead)")
    axes[3].set(xlabel="time [s]", ylabel="θ [rad]")
    axes[3].legend(fontsize=8)
    fig.suptitle("(a–b) right hand: held-out human demonstration vs learned models")
    fig.tight_layout()
    paths.append(out_dir / "fig4ab_demonstration.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    t = np.arange(figure["theta_right"].shape[1]) * dt
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.5))
    for j, axis in enumerate("xyz"):
        axes[j].plot(t, figure["p_left"][0, :, j], "C1", label="operator C (left)")
        axes[j].plot(t, figure["p_right"][0, :, j], "C0", label="partner (right)")
        axes[j].plot(t, figure["block"][0, :, j], "k:", label="block")
        axes[j].set(xlabel="time [s]", ylabel=f"{axis} [m]")
    axes[0].legend(fontsize=8)
    axes[3].plot(t, figure["theta_left"][0], "C1", label="operator C")
    axes[3].plot(t, figure["theta_right"][0], "C0", label="partner")
    axes[3].set(xlabel="time [s]", ylabel="θ [rad]")
    fig.suptitle("(c–d) closed loop: operator C with the IT2 PFMBL partner")
    fig.tight_layout()
    paths.append(out_dir / "fig4cd_closed_loop.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def write_recording(path: Path, loop: dict[str, np.ndarray], dt: float, n: int) -> Path:
    """The first ``n`` episodes of ``loop`` (``p_left, p_right, block (E, T, 3)``, ``theta_left,
    theta_right (E, T)``) as a Rerun file (module docstring)."""
    import rerun as rr  # here, not at the top: the summary and plots do not need rerun-sdk

    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    rec = rr.RecordingStream("fuzzyjax-partner", recording_id=uuid.uuid4())
    rec.save(partial)
    colors = {"left": [230, 120, 30], "right": [30, 120, 230], "block": [250, 160, 20]}
    try:
        for i in range(min(n, loop["theta_left"].shape[0])):
            t = rr.TimeColumn("time", duration=np.arange(loop["theta_left"].shape[1]) * dt)
            base = f"episodes/{i}"
            for part in ("left", "right", "block"):
                pos = loop["block" if part == "block" else f"p_{part}"][i]
                rec.log(f"{base}/{part}/path", rr.LineStrips3D([pos], colors=[colors[part]]), static=True)
                rr.send_columns(
                    f"{base}/{part}/position",
                    indexes=[t],
                    columns=rr.Points3D.columns(positions=pos).partition(np.ones(len(pos), int)),
                    recording=rec,
                )
            for hand in ("left", "right"):
                theta = np.asarray(loop[f"theta_{hand}"][i])
                rr.send_columns(
                    f"{base}/theta/{hand}", indexes=[t], columns=rr.Scalars.columns(scalars=theta), recording=rec
                )
        rec.flush()
    finally:
        rr.disconnect(recording=rec)
    os.replace(partial, path)
    return path


def write_partner(out_dir: Path, run: dict, config: PartnerConfig, command: str | None = None) -> dict:
    """Write ``summary.json``, its tables (``tables/``, :mod:`fuzzyjax.partner.tables`), the plots,
    ``episodes.rrd`` and last ``run.json`` (``command``: the command line it records, default
    ``sys.argv``; :mod:`fuzzyjax.provenance`) under ``out_dir``, then remove ``out_dir/partial/``
    (the seeds kept for an interrupted run); their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    figure = run["seeds"][0]["figure"]
    content = summary(run, config)
    files: dict[str, Path | list[Path]] = {"summary": write_summary(out_dir / "summary.json", content)}
    tables = write_tables(out_dir, partner_tables(content))
    plots = plot_figure4(out_dir, figure, config)
    files["plots"] = plots
    if config.record_episodes:
        files["recording"] = write_recording(
            out_dir / "episodes.rrd",
            figure,
            config.scene.control_dt,
            config.record_episodes,
        )
    figures = {p.name: p.stem.replace("_", " ") for p in plots}
    reused = run.get("reused", {})
    seconds, devices = ({k: r[key] for k, r in reused.items()} for key in ("seconds", "device"))
    files["run"] = write_run(out_dir, run_record("partner", run["wall_s"], command, tables, figures, seconds, devices))
    clear_partial(out_dir)
    return files
