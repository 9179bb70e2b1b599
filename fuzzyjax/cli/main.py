"""Command-line interface: ``fuzzyjax <command> ...``; it only wires configs to library calls.

Each subcommand is a ``_<name>(args) -> int``, registered by ``_add_<name>(subparsers)``.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path


def _simulate(args: argparse.Namespace) -> int:
    """Simulate the finger-pressing data set (MJX).

    Simulate the finger-pressing trials of CONFIG into an .npz file.
    """
    from fuzzyjax.outputs import check_writable
    from fuzzyjax.schema import load_config
    from fuzzyjax.sim import PressingConfig, simulate

    config = load_config(PressingConfig, args.config)  # refuse a bad config before any compilation
    check_writable(args.out, "--out", folder=False)
    trials = simulate(config, args.seed)
    trials.save(args.out)
    print(
        f"wrote {args.out}: {trials.n_trials} trials × {trials.n_samples} samples (ΔT = {trials.dt:g} s)",
        file=sys.stderr,
    )
    return 0


def _add_simulate(subparsers) -> None:
    _command(subparsers, _simulate, _simulate_args)


def _simulate_args(p) -> None:
    p.add_argument("config", type=Path, help="YAML config, e.g. configs/pressing.yaml")
    p.add_argument("--out", type=Path, required=True, help="output .npz file")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same data)")


def _config_args(p) -> None:
    p.add_argument("config", type=Path, help="YAML config")
    _set_arg(p)


def _set_arg(p) -> None:
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config entry, e.g. --set sweep.seeds=3 (repeatable)",
    )


def _command(subparsers, run, args=_config_args) -> argparse.ArgumentParser:
    """Register ``run`` as the subcommand named after it, with the arguments ``args`` adds: the
    first line of its docstring is the command's help, the rest its description."""
    summary, _, description = (run.__doc__ or "").partition("\n\n")
    help_line = summary.strip().rstrip(".")
    p = subparsers.add_parser(
        run.__name__.lstrip("_"), help=help_line[0].lower() + help_line[1:], description=" ".join(description.split())
    )
    args(p)
    # also accepted after the subcommand; SUPPRESS keeps a top-level --debug from being reset
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    p.set_defaults(run=run)
    return p


def _sweep(args: argparse.Namespace) -> int:
    """Few-shot sweep: error vs training fraction (paper Fig. 2a).

    Fit every model at every training fraction x seed (one vectorised computation per model) and write
    points.csv, trials.csv, fewshot.md, paired.csv, paired.md, fewshot.png, timing.json, with a selection
    selection.json and learning_curves.png, the docs tables in tables/ and run.json.
    """
    from fuzzyjax.force.config import FewshotConfig
    from fuzzyjax.force.protocols import run_fewshot
    from fuzzyjax.force.report import aggregate
    from fuzzyjax.schema import load_config

    cfg = load_config(FewshotConfig, args.config, args.set)
    if not args.distributed and (args.coordinator, args.num_processes, args.process_id) != (None, None, None):
        raise ValueError("--coordinator, --num-processes and --process-id: only with --distributed")
    if args.distributed:
        from fuzzyjax.cli import distributed

        distributed.initialize(args.coordinator, args.num_processes, args.process_id)
    rows = run_fewshot(cfg, command=args.command_line)
    print(f"test RMSE per trial [N], mean ± std over {cfg.sweep.seeds} seeds; results in {cfg.sweep.output}")
    for name, (fr, mean, std) in aggregate(rows, "rmse").items():
        print(f"  {name:12s} " + "  ".join(f"{f:g}: {m:.3f}±{s:.3f}" for f, m, s in zip(fr, mean, std)))
    return 0


def _add_sweep(subparsers) -> None:
    _command(subparsers, _sweep, _sweep_args)


def _sweep_args(p) -> None:
    _config_args(p)
    p.add_argument(
        "--distributed",
        action="store_true",
        help="one sweep over the devices of every process of a multi-process (multi-host) run; see docs/performance.md",
    )
    p.add_argument("--coordinator", metavar="HOST:PORT", help="with --distributed: process 0's address")
    p.add_argument("--num-processes", type=int, metavar="N", help="with --distributed: the number of processes")
    p.add_argument("--process-id", type=int, metavar="I", help="with --distributed: this process's rank, 0..N-1")


