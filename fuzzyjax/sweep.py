"""Vectorised sweeps: many fits of one model on one data set, differing only in sample weights
(training fraction, split seed) and PRNG key, as one compiled computation.

Each sweep point is a full :func:`fuzzyjax.fit_rules` (FCM, robust LS, fine-tuning); the points
run through ``jax.lax.map`` with ``batch_size`` points vmapped at a time, so memory is bounded
while the whole sweep remains one jitted program (no Python loop of fits).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .baselines import ModelSpec
from .fit import fit_rules, sample_centres
from .model import Params, predict_one


@functools.partial(jax.jit, static_argnames=("spec", "batch_size"))
def fit_many(spec: ModelSpec, z, y, u, weights, val_weights, keys, batch_size: int | None = None) -> Params:
    """Fit ``spec`` once per row of ``weights, val_weights: (P, N)`` (training and early-stopping
    samples; an all-zero validation row falls back to a random sample split) with ``keys: (P,)``;
    ``u`` is the full dynamics signal (the spec selects its columns). Returns stacked :class:`Params` (leading
    axis ``P``). ``spec.config.clustering.n_rules`` must be set (the rule count is static)."""
    n_rules = spec.config.clustering.n_rules
    if n_rules is None:
        raise ValueError("clustering.n_rules: a sweep needs a fixed rule count (set it in the config)")
    u = u[:, spec.columns((u.shape[1] - 1) // 3)]

    def one(args):
        w, vw, key = args
        k_init, k_fit = jax.random.split(key)
        centres0 = sample_centres(z, w, n_rules, k_init)
        params, _ = fit_rules(z, y, u, w, vw, centres0, k_fit, spec.config)
        return params

    return jax.lax.map(one, (weights, val_weights, keys), batch_size=batch_size)


@functools.partial(jax.jit, static_argnames=("spec", "batch_size"))
def predict_many(spec: ModelSpec, params: Params, z, u, batch_size: int | None = None) -> jax.Array:
    """Predictions ``(P, N, m)`` of stacked ``params`` (from :func:`fit_many`) on ``z, u``."""
    u = u[:, spec.columns((u.shape[1] - 1) // 3)]
    one = lambda p: jax.vmap(predict_one, in_axes=(None, 0, 0))(p, z, u)  # noqa: E731
    return jax.lax.map(one, params, batch_size=batch_size)


def evaluate(spec: ModelSpec, z, u, y_train, y_test, train_masks, keys, levels, val_masks=None,
             batch_size: int | None = None) -> dict:
    """Fit and score ``spec`` at every sweep point.

    ``z, u: (trials, T, .)``, ``y_train, y_test: (trials, T, m)`` (the training targets may be
    corrupted copies of the test ones); ``train_masks: (P, trials)`` bool, the rest of the trials
    is each point's test set; ``val_masks: (P, trials)`` the training trials held out for early
    stopping (``None``: a random sample split inside each fit); ``keys: (P,)``; ``levels: (trials,)`` depth levels. Returns a dict
    of NumPy arrays with leading axis ``P``: the :func:`fuzzyjax.metrics.summary` entries over
    all test trials, and the same per level under ``"level<k>/<name>"``.
    """
    from . import metrics

    trials, t, _ = z.shape
    flat = lambda a: jnp.asarray(a).reshape(trials * t, -1)  # noqa: E731
    masks = jnp.asarray(train_masks, jnp.float32)
    val = jnp.zeros_like(masks) if val_masks is None else jnp.asarray(val_masks, jnp.float32) * masks
    # (P, trials * T): a sample counts if its trial does
    weights, val_weights = jnp.repeat(masks - val, t, axis=1), jnp.repeat(val, t, axis=1)
    params = fit_many(spec, flat(z), flat(y_train), flat(u), weights, val_weights, keys, batch_size)
    pred = predict_many(spec, params, flat(z), flat(u), batch_size).reshape(masks.shape[0], trials, t, -1)
    y_test = jnp.asarray(y_test)
    test = 1.0 - masks
    out = jax.vmap(metrics.summary, in_axes=(0, None, 0))(pred, y_test, test)
    for level in np.unique(levels):
        sel = jnp.asarray(levels == level, jnp.float32)
        per = jax.vmap(metrics.summary, in_axes=(0, None, 0))(pred, y_test, test * sel)
        out.update({f"level{int(level)}/{k}": v for k, v in per.items()})
    return {k: np.asarray(v) for k, v in out.items()}
