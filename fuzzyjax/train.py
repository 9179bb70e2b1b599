"""Training after the LS initialisation with optax, epochs inside ``lax.while_loop``.

Three methods (``FinetuneConfig.method``): ``"gradient"`` moves every parameter with the optimiser;
``"hybrid"`` (variable projection; Golub & Pereyra 1973, ANFIS's hybrid rule of Jang 1993) keeps the
consequents at the penalised LS optimum ``theta*(p)`` of the premise parameters ``p``
(:func:`solve_consequents`) and moves ``p`` along the gradient of ``L(p, theta*(p))``; ``"lm"`` moves
``p`` by optimistix's Levenberg–Marquardt steps on the residuals of that objective (:func:`lm_residuals`).
The consequent penalty (``Batch.penalty``) is part of the training objective, never of the validation loss.
Early stopping keeps the best parameters by validation loss, the starting point included, and the
loop state is one :class:`TrainState` (what a checkpoint stores), which :func:`run_epochs` continues
exactly: a run split into pieces equals an uninterrupted one bit for bit.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import optax
import optimistix as optx

from fuzzyjax import lstsq
from fuzzyjax.config import FinetuneConfig, LstsqConfig
from fuzzyjax.model import Params, Scaler, predict_batch, rule_weights_one, standardise
from fuzzyjax.optimizers import OPTIMIZERS
from fuzzyjax.polynomial import consequent_features


class Batch(NamedTuple):
    """Training data: ``z (N, d)``, ``u (N, q)``, ``y (N, m)``, sample weights ``train_w, val_w (N,)``.

    ``stop_rows (V,)``: optional indices of every row with a nonzero :func:`stopping_weights`
    (padded with ``N``); early stopping's loss then runs over these ``V`` rows instead of all
    ``N`` (the same loss: only zero-weight rows are left out). The hybrid method, whose LS
    evaluates every row anyway, takes that loss from its LS pass instead (except for ``"km"``).
    ``penalty (P*q,)``: the ridge of each consequent coefficient
    (:func:`fuzzyjax.fit.coefficient_penalty`); ``None``: no penalty (method ``"gradient"`` only).
    """

    z: jax.Array
    u: jax.Array
    y: jax.Array
    train_w: jax.Array
    val_w: jax.Array
    stop_rows: jax.Array | None = None
    penalty: jax.Array | None = None


class TrainState(NamedTuple):
    """Complete fine-tuning state. ``history: (epochs, 2)`` train / val loss per epoch (NaN = not run).

    Beyond ``(params, opt_state, step, key)`` it carries the early-stopping bookkeeping so that
    a resumed run stops exactly where an uninterrupted one would.
    """

    params: Params
    opt_state: Any
    step: jax.Array
    key: jax.Array
    best_params: Params
    best_val: jax.Array
    since_best: jax.Array
    history: jax.Array


# the parameter group (FinetuneConfig.freeze) of every trainable field of Params
_GROUPS = {
    "centres": "centres",
    "raw_sigma": "spreads",
    "raw_uncertainty": "spreads",
    "theta": "consequents",
    "raw_b": "type_reduction",
}


def _group_labels(params: Params, cfg: FinetuneConfig) -> Params:
    # the hybrid method sets the consequents by LS: the optimiser never moves them
    frozen = cfg.freeze + (("consequents",) if cfg.method == "hybrid" else ())
    return dataclasses.replace(
        params,
        **{f: "frozen" if g in frozen else "train" for f, g in _GROUPS.items()},
        # optax's labels: a Params-shaped pytree with group names as leaves
        scaler=Scaler(*(["frozen"] * 4)),  # pyright: ignore[reportArgumentType]
    )


def make_optimizer(cfg: FinetuneConfig, params: Params) -> optax.GradientTransformation:
    """The configured optimiser; frozen groups (and the scaler, always) get zero updates.
    ``adamw`` decays the consequents only (:mod:`fuzzyjax.optimizers`)."""
    decay_mask = dataclasses.replace(jax.tree.map(lambda _: False, params), theta=True)
    base = OPTIMIZERS[cfg.optimizer](cfg.learning_rate, cfg.weight_decay, decay_mask)
    return optax.multi_transform({"train": base, "frozen": optax.set_to_zero()}, _group_labels(params, cfg))


def loss(params: Params, z, u, y, w, cfg: FinetuneConfig) -> jax.Array:
    """Weighted mean loss over samples and outputs, residuals in units of the output scale."""
    return _loss_of(predict_batch(params, z, u), y, w, params.scaler.y_scale, cfg)


def _loss_of(pred, y, w, y_scale, cfg: FinetuneConfig) -> jax.Array:
    r = (pred - y) / y_scale[None]
    per = 0.5 * jnp.square(r) if cfg.loss == "mse" else optax.losses.huber_loss(r, delta=cfg.huber_delta)
    return jnp.sum(w[:, None] * per) / (jnp.sum(w) * y.shape[1] + 1e-12)


def objective(params: Params, z, u, y, w, penalty, cfg: FinetuneConfig) -> jax.Array:
    """The training objective: :func:`loss` plus ``0.5 / m * sum_k penalty_k theta_k^2``, the
    LS penalty ``sum_k penalty_k * sum(w) * theta_k^2`` in the same normalisation, so that the
    LS of :func:`solve_consequents` minimises exactly this (for ``mse`` and global LS)."""
    value = loss(params, z, u, y, w, cfg)
    if penalty is None:
        return value
    penalty = jnp.broadcast_to(penalty, params.theta.shape)  # per coefficient, the same for every rule and output
    return value + 0.5 * jnp.sum(penalty * jnp.square(params.theta)) / params.n_outputs


def solve_consequents(params: Params, batch: Batch, ls: LstsqConfig) -> jax.Array:
    """``theta* (R, m, P*q)``: the consequents' penalised (robust) LS optimum on the training
    weights for the premise parameters of ``params``, with the weights the type reduction
    actually mixes the rules with (:func:`fuzzyjax.model.rule_weights_one`)."""
    if batch.penalty is None:
        raise ValueError(
            "Batch.penalty: the hybrid method needs the consequent penalty (fuzzyjax.fit.coefficient_penalty)"
        )
    return _solve_and_predict(params, batch, ls)[0]


def _solve_and_predict(params: Params, batch: Batch, ls: LstsqConfig) -> tuple[jax.Array, jax.Array]:
    """:func:`solve_consequents`'s ``theta*`` and the ``(N, m)`` output the type reduction's
    weights give with it, from one evaluation of the firing. That output is the model's own for
    every type reduction but ``"km"``, whose weights move with the consequents."""
    z_std, u_std = standardise(params, batch.z, batch.u)
    feats = jax.vmap(consequent_features, in_axes=(0, 0, None))(z_std, u_std, params.degree)
    firing = jax.vmap(rule_weights_one, in_axes=(None, 0, 0))(params, z_std, u_std)
    firing = firing[..., 0] if firing.shape[-1] == 1 else firing
    theta = lstsq.fit_consequents(
        feats, batch.y / params.scaler.y_scale[None], firing, batch.train_w, batch.penalty, ls
    )
    return theta, lstsq.consequent_output(feats, firing, theta) * params.scaler.y_scale[None]


def envelope_exact(cfg: FinetuneConfig, ls: LstsqConfig) -> bool:
    """Whether the hybrid LS minimises exactly the training objective, so that its gradient
    needs no derivative through the solve."""
    return cfg.loss == "mse" and ls.mode == "global" and (ls.huber_delta is None or ls.irls_iters == 0)


# the solver's own termination test is unused: epochs, patience and validation end the training
_LM = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-9)


def _premise(params: Params, cfg: FinetuneConfig) -> dict:
    # the consequents are the LS's: LM moves the premise fields that are not frozen
    return {f: getattr(params, f) for f, g in _GROUPS.items() if g != "consequents" and g not in cfg.freeze}


def lm_residuals(premise: dict, args, ls: LstsqConfig):
    """Residuals whose half squared norm is the training :func:`objective` at ``theta*(p)``:
    ``(N, m)`` weighted output residuals and ``(R, m, P*q)`` penalty residuals. ``premise``: the
    trained premise fields of ``params``; ``args = (params, batch)``. Returns ``(residuals, None)``
    (optimistix's form with no auxiliary output)."""
    params, batch = args
    p = dataclasses.replace(params, **premise)
    p = dataclasses.replace(p, theta=solve_consequents(p, batch, ls))
    w = batch.train_w
    scale = jnp.sqrt(w / (jnp.sum(w) * batch.y.shape[1] + 1e-12))[:, None]
    r = (predict_batch(p, batch.z, batch.u) - batch.y) / p.scaler.y_scale[None] * scale
    return (r, jnp.broadcast_to(jnp.sqrt(batch.penalty / p.n_outputs), p.theta.shape) * p.theta), None


def _lm_problem(params: Params, batch: Batch, cfg: FinetuneConfig, ls: LstsqConfig):
    fn = lambda premise, args: lm_residuals(premise, args, ls)
    return fn, _premise(params, cfg), (params, batch)


def _lm_init(fn, premise, args):
    # eval_shape gives the (f_struct, aux_struct) pair of fn's output
    return _LM.init(fn, premise, args, {}, *jax.eval_shape(fn, premise, args), frozenset())  # pyright: ignore[reportCallIssue]


def _lm_step(state: TrainState, batch: Batch, cfg: FinetuneConfig, ls: LstsqConfig):
    fn, premise, args = _lm_problem(state.params, batch, cfg, ls)
    # only the solver state's arrays travel through the training loop's carry: its non-array
    # part (jaxprs) is rebuilt here from shapes alone
    static = eqx.filter(
        eqx.filter_eval_shape(_lm_init, fn, premise, args), lambda x: isinstance(x, jax.ShapeDtypeStruct), inverse=True
    )
    premise, lm_state, _ = _LM.step(fn, premise, args, {}, eqx.combine(state.opt_state, static), frozenset())
    params = dataclasses.replace(state.params, **premise)
    value = 0.5 * sum(jnp.sum(jnp.square(r)) for r in jax.tree.leaves(lm_state.f_info.residual))
    return (
        dataclasses.replace(params, theta=solve_consequents(params, batch, ls)),
        eqx.filter(lm_state, eqx.is_array),
        value,
    )


def init_state(
    params: Params, batch: Batch, key: jax.Array, cfg: FinetuneConfig, ls: LstsqConfig = LstsqConfig()
) -> TrainState:
    """Fresh state at the start parameters; ``best_val`` is their validation loss. For the
    hybrid method the start's consequents are first set to :func:`solve_consequents`."""
    if params.conformity is not None:
        # the optimisers would treat the scores as one more trainable leaf; they belong to the final model
        raise ValueError("params: calibrated (conformity scores); fine-tune the uncalibrated model, then calibrate it")
    if cfg.method != "gradient":
        params = dataclasses.replace(params, theta=solve_consequents(params, batch, ls))
    opt_state = (
        eqx.filter(_lm_init(*_lm_problem(params, batch, cfg, ls)), eqx.is_array)
        if cfg.method == "lm"
        # optax's Params type leaves out registered dataclasses (see _hybrid_step)
        else make_optimizer(cfg, params).init(params)  # pyright: ignore[reportArgumentType]
    )
    start_val = _val_loss(params, batch, cfg)
    return TrainState(
        params=params,
        opt_state=opt_state,
        step=jnp.zeros((), jnp.int32),
        key=key,
        best_params=params,
        best_val=start_val,
        since_best=jnp.zeros((), jnp.int32),
        history=jnp.full((cfg.epochs, 2), jnp.nan, batch.y.dtype),
    )


def stopping_weights(train_w, val_w) -> jax.Array:
    """The sample weights ``(N,)`` of early stopping's loss: ``val_w``, or the training weights
    where there are no validation samples."""
    return jnp.where(jnp.sum(val_w) > 0, val_w, train_w)


def _val_loss(params, batch, cfg):
    w = stopping_weights(batch.train_w, batch.val_w)
    if batch.stop_rows is None:
        return loss(params, batch.z, batch.u, batch.y, w, cfg)
    # a sweep point's validation rows are a few % of the data set's: gather them (the padding
    # index N clips to a real row and gets weight 0)
    rows = lambda a: jnp.take(a, batch.stop_rows, axis=0, mode="clip")
    return loss(
        params,
        rows(batch.z),
        rows(batch.u),
        rows(batch.y),
        jnp.take(w, batch.stop_rows, mode="fill", fill_value=0),
        cfg,
    )


def projected_objective(params: Params, batch: Batch, cfg: FinetuneConfig, ls: LstsqConfig) -> jax.Array:
    """``L(p, theta*(p))``, the hybrid method's objective of the premise parameters ``p`` of
    ``params``, whose gradient the hybrid step follows. Where :func:`envelope_exact`,
    ``params.theta`` must already be ``theta*(p)`` and enters as a constant (the envelope
    theorem: the same gradient without differentiating the solve); otherwise it is re-solved
    here and differentiated through."""
    if envelope_exact(cfg, ls):
        theta = jax.lax.stop_gradient(params.theta)
    else:
        theta = solve_consequents(params, batch, ls)
    p = dataclasses.replace(params, theta=theta)
    return objective(p, batch.z, batch.u, batch.y, batch.train_w, batch.penalty, cfg)


def _hybrid_step(state: TrainState, batch: Batch, cfg: FinetuneConfig, ls: LstsqConfig):
    # state.params.theta is theta*(state.params): solved at the end of the step before
    opt = make_optimizer(cfg, state.params)
    value, g = jax.value_and_grad(projected_objective)(state.params, batch, cfg, ls)
    # optax types params as nests of arrays, dicts and sequences; a registered dataclass is a pytree too
    updates, opt_state = opt.update(g, state.opt_state, state.params)  # pyright: ignore[reportArgumentType]
    params = cast(Params, optax.apply_updates(state.params, updates))  # pyright: ignore[reportArgumentType]
    theta, pred = _solve_and_predict(params, batch, ls)
    params = dataclasses.replace(params, theta=theta)
    if params.type_reduction == "km":
        return params, opt_state, value, _val_loss(params, batch, cfg)
    # early stopping's loss from the firing the LS just used: every row's output is at hand, so
    # the stopping rows need no gather (their weights are zero elsewhere)
    w = stopping_weights(batch.train_w, batch.val_w)
    return params, opt_state, value, _loss_of(pred, batch.y, w, params.scaler.y_scale, cfg)


def _epoch(state: TrainState, batch: Batch, cfg: FinetuneConfig, ls: LstsqConfig) -> TrainState:
    opt = make_optimizer(cfg, state.params)
    grad_fn = jax.value_and_grad(objective)
    key, sub = jax.random.split(state.key)

    def step(carry, idx):
        params, opt_state = carry
        if idx is None:
            value, g = grad_fn(params, batch.z, batch.u, batch.y, batch.train_w, batch.penalty, cfg)
        else:
            value, g = grad_fn(
                params, batch.z[idx], batch.u[idx], batch.y[idx], jnp.ones(idx.shape, batch.y.dtype), batch.penalty, cfg
            )
        updates, opt_state = opt.update(g, opt_state, params)
        return (cast(Params, optax.apply_updates(params, updates)), opt_state), value

    n = batch.z.shape[0]
    val = None
    if cfg.method == "hybrid":
        params, opt_state, train_loss, val = _hybrid_step(state, batch, cfg, ls)
    elif cfg.method == "lm":
        params, opt_state, train_loss = _lm_step(state, batch, cfg, ls)
    elif cfg.batch_size is None:
        (params, opt_state), train_loss = step((state.params, state.opt_state), None)
    else:
        # draw minibatches in proportion to the sample weights: zero-weight rows (other trials
        # of a sweep point) cost nothing, and the expected minibatch loss is the weighted loss
        steps = cfg.steps_per_epoch or -(-n // cfg.batch_size)
        p = batch.train_w / jnp.sum(batch.train_w)
        idx = jax.random.choice(sub, n, (steps, cfg.batch_size), replace=True, p=p)
        (params, opt_state), values = jax.lax.scan(step, (state.params, state.opt_state), idx)
        train_loss = values.mean()

    val = _val_loss(params, batch, cfg) if val is None else val
    improved = val < state.best_val
    pick = lambda new, old: jax.tree_util.tree_map(lambda a, b: jnp.where(improved, a, b), new, old)
    return TrainState(
        params=params,
        opt_state=opt_state,
        step=state.step + 1,
        key=key,
        best_params=pick(params, state.best_params),
        best_val=jnp.where(improved, val, state.best_val),
        since_best=jnp.where(improved, 0, state.since_best + 1),
        history=state.history.at[state.step].set(jnp.stack([train_loss, val])),
    )


def is_done(state: TrainState, cfg: FinetuneConfig) -> jax.Array:
    """True when all epochs ran or early stopping fired."""
    return (state.step >= cfg.epochs) | (state.since_best >= cfg.patience)


def run_epochs(
    state: TrainState, batch: Batch, n_epochs, cfg: FinetuneConfig, ls: LstsqConfig = LstsqConfig()
) -> TrainState:
    """Run up to ``n_epochs`` more epochs (fewer if training ends); ``ls``: the hybrid method's
    LS settings. Pure; jit- and vmap-able."""
    stop_at = jnp.minimum(state.step + n_epochs, cfg.epochs)
    return jax.lax.while_loop(
        lambda s: (s.step < stop_at) & ~is_done(s, cfg),
        lambda s: _epoch(s, batch, cfg, ls),
        state,
    )


def finetune(
    params: Params, batch: Batch, key: jax.Array, cfg: FinetuneConfig, ls: LstsqConfig = LstsqConfig()
) -> TrainState:
    """Train from ``params`` to the end; the result's ``best_params`` is the model to keep."""
    state = init_state(params, batch, key, cfg, ls)
    return run_epochs(state, batch, cfg.epochs, cfg, ls)
