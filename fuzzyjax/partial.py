"""Finished parts of a run kept while it runs, so that an interrupted run picks up at the part it
was working on when the same command runs again: a model of a sweep or comparison
(:mod:`fuzzyjax.force.protocols`), a seed of the shared-control protocol
(:mod:`fuzzyjax.partner.protocol`).

Each finished part leaves ``partial/<name>.npz`` (its arrays) and ``partial/<name>.json`` (the
fingerprint, its JSON record: seconds, the device it ran on, ...), the JSON written last and both
atomically, so a part counts as finished only once both are whole. The caller's fingerprint covers
what the part's results depend on (the resolved config without its output folder, the bytes of the
data), so a changed setting or data file recomputes everything. The run removes the folder once its
outputs are written.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fuzzyjax.outputs import write_atomically

logger = logging.getLogger(__name__)

FOLDER = "partial"


def fingerprint(config: dict, *arrays) -> str:
    """SHA-256 of ``config`` (a plain dict, its output folder already removed) and of each array's
    dtype, shape and bytes."""
    h = hashlib.sha256(yaml.safe_dump(config, sort_keys=True).encode())
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class Partial:
    """The ``partial/`` folder of ``out_dir`` for a run whose fingerprint is ``key``."""

    def __init__(self, out_dir: Path, key: str):
        self.folder, self.key = Path(out_dir) / FOLDER, key

    def load(self, name: str) -> tuple[dict[str, np.ndarray], dict] | None:
        """``(arrays, meta)`` of part ``name`` from an earlier try of this run, ``None`` when there is
        none, it is incomplete or it belongs to another config or data. In a run of several
        processes, process 0's files decide for all of them (every process must run the same
        parts, and only process 0 writes)."""
        meta_path, arrays_path = self.folder / f"{name}.json", self.folder / f"{name}.npz"
        try:
            meta_bytes, arrays_bytes = _from_process_0(meta_path, arrays_path)
            meta = json.loads(meta_bytes)
            if meta.get("fingerprint") != self.key:
                return None
            with np.load(io.BytesIO(arrays_bytes), allow_pickle=False) as f:
                arrays = {k: f[k] for k in f.files}
        except (OSError, ValueError, KeyError):
            return None
        logger.info("%s: results of an interrupted try reused (%s)", name, arrays_path)
        return arrays, meta["meta"]

    def save(self, name: str, arrays: dict[str, np.ndarray], meta: dict) -> None:
        """Keep part ``name``'s ``arrays`` and JSON-serialisable ``meta``."""
        self.folder.mkdir(parents=True, exist_ok=True)
        stored: dict[str, Any] = dict(arrays)  # as savez's **kwds: a name is never one of its own options
        write_atomically(self.folder / f"{name}.npz", lambda f: np.savez(f, **stored))
        record = json.dumps({"fingerprint": self.key, "meta": meta}, default=lambda o: np.asarray(o).tolist()).encode()
        write_atomically(self.folder / f"{name}.json", lambda f: f.write(record))


def clear(out_dir: Path) -> None:
    """Remove ``out_dir``'s ``partial/`` folder: the run's outputs are written."""
    shutil.rmtree(Path(out_dir) / FOLDER, ignore_errors=True)


def device() -> str:
    """The backend and kind of this process's first device, as a part's record names it."""
    import jax

    return f"{jax.default_backend()} ({jax.devices()[0].device_kind})"


def _from_process_0(*paths: Path) -> list[bytes]:
    """The bytes of ``paths`` as process 0 reads them, on every process (one process: read here).
    Raises ``OSError`` on every process when process 0 cannot read one of them."""
    import jax

    if jax.process_count() == 1:
        return [p.read_bytes() for p in paths]
    from jax.experimental import multihost_utils

    blobs = []
    if jax.process_index() == 0:
        try:
            blobs = [p.read_bytes() for p in paths]
        except OSError:
            blobs = []
    sizes = [len(b) for b in blobs] if blobs else [-1] * len(paths)
    sizes = np.asarray(multihost_utils.broadcast_one_to_all(np.asarray(sizes, np.int64)))
    if sizes[0] < 0:
        raise OSError(f"process 0 has no complete {paths[0].parent}")
    flat = np.frombuffer(b"".join(blobs), np.uint8) if blobs else np.zeros(int(sizes.sum()), np.uint8)
    flat = np.asarray(multihost_utils.broadcast_one_to_all(flat)).tobytes()
    ends = np.cumsum(sizes)
    return [flat[int(e - n) : int(e)] for e, n in zip(ends, sizes)]
