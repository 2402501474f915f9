"""The greedy policy relaxed for gradients: the same decisions, and smooth weights beside them.

:class:`RelaxedGreedy` decides exactly as :class:`~jaxsearch.policies.greedy.Greedy` (its
``decide`` is greedy's), so every loop runs it unchanged.  Beside the hard decisions it gives
:class:`DecisionWeights`, the smooth stand-ins that the relaxed search
(:mod:`jaxsearch.sim.relaxed`) differentiates through:

* where to look: ``softmax(log E(f) / T)`` over the views, E(f) = P_Psi(f) / t(f);
* whether to move: ``sigmoid((log theta_move - log max_f cover(f)) / T)``, times 0 where the
  rule cannot move (the robot just arrived, or no position is reachable);
* where to move: ``softmax(log score_j / T)`` over the positions' move scores (unreachable ones
  and the current one get weight 0).

Logarithms make the temperature T scale-free: a view with half the best utility gets weight
``2^(-1/T)`` of the best's, whatever the belief's scale; as T -> 0 the weights tend to the hard
decisions (up to :func:`jaxsearch.planner.first_best`'s tie rule).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxsearch import planner
from jaxsearch.boundaries import travel_row
from jaxsearch.config import ConfigError, Params, StaticConfig
from jaxsearch.params import pytree_dataclass
from jaxsearch.planner import Scores
from jaxsearch.policies.greedy import Greedy
from jaxsearch.types import Action, EpisodeState
from jaxsearch.world import World

__all__ = ["MODES", "DecisionWeights", "RelaxedGreedy", "safe_log"]

MODES = ("straight_through", "soft", "score_function")
_TINY = 1e-30  # below every positive score the planner makes in float32
_NEG = -1e30  # the log of a zero score: its weight underflows to 0 at any T <= 1e7


def safe_log(x: jax.Array) -> jax.Array:
    """log(x) where x > 0, else -1e30, with a finite gradient everywhere (0 where x <= 0)."""
    ok = x > _TINY
    return jnp.where(ok, jnp.log(jnp.where(ok, x, 1.0)), _NEG)


@pytree_dataclass
class DecisionWeights:
    """The smooth weights of one episode's decision (a batch has a leading axis E).

    Attributes:
        view: f32[V] weight of each view for a look (sums to 1).
        move: f32[] weight of moving rather than looking, in [0, 1].
        position: f32[P] weight of each position for a move (sums to 1; 0 where none is
            reachable).
    """

    view: jax.Array
    move: jax.Array
    position: jax.Array


@dataclasses.dataclass(frozen=True)
class RelaxedGreedy:
    """Greedy with smooth decision weights at temperature ``temperature`` (> 0), relaxed as
    ``mode``: "straight_through" (the forward pass is the hard search, bit for bit; gradients
    flow as if the weights were used), "soft" (the search follows the weights' mixture; its
    hard bookkeeping follows their argmax) or "score_function" (the relaxed searches sample
    each decision from the weights, :meth:`sample`, and the gradient of the expected objective
    over those samples is estimated by the score function).  See :mod:`jaxsearch.sim.relaxed`.

    ``edge_sharpness`` s relaxes the detection function's frustum and range edges too (in the
    truth and in the view tables the relaxed searches build): 0 (default) keeps them hard, so a
    tilt or a camera height that moves voxels across a frame's edge has no derivative there;
    s > 0 takes them as sigmoid(s * margin)
    (:func:`jaxsearch.sensor.detection_probability_relaxed`), soft in "soft" mode and
    straight-through otherwise (the forward pass stays the hard search).
    Range [0, 1e4]; for tuning the view geometry (``Params.view``)."""

    temperature: float = 0.1
    mode: str = "straight_through"
    edge_sharpness: float = 0.0
    name = "relaxed-greedy"

    def __post_init__(self) -> None:
        t = self.temperature
        if not (isinstance(t, (int, float)) and 1e-4 <= t <= 1e3):
            raise ConfigError(f"RelaxedGreedy.temperature = {t!r}; allowed 1e-4..1e3")
        if self.mode not in MODES:
            raise ConfigError(f"RelaxedGreedy.mode = {self.mode!r}; allowed {', '.join(MODES)}")
        s = self.edge_sharpness
        if not (isinstance(s, (int, float)) and 0.0 <= s <= 1e4):
            raise ConfigError(f"RelaxedGreedy.edge_sharpness = {s!r}; allowed 0..1e4")

    @property
    def edges(self) -> tuple[str, float] | None:
        """(mode, sharpness) of the relaxed edges, or None for hard ones."""
        if self.edge_sharpness == 0:
            return None
        return ("soft" if self.mode == "soft" else "straight_through", float(self.edge_sharpness))

    def decide(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
    ) -> Action:
        """Greedy's action (:meth:`jaxsearch.policies.greedy.Greedy.decide`)."""
        return Greedy().decide(state, scores, world, config, params)

    def weights(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
    ) -> DecisionWeights:
        """The :class:`DecisionWeights` of one episode (unbatched ``state`` and ``scores``)."""
        t = self.temperature
        cost = planner.look_costs(state.pan, state.tilt, config, params)
        utility = planner.view_utilities(scores.detect, cost)
        view = jax.nn.softmax(safe_log(utility) / t)
        where = planner.move_scores(scores.union, travel_row(state, world), state.position, params)
        reachable = jnp.isfinite(where)
        anywhere = jnp.any(reachable)
        logits = jnp.where(reachable, safe_log(where) / t, -jnp.inf)
        position = jax.nn.softmax(jnp.where(anywhere, logits, 0.0))  # no NaN where none is
        position = jnp.where(anywhere, position, 0.0)
        gate = jax.nn.sigmoid((safe_log(params.theta_move) - safe_log(jnp.max(scores.cover))) / t)
        can = ~state.just_moved & anywhere
        return DecisionWeights(view=view, move=jnp.where(can, gate, 0.0), position=position)

    def sample(
        self, key: jax.Array, weights: DecisionWeights, action: Action
    ) -> tuple[Action, jax.Array]:
        """(action, log-probability f32[]): a decision of one episode drawn from its weights:
        move with probability ``weights.move``, to a position drawn from ``weights.position``;
        else look with a view drawn from ``weights.view``.  ``action`` (the hard one) gives
        the position where none is reachable."""
        k_move, k_view, k_pos = jax.random.split(key, 3)
        move = jax.random.uniform(k_move) < weights.move
        view = jax.random.categorical(k_view, safe_log(weights.view)).astype(jnp.int32)
        anywhere = jnp.any(weights.position > 0)
        drawn = jax.random.categorical(k_pos, safe_log(weights.position)).astype(jnp.int32)
        position = jnp.where(anywhere, drawn, action.position)
        tiny = 1e-30
        gate = jnp.where(move, weights.move, 1.0 - weights.move)
        choice = jnp.where(move, weights.position[position], weights.view[view])
        log_prob = jnp.log(jnp.maximum(gate, tiny)) + jnp.log(jnp.maximum(choice, tiny))
        return Action(move=move, position=position, view=view), log_prob
