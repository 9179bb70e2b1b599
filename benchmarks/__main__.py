"""Speed benchmarks of fuzzyjax against a NumPy, a pyit2fls and an anfis-toolbox reference, in one run.

    python -m benchmarks [--size tiny|small|full] [--only inference,km,lstsq,epoch,hybrid,sweep,sim,fit,compile]
                         [--out results/bench/<backend>.csv] [--profile DIR]

Prints one table row per workload and size as it finishes (progress on stderr) and writes all
rows to CSV (columns: :data:`benchmarks.table.COLUMNS`). What each workload measures:
:mod:`benchmarks.workloads`, :mod:`benchmarks.anfis_peer`, :mod:`benchmarks.end_to_end`; how: :mod:`benchmarks.measure`.
``tiny`` is the CI smoke size (seconds), ``small`` minutes on a laptop CPU, ``full`` the sizes of
the performance targets (N up to 10^7, 100× the paper's data set, the whole few-shot sweep, 16384 simulated trials;
sizes that do not fit in memory become rows with a note). ``--profile DIR`` records a JAX-profiler
trace per workload and prints its hottest XLA operations (:mod:`benchmarks.profile`).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import sys
import time

WORKLOADS = ("inference", "km", "lstsq", "epoch", "hybrid", "sweep", "sim", "fit", "compile")


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", choices=("tiny", "small", "full"), default="small")
    parser.add_argument(
        "--only", default=",".join(WORKLOADS), help=f"comma-separated subset of {','.join(WORKLOADS)} (default: all)"
    )
    parser.add_argument("--out", help="CSV path (default: results/bench/<backend>_<size>.csv)")
    parser.add_argument(
        "--profile",
        metavar="DIR",
        help="write a JAX-profiler trace per workload to DIR/<workload> and print its hottest ops",
    )
    args = parser.parse_args(argv)
    args.only = [w.strip() for w in args.only.split(",") if w.strip()]
    unknown = sorted(set(args.only) - set(WORKLOADS))
    if unknown:
        parser.error(f"--only: unknown workload(s) {', '.join(unknown)}; allowed: {', '.join(WORKLOADS)}")
    return args


def header(size: str) -> str:
    import jax
    import numpy as np

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return (
        f"fuzzyjax benchmarks, size {size}: jax {jax.__version__}, numpy {np.__version__}, python "
        f"{platform.python_version()}; backend {jax.default_backend()}, devices {jax.devices()}; "
        f"{os.cpu_count()} CPU cores, load average (1/5/15 min) {load}"
    )


def main(argv=None) -> list[dict]:
    """Run the selected workloads, print the table, write the CSV; returns the rows."""
    args = parse_args(argv)
    import jax

    from benchmarks import anfis_peer, end_to_end, profile, table, workloads

    size = workloads.SIZES[args.size]
    run = {
        "inference": workloads.inference,
        "km": workloads.km,
        "lstsq": workloads.lstsq_init,
        "epoch": workloads.epoch,
        "hybrid": anfis_peer.hybrid,
        "sweep": end_to_end.sweep,
        "sim": end_to_end.sim,
        "fit": end_to_end.fit,
        "compile": end_to_end.compile_fit,
    }
    out = args.out or f"results/bench/{jax.default_backend()}_{args.size}.csv"
    print(header(args.size), flush=True)
    print(table.header_line(), flush=True)
    rows = []
    for name in WORKLOADS:
        if name not in args.only:
            continue
        tic = time.perf_counter()
        print(f"[{name}] running ...", file=sys.stderr, flush=True)
        trace_dir = os.path.join(args.profile, name) if args.profile else None
        with profile.trace(trace_dir) if trace_dir else contextlib.nullcontext():
            for row in run[name](size):
                rows.append(row)
                print(table.format_row(row), flush=True)
                table.write_csv(out, rows)  # after every row: a long run that dies keeps what it measured
        print(f"[{name}] done in {time.perf_counter() - tic:.1f} s", file=sys.stderr, flush=True)
        if trace_dir:
            print(
                f"[{name}] profile in {trace_dir}; hottest XLA operations (inclusive):\n"
                + profile.format_hottest(profile.hottest(trace_dir)),
                flush=True,
            )
    print(
        f"wrote {out} ({len(rows)} rows); load average at the end {', '.join(f'{x:.2f}' for x in os.getloadavg())}",
        flush=True,
    )
    return rows


if __name__ == "__main__":
    main()
