"""The Robotic Partner (RP): IT2 PFMBL models of the right hand learned from human–human
demonstrations of the peg transfer, and the closed loop with an unseen operator.

Its data form is a variant of the paper's ``[x(k), v(k), y(k)]`` (``docs/partner.md``). The partner
observes its goal-relative state ``x(k) = [e_B, e_T, θ_L, θ_R]`` (8,): ``e_B = (block − hold offset) −
p_R``, where its grasp point must go to hold the block, ``e_T = (target peg, drop height) − block``,
where the block must go, and the operator's and its own jaw openings. The block, the target peg and
``θ_L`` are what its tracker reports (:mod:`fuzzyjax.sim.peg_transfer.tracker`: noise, latency, lost
frames), in the demonstrations too when ``perception.in_demonstrations``. ``h_mt`` predicts the
demonstrator's command velocity ``v_R(k) = (c_R(k) − c_R(k−1)) / ΔT`` (3,) averaged over ``smooth_s``;
``h_ga`` predicts, from ``x`` without ``θ_R`` (7,), the opening commanded ``grip_lookahead_s`` later.
With ``z = x`` and ``u = [x, 1]`` every rule is ``y = K_l(z)·x + f_l(z)`` (the paper's consequent
without ``M·a`` and ``C·v``). The partner integrates the velocity into its position command (at most
``max_speed``, clipped to the workspace) and switches its jaws with a hysteresis on the predicted
opening: it closes below ``grip_close_below`` and opens again only above ``grip_open_above`` (one
threshold makes the jaws chatter while the prediction hovers around it).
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
from fuzzyjax.sim.peg_transfer.tracker import (
    TrackerConfig,
    TrackerState,
    init_tracker,
    peg_estimate,
    track,
    tracker_step,
)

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


class Policy(NamedTuple):
    """What the partner runs: its models and the jaw hysteresis ``close_below < open_above``
    (scalars [rad]; arrays, so that tuning them does not recompile the closed loop)."""

    models: PartnerModels
    close_below: jax.Array
    open_above: jax.Array


def make_policy(models: PartnerModels, band: tuple[float, float]) -> Policy:
    """``models`` with the jaw hysteresis ``band = (close_below, open_above)``."""
    return Policy(models, jnp.float32(band[0]), jnp.float32(band[1]))


def jaw_hysteresis(closed, opening, close_below, open_above):
    """The jaws' next state (``True``: closed) from the state ``closed`` and the predicted
    ``opening``: close below ``close_below``, open above ``open_above``, else keep the state."""
    return jnp.where(closed, opening <= open_above, opening < close_below)


class PartnerState(NamedTuple):
    command: jax.Array  # (4,) [position, θ] sent last
    closed: jax.Array  # bool: the jaws are commanded closed
    tracker: TrackerState
    peg: jax.Array  # (2,) the target peg as located this episode
    key: jax.Array


def perceived(obs: Obs, estimate: jax.Array, peg: jax.Array) -> Obs:
    """``obs`` with the block, the operator's opening and the target peg as the tracker reports
    them (``estimate (4,)``: block (3,), θ_L)."""
    return obs._replace(block=estimate[:3], theta_left=estimate[3], peg_target=peg)


def partner_controller(scene: Scene, max_speed: float, perception: TrackerConfig) -> Controller:
    """The RP on the right hand; its per-episode ``arg`` is a :class:`Policy`."""
    c = scene.config
    lo, hi = jnp.asarray(WORKSPACE[0]), jnp.asarray(WORKSPACE[1])

    def init(policy: Policy, key, home, theta):
        # the peg's registration is drawn when the first frame arrives (its true position is in obs)
        return PartnerState(
            command=jnp.concatenate([home, jnp.reshape(theta, (1,))]),
            closed=jnp.bool_(False),
            tracker=init_tracker(perception, c.control_dt),
            peg=jnp.zeros(2),
            key=key,
        )

    def step(policy: Policy, state: PartnerState, obs: Obs):
        k_peg, k_frame, key = jax.random.split(state.key, 3)
        peg = jnp.where(state.tracker.fresh, peg_estimate(perception, obs.peg_target, k_peg), state.peg)
        frame = jnp.concatenate([obs.block, obs.theta_left[None]])
        tracker, estimate = tracker_step(perception, state.tracker, frame, k_frame)
        v, opening = act(policy.models, features(perceived(obs, estimate, peg), scene))
        speed = jnp.linalg.norm(v)
        v = v * jnp.minimum(1.0, max_speed / jnp.maximum(speed, 1e-9))
        closed = jaw_hysteresis(state.closed, opening, policy.close_below, policy.open_above)
        theta = jnp.where(closed, c.theta_closed, c.theta_open)
        position = jnp.clip(state.command[:3] + v * c.control_dt, lo, hi)
        command = jnp.concatenate([position, theta[None]])
        return command, PartnerState(command, closed, tracker, peg, key), jnp.int32(-1)

    return Controller(init=init, step=step)


# ------------------------------------------------------------------ running episodes


def _over_episodes(rollout, right_batched: bool):
    """``rollout`` over a leading episode axis. On a GPU a ``vmap``. On a CPU one episode after
    the other (``lax.map``): MJX's Newton solver factors its Hessian with a LAPACK Cholesky, and
    XLA:CPU's batched LAPACK kernels split their batch over the intra-op thread pool
    (``docs/performance.md``, "XLA:CPU hang"); a vmapped chunk of 8 episodes ran for more than
    20 minutes where the same episodes one by one took 2 s each. A CPU gains nothing from the vmap
    that the episodes' own vectorised physics does not give."""
    if jax.default_backend() != "cpu":
        return jax.vmap(rollout, in_axes=(0, 0, 0 if right_batched else None, 0))
    if right_batched:
        return lambda e, s, r, k: jax.lax.map(lambda a: rollout(*a), (e, s, r, k))
    return lambda e, s, r, k: jax.lax.map(lambda a: rollout(a[0], a[1], r, a[2]), (e, s, k))


