"""How the simulators split a batch of independent trials or episodes over the local devices."""

from __future__ import annotations

import jax
import numpy as np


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
