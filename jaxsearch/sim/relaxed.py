"""Relaxed searches: the expected outcome of abstract episodes, differentiable through decisions.

:mod:`jaxsearch.sim.expected` gives the exact outcome distribution of a search whose looks are
fixed; its gradient sees only the truth's parameters.  Here the decisions themselves carry
gradients.  The search in which every look misses runs as a fixed-length ``lax.scan`` of
2 x ``max_actions`` iterations (a move is always followed by a look, so that is enough; once
every episode of the batch is done the rest are skipped), each under ``jax.checkpoint``, so
that reverse mode stores one state per iteration and recomputes the rest.  Each iteration
takes the policy's hard action (``decide``) and its smooth :class:`DecisionWeights`
(``weights``, e.g. :class:`jaxsearch.policies.RelaxedGreedy`), and mixes, over the options,
the quantities that a decision selects:

* a look: the model's b (the belief's eq. (2)) and eq. (2)'s normalizer, the look's time t(f)
  and the truth's detection probability, over the views;
* a move: the travel distance (and so its time), over the positions;
* move or look: the belief, the time, the distance and whether the iteration looks at all.

What stays discrete is what indexes tables: the position the robot stands at (its view
tables, the next looks' truth), the camera's pan and tilt (the next slew), the logs and the
look count; they follow the hard actions.  So a move's choice of position has a gradient
through its travel only, not through the looks it leads to; and a view's through its own look,
the belief it leaves and the decisions that belief leads to, not through the slew it sets up.

Two relaxations (``policy.mode``):

* "straight_through": each mixture is ``hard + sum_o (w_o - stop_gradient(w_o)) x_o``; the
  added term is exactly zero, so the forward pass is the hard simulator's all-miss search bit
  for bit (states, decisions, costs; tested), and the gradient is that of the weighted mixture.
* "soft": each mixture is ``sum_o w_o x_o``: the search's belief, costs and detection
  probabilities are the mixture's (a smooth function of the parameters at any temperature),
  its bookkeeping the argmax of its weights.  As the temperature falls it tends to the hard
  search.

The outcome is an :class:`~jaxsearch.sim.expected.ExpectedOutcome`: the look k of it has the
detection probability q_k = (1 - g_k) b_k of its iteration (g the move weight; iterations that
move with weight g < 1 add their look share to the look that follows), and the survival curve,
P(found), expected time and distance follow as there.  Memory: reverse mode keeps one
:class:`~jaxsearch.types.EpisodeState` per iteration, about 2 x max_actions x 4 A bytes per
episode for A admissible voxels.  Known boundaries and dense view tables only.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxsearch import belief, planner, sensor
from jaxsearch.boundaries import travel_row
from jaxsearch.config import (
    DEFAULT_OPTIONS,
    ConfigError,
    ExecOptions,
    Params,
    StaticConfig,
    view_angles,
)
from jaxsearch.policies import RELAXED
from jaxsearch.policies import decide as decide_one
from jaxsearch.policies.relaxed import DecisionWeights, RelaxedGreedy
from jaxsearch.sim.draws import draw_ids
from jaxsearch.sim.expected import MISS_U, ExpectedOutcome, outcome_of_looks
from jaxsearch.sim.run import abstract_inputs, map_in_chunks
from jaxsearch.sim.scoring import miss_normalizers, score_states
from jaxsearch.sim.step import apply, reset_from_draws
from jaxsearch.sim.truth import true_detection
from jaxsearch.types import Action, Draws, EpisodeState, Observation, replace
from jaxsearch.viewtables import ViewTables, build_view_tables
from jaxsearch.world import World

__all__ = [
    "check_relaxed",
    "mixed_b",
    "mixture",
    "relaxed_outcomes",
    "relaxed_search",
    "relaxed_step",
    "relaxed_traced",
    "relaxed_with_tables",
]

_HI = jax.lax.Precision.HIGHEST


def mixture(mode: str, hard: jax.Array, values: jax.Array, weights: jax.Array) -> jax.Array:
    """The relaxed value of a decision: ``values`` (f32[O, ...], one row per option, finite)
    mixed by ``weights`` (f32[O]).  "straight_through": ``hard`` (the chosen option's row) plus
    a term that is zero in value and carries the weights' gradient; "soft": the weighted sum."""
    if mode == "soft":
        return jnp.tensordot(weights, values, axes=1, precision=_HI)
    if mode == "score_function":  # the sampled decision itself
        return hard
    delta = weights - jax.lax.stop_gradient(weights)  # exactly 0.0
    return hard + jnp.tensordot(delta, values, axes=1, precision=_HI)


def relaxed_step(
    state: EpisodeState,
    action: Action,
    weights: DecisionWeights,
    scores: planner.Scores,
    norm: jax.Array,
    b: jax.Array,
    draws: Draws,
    world: World,
    tables: ViewTables,
    config: StaticConfig,
    params: Params,
    mode: str,
    edges: tuple[str, float] | None = None,
) -> tuple[EpisodeState, jax.Array]:
    """(state after, q) of one episode's iteration of the all-miss search: the hard step
    (:func:`jaxsearch.sim.apply` of ``action`` with a miss) with its belief (p, p_out), time
    and distance replaced by their relaxed values, and q f32[] the relaxed probability that
    this iteration's look finds the target (0 for a finished episode).  ``norm`` is the hard
    look's eq. (2) normalizer, as the loop computes it; ``b`` f32[A] the look's relaxed model
    b (:func:`mixed_b`); ``edges`` relaxes the truth's frustum and range edges
    (``RelaxedGreedy.edges``)."""
    hard = apply(
        state, action, Observation(found=jnp.bool_(False)), world, tables, config, params, norm
    )
    view, here = action.view, state.position
    if mode == "soft":
        norm = belief.miss_normalizer(state.p, state.p_out, b)
    else:
        norms = state.p_out + scores.mass - scores.detect  # every view's, as miss_normalizers
        norm = mixture(mode, norm, norms, weights.view)
    p_look, p_out_look = belief.bayes_update(state.p, state.p_out, b, norm)
    costs = planner.look_costs(state.pan, state.tilt, config, params)
    cost = mixture(mode, costs[view], costs, weights.view)
    travel = travel_row(state, world)
    travel = jnp.where(jnp.isfinite(travel), travel, 0.0)
    dist = mixture(mode, travel[action.position], travel, weights.position)
    angles = view_angles(config, params)
    truth = lambda pan, tilt: true_detection(  # noqa: E731
        world, config, params, here, pan, tilt, draws.target_index, draws.target_yaw, edges
    )
    b_true = mixture(mode, truth(*angles[view]), truth(angles[:, 0], angles[:, 1]), weights.view)
    if mode == "soft":
        g = weights.move
    elif mode == "score_function":
        g = action.move.astype(jnp.float32)
    else:
        g = action.move.astype(jnp.float32) + (weights.move - jax.lax.stop_gradient(weights.move))
    stay = 1.0 - g
    relaxed = replace(
        hard,
        p=g * state.p + stay * p_look,
        p_out=g * state.p_out + stay * p_out_look,
        time_s=g * (state.time_s + sensor.travel_time(dist, params)) + stay * (state.time_s + cost),
        distance_m=g * (state.distance_m + dist) + stay * state.distance_m,
    )
    keep = lambda old, new: jnp.where(state.done, old, new)  # noqa: E731
    new = replace(
        hard,
        p=keep(state.p, relaxed.p),
        p_out=keep(state.p_out, relaxed.p_out),
        time_s=keep(state.time_s, relaxed.time_s),
        distance_m=keep(state.distance_m, relaxed.distance_m),
    )
    return new, jnp.where(state.done, 0.0, stay * b_true)


def mixed_b(
    tables: ViewTables,
    state: EpisodeState,
    action: Action,
    weights: DecisionWeights,
    options: ExecOptions,
    mode: str,
) -> jax.Array:
    """The relaxed model b of each episode's look, f32[E, A] (a batch): the views' b at each
    position mixed by the view weights (:func:`mixture`), the products by tiles of episodes
    that share a position (:func:`jaxsearch.planner.mix_views`)."""
    active = ~state.done
    w = weights.view
    if mode == "soft":
        return planner.mix_views(tables, state.position, w, active, options)
    hard = jax.vmap(tables.b)(state.position, action.view)
    if mode == "score_function":
        return hard
    delta = w - jax.lax.stop_gradient(w)  # exactly 0.0
    return hard + planner.mix_views(tables, state.position, delta, active, options)


def relaxed_search(
    draws: Draws,
    world: World,
    tables: ViewTables,
    config: StaticConfig,
    params: Params,
    options: ExecOptions,
    policy: RelaxedGreedy,
    actions: Action | None = None,
    sample_keys: jax.Array | None = None,
) -> tuple[EpisodeState, jax.Array, jax.Array, jax.Array, Action, jax.Array]:
    """The relaxed all-miss searches of a batch (``draws`` with a leading axis E):
    (final state, look_b, time_s, distance_m, taken), look_b, time_s and distance_m f32[E, K]:
    each look's relaxed detection probability, and the time (s) and distance (m) when it ends
    (NaN past the last look); ``taken`` the hard action of every iteration (an Action with
    leading axes [2 K, E]; meaningless where the episode was done).

    ``actions`` (optional, as ``taken``) replays given hard actions instead of the policy's
    (its weights still come from the states): the relaxed search along fixed decisions, a
    function that is smooth in the parameters (its gradient at the parameters that chose the
    decisions is the relaxed search's own: an argmax has no derivative).

    With ``policy.mode`` "score_function" each decision is drawn from the weights
    (``policy.sample``) with the episodes' ``sample_keys`` (one key per episode, folded with
    the iteration), and the sixth value, f32[E], is the log-probability of the drawn
    decisions (0 in the other modes)."""
    k_max = config.max_actions
    draws = replace(draws, detect_u=jnp.full_like(draws.detect_u, MISS_U))
    state = jax.vmap(lambda d: reset_from_draws(d, world, config, params))(draws)
    e = state.actions.shape[0]
    rows = jnp.arange(e)
    decide = jax.vmap(
        lambda st, sc, d: decide_one(policy, st, sc, world, config, params, tables, d)
    )
    weigh = jax.vmap(lambda st, sc: policy.weights(st, sc, world, config, params))
    step = jax.vmap(
        lambda st, a, w, sc, n, b, d: relaxed_step(
            st, a, w, sc, n, b, d, world, tables, config, params, policy.mode, policy.edges
        )
    )

    sampling = policy.mode == "score_function"
    if sampling and sample_keys is None and actions is None:
        raise ValueError("relaxed_search: the score_function mode samples: give sample_keys")
    draw = jax.vmap(lambda k, w, a: policy.sample(k, w, a))

    def iterate(carry, forced):
        s, look_b, times, dists, log_prob, i = carry
        scores = score_states(tables, s, options)
        action = decide(s, scores, draws) if forced is None else forced
        weights = weigh(s, scores)
        if sampling and forced is None:
            keys = jax.vmap(lambda k: jax.random.fold_in(k, i))(sample_keys)
            action, lp = draw(keys, weights, action)
            log_prob = log_prob + jnp.where(s.done, 0.0, lp)
        norm = miss_normalizers(tables, s, scores, action.view)
        b = mixed_b(tables, s, action, weights, options, policy.mode)
        new, q = step(s, action, weights, scores, norm, b, draws)
        k = jnp.minimum(s.actions, k_max - 1)
        a = look_b[rows, k]
        looked = new.actions > s.actions
        look_b = look_b.at[rows, k].set(a + q - a * q)  # 1 - (1 - a)(1 - q), exact for a = 0
        times = times.at[rows, k].set(jnp.where(looked, new.time_s, times[rows, k]))
        dists = dists.at[rows, k].set(jnp.where(looked, new.distance_m, dists[rows, k]))
        return (new, look_b, times, dists, log_prob, i + 1), action

    idle = Action(
        move=jnp.zeros((e,), bool), position=jnp.zeros((e,), jnp.int32),
        view=jnp.zeros((e,), jnp.int32),
    )  # fmt: skip

    @jax.checkpoint
    def body(carry, forced):
        busy = jnp.any(~carry[0].done)
        return jax.lax.cond(busy, iterate, lambda c, _: (c, idle), carry, forced)

    nan = jnp.full((e, k_max), jnp.nan, jnp.float32)
    zero = jnp.zeros((e,), jnp.float32)
    start = (state, jnp.zeros((e, k_max), jnp.float32), nan, nan, zero, jnp.int32(0))
    (final, look_b, times, dists, log_prob, _), taken = jax.lax.scan(
        body, start, actions, length=2 * k_max
    )
    return final, look_b, times, dists, taken, log_prob


def _relaxed_batch(draws, episodes, world, tables, config, params, options, policy, sample_key):
    keys = None
    if policy.mode == "score_function":
        keys = jax.vmap(lambda i: jax.random.fold_in(sample_key, i))(episodes)
    final, look_b, times, dists, _, log_prob = relaxed_search(
        draws, world, tables, config, params, options, policy, sample_keys=keys
    )
    return jax.vmap(outcome_of_looks)(episodes, look_b, times, dists, final.actions, log_prob)


@functools.partial(jax.jit, static_argnames=("config", "options", "policy"))
def relaxed_with_tables(
    key: jax.Array,
    world: World,
    tables: ViewTables,
    params: Params,
    episodes: jax.Array,
    config: StaticConfig,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: RelaxedGreedy = RELAXED,
    candidates=None,
    sample_key: jax.Array | None = None,
) -> ExpectedOutcome:
    """The relaxed expected outcomes of the episodes numbered ``episodes`` (i32[N]) of the run
    with base key ``key`` (the placements of :func:`jaxsearch.sim.run_with_tables`), given
    dense view tables (no gradient flows into them), ``options.slots`` episodes at a time.
    ``sample_key``: the score_function mode's decisions (episode i's from
    ``fold_in(sample_key, i)``; default ``fold_in(key, 2**31 - 1)``)."""
    if sample_key is None:
        sample_key = jax.random.fold_in(key, 2**31 - 1)

    def one_chunk(ids):
        draws = draw_ids(key, world, config, params, ids, candidates)
        return _relaxed_batch(
            draws, ids, world, tables, config, params, options, policy, sample_key
        )

    return map_in_chunks(one_chunk, episodes, options.slots)


@functools.partial(jax.jit, static_argnames=("config", "options", "policy"))
def relaxed_traced(
    key: jax.Array,
    world: World,
    params: Params,
    episodes: jax.Array,
    config: StaticConfig,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: RelaxedGreedy = RELAXED,
    candidates=None,
    sample_key: jax.Array | None = None,
) -> ExpectedOutcome:
    """:func:`relaxed_with_tables` with the dense view tables built inside the traced function
    from ``params.model``, so that gradients reach the model's detection profile too."""
    tables = build_view_tables(world, config, params.model, params.view, policy.edges)
    return relaxed_with_tables(
        key, world, tables, params, episodes, config, options, policy, candidates, sample_key
    )


def check_relaxed(config: StaticConfig, options: ExecOptions, policy) -> None:
    """ConfigError unless a relaxed search can run: known boundaries, dense view tables, XLA
    scoring, and a policy with smooth ``weights``."""
    if config.boundaries != "known":
        raise ConfigError(
            f"StaticConfig.boundaries = {config.boundaries!r}: relaxed searches need known "
            "boundaries; allowed 'known'"
        )
    if options.view_layout == "sparse":
        raise ConfigError(
            "ExecOptions.view_layout = 'sparse': relaxed searches mix the views' dense b; "
            "allowed 'dense', 'auto'"
        )
    if options.score_kernel != "xla":
        raise ConfigError(
            f"ExecOptions.score_kernel = {options.score_kernel!r}: relaxed searches score in "
            "XLA; allowed 'xla'"
        )
    if not callable(getattr(policy, "weights", None)):
        raise ConfigError(
            f"policy {type(policy).__name__} has no weights method: relaxed searches need a "
            "relaxed policy (jaxsearch.policies.RelaxedGreedy)"
        )


def relaxed_outcomes(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes: int,
    first_episode: int = 0,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: RelaxedGreedy = RELAXED,
) -> ExpectedOutcome:
    """The relaxed expected outcomes of ``num_episodes`` abstract episodes, the placements of
    :func:`jaxsearch.sim.run_episodes` with the same arguments (leading axis
    ``num_episodes``; see :class:`~jaxsearch.sim.expected.ExpectedOutcome`).  With
    ``policy.mode`` "straight_through" the values are those of
    :func:`jaxsearch.sim.expected_outcomes`; differentiate :func:`relaxed_with_tables` or
    :func:`relaxed_traced` for gradients."""
    check_relaxed(config, options, policy)
    inputs = abstract_inputs(world, config, params, num_episodes, first_episode, options, policy)
    world, params, episodes, tables, sites = inputs
    if not isinstance(tables, ViewTables):
        raise ConfigError(
            "ExecOptions.view_layout = 'auto' chose sparse tables for this world (the dense "
            "ones are too large): relaxed searches need dense view tables"
        )
    return relaxed_with_tables(key, world, tables, params, episodes, config, options, policy, sites)
