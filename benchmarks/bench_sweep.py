"""Wall time of the few-shot sweep (every model x fraction x seed of a fewshot config).

    python -m benchmarks.bench_sweep [configs/fewshot.yaml] [--set sweep.seeds=2 ...] [--repeat 2]

Runs :func:`fuzzyjax.sweep.evaluate` per model exactly as ``fuzzyjax sweep`` does (no files
written, no plots), ``--repeat`` times: the first pass includes compilation, later passes reuse
the compiled programs. Prints one row per model and pass, and the total.
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from fuzzyjax.baselines import model_spec
from fuzzyjax.config import FewshotConfig, load_config
from fuzzyjax.data import dynamics_dataset, load_or_simulate
from fuzzyjax.protocols import sweep_points
from fuzzyjax.sweep import evaluate


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default="configs/fewshot.yaml")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args(argv)
    cfg = load_config(FewshotConfig, args.config, args.set).validate()
    trials = load_or_simulate(cfg.data.path, cfg.data.simulate, cfg.data.seed)
    z, u, y = dynamics_dataset(trials)
    train, val, grid = sweep_points(trials.depth_level, cfg.sweep.fractions, cfg.sweep.seeds, cfg.sweep.val_trials)
    keys = jax.random.split(jax.random.key(cfg.data.seed), len(grid))
    print(f"backend {jax.default_backend()}  devices {jax.devices()}")
    print(f"sweep: {len(cfg.sweep.fractions)} fractions x {cfg.sweep.seeds} seeds = {len(grid)} points per model, "
          f"{trials.n_trials} trials x {z.shape[1]} samples, batch_size {cfg.sweep.batch_size}")
    print(f"{'pass':>4} {'model':12s} {'wall s':>8} {'fits/s':>8} {'mean test rmse':>15}")
    rows = []
    for rep in range(args.repeat):
        for name in cfg.sweep.models:
            t0 = time.perf_counter()
            res = evaluate(model_spec(name, cfg.fit), z, u, y, y, train, keys, trials.depth_level,
                           val_masks=val if cfg.sweep.val_trials > 0 else None, batch_size=cfg.sweep.batch_size,
                           devices=cfg.sweep.devices)
            wall = time.perf_counter() - t0
            rows.append({"pass": rep, "model": name, "wall_s": wall, "rmse": float(np.mean(res["rmse"]))})
            print(f"{rep:>4} {name:12s} {wall:8.2f} {len(grid) / wall:8.1f} {rows[-1]['rmse']:15.3f}", flush=True)
        total = sum(r["wall_s"] for r in rows if r["pass"] == rep)
        print(f"{rep:>4} {'total':12s} {total:8.2f}")
    return rows


if __name__ == "__main__":
    main()
