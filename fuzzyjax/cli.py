"""Command-line interface: ``fuzzyjax <command> ...``; it only wires configs to library calls.

Each subcommand is a ``_add_<name>(subparsers)`` that registers a ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _simulate(args: argparse.Namespace) -> int:
    from fuzzyjax.sim import load_pressing_config, simulate

    config = load_pressing_config(args.config)  # refuse a bad config before any compilation
    trials = simulate(config, args.seed)
    trials.save(args.out)
    print(f"wrote {args.out}: {trials.n_trials} trials × {trials.n_samples} samples "
          f"(ΔT = {trials.dt:g} s)", file=sys.stderr)
    return 0


def _add_simulate(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="simulate the finger-pressing data set (MJX)",
                              description="Simulate the finger-pressing trials of CONFIG into an .npz file.")
    p.add_argument("config", type=Path, help="YAML config, e.g. configs/pressing.yaml")
    p.add_argument("--out", type=Path, required=True, help="output .npz file")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same data)")
    # also accepted after the subcommand; SUPPRESS keeps a top-level --debug from being reset
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    p.set_defaults(run=_simulate)


def _config_args(p) -> None:
    p.add_argument("config", type=Path, help="YAML config")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config entry, e.g. --set sweep.seeds=3 (repeatable)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)


def _sweep(args: argparse.Namespace) -> int:
    from fuzzyjax.config import FewshotConfig, load_config
    from fuzzyjax.protocols import run_fewshot
    from fuzzyjax.report import aggregate

    cfg = load_config(FewshotConfig, args.config, args.set).validate()
    rows = run_fewshot(cfg)
    print(f"test RMSE per trial [N], mean ± std over {cfg.sweep.seeds} seeds; results in {cfg.sweep.output}")
    for name, (fr, mean, std) in aggregate(rows, "rmse").items():
        print(f"  {name:12s} " + "  ".join(f"{f:g}: {m:.3f}±{s:.3f}" for f, m, s in zip(fr, mean, std)))
    return 0


def _add_sweep(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="few-shot sweep: error vs training fraction (paper Fig. 2a)",
                              description="Fit every model at every training fraction x seed (one vectorised "
                                          "computation per model) and write points.csv, fewshot.png, timing.json.")
    _config_args(p)
    p.set_defaults(run=_sweep)


def _compare(args: argparse.Namespace) -> int:
    from fuzzyjax.config import CompareConfig, load_config
    from fuzzyjax.protocols import run_compare

    cfg = load_config(CompareConfig, args.config, args.set).validate()
    run_compare(cfg)
    print((Path(cfg.output) / "summary.md").read_text())
    return 0


def _add_compare(subparsers) -> None:
    p = subparsers.add_parser("compare", help="model comparison at one fraction: SRMSE/SMAE (paper Fig. 2b)",
                              description="Compare the models at one training fraction over seeds, with clean and "
                                          "corrupted training forces; write summary.{md,csv,json} and compare.png.")
    _config_args(p)
    p.set_defaults(run=_compare)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fuzzyjax", description="IT2 polynomial fuzzy models in JAX.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_simulate(subparsers)
    _add_sweep(subparsers)
    _add_compare(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, OSError) as e:
        if args.debug:
            raise
        print(f"fuzzyjax {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
