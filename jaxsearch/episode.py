"""Episodes: reset, step and ``run_episodes`` (the look-move loop on device, vmapped over episodes).

One episode (Ye & Tsotsos greedy search, as used by Rasouli & Tsotsos):

1. If the best view at the current position covers less than ``theta_move`` of the probability,
   move to the position whose union of influence ranges holds the most probability (travel along
   free space); the robot keeps its pan/tilt.
2. Look with the view maximizing E(f) = sum_i p_i b_i / t(f) (t includes the slew from the last
   view).  The truth decides: the target is detected when it is inside the view's influence range,
   faces the camera within ``facing_limit_rad`` and a uniform draw falls below the true b.
3. Otherwise update the belief by eq. (2).  Stop when found or when the action budget is spent.

Every random number an episode uses is drawn up front in :class:`Draws` from
``fold_in(key, episode_index)``, so an episode is reproducible from (seed, index) alone, independent
of batch size, chunking or device count, and the NumPy reference can replay the same draws.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import belief, geometry, planner, sensor
from jaxsearch.config import ConfigError, Params, StaticConfig, check_compatible
from jaxsearch.world import World


def _register(cls):
    cls = dataclasses.dataclass(frozen=True)(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])


@_register
class Draws:
    """The random draws of one episode.

    Attributes:
        start_position: i32[] index of the robot's start position.
        target_index: i32[] admissible-voxel index of the voxel the target is centred in.
        target_yaw: f32[] heading (rad) of the target's front face.
        findable: bool[] whether the truth can detect the target from some position and view.
        detect_u: f32[max_actions] uniform draws deciding each look's detection.
    """

    start_position: jax.Array
    target_index: jax.Array
    target_yaw: jax.Array
    findable: jax.Array
    detect_u: jax.Array


@_register
class EpisodeState:
    """State of one episode (all arrays; vmapped over episodes).

    Attributes:
        p: f32[A] belief over admissible voxels; p_out: f32[] outside mass.
        position: i32[] current position index; pan, tilt: f32[] current view angles (rad).
        found, done: bool[]; actions, moves: i32[]; time_s, distance_m: f32[].
        view_log, position_log: i32[max_actions] view / position of each look (-1 unused).
    """

    p: jax.Array
    p_out: jax.Array
    position: jax.Array
    pan: jax.Array
    tilt: jax.Array
    found: jax.Array
    done: jax.Array
    actions: jax.Array
    moves: jax.Array
    time_s: jax.Array
    distance_m: jax.Array
    view_log: jax.Array
    position_log: jax.Array


@_register
class EpisodeResult:
    """Per-episode outcome (each field has a leading episode axis when batched).

    ``moved`` is the paper's split: False = No Move (found or stopped before any move).
    """

    episode: jax.Array
    found: jax.Array
    actions: jax.Array
    time_s: jax.Array
    distance_m: jax.Array
    moves: jax.Array
    moved: jax.Array
    start_position: jax.Array
    target_index: jax.Array
    target_yaw: jax.Array
    findable: jax.Array
    final_p_out: jax.Array
    view_log: jax.Array
    position_log: jax.Array


def target_detectability(
    world: World,
    config: StaticConfig,
    params: Params,
    visible: jax.Array,
    target_index: jax.Array,
    target_yaw: jax.Array,
) -> jax.Array:
    """Ground-truth detection probability of a target from every view, f32[P, V]."""
    angles = jnp.asarray(config.view_angles())
    target = world.admissible_centers[target_index]
    cams = planner.camera_positions(world, config)

    def at(position):
        axes = geometry.camera_axes(world.position_yaw[position], angles[:, 0], angles[:, 1])
        coords = jnp.einsum("vij,j->vi", axes, target - cams[position])
        seen = jnp.broadcast_to(visible[position, target_index], (angles.shape[0],))
        b = sensor.detection_probability(
            coords, seen, params.truth, config.fov_h_rad, config.fov_v_rad
        )
        faces = sensor.faces_camera(target, target_yaw, cams[position], params.facing_limit_rad)
        return jnp.where(faces, b, 0.0)

    return jax.vmap(at)(jnp.arange(world.num_positions))


def draw_episode(
    key: jax.Array, world: World, config: StaticConfig, params: Params, visible: jax.Array
) -> Draws:
    """All random draws of one episode from its key.

    Start position uniform over the candidate positions; target voxel uniform over the admissible
    voxels and yaw uniform in [-pi, pi).  With ``config.placement == "findable"`` up to
    ``config.placement_tries`` (voxel, yaw) pairs are drawn and the first one that the truth can
    detect from some position and view is kept (``Draws.findable`` records whether one was).
    """
    k_pos, k_tgt, k_yaw, k_det = jax.random.split(key, 4)
    tries = 1 if config.placement == "uniform" else config.placement_tries
    idx = jax.random.randint(k_tgt, (tries,), 0, world.num_admissible, jnp.int32)
    yaw = jax.random.uniform(k_yaw, (tries,), jnp.float32, -jnp.pi, jnp.pi)
    ok = jax.vmap(
        lambda i, y: jnp.any(target_detectability(world, config, params, visible, i, y) > 0)
    )(idx, yaw)
    pick = jnp.argmax(ok)
    return Draws(
        start_position=jax.random.randint(k_pos, (), 0, world.num_positions, jnp.int32),
        target_index=idx[pick],
        target_yaw=yaw[pick],
        findable=ok[pick],
        detect_u=jax.random.uniform(k_det, (config.max_actions,), jnp.float32),
    )


def episode_key(key: jax.Array, episode: jax.Array) -> jax.Array:
    """The key of episode number ``episode`` of a run with base key ``key``."""
    return jax.random.fold_in(key, episode)


def reset_from_draws(
    draws: Draws,
    world: World,
    config: StaticConfig,
    params: Params,
    prior: tuple[jax.Array, jax.Array] | None = None,
) -> EpisodeState:
    """Initial state: the prior (default uniform over admissible voxels with ``params.p_out``
    outside; or ``prior = (p: f32[A], p_out: f32[])``), robot at its start looking ahead."""
    if prior is None:
        p, p_out = belief.uniform_prior(world.num_admissible, params.p_out)
    else:
        p, p_out = (jnp.asarray(x, jnp.float32) for x in prior)
    empty = jnp.full((config.max_actions,), -1, jnp.int32)
    zero_f, zero_i = jnp.float32(0.0), jnp.int32(0)
    return EpisodeState(
        p=p,
        p_out=p_out,
        position=draws.start_position,
        pan=zero_f,
        tilt=zero_f,
        found=jnp.bool_(False),
        done=jnp.bool_(False),
        actions=zero_i,
        moves=zero_i,
        time_s=zero_f,
        distance_m=zero_f,
        view_log=empty,
        position_log=empty,
    )


def reset(
    key: jax.Array, world: World, config: StaticConfig, params: Params, visible: jax.Array
) -> tuple[EpisodeState, Draws]:
    """Randomize robot start, target position and yaw; return the initial state and the draws.

    ``visible`` is the line-of-sight table (``World.visible``) used to check placements.
    """
    draws = draw_episode(key, world, config, params, visible)
    return reset_from_draws(draws, world, config, params), draws


def true_detection(
    world: World,
    config: StaticConfig,
    params: Params,
    visible: jax.Array,
    position: jax.Array,
    pan: jax.Array,
    tilt: jax.Array,
    draws: Draws,
) -> jax.Array:
    """Ground-truth probability that a look detects the target, f32[]."""
    target = world.admissible_centers[draws.target_index]
    cam = planner.camera_positions(world, config)[position]
    axes = geometry.camera_axes(world.position_yaw[position], pan, tilt)
    coords = geometry.camera_coordinates(target[None, :], cam, axes)
    seen = visible[position, draws.target_index][None]
    b = sensor.detection_probability(
        coords, seen, params.truth, config.fov_h_rad, config.fov_v_rad
    )[0]
    faces = sensor.faces_camera(target, draws.target_yaw, cam, params.facing_limit_rad)
    return jnp.where(faces, b, 0.0)


def step(
    state: EpisodeState,
    draws: Draws,
    world: World,
    tables: planner.ViewTables,
    config: StaticConfig,
    params: Params,
) -> EpisodeState:
    """One look (preceded by a move when the coverage here is below theta_move)."""
    angles = jnp.asarray(config.view_angles())
    scores = planner.score_all(tables, state.p)

    # where to move next
    move = planner.must_move(scores.cover[state.position], params)
    travel = world.travel_distance_m[state.position]
    best = jnp.argmax(planner.move_scores(scores.union, travel, state.position, params))
    position = jnp.where(move, best.astype(jnp.int32), state.position)
    dist = jnp.where(move, travel[position], 0.0)

    # where to look next
    cost = sensor.look_cost(state.pan, state.tilt, angles[:, 0], angles[:, 1], params)
    view = jnp.argmax(planner.view_utilities(scores.detect[position], cost)).astype(jnp.int32)
    pan, tilt = angles[view, 0], angles[view, 1]

    # the truth decides
    b_true = true_detection(world, config, params, world.visible, position, pan, tilt, draws)
    found = draws.detect_u[state.actions] < b_true
    p_new, p_out_new = belief.bayes_update(state.p, state.p_out, tables.b(position, view))
    p_new = jnp.where(found, state.p, p_new)
    p_out_new = jnp.where(found, state.p_out, p_out_new)

    actions = state.actions + 1
    time_s = state.time_s + sensor.travel_time(dist, params) + cost[view]
    return EpisodeState(
        p=p_new,
        p_out=p_out_new,
        position=position,
        pan=pan,
        tilt=tilt,
        found=found,
        done=found | (actions >= config.max_actions),
        actions=actions,
        moves=state.moves + move.astype(jnp.int32),
        time_s=time_s,
        distance_m=state.distance_m + dist,
        view_log=state.view_log.at[state.actions].set(view),
        position_log=state.position_log.at[state.actions].set(position),
    )


def run_episode(
    draws: Draws,
    world: World,
    tables: planner.ViewTables,
    config: StaticConfig,
    params: Params,
    prior: tuple[jax.Array, jax.Array] | None = None,
) -> EpisodeState:
    """Run one episode to the end on device (``lax.while_loop``; masked when vmapped)."""
    state = reset_from_draws(draws, world, config, params, prior)
    return jax.lax.while_loop(
        lambda s: ~s.done,
        lambda s: step(s, draws, world, tables, config, params),
        state,
    )


def _result(episode: jax.Array, draws: Draws, final: EpisodeState) -> EpisodeResult:
    return EpisodeResult(
        episode=episode,
        found=final.found,
        actions=final.actions,
        time_s=final.time_s,
        distance_m=final.distance_m,
        moves=final.moves,
        moved=final.moves > 0,
        start_position=draws.start_position,
        target_index=draws.target_index,
        target_yaw=draws.target_yaw,
        findable=draws.findable,
        final_p_out=final.p_out,
        view_log=final.view_log,
        position_log=final.position_log,
    )


@functools.partial(jax.jit, static_argnames=("config",))
def _run(key, world, params, episodes, config):
    tables = planner.build_view_tables(world, config, params.model)

    def one(episode):
        draws = draw_episode(episode_key(key, episode), world, config, params, world.visible)
        return _result(episode, draws, run_episode(draws, world, tables, config, params))

    return jax.lax.map(one, episodes, batch_size=min(config.episode_chunk, episodes.shape[0]))


def _check_inputs(world: World, config: StaticConfig, params: Params) -> None:
    if not isinstance(config, StaticConfig):
        raise ConfigError(f"config must be a StaticConfig, got {type(config).__name__}")
    if not isinstance(params, Params):
        raise ConfigError(f"params must be a Params, got {type(params).__name__}")
    for name, built in world.built_with:
        now = getattr(config, name)
        if built != now:
            raise ConfigError(
                f"the world was built with StaticConfig.{name} = {built!r} but the run uses "
                f"{now!r}; build the world with the same config"
            )
    check_compatible(config, params)


def canonical_params(params: Params) -> Params:
    """Params with every leaf a concrete f32 (bool for switches) array, so that new values of any
    Python or NumPy type reuse the same compilation."""

    def conv(x):
        if isinstance(x, (bool, np.bool_)) or np.dtype(getattr(x, "dtype", float)) == np.bool_:
            return jnp.asarray(x, bool)
        return jnp.asarray(x, jnp.float32)

    return jax.tree.map(conv, params)


def run_episodes(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes: int,
    first_episode: int = 0,
) -> EpisodeResult:
    """Run ``num_episodes`` independent randomized episodes in one call.

    Episode i (counting from ``first_episode``) uses ``fold_in(key, i)``, so splitting a run into
    chunks with the matching ``first_episode`` gives exactly the same episodes.  Compiles once per
    (world shapes, config, num_episodes); new keys, params and first_episode reuse the compilation.

    Returns an :class:`EpisodeResult` whose fields have a leading axis of length ``num_episodes``.
    """
    _check_inputs(world, config, params)
    if not isinstance(num_episodes, (int, np.integer)) or num_episodes < 1:
        raise ConfigError(f"num_episodes = {num_episodes!r} must be an int >= 1")
    if not isinstance(first_episode, (int, np.integer)) or first_episode < 0:
        raise ConfigError(f"first_episode = {first_episode!r} must be an int >= 0")
    episodes = jnp.arange(num_episodes, dtype=jnp.int32) + jnp.int32(first_episode)
    return _run(key, world, canonical_params(params), episodes, config)
