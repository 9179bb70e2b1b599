"""Vectorised sweeps: many fits of one model on one data set, differing only in sample weights
(training fraction, split seed) and PRNG key, as one compiled computation.

Each point is a full :func:`fuzzyjax.fit_rules`; the points run through ``jax.lax.map`` with
``batch_size`` of them vmapped at a time per device (``"auto"``: as many as the device's free
memory holds by :mod:`fuzzyjax.memory`), split over the devices of a 1-D mesh (:func:`point_mesh`)
with the data replicated, and predictions stream over chunks of ``chunk_size`` samples; see
``docs/performance.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from fuzzyjax import memory, metrics
from fuzzyjax.config import ClusteringConfig, FitConfig, check_size
from fuzzyjax.fit import Penalty, fit_point, fit_weights, stage_keys
from fuzzyjax.model import Params, predict_batch
from fuzzyjax.train import stopping_weights

logger = logging.getLogger(__name__)

POINTS = "points"  # the mesh axis the sweep points are split over
_Size = int | Literal["auto"] | None  # a batch or chunk size: "auto" from fuzzyjax.memory, None: see _plan


def point_mesh(devices: int | None = None) -> Mesh | None:
    """The 1-D mesh ``("points",)`` over the first ``devices`` of :func:`jax.devices` (``None``:
    all of them; on several hosts, after ``jax.distributed.initialize()``, that is every device
    of every process). Returns ``None`` for one device: no sharding, the plain single-device
    program."""
    available = jax.devices()
    n = len(available) if devices is None else devices
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= len(available):
        raise ValueError(
            f"sweep.devices: must be null or in 1..{len(available)} "
            f"(the visible {available[0].platform} devices), got {devices!r}"
        )
    if jax.process_count() > 1 and n != len(available):
        # every process must own a part of the mesh, or it has nothing to run
        raise ValueError(
            f"sweep.devices: with {jax.process_count()} processes use all "
            f"{len(available)} devices (null), got {devices!r}"
        )
    return None if n == 1 else Mesh(np.asarray(available[:n]), (POINTS,))


def _pad_index(n_points: int, mesh: Mesh | None) -> np.ndarray:
    """Row index that pads ``n_points`` to a multiple of the mesh size with the last point.

    Padding repeats a real point (real weights: no empty training set, no NaN in the
    padding) rather than zeros; its results are dropped."""
    size = 1 if mesh is None else mesh.size
    return np.minimum(np.arange(-(-n_points // size) * size), n_points - 1)


def _place(x, mesh: Mesh | None, spec: PartitionSpec):
    """``x`` as a global array laid out as ``spec`` on ``mesh`` (unchanged for ``mesh=None``).

    ``make_array_from_callback`` rather than ``device_put``: it also works on several hosts,
    where every process holds the same host copy of the (small) sweep inputs."""
    if mesh is None:
        return x
    sharding = NamedSharding(mesh, spec)
    if isinstance(x, jax.Array) and x.sharding == sharding:
        return x
    if not (isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jax.dtypes.prng_key)):
        x = np.asarray(x)
    return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])


def _over_points(body, mesh: Mesh | None, n_sharded: int):
    """``body(*sharded, *replicated)`` as is (``mesh=None``) or run per device on its block of
    the leading axis of the first ``n_sharded`` arguments, the rest replicated.

    ``jax.shard_map``, not ``jit`` with shardings (automatic partitioning makes the sharded axis
    the loop axis of ``lax.map``'s scan; docs/performance.md): every device runs the unchanged
    ``lax.map`` over its own ``P / devices`` points without communication, so the per-point
    numbers are the single-device program's up to float32 reassociation. ``check_vma=False``:
    there are no collectives to check.
    """
    if mesh is None:
        return body

    def wrapped(*args):
        specs = tuple(PartitionSpec(POINTS) if i < n_sharded else PartitionSpec() for i in range(len(args)))
        return jax.shard_map(body, mesh=mesh, in_specs=specs, out_specs=PartitionSpec(POINTS), check_vma=False)(*args)

    return wrapped


_STOP_ROWS_STEP = 256  # the gathered validation rows are rounded up to this: fewer distinct programs


@functools.partial(jax.jit, static_argnames=("config",))
def _stop_counts(weights, val_weights, keys, config):
    def count(w, vw, key):
        return jnp.sum(stopping_weights(*fit_weights(w, vw, stage_keys(key)[1], config)) > 0)

    return jax.vmap(count)(weights, val_weights, keys)


def _stop_rows(config: FitConfig, weights, val_weights, keys) -> int | None:
    """``fit_rules``' static ``stop_rows`` for these points (``(P, N)`` weights, ``(P,)`` keys,
    as ``_fit_points`` derives each fit's key): the most early-stopping rows of any point,
    rounded up; ``None`` (all rows) without fine-tuning or when that is all rows anyway. Early
    stopping's loss, the sweep's hot spot on CPU, then runs over a point's validation rows, a
    small part of ``N``, instead of all rows (docs/performance.md)."""
    if config.finetune.epochs == 0:
        return None
    most = int(np.max(_stop_counts(weights, val_weights, keys, config)))
    rows = -(-max(most, 1) // _STOP_ROWS_STEP) * _STOP_ROWS_STEP
    return None if rows >= weights.shape[1] else rows


_SHARED_RIDGE = 1.0  # the static ridge of a program whose points carry their own (any valid value)


def point_ridge(config: FitConfig) -> float | None:
    """The ridge of ``config``'s fits where ``config.lstsq`` has one penalty strength (then sweep
    points may carry their own: ``fit_many``'s ``ridges``), ``None`` where it lists several (each
    fit's own cross-validation chooses)."""
    pairs = config.lstsq.strengths(config.model.degree)
    return pairs[0][0] if len(pairs) == 1 else None


def shared_config(config: FitConfig) -> FitConfig:
    """``config`` with the fields no sweep program reads as constants set to one value: the
    subtractive radius (a sweep has a fixed rule count), the Gaussian width and, with one penalty
    strength, the ridge (both per-point arrays of the programs). Configs that differ only there
    therefore compile one program of each kind, as the force protocols' candidates do."""
    default = ClusteringConfig()
    rep = dataclasses.replace
    clustering = rep(config.clustering, radius=default.radius, spread_scale=default.spread_scale)
    lstsq = config.lstsq if point_ridge(config) is None else rep(config.lstsq, ridge=_SHARED_RIDGE)
    return rep(config, clustering=clustering, lstsq=lstsq)


def _point_settings(config: FitConfig, n: int, ridges, spread_scales, dtype) -> tuple[np.ndarray, np.ndarray]:
    """Per-point ridges and widths ``(n,)``, ``config``'s where not given; a ``ValueError``
    naming the argument for a wrong shape, a value that is not finite and > 0, or ridges where
    ``config.lstsq`` lists several strengths (its own cross-validation chooses there)."""
    ridge = point_ridge(config)
    if ridges is not None and ridge is None:
        raise ValueError("ridges: config.lstsq lists several penalty strengths (cross-validated per fit); give one")
    out = []
    for name, given, default in (
        ("ridges", ridges, _SHARED_RIDGE if ridge is None else ridge),  # with several strengths, unread
        ("spread_scales", spread_scales, config.clustering.spread_scale),
    ):
        a = np.full(n, default, dtype) if given is None else np.asarray(given, dtype)
        if a.shape != (n,) or not np.all(np.isfinite(a) & (a > 0)):
            raise ValueError(f"{name}: must be {n} finite values > 0 (one per point), got shape {a.shape}")
        out.append(a)
    return out[0], out[1]


@functools.partial(jax.jit, static_argnames=("config", "batch_size", "mesh", "stop_rows"))
def _fit_points(
    config: FitConfig, z, y, u, weights, val_weights, keys, ridges, spread_scales, batch_size, mesh, stop_rows=None
) -> Params:
    per_point_ridge = point_ridge(config) is not None
    degree_penalty = config.lstsq.strengths(config.model.degree)[0][1]

    def block(weights, val_weights, keys, ridges, spread_scales, z, y, u):
        def one(args):
            w, vw, key, ridge, scale = args
            penalty = Penalty(ridge, jnp.asarray(degree_penalty, ridge.dtype)) if per_point_ridge else None
            params, _ = fit_point(z, y, u, w, vw, key, config, stop_rows, penalty, scale)
            return params

        return jax.lax.map(one, (weights, val_weights, keys, ridges, spread_scales), batch_size=batch_size)

    return _over_points(block, mesh, 5)(weights, val_weights, keys, ridges, spread_scales, z, y, u)


@functools.partial(jax.jit, static_argnames=("config", "batch_size", "chunk_size", "mesh"))
def _predict_points(config: FitConfig, params: Params, z, u, batch_size, chunk_size, mesh) -> jax.Array:

    def samples(p, z, u):
        if chunk_size is None or chunk_size >= z.shape[0]:  # all samples at once
            return predict_batch(p, z, u)
        # chunk_size samples per step, the last chunk padded with zero rows (finite outputs,
        # dropped): one loop body, so one chunk's temporaries (a separate remainder call would
        # hold its own too); each step sees its chunk as a batch, as KM needs
        n = z.shape[0]
        n_chunks = -(-n // chunk_size)
        chunks = tuple(
            jnp.pad(a, ((0, n_chunks * chunk_size - n), (0, 0))).reshape(n_chunks, chunk_size, -1) for a in (z, u)
        )
        return jax.lax.map(lambda zu: predict_batch(p, *zu), chunks).reshape(n_chunks * chunk_size, -1)[:n]

    def block(params, z, u):
        return jax.lax.map(lambda p: samples(p, z, u), params, batch_size=batch_size)

    return _over_points(block, mesh, 1)(params, z, u)


def _check_rules(config: FitConfig) -> None:
    if config.clustering.n_rules is None:
        raise ValueError("clustering.n_rules: a sweep needs a fixed rule count (set it in the config)")


def _check_shapes(expected: dict[str, tuple], arrays: dict) -> None:
    """``ValueError`` naming the first of ``arrays`` (a namespace, e.g. the caller's ``locals()``)
    whose shape differs from ``expected`` (``None``: any size)."""
    for name, want in expected.items():
        got = tuple(np.shape(arrays[name]))
        if len(got) != len(want) or any(w is not None and g != w for g, w in zip(got, want)):
            shown = ", ".join("*" if w is None else str(w) for w in want) + ("," if len(want) == 1 else "")
            raise ValueError(f"{name}: must have shape ({shown}), got {got}")


def _plan(
    config: FitConfig, mesh: Mesh | None, n_points: int, z, u, n_outputs: int, batch_size, chunk_size, fit: bool
) -> tuple[int | None, int | None]:
    """The per-device ``lax.map`` batch over points and the sample chunk of the predictions.

    ``"auto"`` sizes come from :mod:`fuzzyjax.memory`: the batch from the bytes of one fit point
    (``fit``) or of one point's predictions, the chunk so that ``batch`` points' predictions fit
    the same free memory (fit and prediction are separate programs). An explicit integer is
    used as it is (``batch_size=None``: ``lax.map``'s one point at a time). A chunk that holds
    all samples is returned as ``None``: one vmap, no streaming. The chosen sizes are logged
    (INFO). ``z: (N, d)``, ``u: (N, q)`` (only their shapes are read)."""
    check_size(batch_size, "sweep.batch_size", allow_none=True)
    check_size(chunk_size, "chunk_size", allow_none=True)
    n_samples = z.shape[0]
    if "auto" not in (batch_size, chunk_size):
        return batch_size, None if chunk_size is None or chunk_size >= n_samples else chunk_size
    cfg = config
    dims = {
        "n_rules": cfg.clustering.n_rules,
        "n_premise": z.shape[1],
        "n_signal": u.shape[1],
        "n_outputs": n_outputs,
        "degree": cfg.model.degree,
        "itemsize": jnp.dtype(z.dtype).itemsize,
    }
    robust = cfg.lstsq.huber_delta is not None and cfg.lstsq.irls_iters > 0
    device = (
        jax.local_devices()[0]
        if mesh is None
        else next(d for d in mesh.devices.flat if d.process_index == jax.process_index())
    )
    local = 1 if mesh is None else sum(d.process_index == jax.process_index() for d in mesh.devices.flat)
    free = memory.free_bytes(device, sharing=local)
    per_device = -(-n_points // (1 if mesh is None else mesh.size))
    sample = memory.predict_sample_bytes(**dims, membership=cfg.model.membership)
    strengths = len(cfg.lstsq.strengths(cfg.model.degree))
    cv = {"cv_folds": cfg.lstsq.cv_folds if strengths > 1 else 0, "n_strengths": strengths}
    point = (
        memory.fit_point_bytes(n_samples, **dims, ls_mode=cfg.lstsq.mode, robust=robust, **cv)
        if fit
        else n_samples * sample
    )
    note = []
    if batch_size == "auto":
        batch_size = memory.batch_size(point, per_device, free)
        note.append(
            f"batch_size auto = {batch_size} of {per_device} points per device ({point / 2**20:.1f} MiB a point)"
        )
    if chunk_size == "auto":
        chunk_size = memory.chunk_size(sample, n_samples, batch_size or 1, free)
        if chunk_size < n_samples:
            note.append(f"predictions in chunks of {chunk_size} of {n_samples} samples")
    if note:
        logger.info(
            "sweep: %s (%.1f GiB to plan with on %s, fuzzyjax.memory)", "; ".join(note), free / 2**30, device.platform
        )
    return batch_size, None if chunk_size is None or chunk_size >= n_samples else chunk_size


def fit_many(
    config: FitConfig,
    z,
    y,
    u,
    weights,
    val_weights,
    keys,
    batch_size: _Size = "auto",
    devices: int | None = None,
    ridges=None,
    spread_scales=None,
) -> Params:
    """Fit ``config`` (``clustering.n_rules`` set: the rule count is static) once per sweep point.

    Args:
      z, y, u: (N, d) premises, (N, m) targets, (N, q) signals.
      weights, val_weights: (P, N) training and early-stopping weights of each point (an all-zero
        validation row: a random sample split). keys: (P,).
      ridges, spread_scales: (P,) each point's ``lstsq.ridge`` (``config.lstsq`` with one strength)
        and ``clustering.spread_scale`` (``None``: the config's); points of any values share one program.
      batch_size: points vmapped at a time per device (``"auto"``: from :mod:`fuzzyjax.memory`).
      devices: devices the points are split over (``None``: all visible, 1: no sharding; :func:`point_mesh`).

    Returns:
      Stacked :class:`Params` (leading axis ``P``), sharded along ``P`` when it divides evenly.
    """
    _check_rules(config)
    n, n_samples = np.shape(weights)[0], np.shape(z)[0]
    shapes = dict(z=(n_samples, None), y=(n_samples, None), u=(n_samples, None), keys=(n,))
    _check_shapes(shapes | dict(weights=(n, n_samples), val_weights=(n, n_samples)), locals())
    settings = _point_settings(config, n, ridges, spread_scales, jnp.result_type(z))
    config = shared_config(config)
    mesh = point_mesh(devices)
    batch_size, _ = _plan(config, mesh, n, z, u, y.shape[1], batch_size, None, fit=True)
    idx = _pad_index(n, mesh)
    points = [a[idx] for a in (weights, val_weights, keys, *settings)]
    stop_rows = _stop_rows(config, *points[:3])
    sharded = [_place(a, mesh, PartitionSpec(POINTS)) for a in points]
    data = [_place(a, mesh, PartitionSpec()) for a in (z, y, u)]
    params = _fit_points(config, *data, *sharded, batch_size=batch_size, mesh=mesh, stop_rows=stop_rows)
    return params if len(idx) == n else jax.tree.map(lambda a: a[:n], params)


def predict_many(
    config: FitConfig,
    params: Params,
    z,
    u,
    batch_size: _Size = "auto",
    devices: int | None = None,
    chunk_size: _Size = "auto",
) -> jax.Array:
    """Predictions ``(P, N, m)`` of stacked ``params`` (from :func:`fit_many`) on ``z: (N, d)``,
    ``u: (N, q)``, split over ``devices`` as :func:`fit_many`. Each point's samples are
    predicted ``chunk_size`` at a time (``"auto"``: from the memory model; ``None``: all at
    once), which bounds the memory of many samples; the numbers depend on it only through
    float32 rounding (another vmap width)."""
    config = shared_config(config)
    mesh = point_mesh(devices)
    n = jax.tree.leaves(params)[0].shape[0]
    batch_size, chunk_size = _plan(config, mesh, n, z, u, params.n_outputs, batch_size, chunk_size, fit=False)
    idx = _pad_index(n, mesh)
    if len(idx) != n:
        params = jax.tree.map(lambda a: a[idx], params)
    params = jax.tree.map(lambda a: _place(a, mesh, PartitionSpec(POINTS)), params)
    z, u = (_place(a, mesh, PartitionSpec()) for a in (z, u))
    pred = _predict_points(config, params, z, u, batch_size=batch_size, chunk_size=chunk_size, mesh=mesh)
    return pred if len(idx) == n else pred[:n]


@jax.jit
def _scores(pred, y_test, test, level_masks):
    """:func:`fuzzyjax.metrics.summary` per point over all test trials and per level
    (``level_masks: (L, trials)``), and each point's per-trial RMSE ``(P, trials)``, NaN for its
    training trials; ``pred: (P, trials * T, m)``, ``test: (P, trials)``."""
    pred = pred.reshape(pred.shape[0], *y_test.shape[:2], -1)
    summary = jax.vmap(metrics.summary, in_axes=(0, None, 0))
    overall = summary(pred, y_test, test)
    per_trial = jax.vmap(lambda p: metrics.per_trial(p, y_test)["rmse"])(pred)
    overall["rmse_trial"] = jnp.where(test > 0, per_trial, jnp.nan)
    return overall, [summary(pred, y_test, test * sel[None]) for sel in level_masks]


def to_host(a) -> np.ndarray:
    """NumPy copy of a (possibly multi-host) global array: on several processes, gathered from all
    of them (a collective: every process must call it)."""
    if getattr(a, "is_fully_addressable", True):
        return np.asarray(a)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(a, tiled=True))


def evaluate(
    config: FitConfig,
    z,
    u,
    y_train,
    y_test,
    train_masks,
    keys,
    levels,
    val_masks=None,
    batch_size: _Size = "auto",
    devices: int | None = None,
    chunk_size: _Size = "auto",
    ridges=None,
    spread_scales=None,
) -> dict:
    """Fit and score ``config`` at every sweep point.

    Args:
      z, u: (trials, T, .). y_train, y_test: (trials, T, m); the training targets may be corrupted copies.
      train_masks: (P, trials) bool, each point's training trials (the rest its test set). keys: (P,).
      levels: (trials,) depth levels. val_masks: (P, trials) early-stopping trials (``None``: a sample split).
      batch_size, devices, chunk_size: as :func:`fit_many` and :func:`predict_many` (``"auto"``: memory model).
      ridges, spread_scales: (P,) per-point settings, as :func:`fit_many`.

    Returns:
      A dict of NumPy arrays with leading axis ``P``: the :func:`fuzzyjax.metrics.summary` entries over all
      test trials, per level under ``"level<k>/<name>"``, and ``"rmse_trial": (P, trials)`` the test RMSE of
      every trial (:func:`fuzzyjax.metrics.per_trial`), NaN for the point's training trials.
    """
    _check_rules(config)
    trials, p = np.shape(z)[0], np.shape(train_masks)[0]
    t = np.shape(z)[1] if np.ndim(z) == 3 else None
    m = np.shape(y_test)[-1] if np.ndim(y_test) == 3 else None
    shapes = dict(z=(trials, t, None), u=(trials, t, None), y_train=(trials, t, m), y_test=(trials, t, None))
    shapes |= dict(train_masks=(p, trials), keys=(p,), levels=(trials,))
    _check_shapes(shapes if val_masks is None else shapes | dict(val_masks=(p, trials)), locals())
    settings = _point_settings(config, p, ridges, spread_scales, jnp.result_type(z))
    config = shared_config(config)
    mesh = point_mesh(devices)
    trials, t, _ = z.shape
    flat = lambda a: np.asarray(a).reshape(trials * t, -1)
    batch_size, chunk_size = _plan(
        config, mesh, len(keys), flat(z), flat(u), np.shape(y_train)[-1], batch_size, chunk_size, fit=True
    )
    masks = np.asarray(train_masks, np.float32)
    n = masks.shape[0]
    val = np.zeros_like(masks) if val_masks is None else np.asarray(val_masks, np.float32) * masks
    # pad the points once: fit, predict and score all work on the padded, sharded rows
    idx = _pad_index(n, mesh)
    masks, val, keys = masks[idx], val[idx], keys[idx]
    ridges, spread_scales = (a[idx] for a in settings)
    # (P, trials * T): a sample counts if its trial does
    weights, val_weights = np.repeat(masks - val, t, axis=1), np.repeat(val, t, axis=1)
    stop_rows = _stop_rows(config, weights, val_weights, keys)
    rows = PartitionSpec(POINTS)
    weights, val_weights, keys, ridges, spread_scales, test = (
        _place(a, mesh, rows) for a in (weights, val_weights, keys, ridges, spread_scales, 1.0 - masks)
    )
    zf, uf, yf, y_test = (
        _place(a, mesh, PartitionSpec()) for a in (flat(z), flat(u), flat(y_train), np.asarray(y_test))
    )
    params = _fit_points(
        config,
        zf,
        yf,
        uf,
        weights,
        val_weights,
        keys,
        ridges,
        spread_scales,
        batch_size=batch_size,
        mesh=mesh,
        stop_rows=stop_rows,
    )
    pred = _predict_points(config, params, zf, uf, batch_size=batch_size, chunk_size=chunk_size, mesh=mesh)
    level_values = np.unique(levels)
    level_masks = _place(np.stack([np.asarray(levels == k, np.float32) for k in level_values]), mesh, PartitionSpec())
    overall, per_level = _scores(pred, y_test, test, level_masks)
    out = dict(overall)
    for level, per in zip(level_values, per_level):
        out.update({f"level{int(level)}/{k}": v for k, v in per.items()})
    return {k: to_host(v)[:n] for k, v in out.items()}
