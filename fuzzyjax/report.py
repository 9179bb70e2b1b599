"""Tables, CSV/JSON files and plots of the force-estimation protocols (:mod:`fuzzyjax.protocols`)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

COLUMNS = ("model", "fraction", "seed", "n_train", "rmse", "mae", "srmse", "smae", "nrmse")
LEVELS = ("shallow", "medium", "deep")


def write_fewshot(out_dir: Path, rows: list[dict], timing: dict) -> None:
    """``points.csv`` (one row per model x fraction x seed), ``timing.json``, ``fewshot.png``."""
    with open(out_dir / "points.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    (out_dir / "timing.json").write_text(json.dumps(timing, indent=2))
    plot_fewshot(rows, out_dir / "fewshot.png")


def aggregate(rows: list[dict], metric: str) -> dict:
    """``{model: (fractions, mean, std)}`` of ``metric`` over seeds."""
    out = {}
    for name in dict.fromkeys(r["model"] for r in rows):
        fr = sorted({r["fraction"] for r in rows if r["model"] == name})
        vals = [[r[metric] for r in rows if r["model"] == name and r["fraction"] == f] for f in fr]
        out[name] = (np.array(fr), np.array([np.mean(v) for v in vals]), np.array([np.std(v) for v in vals]))
    return out


def plot_fewshot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, metric, label in ((axes[0], "rmse", "test RMSE per trial [N]"), (axes[1], "nrmse", "test NRMSE")):
        for name, (fr, mean, std) in aggregate(rows, metric).items():
            ax.plot(fr, mean, marker="o", label=name)
            ax.fill_between(fr, mean - std, mean + std, alpha=0.2)
        ax.set_xscale("log")
        ax.set_xlabel("training fraction of the trials")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.suptitle("Few-shot force estimation (mean ± std over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def table_rows(results: dict) -> list[dict]:
    """One row per model x condition x scope (all / each depth), mean and std over seeds."""
    rows = []
    for name, by_cond in results.items():
        for cond, res in by_cond.items():
            for scope, prefix in [("all", "")] + [(lv, f"level{k}/") for k, lv in enumerate(LEVELS)]:
                row = {"model": name, "condition": cond, "depth": scope}
                for metric in ("srmse", "smae"):
                    v = res[prefix + metric]
                    row[f"{metric}_mean"], row[f"{metric}_std"] = float(v.mean()), float(v.std())
                rows.append(row)
    return rows


def wins(results: dict, model: str = "it2pfmbl") -> dict:
    """Per baseline and scope: the fraction of seeds where ``model`` has the lower clean SRMSE."""
    if model not in results:
        return {}
    mine = results[model]["clean"]
    out = {}
    for name, by_cond in results.items():
        if name == model:
            continue
        other = by_cond["clean"]
        out[name] = {scope: float(np.mean(mine[p + "srmse"] < other[p + "srmse"]))
                     for scope, p in [("all", "")] + [(lv, f"level{k}/") for k, lv in enumerate(LEVELS)]}
    return out


def write_compare(out_dir: Path, results: dict, timing: dict) -> None:
    """``summary.csv``, ``summary.json`` (``{model: {srmse_mean, ...}}``, models only),
    ``wins.json`` (seeds won by it2pfmbl), ``timing.json``, ``summary.md``, ``compare.png``."""
    rows = table_rows(results)
    with open(out_dir / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary = {}
    for r in rows:
        if r["depth"] != "all":
            continue
        entry = summary.setdefault(r["model"], {})
        prefix = "" if r["condition"] == "clean" else "robust_"
        entry.update({prefix + k: r[k] for k in ("srmse_mean", "srmse_std", "smae_mean", "smae_std")})
    win = wins(results)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    (out_dir / "wins.json").write_text(json.dumps(win, indent=2))
    (out_dir / "timing.json").write_text(json.dumps(timing, indent=2))
    (out_dir / "summary.md").write_text(markdown(rows, win))
    plot_compare(rows, out_dir / "compare.png")


def markdown(rows: list[dict], win: dict) -> str:
    lines = ["| model | depth | SRMSE clean | SMAE clean | SRMSE robust | SMAE robust |",
             "|---|---|---|---|---|---|"]
    index = {(r["model"], r["condition"], r["depth"]): r for r in rows}
    for model in dict.fromkeys(r["model"] for r in rows):
        for depth in ("all", *LEVELS):
            c, b = index[(model, "clean", depth)], index[(model, "robust", depth)]
            cell = lambda r, m: f"{r[m + '_mean']:.1f} ± {r[m + '_std']:.1f}"  # noqa: E731
            lines.append(f"| {model} | {depth} | {cell(c, 'srmse')} | {cell(c, 'smae')} | "
                         f"{cell(b, 'srmse')} | {cell(b, 'smae')} |")
    if win:
        lines += ["", "Fraction of seeds where it2pfmbl has the lower clean SRMSE:", "",
                  "| baseline | " + " | ".join(("all", *LEVELS)) + " |", "|---" * 5 + "|"]
        lines += [f"| {name} | " + " | ".join(f"{v:.0%}" for v in w.values()) + " |" for name, w in win.items()]
    return "\n".join(lines) + "\n"


def plot_compare(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = list(dict.fromkeys(r["model"] for r in rows))
    scopes = ("all", *LEVELS)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.8 / len(models)
    for ax, metric in zip(axes, ("srmse", "smae")):
        for i, model in enumerate(models):
            sel = [next(r for r in rows if r["model"] == model and r["condition"] == "clean" and r["depth"] == s)
                   for s in scopes]
            ax.bar(np.arange(len(scopes)) + i * width, [r[f"{metric}_mean"] for r in sel], width,
                   yerr=[r[f"{metric}_std"] for r in sel], label=model, capsize=2)
        ax.set_xticks(np.arange(len(scopes)) + 0.4 - width / 2, scopes)
        ax.set_ylabel(f"{metric.upper()} over test trials [N]")
    axes[0].legend(fontsize=8)
    fig.suptitle("Force estimation at the comparison fraction (mean ± std over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
