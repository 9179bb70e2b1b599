"""The benchmark table: one row per workload and size, printed as text and written as CSV."""

from __future__ import annotations

import csv
from pathlib import Path

import jax

# every row has every column ("" where it does not apply); epochs, test_nrmse and ratio are the
# fit workload's (benchmarks.end_to_end.fit), start_rmse and train_rmse the hybrid peer's
# (benchmarks.anfis_peer), which also fills epochs and ratio
COLUMNS = (
    "workload",
    "variant",
    "backend",
    "device",
    "n",
    "rules",
    "degree",
    "trials",
    "compile_s",
    "wall_s",
    "runs",
    "throughput",
    "unit",
    "peak_mem_mb",
    "xla_mem_mb",
    "numpy_s",
    "vs_numpy",
    "pyit2fls_s",
    "vs_pyit2fls",
    "max_err",
    "epochs",
    "start_rmse",
    "train_rmse",
    "test_nrmse",
    "ratio",
    "target",
    "target_met",
    "note",
)

# what the printed table shows (the CSV has all columns)
_SHOWN = (
    ("workload", 9),
    ("variant", 14),
    ("n", 9),
    ("rules", 5),
    ("degree", 6),
    ("trials", 6),
    ("compile_s", 9),
    ("wall_s", 10),
    ("runs", 4),
    ("throughput", 10),
    ("unit", 15),
    ("peak_mem_mb", 11),
    ("xla_mem_mb", 10),
    ("vs_numpy", 8),
    ("vs_pyit2fls", 11),
    ("max_err", 8),
    ("epochs", 6),
    ("train_rmse", 10),
    ("test_nrmse", 10),
    ("ratio", 6),
    ("target", 14),
    ("target_met", 10),
    ("note", 0),
)


def new_row(workload: str, variant: str = "", **values) -> dict:
    """A row of ``workload`` on the default device; ``values`` fill other columns."""
    return dict(
        workload=workload, variant=variant, backend=jax.default_backend(), device=jax.devices()[0].device_kind, **values
    )


def set_target(row: dict, name: str, met: bool) -> None:
    """Record that ``row`` is checked against target ``name`` and whether it is met."""
    row.update(target=name, target_met=bool(met))


def _cell(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def format_row(row: dict) -> str:
    """One aligned line of the printed table."""
    return " ".join(f"{_cell(row.get(k, '')):>{w}}" if w else _cell(row.get(k, "")) for k, w in _SHOWN)


def header_line() -> str:
    return " ".join(f"{k:>{w}}" if w else k for k, w in _SHOWN)


def write_csv(path: str | Path, rows: list[dict]) -> None:
    """All rows with all :data:`COLUMNS` (floats at full precision); parent folders are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, restval="", extrasaction="raise")
        writer.writeheader()
        writer.writerows(rows)
