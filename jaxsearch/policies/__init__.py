"""Policies: where to look or move next, as a pure, jit/vmap-able object with ``decide``.

A policy is a frozen (hashable) dataclass with a ``name`` and a method

    decide(state, scores, world, config, params) -> jaxsearch.sim.Action

for one episode (the search loop vmaps it): ``state`` is the episode's
:class:`~jaxsearch.sim.EpisodeState`, ``scores`` its :class:`~jaxsearch.planner.Scores` at the
current position (P_Psi(f) and the cover of every view, the union mass of every position).  The
loop then observes the chosen look and applies the action (:func:`jaxsearch.sim.apply`), the same
for every policy.  Pass a policy to :func:`jaxsearch.sim.run_episodes` (``policy=``) or
``jaxsearch run --policy NAME``.

A policy may also have ``decide_batch(states, scores, world, config, params, tables, options)``
for a whole batch (leading axis E), taking the same decisions as ``decide`` vmapped but
grouping its work across episodes (:class:`Lookahead`: the episodes that share a position
search against its table once); the loops call it through :func:`decide_batch`.

A relaxed policy (:class:`RelaxedGreedy`) also has ``weights(state, scores, world, config,
params) -> DecisionWeights``, the smooth stand-ins of its decisions that the relaxed searches
differentiate through (:mod:`jaxsearch.sim.relaxed`).
"""

from __future__ import annotations

from typing import Protocol

import jax

from jaxsearch.config import ConfigError, Params, StaticConfig
from jaxsearch.planner import Scores
from jaxsearch.policies.baselines import GreedyCost, Random, Sweep
from jaxsearch.policies.frontier import Frontier
from jaxsearch.policies.greedy import Greedy
from jaxsearch.policies.lookahead import Lookahead
from jaxsearch.policies.relaxed import DecisionWeights, RelaxedGreedy
from jaxsearch.types import Action, EpisodeState
from jaxsearch.world import World

__all__ = [
    "GREEDY",
    "POLICIES",
    "RELAXED",
    "DecisionWeights",
    "Frontier",
    "Greedy",
    "GreedyCost",
    "Lookahead",
    "Policy",
    "Random",
    "RelaxedGreedy",
    "Sweep",
    "by_name",
    "decide",
    "decide_batch",
]


class Policy(Protocol):
    """What the search loop needs of a policy (see the module docstring)."""

    name: str

    def decide(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
    ) -> Action: ...


GREEDY = Greedy()
"""The paper's policy and the default everywhere."""

RELAXED = RelaxedGreedy()
"""Greedy relaxed for gradients (straight-through, temperature 0.1): the relaxed searches'
default (:mod:`jaxsearch.sim.relaxed`); in the hard loop it decides exactly as GREEDY."""

POLICIES: dict[str, Policy] = {
    p.name: p
    for p in (
        GREEDY,
        GreedyCost(),
        Random(),
        Sweep(),
        Lookahead(),
        Lookahead(moves=True),
        Frontier(),
    )  # fmt: skip
}
"""Every policy ``jaxsearch run --policy NAME`` can name, by name."""


def by_name(name: str) -> Policy:
    """The policy called ``name`` (ConfigError listing the names otherwise)."""
    if name not in POLICIES:
        raise ConfigError(f"policy = {name!r}; allowed {', '.join(repr(n) for n in POLICIES)}")
    return POLICIES[name]


def decide(policy: Policy, state, scores, world, config, params, tables, draws=None) -> Action:
    """``policy.decide`` for one episode, with the view tables for a policy that reads them
    (``needs_tables``, e.g. :class:`Lookahead`) and the episode's draws for one that draws its
    decisions (``needs_draws``, :class:`Random`): what every loop calls."""
    extra = {}
    if getattr(policy, "needs_tables", False):
        extra["tables"] = tables
    if getattr(policy, "needs_draws", False):
        extra["draws"] = draws
    return policy.decide(state, scores, world, config, params, **extra)


def decide_batch(
    policy: Policy, states, scores, world, config, params, tables, draws, options
) -> Action:
    """The actions of a batch (leading axis E on ``states``, ``scores`` and ``draws``): the
    policy's ``decide_batch`` where it has one, else :func:`decide` vmapped over the episodes."""
    if hasattr(policy, "decide_batch"):
        return policy.decide_batch(states, scores, world, config, params, tables, options)
    one = lambda st, sc, d: decide(policy, st, sc, world, config, params, tables, d)  # noqa: E731
    return jax.vmap(one)(states, scores, draws)
