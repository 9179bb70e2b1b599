"""What produced a results folder: ``run.json``, written by every protocol run beside its outputs.

``run.json`` holds ``protocol`` (the name of the run, e.g. ``"compare"``), ``fuzzyjax_version``,
``git_commit`` and ``git_dirty`` (of the source tree when it is a git checkout, else ``null``),
``jax_version``, ``backend``, ``device_kind``, ``device_count``, ``cpu_count``, ``date_utc``
(ISO 8601), ``command`` (the command line), ``wall_s``, ``tables`` (the names of the Markdown
tables in ``tables/<name>.md``) and ``figures`` (``{file name: caption}`` of its PNG files). It is
written last, so a folder with one holds a finished run. :func:`provenance_line` is its one-line
summary, the line that heads every generated table in the docs (:mod:`fuzzyjax.force.docs`).
"""

from __future__ import annotations

import datetime
import json
import logging
import os
import shlex
import subprocess
import sys
from pathlib import Path

logger = logging.getLogger(__name__)

RUN_FILE = "run.json"
TABLES = "tables"  # the folder of a run's docs tables, one <name>.md each


def git_state(path: Path | None = None) -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the git checkout holding ``path`` (default: this package's source),
    ``(None, None)`` when it is none or git is unavailable. ``dirty``: tracked files differ from the
    commit. Two short ``git`` calls with a timeout; never raises."""
    root = Path(__file__).resolve().parent if path is None else Path(path)
    if not any((p / ".git").exists() for p in (root, *root.parents)):
        return None, None  # an installed wheel: not a checkout, no git call

    def git(*args: str) -> str:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10, check=True)
        return done.stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError) as e:
        logger.debug("provenance: no git state (%s)", e)
        return None, None
    return commit, dirty


def command_line(argv: list[str] | None = None) -> str:
    """``argv`` (default ``sys.argv``) as one shell line, the program by its file name only."""
    argv = list(sys.argv if argv is None else argv)
    if argv:
        argv[0] = Path(argv[0]).name
    return shlex.join(argv)


def run_record(
    protocol: str,
    wall_s: float,
    command: str | None = None,
    tables: list[str] | tuple[str, ...] = (),
    figures: dict[str, str] | None = None,
    reused: dict[str, float] | None = None,
    reused_on: dict[str, str] | None = None,
) -> dict:
    """The contents of ``run.json`` (module docstring) for a run that took ``wall_s`` seconds;
    ``command`` defaults to :func:`command_line`; ``reused``: ``{model: seconds}`` of the models an
    interrupted earlier try finished (``OUTPUT/partial/``), whose time ``wall_s`` leaves out, and
    ``reused_on``: ``{model: device}`` where that try ran (a try may have run on another machine)."""
    import jax

    from fuzzyjax.version import __version__

    commit, dirty = git_state()
    devices = jax.devices()
    return {
        "protocol": protocol,
        "fuzzyjax_version": __version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "jax_version": jax.__version__,
        "backend": jax.default_backend(),
        "device_kind": devices[0].device_kind,
        "device_count": len(devices),
        "cpu_count": os.cpu_count(),
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "command": command_line() if command is None else command,
        "wall_s": float(wall_s),
        "tables": list(tables),
        "figures": dict(figures or {}),
        "reused_s": dict(reused or {}),
        "reused_on": dict(reused_on or {}),
    }


def write_tables(out_dir: Path, tables: dict[str, str]) -> list[str]:
    """Write each Markdown table of ``tables`` (``{name: text}``) to ``out_dir/tables/<name>.md``;
    returns the names."""
    folder = Path(out_dir) / TABLES
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in tables.items():
        (folder / f"{name}.md").write_text(text)
    return list(tables)


def write_run(out_dir: Path, record: dict) -> Path:
    """Write ``record`` (:func:`run_record`) as ``out_dir/run.json``."""
    path = Path(out_dir) / RUN_FILE
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path


def provenance_line(record: dict) -> str:
    """One Markdown line naming what produced a run: version, commit, date, device, wall time and
    command of ``record`` (the contents of a ``run.json``)."""
    commit = record.get("git_commit")
    source = (
        "no git commit"
        if not commit
        else f"commit `{commit[:10]}`" + (" with uncommitted changes" if record.get("git_dirty") else "")
    )
    date = str(record.get("date_utc", "?")).replace("T", " ").removesuffix("Z") + " UTC"
    count, kind = record.get("device_count", 1), record.get("device_kind", "?")
    backend = record.get("backend", "?")
    device = backend if kind == backend else f"{backend}: {kind}"
    if count != 1:
        device = f"{count} × {device}"
    if record.get("cpu_count"):
        device += f", {record['cpu_count']} CPU cores"
    duration = lambda t: f"{t / 60:.1f} min" if t >= 120 else f"{t:.0f} s"
    wall_text = duration(float(record.get("wall_s", float("nan")))) + " wall"
    if reused := record.get("reused_s"):
        where = record.get("reused_on") or {}
        by_device: dict[str | None, list[str]] = {}
        for name in reused:
            by_device.setdefault(where.get(name), []).append(name)
        parts = [", ".join(names) + ("" if dev is None else f" on {dev}") for dev, names in by_device.items()]
        wall_text += f" (and {duration(sum(reused.values()))} in earlier tries: {'; '.join(parts)})"
    return (
        f"*Run: fuzzyjax {record.get('fuzzyjax_version', '?')}, {source}, {date}, jax {record.get('jax_version', '?')} "
        f"on {device}; {wall_text}; `{record.get('command', '?')}`.*"
    )
