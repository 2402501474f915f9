"""Exact expected outcomes of abstract episodes: the chance of finding the target by each look.

Given an episode's draws but its detection draws (start, target voxel and yaw), the search up to
the look that finds the target is deterministic: every look before it is a miss, and the belief
after k misses is a function of the looks alone.  So one search in which every look misses (its
detection draws set above 1) fixes the looks; the truth's detection probability b_k of look k
(:func:`jaxsearch.sim.truth.true_detection`) then gives, with no detection draw at all,

    P(found at look k)       = b_k * prod_{j < k} (1 - b_j)
    P(found within look k)   = 1 - prod_{j <= k} (1 - b_j)

and the expected looks, time and distance of the searches that find the target within the
budget follow from the times and distances at which each look ends.  The hard simulator
(:func:`jaxsearch.sim.run_episodes`) draws one of these outcomes per episode; this gives their
distribution.  Abstract mode only: there b is a probability; in rendered mode the recognizer's
verdict on a frame is deterministic.  Everything is traced (no host round trip); the curve is
differentiable in the truth's parameters (``Params.truth``, through b), the looks and their
costs held fixed: the decisions come from a ``lax.while_loop``, which reverse mode does not
enter (gradients through the decisions are a relaxed policy's, not this module's).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxsearch import planner
from jaxsearch.config import DEFAULT_OPTIONS, ExecOptions, Params, StaticConfig, view_angles
from jaxsearch.params import pytree_dataclass
from jaxsearch.policies import GREEDY, Policy
from jaxsearch.sim.draws import draw_ids
from jaxsearch.sim.loop import iteration
from jaxsearch.sim.placement import StudySites
from jaxsearch.sim.run import abstract_inputs, map_in_chunks
from jaxsearch.sim.scoring import loop_inputs
from jaxsearch.sim.step import reset_from_draws
from jaxsearch.sim.truth import true_detection
from jaxsearch.types import Draws, EpisodeState, replace
from jaxsearch.world import World

__all__ = [
    "ExpectedOutcome",
    "expected_outcomes",
    "expected_with_tables",
    "look_detection",
    "miss_search",
    "outcome_of_looks",
]

MISS_U = 2.0
"""A detection draw that no look's b (at most 1) exceeds: the look misses."""


@pytree_dataclass
class ExpectedOutcome:
    """The exact outcome distribution of one episode (a batch has a leading axis E).

    Attributes:
        episode: i32[] the episode's number in its run.
        look_b: f32[K] the truth's detection probability of look k of the search in which
            every look misses (K = ``StaticConfig.max_actions``; 0 past its last look).
        look_time_s: f32[K] the episode's time (s) when look k ends; look_distance_m: f32[K]
            the distance (m) travelled by then (both NaN past the last look).
        found_by: f32[K] P(the target is found within looks 0..k).
        p_found: f32[] P(found within the budget), ``found_by[-1]``.
        actions, time_s, distance_m: f32[] the expected looks, time (s) and distance (m) of the
            search given that it finds the target within the budget (NaN where p_found = 0),
            the quantities the hard simulator's tables average over found searches.
        all_actions, all_time_s, all_distance_m: f32[] the same expected over every outcome,
            a search that does not find the target counted at the end of its last look (the
            mean cost of a search within the budget, found or not).
        looks: i32[] the looks of the all-miss search (the budget, unless it ended early).
        log_prob: f32[] the log-probability of the decisions a sampling relaxation took
            (:mod:`jaxsearch.sim.relaxed`, "score_function"); 0 otherwise.
    """

    episode: jax.Array
    look_b: jax.Array
    look_time_s: jax.Array
    look_distance_m: jax.Array
    found_by: jax.Array
    p_found: jax.Array
    actions: jax.Array
    time_s: jax.Array
    distance_m: jax.Array
    all_actions: jax.Array
    all_time_s: jax.Array
    all_distance_m: jax.Array
    looks: jax.Array
    log_prob: jax.Array


def miss_search(
    draws: Draws,
    world: World,
    tables: planner.Tables,
    config: StaticConfig,
    params: Params,
    options: ExecOptions,
    policy: Policy,
) -> tuple[EpisodeState, jax.Array, jax.Array]:
    """The searches of a batch (``draws`` with a leading axis E) in which every look misses:
    (final state, time_s, distance_m), the last two f32[E, K]: the time (s) and distance (m)
    at the end of each look k (NaN past the last; the looks are the state's ``view_log`` and
    ``position_log``).  The same loop as :func:`jaxsearch.sim.run_batch`
    (:func:`jaxsearch.sim.iteration`), on device."""
    k_max = config.max_actions
    draws = replace(draws, detect_u=jnp.full_like(draws.detect_u, MISS_U))
    state = jax.vmap(lambda d: reset_from_draws(d, world, config, params))(draws)
    tables, state = loop_inputs(tables, state, options)
    iterate = iteration(world, tables, config, params, options, policy)
    e = state.actions.shape[0]
    rows = jnp.arange(e)
    nan = jnp.full((e, k_max), jnp.nan, jnp.float32)

    def body(carry):
        s, times, dists = carry
        new = iterate(s, draws)
        looked = new.actions > s.actions
        k = jnp.minimum(s.actions, k_max - 1)
        times = times.at[rows, k].set(jnp.where(looked, new.time_s, times[rows, k]))
        dists = dists.at[rows, k].set(jnp.where(looked, new.distance_m, dists[rows, k]))
        return new, times, dists

    return jax.lax.while_loop(lambda c: jnp.any(~c[0].done), body, (state, nan, nan))


