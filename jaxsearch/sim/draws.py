"""An episode's random draws: every random number it uses, drawn up front from its key.

Episode i of a run with base key ``key`` uses ``fold_in(key, i)`` (:func:`episode_key`), so an
episode is reproducible from (seed, index) alone, independent of batch size, chunking or device
count, and the NumPy reference can replay the same draws.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.config import ConfigError, Params, StaticConfig
from jaxsearch.params import canonical_params
from jaxsearch.sim.placement import StudySites, study_pick
from jaxsearch.sim.truth import target_detectability
from jaxsearch.types import Draws
from jaxsearch.world import World

__all__ = [
    "MAX_SEED",
    "check_seed",
    "draw_episode",
    "draw_episodes",
    "draw_ids",
    "episode_key",
    "placement_draws",
    "run_key",
]


def draw_episode(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    candidates: jax.Array | None = None,
) -> Draws:
    """All random draws of one episode from its key.

    Start position uniform over the candidate positions; target voxel uniform over the admissible
    voxels (or over ``candidates``, i32[K] admissible indices, e.g. those where the rendered
    target cube fits) and yaw uniform in [-pi, pi).  With ``config.placement == "findable"`` up to
    ``config.placement_tries`` (voxel, yaw) pairs are drawn and the first one that the truth can
    detect from some position and view is kept (``Draws.findable`` records whether one was).
    With ``config.placement == "study"`` ``candidates`` are the scene's
    :class:`~jaxsearch.sim.placement.StudySites` and each try is a study draw
    (:func:`~jaxsearch.sim.placement.study_pick`), kept as for "findable".
    """
    k_pos, k_tgt, k_yaw, k_det = jax.random.split(key, 4)
    idx, yaw = _target_tries(k_tgt, k_yaw, world, config, candidates)
    ok = jax.vmap(lambda i, y: jnp.any(target_detectability(world, config, params, i, y) > 0))(
        idx, yaw
    )
    pick = jnp.argmax(ok)
    return Draws(
        start_position=jax.random.randint(k_pos, (), 0, world.num_positions, jnp.int32),
        target_index=idx[pick],
        target_yaw=yaw[pick],
        findable=ok[pick],
        detect_u=jax.random.uniform(k_det, (config.max_actions,), jnp.float32),
        policy_u=policy_draws(key, config),
    )


def policy_draws(key: jax.Array, config: StaticConfig) -> jax.Array:
    """f32[2 max_actions, 2]: an episode's uniforms for a policy that draws its decisions,
    from ``fold_in(key, 1)`` (apart from the split that gives the other draws, which stay as
    they were)."""
    return jax.random.uniform(jax.random.fold_in(key, 1), (2 * config.max_actions, 2))


def _target_tries(k_tgt, k_yaw, world, config, candidates):
    """(i32[T] admissible indices, f32[T] yaws in rad) of an episode's T target tries."""
    tries = 1 if config.placement == "uniform" else config.placement_tries
    if config.placement == "study":
        if not isinstance(candidates, StudySites):
            raise ConfigError(
                'StaticConfig.placement = "study" needs the scene\'s StudySites as candidates '
                "(jaxsearch.sim.placement.study_sites)"
            )
        u_class, u_site = jax.random.uniform(k_tgt, (2, tries), jnp.float32)
        u_yaw = jax.random.uniform(k_yaw, (tries,), jnp.float32)
        share, spread = config.study_top_share, config.study_yaw_spread_rad
        return study_pick(candidates, share, spread, u_class, u_site, u_yaw)
    if candidates is None:
        idx = jax.random.randint(k_tgt, (tries,), 0, world.num_admissible, jnp.int32)
    else:
        pick_c = jax.random.randint(k_tgt, (tries,), 0, candidates.shape[0], jnp.int32)
        idx = jnp.asarray(candidates, jnp.int32)[pick_c]
    return idx, jax.random.uniform(k_yaw, (tries,), jnp.float32, -jnp.pi, jnp.pi)


def placement_draws(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    start_position,
    target_index,
    target_yaw,
) -> Draws:
    """Draws for chosen placements (i32[E] start positions, i32[E] admissible target voxels,
    f32[E] target yaws in rad), with ``findable`` computed from the truth and fresh detection
    draws from ``key``: for studies that fix where the robot and the target are."""
    start = jnp.asarray(start_position, jnp.int32)
    target = jnp.asarray(target_index, jnp.int32)
    yaw = jnp.asarray(target_yaw, jnp.float32)
    n = start.shape[0]
    if target.shape != (n,) or yaw.shape != (n,):
        raise ConfigError(
            f"start_position, target_index and target_yaw need one value per episode; got "
            f"shapes {start.shape}, {target.shape}, {yaw.shape}"
        )
    if n and (int(start.min()) < 0 or int(start.max()) >= world.num_positions):
        raise ConfigError(f"start_position must lie in [0, {world.num_positions - 1}]")
    if n and (int(target.min()) < 0 or int(target.max()) >= world.num_admissible):
        raise ConfigError(f"target_index must lie in [0, {world.num_admissible - 1}]")
    prm = canonical_params(params)
    findable = jax.vmap(lambda i, y: jnp.any(target_detectability(world, config, prm, i, y) > 0))(
        target, yaw
    )
    return Draws(
        start_position=start,
        target_index=target,
        target_yaw=yaw,
        findable=findable,
        detect_u=jax.random.uniform(key, (n, config.max_actions), jnp.float32),
        policy_u=jax.vmap(lambda i: policy_draws(jax.random.fold_in(key, i), config))(
            jnp.arange(n)
        ),
    )


MAX_SEED = (1 << 32) - 1


def check_seed(seed) -> int:
    """``seed`` as an int, or ConfigError unless it is an int in [0, 2^32 - 1]: all the bits a
    key takes from a seed (a larger or negative seed would alias a smaller one).  Touches no
    JAX backend."""
    is_int = isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
    if not is_int or not 0 <= seed <= MAX_SEED:
        raise ConfigError(f"seed = {seed!r}; allowed an int in [0, {MAX_SEED}]")
    return int(seed)


def run_key(seed: int) -> jax.Array:
    """The base key of the run with seed ``seed`` (:func:`check_seed`)."""
    return jax.random.PRNGKey(check_seed(seed))


def episode_key(key: jax.Array, episode: jax.Array) -> jax.Array:
    """The key of episode number ``episode`` of a run with base key ``key``."""
    return jax.random.fold_in(key, episode)


def draw_ids(key, world, config, params, ids, candidates=None):
    """Draws of the episodes numbered ``ids`` (i32[E]) of a run with base key ``key``
    (targets drawn from ``candidates``, i32[K] admissible indices, when given)."""
    return jax.vmap(lambda e: draw_episode(episode_key(key, e), world, config, params, candidates))(
        ids
    )


@functools.partial(jax.jit, static_argnames=("config", "num_episodes"))
def _draw_many(key, world, params, first_episode, config, num_episodes):
    ids = first_episode + jnp.arange(num_episodes, dtype=jnp.int32)
    return draw_ids(key, world, config, params, ids)


def draw_episodes(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes: int,
    first_episode: int = 0,
) -> Draws:
    """The draws of episodes first_episode .. first_episode + num_episodes - 1 of a run with base
    key ``key`` (exactly those :func:`run_episodes` uses), batched along a leading axis."""
    return _draw_many(key, world, canonical_params(params), first_episode, config, num_episodes)