def _compare(args: argparse.Namespace) -> int:
    """Model comparison at one fraction: SRMSE/SMAE (paper Fig. 2b).

    Compare the models at one training fraction over seeds, with clean and corrupted training forces; write
    summary.{md,csv,json}, paired.json, trials.csv, compare.png, error_map.png, the docs tables in tables/ and
    run.json.
    """
    from fuzzyjax.force.config import CompareConfig
    from fuzzyjax.force.protocols import run_compare

    return _run_protocol(args, CompareConfig, run_compare, "summary.md")


def _run_protocol(args: argparse.Namespace, config_class, run, table: str) -> int:
    """Load ``config_class`` from the command line, ``run`` it and print its ``table`` (a file of its output)."""
    from fuzzyjax.schema import load_config

    cfg = load_config(config_class, args.config, args.set)
    run(cfg, command=args.command_line)
    print((Path(cfg.output) / table).read_text())
    return 0


def _add_compare(subparsers) -> None:
    _command(subparsers, _compare)


def _intervals(args: argparse.Namespace) -> int:
    """Calibrated IT2 force intervals: coverage and width on the test trials.

    Fit the IT2 models on part of each point's training trials, calibrate their Karnik–Mendel band by split
    conformal prediction on the rest, and write intervals.csv, intervals.md, band.png (both bands over time on
    one test trial per depth level), the docs table in tables/ and run.json.
    """
    from fuzzyjax.force.config import IntervalsConfig
    from fuzzyjax.force.protocols import run_intervals

    return _run_protocol(args, IntervalsConfig, run_intervals, "intervals.md")


def _add_intervals(subparsers) -> None:
    _command(subparsers, _intervals)


def _report(args: argparse.Namespace) -> int:
    """Fill a Markdown document's generated tables from results folders.

    Regenerate, inside DOC, every block between a marker line `<!-- table: FOLDER/NAME -->` and
    `<!-- end table -->`: table NAME of the results folder FOLDER (summary, paired, axes, depth of compare;
    fewshot, paired of the sweep; intervals; test, paired, validation, tuning, trajectory of partner; study,
    study_paired of study; figures of any: links to its plots), headed by one provenance line from the folder's
    run.json. Missing results are an error naming the folder and the command that makes them. Running it twice
    changes nothing; --check changes nothing and exits 1 when a block is stale; --only FOLDER regenerates only
    that folder's blocks (after one protocol ran again, the others' results need not be at hand).
    """
    from fuzzyjax.force.docs import update

    changed = update(args.doc, root=args.root, check=args.check, only=tuple(args.only))
    if args.check:
        if changed:
            print(f"fuzzyjax report: {args.doc}: stale: {', '.join(changed)}", file=sys.stderr)
            return 1
        print(f"fuzzyjax report: {args.doc}: up to date", file=sys.stderr)
        return 0
    print(f"fuzzyjax report: {args.doc}: {len(changed)} block(s) regenerated", file=sys.stderr)
    return 0


def _report_args(p) -> None:
    p.add_argument("doc", type=Path, metavar="DOC", help="Markdown file, e.g. docs/results.md")
    p.add_argument("--check", action="store_true", help="change nothing; exit 1 when a block is stale")
    p.add_argument(
        "--root", type=Path, default=None, help="folder the markers' paths are relative to (default: the current one)"
    )
    p.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="FOLDER",
        help="regenerate only the blocks of this results folder, e.g. results/fewshot (repeatable)",
    )


def _add_report(subparsers) -> None:
    _command(subparsers, _report, _report_args)