@functools.lru_cache(maxsize=8)
def _batched(scene_config: SceneConfig, kind: str, max_speed: float | None, perception: TrackerConfig | None):
    scene = make_scene(scene_config)
    if kind == "scripted":
        return jax.jit(_over_episodes(make_rollout(scene, scripted_right(scene)), right_batched=True))
    assert max_speed is not None and perception is not None
    controller = partner_controller(scene, max_speed, perception)
    return jax.jit(_over_episodes(make_rollout(scene, controller), right_batched=False))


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
    """Run ``runner`` (from :func:`episode_runner`) over all episodes in chunks of exactly
    ``chunk_size`` (a batch or its last chunk padded with copies of its final episode, so that
    batches of every size share one compilation), each chunk split over the local devices when
    its size allows (:func:`fuzzyjax.sim.batching.run_in_chunks`). NumPy ``Record`` of the
    episodes asked for."""
    batched = (episodes, left_styles, right_arg, keys) if right_batched else (episodes, left_styles, keys)
    n = jax.tree.leaves(batched)[0].shape[0]
    padded = -(-n // chunk_size) * chunk_size
    idx = np.minimum(np.arange(padded), n - 1)
    batched = jax.tree.map(lambda a: a[idx], batched)
    fn = runner if right_batched else (lambda e, s, k: runner(e, s, right_arg, k))
    record = run_in_chunks(fn, batched, chunk_size, label=label, unit="episodes")
    return jax.tree.map(lambda a: a[:n], record)


def episode_runner(scene: Scene, kind: str, config: PartnerConfig):
    """Jitted batch runner (cached: one compilation per scene, kind and perception): ``kind``
    "scripted" (the operator's own right hand, per-episode style) or "partner" (the RP, one
    :class:`Policy` shared by all episodes)."""
    if kind not in ("scripted", "partner"):
        raise ValueError(f"kind: must be 'scripted' or 'partner', got {kind!r}")
    if kind == "scripted":  # the operator's own hands: the partner's settings do not recompile them
        return _batched(scene.config, kind, None, None)
    return _batched(scene.config, kind, config.max_speed, config.perception)


def draw_setup(config: PartnerConfig, left: StyleConfig, right: StyleConfig, key: jax.Array, n: int):
    """``n`` episodes with their poses, per-episode styles of the ``left`` and ``right`` hands'
    operators, and the episodes' keys."""
    k_ep, k_left, k_right, k_run = jax.random.split(key, 4)
    episodes = draw_episodes(config.scene, k_ep, n)
    draw = lambda style, k: jax.vmap(lambda kk: draw_style(style, kk))(jax.random.split(k, n))
    return episodes, draw(left, k_left), draw(right, k_right), jax.random.split(k_run, n)


def demonstrations(config: PartnerConfig, scene: Scene, runner, seed: int) -> tuple[Record, Episode, np.ndarray]:
    """Human–human demonstrations, ``demos_per_operator`` for every pair of ``demo_pairs``
    (left hand's operator, right hand's): ``(records, episodes, pair index (E,))``."""
    key = jax.random.key(seed)
    recs, eps, who = [], [], []
    for i, (left, right) in enumerate(config.demo_pairs):
        styles = config.operators.style(left), config.operators.style(right)
        episodes, sl, sr, keys = draw_setup(config, *styles, jax.random.fold_in(key, i), config.demos_per_operator)
        label = f"demonstrations {left.upper()}+{right.upper()}"
        recs.append(run_episodes(runner, episodes, sl, sr, keys, config.chunk_size, label=label))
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


@functools.partial(jax.jit, static_argnums=(0, 4))
def _track_episodes(perception: TrackerConfig, frames, pegs, keys, control_dt: float):
    return jax.vmap(lambda f, p, k: track(perception, f, p, k, control_dt))(frames, pegs, keys)


def perceived_observations(obs: Obs, perception: TrackerConfig, key: jax.Array, control_dt: float) -> Obs:
    """Recorded observations ``(E, T, ...)`` as the partner's tracker would have reported them."""
    frames = np.concatenate([np.asarray(obs.block), np.asarray(obs.theta_left)[..., None]], axis=-1)
    pegs = np.asarray(obs.peg_target)[:, 0]
    keys = jax.random.split(key, frames.shape[0])
    estimates, peg = (np.asarray(a) for a in _track_episodes(perception, frames, pegs, keys, control_dt))
    return obs._replace(
        block=estimates[..., :3],
        theta_left=estimates[..., 3],
        peg_target=np.broadcast_to(peg[:, None], obs.peg_target.shape),
    )


def demo_dataset(
    record: Record,
    episodes: Episode,
    scene: Scene,
    smooth_s: float,
    lookahead_s: float,
    perception: TrackerConfig | None = None,
    key: jax.Array | None = None,
):
    """``x (E, T, 8)`` (seen through ``perception`` with ``key`` when given), the demonstrated
    velocities ``v (E, T, 3)`` (smoothed over ``smooth_s``), jaw openings ``lookahead_s`` later
    ``θ (E, T)`` and a mask of the steps until 1 s after the right hand finished its script (the
    rest is idle)."""
    obs = observations(record, episodes)
    if perception is not None:
        if key is None:
            raise ValueError("key: demo_dataset needs a key to draw the tracker's noise")
        obs = perceived_observations(obs, perception, key, scene.config.control_dt)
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
    the masked demonstration steps: ``x (E, T, 8)``, ``v (E, T, 3)``, ``theta (E, T)``.

    Every step of an episode with any masked step enters the fits, those outside the mask with
    weight 0: the masked count changes from seed to seed, the episodes' shape does not, so the fits
    of every seed share one compilation (an unmasked shape compiled anew each time, about 10 s
    for each of the two fits on a 2-core CPU)."""
    config = family_config(name, config)
    mask = np.asarray(mask)
    episodes = mask.any(axis=1)
    z = x[episodes].reshape(-1, x.shape[-1])
    w = mask[episodes].reshape(-1).astype(np.float32)
    zg = z[:, :GRIP_FEATURES]
    motion = fit(
        z, v[episodes].reshape(-1, v.shape[-1]), np.asarray(signal(jnp.asarray(z))), config=config, weights=w, key=seed
    )
    grip = theta[episodes].reshape(-1, 1)
    gripper = fit(zg, grip, np.asarray(signal(jnp.asarray(zg))), config=config, weights=w, key=seed + 1)
    seen = z[w > 0]
    return PartnerModels(motion, gripper, jnp.asarray(seen.min(axis=0)), jnp.asarray(seen.max(axis=0)))


_act_episodes = jax.jit(jax.vmap(jax.vmap(act, in_axes=(None, 0)), in_axes=(None, 0)))


def replay(models: PartnerModels, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The models on demonstrated observations ``x (E, T, 8)``: ``(v̂ (E, T, 3), θ̂ (E, T))``."""
    v, theta = _act_episodes(models, jnp.asarray(x))
    return np.asarray(v), np.asarray(theta)
