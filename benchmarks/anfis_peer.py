"""The training-speed peer: hybrid epochs of one 16-rule Gaussian TSK model in anfis-toolbox and
in fuzzyjax, on the same samples, in one run.

The model is anfis-toolbox's default grid (``ANFISRegressor(n_mfs=2, mf_type="gaussian")``): 2
Gaussian memberships per input over 4 inputs, 16 rules, centred at the ends of each input's range
padded by 10 % on each side, sigma half that padded range, linear consequents. fuzzyjax starts
from exactly that model (:func:`grid_params`, in data units), so both report the same error
before their first premise step (``start_rmse``). An epoch is Jang's hybrid step in both: the
consequents by least squares over all rules at once (anfis-toolbox: ridge 1e-6 on ``AᵀA``;
fuzzyjax: ``lstsq.mode: global``, the same ridge per sample), then one full-batch gradient step
of the premises. What differs: anfis-toolbox steps by plain gradient descent at its default rate
0.01 and its rules share the grid's memberships; fuzzyjax steps by Adam at its default rate 0.01
and each rule moves its own centres and widths.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from importlib.metadata import version

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import problems
from benchmarks.measure import compile_aot, repeat, specs
from benchmarks.table import new_row, set_target
from fuzzyjax.config import FinetuneConfig, LstsqConfig
from fuzzyjax.fit import Penalty, coefficient_penalty
from fuzzyjax.model import Params, Scaler, init_params, predict_batch
from fuzzyjax.train import Batch, init_state, run_epochs

N_INPUTS, N_MFS = 4, 2
MARGIN, OVERLAP = 0.10, 0.5  # anfis-toolbox's grid defaults
ANFIS_RIDGE = 1e-6  # anfis-toolbox's regularisation of AᵀA in its hybrid LS
# the per-epoch ratio fuzzyjax should reach: anfis-toolbox's epoch / fuzzyjax's
TARGETS = {"cpu": 50, "gpu": 1000}


def grid_params(z: np.ndarray) -> Params:
    """anfis-toolbox's initial grid model for ``z: (N, 4)`` as fuzzyjax :class:`Params` (identity
    scaler: data units; type-1 Gaussians; zero consequents, set by the first LS)."""
    lo, hi = z.min(0), z.max(0)
    pad = MARGIN * (hi - lo)
    lo, hi = lo - pad, hi + pad
    levels = np.stack([lo, hi])  # (2, d): the two memberships of each input
    index = np.array(np.meshgrid(*[range(N_MFS)] * z.shape[1], indexing="ij")).reshape(z.shape[1], -1).T
    centres = levels[index, np.arange(z.shape[1])]  # (16, d), rule r's level of each input
    sigma = np.broadcast_to((hi - lo) / (N_MFS - 1) * OVERLAP, centres.shape)
    d = z.shape[1]
    scaler = Scaler(jnp.zeros(d), jnp.ones(d), jnp.ones(1), jnp.ones(1))
    theta = jnp.zeros((centres.shape[0], 1, d + 1))
    return init_params(
        jnp.asarray(centres, jnp.float32),
        jnp.asarray(sigma, jnp.float32),
        jnp.zeros_like(jnp.asarray(sigma, jnp.float32)),
        theta,
        scaler,
        membership_kind="gauss",
        degree=1,
    )


def _rmse(pred, y) -> float:
    return float(np.sqrt(np.mean((np.asarray(pred, np.float64).ravel() - np.asarray(y, np.float64).ravel()) ** 2)))


def _row(variant: str, n: int, epochs: int, epoch_s: float, **values) -> dict:
    return new_row(
        "hybrid",
        variant,
        n=n,
        rules=N_MFS**N_INPUTS,
        degree=1,
        wall_s=epoch_s,
        throughput=1 / epoch_s,
        unit="epochs/s",
        epochs=epochs,
        **values,
    )


def hybrid(size: dict) -> Iterator[dict]:
    for n, epochs in size["hybrid"]:
        z, y = problems.tsk4(n, seed=0)
        anfis = _anfis_row(z, y, epochs)
        yield anfis
        yield _fuzzyjax_row(z, y, epochs, anfis["wall_s"], size["runs"], size["budget_s"])


def _anfis_row(z, y, epochs: int) -> dict:
    from anfis_toolbox import ANFISRegressor

    model = ANFISRegressor(n_mfs=N_MFS, mf_type="gaussian", optimizer="hybrid", epochs=epochs, random_state=0)
    tic = time.perf_counter()
    model.fit(z.astype(np.float64), y.astype(np.float64))
    wall = (time.perf_counter() - tic) / epochs
    losses = (model.training_history_ or {}).get("train") or [float("nan")]

    row = _row(
        "anfis-toolbox",
        len(y),
        epochs,
        wall,
        runs=1,
        start_rmse=float(np.sqrt(losses[0])),
        train_rmse=_rmse(model.predict(z.astype(np.float64)), y),
        note=f"anfis-toolbox {version('anfis-toolbox')}: gradient descent, rate 0.01; epoch time with its set-up",
    )
    return {**row, "backend": "numpy", "device": "host CPU"}


def _fuzzyjax_row(z, y, epochs: int, anfis_epoch_s: float, runs: int, budget_s: float) -> dict:
    cfg = FinetuneConfig(method="hybrid", epochs=epochs, val_fraction=0.0, patience=epochs + 1)
    ls = LstsqConfig(mode="global", ridge=ANFIS_RIDGE / len(y), degree_penalty=0.0, huber_delta=None)
    # fuzzyjax's ridge is per unit of training weight: 1e-6 / N on every coefficient is anfis-toolbox's 1e-6
    penalty = coefficient_penalty(N_INPUTS, 1, 1, Penalty(jnp.float32(ls.ridge), jnp.float32(0.0)))
    zj, yj = jnp.asarray(z), jnp.asarray(y)[:, None]
    ones, zeros = jnp.ones(len(y)), jnp.zeros(len(y))
    batch = Batch(zj, jnp.ones((len(y), 1)), yj, ones, zeros, penalty=penalty)
    state = init_state(grid_params(z), batch, jax.random.key(0), cfg, ls)
    start = _rmse(predict_batch(state.params, zj, batch.u), y)
    # all epochs in one compiled loop, as fuzzyjax.fit trains
    train, compile_s = compile_aot(lambda s, b: run_epochs(s, b, epochs, cfg, ls), *specs((state, batch)))
    total, runs, final = repeat(lambda: train(state, batch), runs, budget_s)
    assert final is not None
    wall = total / epochs
    row = _row(
        "fuzzyjax",
        len(y),
        epochs,
        wall,
        runs=runs,
        compile_s=compile_s,
        start_rmse=start,
        train_rmse=_rmse(predict_batch(final.params, zj, batch.u), y),
        ratio=anfis_epoch_s / wall,
        note="Adam, rate 0.01, untied premises, the epochs in one compiled loop; ratio: anfis-toolbox's epoch / this",
    )
    backend = jax.default_backend()
    if backend in TARGETS:
        set_target(row, f">={TARGETS[backend]}x anfis-toolbox per epoch", row["ratio"] >= TARGETS[backend])
    return row