def _train(args: argparse.Namespace) -> int:
    """Train a model from a config, with checkpoints; print test metrics.

    Fit the IT2 polynomial fuzzy model of CONFIG on the training trials (rule structure, robust LS, fine-tuning
    in pieces of checkpoint.every epochs, each checkpointed), then write the model, config.yaml and metrics.json
    into the config's output folder and print the test metrics. With a calibration block, that fraction of the
    training trials is held out of the fit and calibrates the model's band (its test coverage and width join the
    metrics; band.png plots it). Ctrl-C keeps the latest checkpoint; `--resume RUN_DIR` continues the run in
    that folder from the config saved there (the folder may have been moved) and ends with the same parameters
    as an uninterrupted run.
    """
    from fuzzyjax.cli import interrupt, runner
    from fuzzyjax.cli.run_config import TrainConfig
    from fuzzyjax.schema import load_config

    if (args.config is None) == (args.resume is None):
        raise ValueError("give either CONFIG (a new run) or --resume RUN_DIR (continue one), not both or neither")
    if args.resume is not None and args.set:
        raise ValueError(f"--set: a resumed run keeps the config saved in {args.resume}/config.yaml")
    cfg = load_config(TrainConfig, args.config, args.set) if args.resume is None else runner.resume_config(args.resume)
    interrupt.set_message(lambda: runner.interrupted(cfg.output))
    try:
        result = runner.train(cfg, resume=args.resume is not None)
    except KeyboardInterrupt:
        print(runner.interrupted(cfg.output), file=sys.stderr)
        return 130
    print(f"test metrics of {result.run_dir} ({result.steps} fine-tuning epochs):")
    print(result.table)
    if args.record:
        print(f"wrote {runner.record(result.run_dir)}", file=sys.stderr)
    return 0


def _train_args(p) -> None:
    p.add_argument("config", type=Path, nargs="?", help="YAML config of a new run")
    _set_arg(p)
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR from its latest intact checkpoint, with the config saved there",
    )
    p.add_argument("--record", action="store_true", help="also write OUTPUT/recording.rrd (see `fuzzyjax record`)")


def _add_train(subparsers) -> None:
    _command(subparsers, _train, _train_args)


def _run_dir_args(p) -> None:
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="output folder of `fuzzyjax train`")


def _evaluate(args: argparse.Namespace) -> int:
    """Recompute the test metrics of a trained run.

    Load the model and config.yaml of RUN_DIR and print the test metrics (SRMSE, SMAE, mean RMSE, NRMSE, and the
    calibrated band's coverage and mean width for a calibrated run; overall and per depth level) without retraining.
    """
    from fuzzyjax.cli import runner

    result = runner.evaluate(args.run_dir)
    print(f"test metrics of {result.run_dir}:")
    print(result.table)
    return 0


def _add_evaluate(subparsers) -> None:
    _command(subparsers, _evaluate, _run_dir_args)


def _record(args: argparse.Namespace) -> int:
    """Write a Rerun recording (.rrd) of a trained run.

    Write a Rerun .rrd of RUN_DIR: per recorded test trial (record.trials of the config) the measured and
    predicted force, the IT2 interval band (and the calibrated band of a calibrated run), the error, the finger
    position, the press depth and the rule firing over time, and the training loss curve.
    """
    from fuzzyjax.cli import runner

    print(f"wrote {runner.record(args.run_dir, args.out, spawn=args.spawn)}", file=sys.stderr)
    return 0


def _record_args(p) -> None:
    _run_dir_args(p)
    p.add_argument(
        "--out", type=Path, default=None, metavar="FILE.rrd", help="output file (default RUN_DIR/recording.rrd)"
    )
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer on the file when one is installed")


def _add_record(subparsers) -> None:
    _command(subparsers, _record, _record_args)


def _partner(args: argparse.Namespace) -> int:
    """Shared-control peg transfer with a learned Robotic Partner.

    Cross-paired demonstrations by operators A and B, IT2 PFMBL partner models and baselines, settings tuned
    with the validation operator D, closed loop with the test operator C; write summary.json, plots,
    episodes.rrd and run.json.
    """
    import json

    from fuzzyjax.outputs import check_writable
    from fuzzyjax.partner.config import PartnerConfig
    from fuzzyjax.partner.protocol import run_partner
    from fuzzyjax.partner.report import HEADLINE, write_partner
    from fuzzyjax.schema import load_config

    cfg = load_config(PartnerConfig, args.config, args.set)
    check_writable(cfg.output, "output", folder=True)
    files = write_partner(Path(cfg.output), run_partner(cfg), cfg, command=args.command_line)
    summary = json.loads(files["summary"].read_text())
    print(json.dumps({k: summary[k] for k in HEADLINE}, indent=2))
    return 0


