"""Outputs of the shared-control experiment: ``summary.json``, Fig. 4-like plots, a Rerun file.

``summary.json`` holds the IT2 partner's headline measures at the top level (``success_rate``,
``completion_s_median``, ``completion_s_p90``, ``workload_reduction``, ``n_episodes``) and every
condition under ``conditions``; the Rerun file holds per episode ``episodes/<i>/{left,right,block}/path``
(static 3-D trajectories), ``episodes/<i>/{left,right,block}/position`` (moving points on ``"time"``)
and ``episodes/<i>/theta/{left,right}`` (jaw openings on ``"time"``).
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import numpy as np

from fuzzyjax.partner.config import PartnerConfig
from fuzzyjax.schema import to_dict

HEADLINE = ("success_rate", "completion_s_median", "completion_s_p90", "workload_reduction", "n_episodes")
_SCALARS = HEADLINE + ("path_reduction",)


def _condition(stats: dict) -> dict:
    out = {k: stats[k] for k in _SCALARS if k in stats}
    if "engaged_s" in stats:
        out["engaged_s_mean"] = float(np.mean(stats["engaged_s"]))
        out["path_m_mean"] = float(np.mean(stats["path_m"]))
    if "trajectory" in stats:
        out["trajectory"] = {k: v for k, v in stats["trajectory"].items() if k not in ("estimate", "theta_hat")}
    return out


def summary(results: dict, config: PartnerConfig) -> dict:
    """The machine-readable summary (module docstring)."""
    main = results[config.models[0]]
    conditions = {name: _condition(results[name]) for name in ("demonstrations", "alone", *config.models)}
    return {
        **{k: main[k] for k in HEADLINE},
        "partner_model": config.models[0],
        "conditions": conditions,
        "wall_s": results["wall_s"],
        "workload_definition": "engaged operator hand-time (module fuzzyjax.partner.protocol)",
        "config": to_dict(config),
    }


def write_summary(path: Path, results: dict, config: PartnerConfig) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps(summary(results, config), indent=2))
    os.replace(partial, path)
    return path


def plot_figure4(out_dir: Path, results: dict, records: dict, config: PartnerConfig) -> list[Path]:
    """``fig4ab_demonstration.png``: a held-out demonstration vs the IT2 models' estimate
    (x, y, z and θ); ``fig4cd_closed_loop.png``: operator C and the partner in one episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = config.scene.control_dt
    name = config.models[0]
    traj = results[name]["trajectory"]
    demo = records["held_out"]
    t = np.arange(demo.theta_right.shape[1]) * dt
    paths = []
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.5))
    for j, axis in enumerate("xyz"):
        axes[j].plot(t, demo.command_right[0, :, j], "k", label="demonstrated")
        axes[j].plot(t, traj["estimate"][0, :, j], "C0--", label=f"{name} estimate")
        axes[j].set(xlabel="time [s]", ylabel=f"{axis} [m]")
    axes[3].plot(t, demo.command_right[0, :, 3], "k", label="demonstrated")
    axes[3].plot(t, traj["theta_hat"][0], "C0--", label=f"{name} (θ, {config.grip_lookahead_s:g} s ahead)")
    axes[3].set(xlabel="time [s]", ylabel="θ [rad]")
    axes[3].legend(fontsize=8)
    fig.suptitle("(a–b) right hand: held-out human demonstration vs learned models")
    fig.tight_layout()
    paths.append(out_dir / "fig4ab_demonstration.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    rec = records[name]
    t = np.arange(rec.theta_right.shape[1]) * dt
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.5))
    for j, axis in enumerate("xyz"):
        axes[j].plot(t, rec.p_left[0, :, j], "C1", label="operator C (left)")
        axes[j].plot(t, rec.p_right[0, :, j], "C0", label="partner (right)")
        axes[j].plot(t, rec.block[0, :, j], "k:", label="block")
        axes[j].set(xlabel="time [s]", ylabel=f"{axis} [m]")
    axes[0].legend(fontsize=8)
    axes[3].plot(t, rec.theta_left[0], "C1", label="operator C")
    axes[3].plot(t, rec.theta_right[0], "C0", label="partner")
    axes[3].set(xlabel="time [s]", ylabel="θ [rad]")
    fig.suptitle("(c–d) closed loop: operator C with the IT2 PFMBL partner")
    fig.tight_layout()
    paths.append(out_dir / "fig4cd_closed_loop.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def write_recording(path: Path, record, dt: float, n: int) -> Path:
    """The first ``n`` episodes of ``record`` as a Rerun file (module docstring)."""
    import rerun as rr  # here, not at the top: the summary and plots do not need rerun-sdk

    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    rec = rr.RecordingStream("fuzzyjax-partner", recording_id=uuid.uuid4())
    rec.save(partial)
    colors = {"left": [230, 120, 30], "right": [30, 120, 230], "block": [250, 160, 20]}
    try:
        for i in range(min(n, record.theta_left.shape[0])):
            t = rr.TimeColumn("time", duration=np.arange(record.theta_left.shape[1]) * dt)
            base = f"episodes/{i}"
            for part, pos in (("left", record.p_left[i]), ("right", record.p_right[i]), ("block", record.block[i])):
                rec.log(f"{base}/{part}/path", rr.LineStrips3D([pos], colors=[colors[part]]), static=True)
                rr.send_columns(
                    f"{base}/{part}/position",
                    indexes=[t],
                    columns=rr.Points3D.columns(positions=pos).partition(np.ones(len(pos), int)),
                    recording=rec,
                )
            for hand in ("left", "right"):
                theta = np.asarray(getattr(record, f"theta_{hand}")[i])
                rr.send_columns(
                    f"{base}/theta/{hand}", indexes=[t], columns=rr.Scalars.columns(scalars=theta), recording=rec
                )
        rec.flush()
    finally:
        rr.disconnect(recording=rec)
    os.replace(partial, path)
    return path


def write_partner(out_dir: Path, run: dict, config: PartnerConfig) -> dict:
    """Write ``summary.json``, the plots and ``episodes.rrd`` under ``out_dir``; their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    results, records = run["results"], run["records"]
    files: dict[str, Path | list[Path]] = {"summary": write_summary(out_dir / "summary.json", results, config)}
    files["plots"] = plot_figure4(out_dir, results, records, config)
    if config.record_episodes:
        files["recording"] = write_recording(
            out_dir / "episodes.rrd", records[config.models[0]], config.scene.control_dt, config.record_episodes
        )
    return files