def look_detection(
    world: World, config: StaticConfig, params: Params, draws: Draws, state: EpisodeState
) -> jax.Array:
    """f32[K]: the truth's detection probability (``params.truth``) of each look one episode
    logged (``state.view_log``, ``state.position_log``), 0 where none was taken."""
    angles = view_angles(config, params)
    views = jnp.maximum(state.view_log, 0)
    one = lambda j, pan, tilt: true_detection(  # noqa: E731
        world, config, params, j, pan, tilt, draws.target_index, draws.target_yaw
    )
    b = jax.vmap(one)(jnp.maximum(state.position_log, 0), angles[views, 0], angles[views, 1])
    return jnp.where(state.view_log >= 0, b, 0.0)


def outcome_of_looks(
    episode: jax.Array,
    b: jax.Array,
    times: jax.Array,
    dists: jax.Array,
    looks: jax.Array,
    log_prob: jax.Array | None = None,
) -> ExpectedOutcome:
    """The :class:`ExpectedOutcome` of one episode from its looks' detection probabilities
    ``b`` (f32[K], 0 past the last look), the times (s) and distances (m) at which they end
    (f32[K] each), the number of looks (i32[]) and the decisions' log-probability (f32[],
    default 0)."""
    miss = jnp.cumprod(1.0 - b)
    found_by = 1.0 - miss
    at = b * jnp.concatenate([jnp.ones((1,), b.dtype), miss[:-1]])  # P(found at look k)
    p_found = found_by[-1]
    ks = jnp.arange(1, b.shape[0] + 1, dtype=jnp.float32)
    safe = jnp.where(p_found > 0, p_found, 1.0)

    def found_sum(values):
        return jnp.sum(at * jnp.where(at > 0, values, 0.0))  # no NaN past the last look

    def given_found(values):
        return jnp.where(p_found > 0, found_sum(values) / safe, jnp.nan)

    last = jnp.maximum(looks - 1, 0)

    def over_all(values, at_end):
        return found_sum(values) + (1.0 - p_found) * jnp.where(looks > 0, at_end, 0.0)

    return ExpectedOutcome(
        episode=episode,
        look_b=b,
        look_time_s=times,
        look_distance_m=dists,
        found_by=found_by,
        p_found=p_found,
        actions=given_found(ks),
        time_s=given_found(times),
        distance_m=given_found(dists),
        all_actions=over_all(ks, looks.astype(jnp.float32)),
        all_time_s=over_all(times, times[last]),
        all_distance_m=over_all(dists, dists[last]),
        looks=looks,
        log_prob=jnp.float32(0.0) if log_prob is None else log_prob,
    )


def _expected_batch(draws, episodes, world, tables, config, params, options, policy):
    """The loop decides with its parameters held (no gradient flows through a while_loop);
    the looks' b is a differentiable function of the truth's."""
    held = jax.lax.stop_gradient(params)
    final, times, dists = miss_search(draws, world, tables, config, held, options, policy)
    b = jax.vmap(lambda d, s: look_detection(world, config, params, d, s))(draws, final)
    return jax.vmap(outcome_of_looks)(episodes, b, times, dists, final.actions)


@functools.partial(jax.jit, static_argnames=("config", "options", "policy"))
def expected_with_tables(
    key: jax.Array,
    world: World,
    tables: planner.Tables,
    params: Params,
    episodes: jax.Array,
    config: StaticConfig,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
    candidates: jax.Array | StudySites | None = None,
) -> ExpectedOutcome:
    """The expected outcomes of the episodes numbered ``episodes`` (i32[N]) of the run with
    base key ``key`` (the same draws as :func:`jaxsearch.sim.run_with_tables`), given the view
    tables, ``options.slots`` episodes at a time."""

    def one_chunk(ids):
        draws = draw_ids(key, world, config, params, ids, candidates)
        return _expected_batch(draws, ids, world, tables, config, params, options, policy)

    return map_in_chunks(one_chunk, episodes, options.slots)


def expected_outcomes(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes: int,
    first_episode: int = 0,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
) -> ExpectedOutcome:
    """The exact outcome distributions of ``num_episodes`` abstract episodes: those of
    :func:`jaxsearch.sim.run_episodes` with the same arguments (the same placements; episode i
    depends only on ``key`` and i), each over all its detection draws.  Fields have a leading
    axis of length ``num_episodes``; see :class:`ExpectedOutcome`.

    The hard simulator's searches stop at detection; these take every look of the budget (a
    look that misses the target seldom makes the next one more likely to see it, so the
    chance of missing it rarely becomes negligible before the budget ends), so they cost up
    to max_actions / (mean looks) times as much."""
    inputs = abstract_inputs(world, config, params, num_episodes, first_episode, options, policy)
    world, params, episodes, tables, sites = inputs
    return expected_with_tables(
        key, world, tables, params, episodes, config, options, policy, sites
    )
