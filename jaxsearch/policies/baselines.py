"""Baseline policies beside the paper's greedy: greedy with cost-aware moves, and the
exhaustive sweep (a floor for planning studies).  Each decides for one episode from its state
and scores, as :class:`~jaxsearch.policies.greedy.Greedy` (the loop vmaps it); their NumPy
references are :mod:`jaxsearch.reference.policies`."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from jaxsearch import planner
from jaxsearch.boundaries import travel_row
from jaxsearch.config import Params, StaticConfig
from jaxsearch.planner import Scores
from jaxsearch.policies.greedy import Greedy
from jaxsearch.types import Action, EpisodeState
from jaxsearch.world import World

__all__ = ["GreedyCost", "Random", "Sweep", "looks_here"]


@dataclasses.dataclass(frozen=True)
class GreedyCost:
    """Greedy with moves scored by the union's probability over (travel time + one look's
    time): ``Params.move_by_cost`` on, whatever the params say (``--move-by-cost``)."""

    name = "greedy-cost"

    def decide(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
    ) -> Action:
        return Greedy().decide(state, scores, world, config, params.replace(move_by_cost=True))


def looks_here(state: EpisodeState) -> jnp.ndarray:
    """i32[]: the looks taken at the current position since the robot last arrived there
    (the trailing run of the look log at this position; 0 right after a move)."""
    k_max = state.view_log.shape[-1]
    idx = jnp.arange(k_max)
    taken = idx < state.actions
    elsewhere = taken & (state.position_log != state.position)
    last = jnp.max(jnp.where(elsewhere, idx, -1))
    return state.actions - 1 - last


@dataclasses.dataclass(frozen=True)
class Sweep:
    """The exhaustive floor: every view at a position in index order, then a move to the
    nearest reachable position not looked from yet (the nearest other one once every position
    has been), and the same there.  Ties go to the lowest index
    (:func:`jaxsearch.planner.first_best`); where no position is reachable it keeps sweeping
    the views where it stands."""

    name = "sweep"

    def decide(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
    ) -> Action:
        num_v = scores.detect.shape[-1]
        since = looks_here(state)
        travel = travel_row(state, world)
        num_p = travel.shape[-1]
        taken = jnp.arange(state.view_log.shape[-1]) < state.actions
        logged = jnp.where(taken, state.position_log, num_p)
        seen = jnp.zeros((num_p,), bool).at[logged].set(True, mode="drop")
        other = jnp.isfinite(travel) & (jnp.arange(num_p) != state.position)
        fresh = other & ~seen
        pool = jnp.where(jnp.any(fresh), fresh, other)
        target = planner.first_best(jnp.where(pool, -travel, -jnp.inf))
        move = (since >= num_v) & ~state.just_moved & jnp.any(other)
        return Action(move=move, position=target, view=(since % num_v).astype(jnp.int32))


@dataclasses.dataclass(frozen=True)
class Random:
    """The random floor: each look a uniformly random view; moves by greedy's Theta_move rule
    (the best view here covers less than theta_move, and the robot did not just arrive) to a
    uniformly random other reachable position.  Its randomness is the episode's
    ``Draws.policy_u`` (row d for decision d = looks + moves so far), so it is reproducible
    from the seed and the episode's number like every other draw (``needs_draws``)."""

    name = "random"
    needs_draws = True

    def decide(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
        draws=None,
    ) -> Action:
        if draws is None or draws.policy_u is None:
            raise ValueError("the random policy draws its decisions: it needs Draws.policy_u")
        u = draws.policy_u[jnp.minimum(state.actions + state.moves, draws.policy_u.shape[0] - 1)]
        num_v = scores.detect.shape[-1]
        view = jnp.minimum(jnp.floor(u[0] * num_v), num_v - 1).astype(jnp.int32)
        travel = travel_row(state, world)
        other = jnp.isfinite(travel) & (jnp.arange(travel.shape[-1]) != state.position)
        count = jnp.sum(other)
        rank = jnp.minimum(jnp.floor(u[1] * count), jnp.maximum(count - 1, 0))
        position = jnp.argmax(other & (jnp.cumsum(other) - 1 == rank)).astype(jnp.int32)
        move = ~state.just_moved & planner.must_move(scores.cover, params) & (count > 0)
        return Action(move=move, position=position, view=view)
