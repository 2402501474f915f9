"""The paper's policy: Ye & Tsotsos' greedy look-move (Rasouli & Tsotsos section II)."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from jaxsearch import planner
from jaxsearch.boundaries import travel_row
from jaxsearch.config import Params, StaticConfig
from jaxsearch.planner import Scores
from jaxsearch.types import Action, EpisodeState
from jaxsearch.world import World

__all__ = ["Greedy"]


@dataclasses.dataclass(frozen=True)
class Greedy:
    """Where to look: the view maximizing E(f) = P_Psi(f) / t(f) at the current position.
    Where to move: when the best view here covers less than ``params.theta_move`` (and the robot
    did not just arrive), the reachable position whose union of influence ranges holds the most
    probability (divided by travel + look time with ``params.move_by_cost``); no move when none
    is reachable (unknown boundaries).  Ties go to the lowest index
    (:func:`jaxsearch.planner.first_best`)."""

    name = "greedy"

    def decide(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
    ) -> Action:
        """The action for one episode (unbatched ``state`` and ``scores``)."""
        cost = planner.look_costs(state.pan, state.tilt, config, params)
        view = planner.first_best(planner.view_utilities(scores.detect, cost))
        where = planner.move_scores(scores.union, travel_row(state, world), state.position, params)
        can = jnp.any(jnp.isfinite(where))  # unknown boundaries: no position may be reachable
        move = ~state.just_moved & planner.must_move(scores.cover, params) & can
        return Action(move=move, position=planner.first_best(where), view=view)