def _add_partner(subparsers) -> None:
    _command(subparsers, _partner)


def _study(args: argparse.Namespace) -> int:
    """A grid of shared-control protocol runs (the IT2 study).

    One partner protocol per combination of the grid's config values (demonstrations, perception noise,
    footprint, ...), each in its own folder; points finished by an earlier try are read back. Write study.csv,
    the tables in tables/, study.png and run.json.
    """
    from fuzzyjax.outputs import check_writable
    from fuzzyjax.partner.study import StudyConfig, run_study
    from fuzzyjax.schema import load_config

    cfg = load_config(StudyConfig, args.config, args.set)
    check_writable(cfg.output, "output", folder=True)
    files = run_study(cfg, command=args.command_line)["files"]
    print(f"wrote {files['csv']} and {files['plot']}", file=sys.stderr)
    return 0


def _add_study(subparsers) -> None:
    _command(subparsers, _study)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fuzzyjax", description="IT2 polynomial fuzzy models in JAX.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress messages, warnings and errors only")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_simulate(subparsers)
    _add_train(subparsers)
    _add_evaluate(subparsers)
    _add_record(subparsers)
    _add_sweep(subparsers)
    _add_compare(subparsers)
    _add_intervals(subparsers)
    _add_partner(subparsers)
    _add_study(subparsers)
    _add_report(subparsers)
    return parser


def _hide_closed_event_loop(unraisable) -> None:
    # after a failed read of a damaged checkpoint, orbax closes its event loop while tensorstore
    # callbacks still post to it; the read has already failed cleanly, so that report is noise
    err = unraisable.exc_value
    if isinstance(err, RuntimeError) and str(err) == "Event loop is closed":
        return
    sys.__unraisablehook__(unraisable)


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at the time (tests and notebooks replace it)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, _):
        pass


def _show_progress(quiet: bool) -> None:
    """The library's log records (progress at INFO) on stderr, once per process."""
    logger = logging.getLogger("fuzzyjax")
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    # shown by this handler alone: importing orbax gives the root logger one too (absl's basicConfig)
    logger.propagate = False


def main(argv: list[str] | None = None) -> int:
    """The ``fuzzyjax`` program with ``argv`` (default: ``sys.argv[1:]``, and then it is the program:
    Ctrl-C ends the process at once, :mod:`fuzzyjax.cli.interrupt`, and compiled programs are cached
    on disk, :mod:`fuzzyjax.cli.compile_cache`); returns the exit code."""
    # the program never renders: without this, importing mujoco loads glfw, whose library probe
    # runs a Python child that prints a traceback when the program is killed meanwhile
    os.environ.setdefault("MUJOCO_GL", "disable")
    args = build_parser().parse_args(argv)
    if argv is None:
        from fuzzyjax.cli import interrupt

        interrupt.exit_on_interrupt(args.command)
    from fuzzyjax.provenance import command_line

    # what run.json records: the command as typed, whether from a shell or from a script
    args.command_line = command_line(["fuzzyjax", *(sys.argv[1:] if argv is None else argv)])
    _show_progress(args.quiet)
    if not args.debug:
        # left installed: the callbacks can arrive after main() has returned
        sys.unraisablehook = _hide_closed_event_loop
    try:
        if argv is None:
            from fuzzyjax.cli import compile_cache

            compile_cache.enable()  # a bad settings file is one error line, as a bad config
        return args.run(args)
    except (ValueError, OSError) as e:
        if args.debug:
            raise
        print(f"fuzzyjax {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.debug:
            raise
        # every file is written whole or not at all (beside, then renamed), so nothing half-written is left
        print(f"fuzzyjax {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        logging.getLogger("fuzzyjax").propagate = True  # library use after main() (tests, notebooks) as before


if __name__ == "__main__":
    sys.exit(main())
