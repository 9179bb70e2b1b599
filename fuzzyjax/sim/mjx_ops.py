"""The MJX entry points the simulators call. MJX's own code broadcasts implicitly (e.g.
``smooth.inert_com`` multiplies ``(3, 3)`` by ``(3,)``), so :func:`step` and :func:`forward` trace
it with JAX's implicit rank promotion allowed whatever the caller's ``jax_numpy_rank_promotion``;
fuzzyjax's own code around them broadcasts explicitly."""

from __future__ import annotations

import io
from contextlib import redirect_stdout

import jax

with redirect_stdout(io.StringIO()):
    # mjx prints "Failed to import warp" on stdout; the JAX implementation is used either way.
    from mujoco import mjx

put_model = mjx.put_model
make_data = mjx.make_data


def step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.step(m, d)``: one physics step."""
    with jax.numpy_rank_promotion("allow"):  # MJX's implicit broadcasts, not fuzzyjax's
        return mjx.step(m, d)


def forward(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.forward(m, d)``: the forward dynamics without integration."""
    with jax.numpy_rank_promotion("allow"):  # MJX's implicit broadcasts, not fuzzyjax's
        return mjx.forward(m, d)
