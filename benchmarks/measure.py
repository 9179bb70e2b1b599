"""Timing and memory measurements shared by the workloads.

- Compile time is measured ahead of time: ``jax.jit(fn).lower(*specs).compile()`` on
  ``jax.ShapeDtypeStruct`` specs, so nothing is allocated before we know the program fits.
- Wall time is the median of repeated calls of the compiled program with
  ``block_until_ready`` (inputs already on the device: no host transfer is timed).
- Inside a library call that compiles its own programs (:func:`fuzzyjax.fit`),
  :class:`CompileTime` adds up JAX's own tracing, lowering and XLA compile durations
  (``jax.monitoring`` events), so one call gives both its compile and its run time.
- Memory: XLA's static analysis of the compiled program (arguments + outputs + temporaries,
  :func:`program_bytes`) decides whether a size fits, on every backend. The measured peak is the
  device's ``memory_stats()["peak_bytes_in_use"]`` where the backend reports it (GPU); the
  CPU client reports no memory statistics, so the column is empty there.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import jax
import numpy as np

# share of the free memory a program may plan to use: the CPU is shared with other jobs,
# and on the GPU XLA needs headroom beyond the static estimate (autotuning, fragmentation)
HOST_SHARE, DEVICE_SHARE = 0.4, 0.8


def specs(tree):
    """``jax.ShapeDtypeStruct`` of every array leaf of ``tree`` (other leaves kept)."""
    return jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype) if hasattr(a, "shape") else a, tree)


def compile_aot(fn: Callable, *arg_specs, static_argnums=()):
    """``(compiled, seconds)``: trace, lower and compile ``fn`` for ``arg_specs``."""
    tic = time.perf_counter()
    compiled = jax.jit(fn, static_argnums=static_argnums).lower(*arg_specs).compile()
    return compiled, time.perf_counter() - tic


def program_bytes(compiled) -> int | None:
    """Arguments + outputs + temporaries of a compiled program (XLA's buffer assignment), or None."""
    try:
        m = compiled.memory_analysis()
    except Exception:
        return None
    if m is None:
        return None
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes - m.alias_size_in_bytes)


def memory_budget() -> int:
    """Bytes a benchmark program may use: a share of the device's free memory (GPU) or of the
    host's available memory (``MemAvailable`` in /proc/meminfo, CPU)."""
    stats = jax.devices()[0].memory_stats()
    if stats and "bytes_limit" in stats:
        return int(DEVICE_SHARE * (stats["bytes_limit"] - stats.get("bytes_in_use", 0)))
    with open("/proc/meminfo") as f:
        fields = dict(line.split(":", 1) for line in f)
    return int(HOST_SHARE * int(fields["MemAvailable"].split()[0]) * 1024)


def too_big(compiled) -> str:
    """A row note when ``compiled`` would not fit in :func:`memory_budget`, else ``""``."""
    need, budget = program_bytes(compiled), memory_budget()
    if need is not None and need > budget:
        return f"skipped: needs {need / 2**30:.1f} GiB, budget {budget / 2**30:.1f} GiB"
    return ""


def repeat(fn: Callable[[], object], runs: int, budget_s: float = float("inf")):
    """Median wall time of up to ``runs`` calls of ``fn`` (fewer once ``budget_s`` seconds are spent,
    at least one), the number of calls made, and the last result."""
    times, result = [], None
    while len(times) < runs and (not times or sum(times) < budget_s):
        tic = time.perf_counter()
        result = jax.block_until_ready(fn())
        times.append(time.perf_counter() - tic)
    return float(np.median(times)), len(times), result


class CompileTime:
    """Seconds JAX spent tracing, lowering and compiling programs inside a ``with`` block.

    Sums the duration events JAX records for every program it compiles
    (:data:`EVENTS`; a nested ``jit`` is traced as part of its caller, not counted twice).
    ``seconds`` is the total, ``until(t)`` the part of it that finished by ``time.perf_counter()
    == t``. Cache hits record nothing, so a repeated call with the same shapes counts ~0.
    """

    EVENTS = (
        "/jax/core/compile/jaxpr_trace_duration",
        "/jax/core/compile/jaxpr_to_mlir_module_duration",
        "/jax/core/compile/backend_compile_duration",
    )

    def __enter__(self):
        self.events = []  # (perf_counter at the end of the event, seconds)
        self._listener = self._record
        jax.monitoring.register_event_duration_secs_listener(self._listener)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listener)

    def _record(self, event: str, duration: float, **_):
        if event in self.EVENTS:
            self.events.append((time.perf_counter(), duration))

    @property
    def seconds(self) -> float:
        return sum(d for _, d in self.events)

    def until(self, t: float) -> float:
        return sum(d for at, d in self.events if at <= t)


class PeakMemory:
    """The device's ``peak_bytes_in_use`` across one row (a context manager).

    The counter is a process-wide high-water mark that cannot be reset, so the row's own peak
    is known only when the row raised it; otherwise it is at most the earlier mark, written
    ``<=X``. ``mb`` is ``""`` where the backend reports no statistics (CPU).
    """

    def __enter__(self):
        self.before = self._peak()
        return self

    def __exit__(self, *exc):
        after = self._peak()
        if after is None:
            self.mb = ""
        elif after > self.before:
            self.mb = f"{after / 2**20:.0f}"
        else:
            self.mb = f"<={after / 2**20:.0f}"

    @staticmethod
    def _peak():
        stats = jax.devices()[0].memory_stats()
        return stats.get("peak_bytes_in_use") if stats else None
