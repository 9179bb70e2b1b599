"""JAX-profiler traces of the benchmark workloads and the XLA operations that take their time.

    python -m benchmarks --size small --only lstsq,sweep --profile results/profile

writes one trace per workload under ``<dir>/<workload>/plugins/profile/<run>/`` (``*.xplane.pb``
for TensorBoard / XProf, ``*.trace.json.gz`` for https://ui.perfetto.dev) and prints the
operations with the most time: every trace event that XLA tags with the HLO module and
instruction it ran (``args.hlo_module``, ``args.hlo_op``: thunks on the CPU, kernels on the
GPU), its durations summed over the workload. Times are inclusive: a ``while`` loop's row holds
the fusions it ran, which also have rows of their own. Programs of the same name (one jitted
function compiled for several shapes or static arguments, e.g. the sweep's fit of each model)
share their rows: profile one model (``--only`` and a config) to tell them apart. Compilation
and the Python side are in the trace but not in the table.
"""

from __future__ import annotations

import collections
import gzip
import json
import sys
from pathlib import Path

import jax

_TRACE_EVENT_CAP = 1_000_000  # events the XPlane -> JSON conversion keeps


def trace(out_dir: str | Path):
    """Context manager: the JAX profiler's trace of the block, written to ``out_dir``."""
    options = jax.profiler.ProfileOptions()
    # the Python tracer's frames would fill the JSON trace's 10^6 events within seconds,
    # leaving the XLA events of a longer workload out of the table
    options.python_tracer_level = 0
    return jax.profiler.trace(str(out_dir), create_perfetto_trace=True, profiler_options=options)


def hottest(out_dir: str | Path, top: int = 10) -> list[tuple[str, str, float, int]]:
    """``(hlo_module, hlo_op, total_ms, calls)`` of the ``top`` operations with the most time in
    the newest trace under ``out_dir``, most first."""
    traces = sorted(Path(out_dir).glob("plugins/profile/*/*.trace.json.gz"))
    if not traces:
        raise FileNotFoundError(f"--profile: no *.trace.json.gz under {out_dir}/plugins/profile")
    with gzip.open(traces[-1]) as f:
        events = json.load(f)["traceEvents"]
    if len(events) >= _TRACE_EVENT_CAP:
        print(
            f"profile: {traces[-1]} holds the converter's cap of {_TRACE_EVENT_CAP} events; later ones "
            "are missing from the table (the *.xplane.pb beside it has them all)",
            file=sys.stderr,
        )
    total, calls = collections.Counter(), collections.Counter()
    for e in events:
        args = e.get("args") or {}
        if e.get("ph") == "X" and "hlo_op" in args:
            key = (args.get("hlo_module", "?"), args["hlo_op"])
            total[key] += e.get("dur", 0)
            calls[key] += 1
    return [(mod, op, us / 1e3, calls[(mod, op)]) for (mod, op), us in total.most_common(top)]


def format_hottest(rows: list[tuple[str, str, float, int]]) -> str:
    """The table printed after a profiled workload."""
    lines = [f"{'ms':>10}  {'calls':>6}  hlo_module / hlo_op"]
    lines += [f"{ms:10.1f}  {n:6d}  {mod} / {op}" for mod, op, ms, n in rows]
    return "\n".join(lines)
