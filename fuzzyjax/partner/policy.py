"""The Robotic Partner (RP): IT2 PFMBL models of the right hand learned from human–human
demonstrations of the peg transfer, and the closed loop with an unseen operator.

Its data form is a variant of the paper's ``[x(k), v(k), y(k)]`` (``docs/results.md``). The partner
observes its goal-relative state ``x(k) = [e_B, e_T, θ_L, θ_R]`` (8,): ``e_B = (block − hold offset) −
p_R``, where its grasp point must go to hold the block, ``e_T = (target peg, drop height) − block``,
where the block must go, and the operator's and its own jaw openings. ``h_mt`` predicts the
demonstrator's command velocity ``v_R(k) = (c_R(k) − c_R(k−1)) / ΔT`` (3,) averaged over ``smooth_s``;
``h_ga`` predicts, from ``x`` without ``θ_R`` (7,), the opening commanded ``grip_lookahead_s`` later.
With ``z = x`` and ``u = [x, 1]`` every rule is ``y = K_l(z)·x + f_l(z)`` (the paper's consequent
without ``M·a`` and ``C·v``). The partner integrates the velocity into its position command (at most
``max_speed``, clipped to the workspace) and closes or opens its jaws when the predicted opening
crosses the midpoint.
"""

from __future__ import annotations

import functools
from typing import NamedTuple, cast

import jax
import jax.numpy as jnp
import numpy as np

from fuzzyjax.config import FitConfig
from fuzzyjax.families import family_config
from fuzzyjax.fit import fit
from fuzzyjax.model import Params, predict_one
from fuzzyjax.partner.config import PartnerConfig
from fuzzyjax.sim.batching import run_in_chunks
from fuzzyjax.sim.peg_transfer import (
    Controller,
    Episode,
    Record,
    Scene,
    SceneConfig,
    draw_episodes,
    make_rollout,
    make_scene,
    scripted_right,
)
from fuzzyjax.sim.peg_transfer.operators import Obs, StyleConfig, draw_style

N_FEATURES = 8
GRIP_FEATURES = 7  # x without the partner's own opening
WORKSPACE = ((-0.15, -0.1, 0.015), (0.2, 0.1, 0.15))  # the right gripper's reach [m]


def features(obs: Obs, scene: Scene) -> jax.Array:
    """The partner's goal-relative observation ``x(k): (8,)`` (module docstring); the gripper
    model uses the first 7 entries (``GRIP_FEATURES``)."""
    g = scene.geometry
    e_block = obs.block - jnp.asarray(g.hold_right) - obs.p_right
    goal = jnp.stack([obs.peg_target[0], obs.peg_target[1], jnp.float32(g.drop_z)])
    return jnp.concatenate([e_block, goal - obs.block, jnp.stack([obs.theta_left, obs.theta_right])])


def signal(x: jax.Array) -> jax.Array:
    """``u = [x, 1]`` for premises ``x: (..., 8)``."""
    return jnp.concatenate([x, jnp.ones((*x.shape[:-1], 1), x.dtype)], axis=-1)


class PartnerModels(NamedTuple):
    """The two fitted models, ``motion`` (h_mt, 3 outputs) and ``gripper`` (h_ga, 1 output),
    and the range ``lo, hi (8,)`` of the demonstrated ``x``: the partner clips what it observes
    to that range, because polynomial consequents extrapolate without bound outside it."""

    motion: Params
    gripper: Params
    lo: jax.Array
    hi: jax.Array


