"""Where a ``fuzzyjax`` command's compilation goes, program by program.

    python -m benchmarks.programs [--csv FILE] [--top N] -- COMMAND ARGS...

runs the ``fuzzyjax`` program with ``COMMAND ARGS`` (as a user starts it: the persistent
compilation cache on, as the user's settings have it) and prints at its end, for every program
JAX built, the seconds of tracing, lowering to MLIR and XLA compilation, the programs with the
most seconds first, and their sum against the process's wall time. A program built again for
other shapes or settings counts once per build (``builds``). For a program served from the
persistent cache ``compile_s`` is the cache read, so a warm run shows what the cache cannot save
(tracing and lowering). The events are JAX's own (:class:`benchmarks.measure.CompileTime`, the
same as ``JAX_LOG_COMPILES=1`` logs); a ``jit`` nested inside another is part of its caller's
program.
"""

from __future__ import annotations

import argparse
import atexit
import csv
import re
import sys
import time
from collections import defaultdict

from benchmarks.measure import CompileTime

STAGES = {
    "/jax/core/compile/jaxpr_trace_duration": "trace_s",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
    "/jax/core/compile/backend_compile_duration": "compile_s",
}
COLUMNS = ("program", "builds", "trace_s", "lower_s", "compile_s", "total_s")


def _program(name: str) -> str:
    # tracing names the function, lowering and compiling its module, jit(f)
    match = re.fullmatch(r"jit\((.*)\)", name)
    return match.group(1) if match else name


class ProgramTimes(CompileTime):
    """:class:`CompileTime` that also keeps each event's program name."""

    def _record(self, event: str, duration: float, **kw):
        super()._record(event, duration, **kw)
        if event in self.EVENTS:
            self.named.append((event, str(kw.get("fun_name", "?")), duration))

    def __enter__(self):
        self.named = []  # (event, program, seconds)
        return super().__enter__()

    def table(self) -> list[dict]:
        """One row per program (the traced ``f`` and its module ``jit(f)`` are one), most seconds first."""
        rows = defaultdict(lambda: {"builds": 0, **dict.fromkeys(COLUMNS[2:], 0.0)})
        for event, name, seconds in self.named:
            row = rows[_program(name)]
            row[STAGES[event]] += seconds
            row["total_s"] += seconds
            row["builds"] += int(event.endswith("backend_compile_duration"))
        out = [{"program": name, **row} for name, row in rows.items()]
        return sorted(out, key=lambda r: -r["total_s"])


def report(times: ProgramTimes, wall: float, top: int, path: str | None) -> None:
    rows = times.table()
    out = sys.stderr
    print(f"\nprograms: {len(rows)}; {times.seconds:.1f} s of the process's {wall:.1f} s built them", file=out)
    head = "".join(f" {c:>{w}s}" for c, w in zip(COLUMNS[1:], (6, 8, 8, 9, 8), strict=True))
    print(f"  {'program':40s}{head}", file=out)
    for r in rows[:top]:
        name = r["program"] if len(r["program"]) <= 40 else r["program"][:39] + "…"
        print(
            f"  {name:40s} {r['builds']:6d} {r['trace_s']:8.2f} {r['lower_s']:8.2f} {r['compile_s']:9.2f}"
            f" {r['total_s']:8.2f}",
            file=out,
        )
    if path:
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, COLUMNS)
            writer.writeheader()
            writer.writerows({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()} for r in rows)
        print(f"wrote {path} ({len(rows)} programs)", file=out)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--" not in argv:
        print("usage: python -m benchmarks.programs [--csv FILE] [--top N] -- COMMAND ARGS...", file=sys.stderr)
        return 2
    cut = argv.index("--")
    parser = argparse.ArgumentParser(prog="python -m benchmarks.programs")
    parser.add_argument("--csv", help="write every program's row to this CSV file")
    parser.add_argument("--top", type=int, default=15, help="programs printed (default 15)")
    args = parser.parse_args(argv[:cut])
    tic = time.perf_counter()
    times = ProgramTimes().__enter__()
    # at exit: the fuzzyjax program may end by sys.exit (and Ctrl-C ends it at once) after its last output
    atexit.register(lambda: report(times, time.perf_counter() - tic, args.top, args.csv))
    from fuzzyjax.cli.main import main as fuzzyjax

    sys.argv = ["fuzzyjax", *argv[cut + 1 :]]  # argv None: the program as a user starts it
    return fuzzyjax()


if __name__ == "__main__":
    sys.exit(main())
