"""The search loop on device: score, decide, observe, apply, for a whole batch at once.

One iteration (:func:`iteration`) scores every unfinished episode at its position
(:mod:`jaxsearch.sim.scoring`), lets the policy decide for each (``policy.decide`` vmapped, or
its ``decide_batch``), observes the chosen looks and applies every action
(:func:`jaxsearch.sim.step.apply`).  :func:`run_batch` repeats it in a ``lax.while_loop`` until
every episode is done; finished episodes are masked.  :func:`jaxsearch.sim.stream.run_stream`
refills finished slots instead.

An observer is a hashable callable ``observe(draws, look, params) -> Observation`` for one
episode (vmapped by the loop); None is the abstract truth
(:func:`jaxsearch.sim.truth.abstract_observation`).  Rendered mode's observer renders the look's
frame and runs the recognizer (``jaxsearch.rendered.RenderedSearch.observe``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch import boundaries, planner
from jaxsearch.config import ExecOptions, Params, StaticConfig, view_angles
from jaxsearch.policies import Policy, decide_batch
from jaxsearch.sim.scoring import (
    apply_pending,
    defers_update,
    loop_inputs,
    miss_normalizers,
    score_states,
    score_states_after_misses,
)
from jaxsearch.sim.step import apply, look_of, reset_from_draws
from jaxsearch.sim.truth import abstract_observation
from jaxsearch.types import Draws, EpisodeState, Look, replace
from jaxsearch.world import World

__all__ = ["bcast", "iteration", "observe_served", "run_batch"]


def bcast(mask: jax.Array, like: jax.Array) -> jax.Array:
    """bool[E] reshaped to broadcast against an array with leading axis E."""
    return mask.reshape(mask.shape + (1,) * (like.ndim - 1))


def _observer(world: World, config: StaticConfig, observe):
    """``observe``, or the abstract truth for None."""
    if observe is not None:
        return observe
    return lambda d, look, prm: abstract_observation(world, config, prm, d, look)


def iteration(
    world: World,
    tables: planner.Tables,
    config: StaticConfig,
    params: Params,
    options: ExecOptions,
    policy: Policy,
    observe=None,
):
    """One loop iteration of a batch, ``(state, draws) -> state`` (leading axis E on both).

    With an observer and ``options.frames_per_iteration`` (K) set, at most K of the episodes
    that look this iteration are observed (lowest index first), ``options.frames_per_batch``
    (c) at a time in ceil(served / c) trips, and advanced; the other lookers wait, unchanged,
    for a later iteration (their decision is a pure function of their state, so it will be the
    same).  Results are identical for every K and c, given the same observations.  When the
    loop defers its updates (:func:`jaxsearch.sim.scoring.defers_update`), the scoring pass
    first applies the previous iteration's misses, and each look records its own for the next.
    """
    defer = defers_update(options, observe)
    look_fn = _observer(world, config, observe)
    scan = jax.vmap(lambda st, a: boundaries.with_scan(st, a, world, config))

    def decide(s: EpisodeState, sc: planner.Scores, draws: Draws):
        return scan(s, decide_batch(policy, s, sc, world, config, params, tables, draws, options))

    advance = jax.vmap(
        lambda st, a, ob, n: apply(st, a, ob, world, tables, config, params, n, defer)
    )

    def iterate(s: EpisodeState, draws: Draws) -> EpisodeState:
        if defer:
            sc, s = score_states_after_misses(tables, s, options)
        else:
            sc = score_states(tables, s, options)
        action = decide(s, sc, draws)
        unknown = config.boundaries == "unknown"  # its looks sum their own normalizers
        norm = None if unknown else miss_normalizers(tables, s, sc, action.view)
        if options.frames_per_iteration is None or observe is None:
            looks = jax.vmap(lambda st, a: look_of(st, a, config, params))(s, action)
            obs = jax.vmap(look_fn, in_axes=(0, 0, None))(draws, looks, params)
            return advance(s, action, obs, norm)
        looking = ~s.done & ~action.move
        obs, served = observe_served(s, action, draws, looking, look_fn, config, params, options)
        new = advance(s, action, obs, norm)
        wait = looking & ~served
        return jax.tree.map(lambda old, nw: jnp.where(bcast(wait, old), old, nw), s, new)

    return iterate


def run_batch(
    draws: Draws,
    world: World,
    tables: planner.Tables,
    config: StaticConfig,
    params: Params,
    options: ExecOptions,
    policy: Policy,
    prior: tuple[jax.Array, jax.Array] | None = None,
    live: jax.Array | None = None,
    observe=None,
) -> EpisodeState:
    """Run a batch of episodes (leading axis E on every ``draws`` field) to the end, on device.

    ``prior`` optionally gives per-episode priors (p: f32[E, A], p_out: f32[E]); ``live``
    (bool[E]) marks padding episodes as already finished; ``observe`` as in :func:`iteration`.
    A loop that defers its updates applies the last misses after it ends, so the returned
    beliefs are those of the update at once.
    """
    memory = observe is not None  # an observer with frames gives saliency
    reset = jax.vmap(lambda d, pr: reset_from_draws(d, world, config, params, pr, memory))
    state = reset(draws, prior)
    if live is not None:
        state = replace(state, done=state.done | ~live)
    num_a = state.p.shape[-1]
    tables, state = loop_inputs(tables, state, options)
    iterate = iteration(world, tables, config, params, options, policy, observe)
    final = jax.lax.while_loop(lambda s: jnp.any(~s.done), lambda s: iterate(s, draws), state)
    if defers_update(options, observe):  # the last misses
        final = apply_pending(tables, final)
    return replace(final, p=final.p[:, :num_a], seen=final.seen[:, :num_a])


def observe_served(s, action, draws, looking, look_fn, config, params, options):
    """(observations, served bool[E]): the observations (:class:`Observation` with a leading
    axis E; saliency f32[E, A] and on_target bool[E] where the observer gives them) of the
    first ``options.frames_per_iteration`` lookers (``looking``, bool[E]), made
    ``options.frames_per_batch`` at a time in a loop over the chunks that hold one.  Episodes
    not served get found False (and are held back by the caller)."""
    num_e = s.p.shape[0]
    k = min(options.frames_per_iteration, num_e)
    c = min(options.frames_per_batch or k, k)
    served = looking & (jnp.cumsum(looking) <= k)
    num_chunks = -(-k // c)
    slots = jnp.nonzero(served, size=num_chunks * c, fill_value=0)[0]
    valid = jnp.arange(num_chunks * c) < jnp.sum(served)
    angles = view_angles(config, params)

    @jax.jit  # traced once: the probe below and the loop's body share the trace
    def observe_at(idx):
        view = action.view[idx]
        look = Look(s.position[idx], angles[view, 0], angles[view, 1], s.actions[idx])
        sub = jax.tree.map(lambda x: x[idx], draws)
        return jax.vmap(look_fn, in_axes=(0, 0, None))(sub, look, params)

    probe = jax.eval_shape(observe_at, slots[:c])  # its saliency is over the A voxels

    def empty(x):
        """Zeros for every episode, bools as int32: the fields are accumulated with a max
        (scatter has none for bools), and all are >= 0, so a served value wins over the
        padding's zeros."""
        return jnp.zeros((num_e, *x.shape[1:]), jnp.int32 if x.dtype == bool else x.dtype)

    def observe_chunk(j, acc):
        """Observe the j-th c served episodes; padding repeats episode 0 and is dropped."""
        idx = jax.lax.dynamic_slice_in_dim(slots, j * c, c)
        ok = jax.lax.dynamic_slice_in_dim(valid, j * c, c)

        def put(total, got):
            mask = ok.reshape(ok.shape + (1,) * (got.ndim - 1))
            return total.at[idx].max(jnp.where(mask, got, 0).astype(total.dtype))

        return jax.tree.map(put, acc, observe_at(idx))

    todo = -(-jnp.sum(served) // c)  # the chunks that hold a served episode
    acc = jax.lax.fori_loop(0, todo, observe_chunk, jax.tree.map(empty, probe))
    return jax.tree.map(lambda t, x: t.astype(x.dtype), acc, probe), served
