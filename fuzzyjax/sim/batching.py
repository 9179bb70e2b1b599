"""How the simulators run a batch of independent trials or episodes: in equal chunks (one
compilation), each chunk split over the local devices."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import jax
import numpy as np

logger = logging.getLogger(__name__)


def batch_sharding(size: int) -> jax.sharding.NamedSharding | None:
    """Split a leading batch axis of ``size`` over all local devices when it divides evenly
    (else ``None``: everything stays on the default device).

    Trials are independent, so the jitted vmap partitions without communication.
    """
    devices = jax.local_devices()
    if len(devices) == 1 or size % len(devices):
        return None
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))


def run_in_chunks(fn: Callable, batched: tuple, chunk_size: int, *, label: str, unit: str):
    """``fn(*batched)`` over the leading axis of every leaf of ``batched``, in chunks of
    ``chunk_size`` (the last one padded with copies of the final item, so every call has the same
    shape), each chunk sharded by :func:`batch_sharding`; a progress line per chunk at log level INFO.
    Returns ``fn``'s output pytree as NumPy arrays concatenated over all items."""
    n = jax.tree.leaves(batched)[0].shape[0]
    size = min(chunk_size, n)
    sharding = batch_sharding(size)
    parts = []
    for c, lo in enumerate(range(0, n, size)):
        idx = np.minimum(np.arange(lo, lo + size), n - 1)
        tic = time.perf_counter()
        chunk = jax.tree.map(lambda a, idx=idx: a[idx], batched)
        if sharding is not None:
            chunk = jax.device_put(chunk, sharding)
        parts.append(jax.tree.map(lambda a, k=lo: np.asarray(a)[: n - k], fn(*chunk)))
        logger.info(
            "%s: chunk %d/%d (%d %s) %.1f s",
            label,
            c + 1,
            -(-n // size),
            min(size, n - lo),
            unit,
            time.perf_counter() - tic,
        )
    return jax.tree.map(lambda *a: np.concatenate(a), *parts)
