"""Frontier exploration for search with unknown boundaries: move where the map opens most.

Greedy (the paper's policy) moves to the reachable position whose union of influence ranges
holds the most probability; with unknown boundaries that mass lies only inside the region the
robot has mapped so far, so greedy never moves *in order to* map more.  The frontier policy
looks as greedy does and moves when greedy would (the Theta_move rule), but to the reachable
position that opens most of the map: the one with the largest share of the map's frontier
(unknown voxels beside known free space, after Yamauchi's frontier-based exploration), a
baseline for planning studies of unknown-boundary search.  Two simpler scores fail: all
unknown voxels in a position's viewing sphere send the robot to walls with unknown space
behind them that no look opens, and all frontier voxels in it are the same for every position
of a room that one viewing sphere covers (the default 5 m radius covers the built-in rooms).
Its NumPy reference is :class:`jaxsearch.reference.boundaries.ReferenceFrontier`.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from jaxsearch import map_frontier, planner
from jaxsearch.boundaries import travel_row
from jaxsearch.config import Params, StaticConfig
from jaxsearch.planner import Scores
from jaxsearch.policies.greedy import Greedy
from jaxsearch.types import Action, EpisodeState
from jaxsearch.world import World

__all__ = ["Frontier"]


@dataclasses.dataclass(frozen=True)
class Frontier:
    """Where to look: greedy's view.  Whether to move: greedy's rule (the best view here covers
    less than ``params.theta_move``, the robot did not just arrive, a position is reachable).
    Where to: the reachable position not visited yet with the largest share of the map's
    frontier (unknown voxels beside known free space) among those and the visited positions:
    the frontier voxels inside its viewing sphere (``params.viewing_radius_m``) nearer to its
    camera than to theirs (:func:`jaxsearch.map_frontier.frontier_shares`); of equal shares the
    nearest by travel, then the lowest index; greedy's position once no such position has a
    share.  Needs ``StaticConfig.boundaries`` "unknown" (with known boundaries nothing is
    unknown)."""

    name = "frontier"
    needs_boundaries = "unknown"

    def decide(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
    ) -> Action:
        greedy = Greedy().decide(state, scores, world, config, params)
        travel = travel_row(state, world)
        fresh = jnp.isfinite(travel) & ~state.visited  # the current position is visited
        opening = map_frontier.frontier_shares(
            state.known_map, fresh | state.visited, world, params
        )
        most = jnp.max(jnp.where(fresh, opening, -1))
        pool = fresh & (opening == most)
        best = planner.first_best(jnp.where(pool, -travel, -jnp.inf))
        opens = most > 0
        position = jnp.where(opens, best, greedy.position)
        return Action(move=greedy.move, position=position, view=greedy.view)