def act(models: PartnerModels, x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The models on one observation ``x (8,)``: velocity ``(3,)`` and jaw opening ``()``."""
    x = jnp.clip(x, models.lo, models.hi)
    xg = x[:GRIP_FEATURES]
    return predict_one(models.motion, x, signal(x)), predict_one(models.gripper, xg, signal(xg))[0]


def partner_controller(scene: Scene, max_speed: float) -> Controller:
    """The RP on the right hand; its per-episode ``arg`` is a :class:`PartnerModels`."""
    c = scene.config
    lo, hi = jnp.asarray(WORKSPACE[0]), jnp.asarray(WORKSPACE[1])
    midpoint = 0.5 * (c.theta_open + c.theta_closed)

    def init(models, key, home, theta):
        return jnp.concatenate([home, jnp.reshape(theta, (1,))])

    def step(models: PartnerModels, command, obs):
        v, opening = act(models, features(obs, scene))
        speed = jnp.linalg.norm(v)
        v = v * jnp.minimum(1.0, max_speed / jnp.maximum(speed, 1e-9))
        theta = jnp.where(opening > midpoint, c.theta_open, c.theta_closed)
        position = jnp.clip(command[:3] + v * c.control_dt, lo, hi)
        command = jnp.concatenate([position, theta[None]])
        return command, command, jnp.int32(-1)

    return Controller(init=init, step=step)


# ------------------------------------------------------------------ running episodes


@functools.lru_cache(maxsize=8)
def _batched(scene_config: SceneConfig, kind: str, max_speed: float):
    scene = make_scene(scene_config)
    if kind == "scripted":
        return jax.jit(jax.vmap(make_rollout(scene, scripted_right(scene)), in_axes=(0, 0, 0, 0)))
    controller = partner_controller(scene, max_speed)
    return jax.jit(jax.vmap(make_rollout(scene, controller), in_axes=(0, 0, None, 0)))


def run_episodes(
    runner,
    episodes: Episode,
    left_styles,
    right_arg,
    keys,
    chunk_size: int,
    label: str = "episodes",
    right_batched: bool = True,
) -> Record:
    """Run ``runner`` (from :func:`episode_runner`) over all episodes in equal chunks (one
    compilation; the last chunk padded with copies of its final episode), each chunk split over
    the local devices when its size allows (:func:`fuzzyjax.sim.batching.run_in_chunks`).  NumPy ``Record``."""
    if right_batched:
        return run_in_chunks(runner, (episodes, left_styles, right_arg, keys), chunk_size, label=label, unit="episodes")
    return run_in_chunks(
        lambda e, s, k: runner(e, s, right_arg, k),
        (episodes, left_styles, keys),
        chunk_size,
        label=label,
        unit="episodes",
    )


def episode_runner(scene: Scene, kind: str, config: PartnerConfig):
    """Jitted batch runner (cached: one compilation per scene and kind): ``kind`` "scripted"
    (the operator's own right hand, per-episode style) or "partner" (the RP, one
    :class:`PartnerModels` shared by all episodes)."""
    if kind not in ("scripted", "partner"):
        raise ValueError(f"kind: must be 'scripted' or 'partner', got {kind!r}")
    return _batched(scene.config, kind, config.max_speed)


def draw_setup(config: PartnerConfig, style: StyleConfig, key: jax.Array, n: int):
    """``n`` episodes with their poses, the operator's per-episode styles for each hand, keys."""
    k_ep, k_left, k_right, k_run = jax.random.split(key, 4)
    episodes = draw_episodes(config.scene, k_ep, n)
    draw = jax.vmap(lambda k: draw_style(style, k))
    return episodes, draw(jax.random.split(k_left, n)), draw(jax.random.split(k_right, n)), jax.random.split(k_run, n)


def demonstrations(config: PartnerConfig, scene: Scene, runner) -> tuple[Record, Episode, np.ndarray]:
    """Human–human demonstrations by A then B: ``(records, episodes, operator index (E,))``."""
    key = jax.random.key(config.seed)
    recs, eps, who = [], [], []
    for i, style in enumerate((config.operators.a, config.operators.b)):
        episodes, left, right, keys = draw_setup(config, style, jax.random.fold_in(key, i), config.demos_per_operator)
        recs.append(
            run_episodes(runner, episodes, left, right, keys, config.chunk_size, label=f"demonstrations {'AB'[i]}")
        )
        eps.append(jax.tree.map(np.asarray, episodes))
        who.append(np.full(config.demos_per_operator, i))
    cat = lambda parts: jax.tree.map(lambda *a: np.concatenate(a), *parts)
    return cat(recs), cat(eps), np.concatenate(who)


# ------------------------------------------------------------------ learning


def observations(record: Record, episodes: Episode) -> Obs:
    """Per-step observations ``(E, T, ...)`` rebuilt from records (block velocity not kept)."""
    n, t = record.theta_left.shape
    # an Obs of NumPy leaves: its fields are annotated with the traced (jax.Array) kind
    return Obs(
        t=np.zeros((n, t), np.float32),  # pyright: ignore[reportArgumentType]
        p_left=record.p_left,
        p_right=record.p_right,
        theta_left=record.theta_left,
        theta_right=record.theta_right,
        block=record.block,
        block_vel=np.zeros_like(record.block),  # pyright: ignore[reportArgumentType]
        held_left=record.held_left,
        held_right=record.held_right,
        peg_target=np.broadcast_to(episodes.peg_target[:, None], (n, t, 2)),  # pyright: ignore[reportArgumentType]
    )


def moving_average(a: np.ndarray, window: int, axis: int = 1) -> np.ndarray:
    """Centred moving average over ``window`` samples along ``axis`` (edges: shorter windows)."""
    if window <= 1:
        return a
    kernel = np.ones(window)
    num = np.apply_along_axis(lambda r: np.convolve(r, kernel, "same"), axis, a)
    den = np.convolve(np.ones(a.shape[axis]), kernel, "same")
    shape = [1] * a.ndim
    shape[axis] = -1
    return num / den.reshape(shape)


def demo_dataset(record: Record, episodes: Episode, scene: Scene, smooth_s: float, lookahead_s: float):
    """``x (E, T, 8)``, the demonstrated velocities ``v (E, T, 3)`` (smoothed over
    ``smooth_s``), jaw openings ``lookahead_s`` later ``θ (E, T)`` and a mask of the steps until
    1 s after the right hand finished its script (the rest is idle)."""
    obs = observations(record, episodes)
    x = np.asarray(jax.vmap(jax.vmap(lambda o: features(o, scene)))(jax.tree.map(jnp.asarray, obs)))
    dt = scene.config.control_dt
    pos = cast(np.ndarray, record.command_right[..., :3])  # a NumPy Record (demonstrations)
    start = np.broadcast_to(np.asarray(scene.home_right), (pos.shape[0], 1, 3))
    v = moving_average((pos - np.concatenate([start, pos[:, :-1]], axis=1)) / dt, round(smooth_s / dt))
    last_phase = record.phase_right.max(axis=1, keepdims=True)
    finished = np.argmax(record.phase_right == last_phase, axis=1)
    steps = np.arange(pos.shape[1])[None]
    mask = steps <= (finished[:, None] + round(1.0 / dt))
    h = round(lookahead_s / dt)
    theta = record.command_right[..., 3]
    theta = np.concatenate([theta[:, h:], np.repeat(theta[:, -1:], h, axis=1)], axis=1)
    return x.astype(np.float32), v.astype(np.float32), theta.astype(np.float32), mask


def split_demos(who: np.ndarray, holdout_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Stratified by operator: ``(train, held-out)`` episode indices."""
    rng = np.random.default_rng(seed)
    train, test = [], []
    for op in np.unique(who):
        idx = rng.permutation(np.nonzero(who == op)[0])
        k = max(1, round(holdout_fraction * len(idx)))
        test.append(idx[:k])
        train.append(idx[k:])
    return np.sort(np.concatenate(train)), np.sort(np.concatenate(test))


def fit_partner(x, v, theta, mask, name: str, config: FitConfig, seed: int) -> PartnerModels:
    """Fit ``h_mt`` (on ``x``) and ``h_ga`` (on ``x[..., :GRIP_FEATURES]``) of model ``name`` on
    the masked demonstration steps: ``x (E, T, 8)``, ``v (E, T, 3)``, ``theta (E, T)``."""
    config = family_config(name, config)
    z = x[mask]
    zg = z[:, :GRIP_FEATURES]
    motion = fit(z, v[mask], np.asarray(signal(jnp.asarray(z))), config=config, key=seed)
    gripper = fit(zg, theta[mask][:, None], np.asarray(signal(jnp.asarray(zg))), config=config, key=seed + 1)
    return PartnerModels(motion, gripper, jnp.asarray(z.min(axis=0)), jnp.asarray(z.max(axis=0)))


_act_episodes = jax.jit(jax.vmap(jax.vmap(act, in_axes=(None, 0)), in_axes=(None, 0)))


def replay(models: PartnerModels, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The models on demonstrated observations ``x (E, T, 8)``: ``(v̂ (E, T, 3), θ̂ (E, T))``."""
    v, theta = _act_episodes(models, jnp.asarray(x))
    return np.asarray(v), np.asarray(theta)
