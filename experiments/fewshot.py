"""Few-shot sweep (the paper's Fig. 2a): test error vs training fraction x seeds x models.

    python experiments/fewshot.py configs/fewshot.yaml [--set sweep.seeds=3 ...]

Each model's whole sweep (every fraction x seed) is one vectorised computation
(:func:`fuzzyjax.sweep.evaluate`). Writes ``points.csv`` (one row per model, fraction, seed),
``fewshot.png`` (mean +- std over seeds, log-x), ``timing.json`` and the resolved config to
``sweep.output``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np
import yaml

from fuzzyjax.baselines import model_spec
from fuzzyjax.config import FewshotConfig, load_config, to_dict
from fuzzyjax.data import dynamics_dataset, load_or_simulate, stratified_split, validation_split
from fuzzyjax.sweep import evaluate

COLUMNS = ("model", "fraction", "seed", "n_train", "rmse", "mae", "srmse", "smae", "nrmse")


def sweep_points(levels, fractions, seeds: int, val_trials: float):
    """Training / validation masks ``(P, trials)`` and the (fraction, seed) of each point."""
    grid = [(f, s) for f in fractions for s in range(seeds)]
    train = np.stack([stratified_split(levels, f, s) for f, s in grid])
    val = np.stack([validation_split(m, val_trials, 10_000 + i) for i, m in enumerate(train)])
    return train, val, grid


def run(cfg: FewshotConfig) -> list[dict]:
    out_dir = Path(cfg.sweep.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    trials = load_or_simulate(cfg.data.path, cfg.data.simulate, cfg.data.seed)
    z, u, y = dynamics_dataset(trials)
    train, val, grid = sweep_points(trials.depth_level, cfg.sweep.fractions, cfg.sweep.seeds, cfg.sweep.val_trials)
    keys = jax.random.split(jax.random.key(cfg.data.seed), len(grid))
    rows, timing = [], {}
    for name in cfg.sweep.models:
        t0 = time.perf_counter()
        res = evaluate(model_spec(name, cfg.fit), z, u, y, y, train, keys, trials.depth_level,
                       val_masks=val if cfg.sweep.val_trials > 0 else None, batch_size=cfg.sweep.batch_size)
        timing[name] = time.perf_counter() - t0
        print(f"fewshot: {name}: {len(grid)} fits in {timing[name]:.1f} s", file=sys.stderr, flush=True)
        for i, (f, s) in enumerate(grid):
            rows.append({"model": name, "fraction": f, "seed": s, "n_train": int(train[i].sum()),
                         **{k: float(res[k][i]) for k in COLUMNS[4:]}})
    timing["total"] = sum(timing.values())
    timing["backend"] = jax.default_backend()
    write_points(out_dir / "points.csv", rows)
    (out_dir / "timing.json").write_text(json.dumps(timing, indent=2))
    plot(rows, out_dir / "fewshot.png")
    return rows


def write_points(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)


def aggregate(rows: list[dict], metric: str) -> dict:
    """``{model: (fractions, mean, std)}`` of ``metric`` over seeds."""
    out = {}
    for name in dict.fromkeys(r["model"] for r in rows):
        fr = sorted({r["fraction"] for r in rows if r["model"] == name})
        vals = [[r[metric] for r in rows if r["model"] == name and r["fraction"] == f] for f in fr]
        out[name] = (np.array(fr), np.array([np.mean(v) for v in vals]), np.array([np.std(v) for v in vals]))
    return out


def plot(rows: list[dict], path: Path) -> None:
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", type=Path)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config entry")
    args = parser.parse_args(argv)
    try:
        cfg = load_config(FewshotConfig, args.config, args.set).validate()
    except ValueError as e:
        print(f"fewshot: error: {e}", file=sys.stderr)
        return 2
    rows = run(cfg)
    for name, (fr, mean, std) in aggregate(rows, "rmse").items():
        print(f"{name:12s} " + "  ".join(f"{f:g}:{m:.3f}±{s:.3f}" for f, m, s in zip(fr, mean, std)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
