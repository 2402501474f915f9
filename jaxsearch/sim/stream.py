"""Streaming: N episodes through S concurrent slots, each slot refilled as its episode ends."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch import planner
from jaxsearch.config import ExecOptions, Params, StaticConfig
from jaxsearch.policies import Policy
from jaxsearch.sim.loop import bcast, iteration
from jaxsearch.sim.scoring import loop_state, loop_tables
from jaxsearch.sim.step import reset_from_draws
from jaxsearch.types import Draws, EpisodeState, replace
from jaxsearch.world import World

__all__ = ["refill_rows", "run_stream"]


def _on_cpu() -> bool:
    return jax.default_backend() == "cpu"


def run_stream(
    draws: Draws,
    world: World,
    tables: planner.Tables,
    config: StaticConfig,
    params: Params,
    options: ExecOptions,
    policy: Policy,
    observe=None,
) -> EpisodeState:
    """Run N episodes (leading axis N on every ``draws`` field) through ``options.slots`` (S)
    concurrent slots, refilling each slot with the next episode as soon as its episode ends.

    The same as :func:`jaxsearch.sim.loop.run_batch` on all N at once, episode by episode (each
    episode's decisions are a pure function of its draws), but the loop keeps S episodes busy
    until the last S: a fixed batch runs until its longest episode ends, with finished slots
    idle.  Memory is that of S episodes plus the N final states (without beliefs).

    Ended episodes are collected, and their slots refilled, under a ``lax.cond`` on whether any
    ended when ``options.collect_when_ended`` (default: on the CPU, and with unknown
    boundaries, whose reset maps a grid per slot), else in every iteration (on a GPU the cond's
    predicate is a device-to-host copy per iteration).  Both give the same results.

    Returns:
        The final EpisodeState of each episode, leading axis N, in the order of ``draws``,
        without the beliefs (``p`` is f32[N, 0]: N final beliefs need not fit in memory).
    """
    num = draws.start_position.shape[0]
    s_num = min(options.slots, num)
    when_ended = options.collect_when_ended
    # an unknown-boundary reset maps and floods a grid per slot: only when some episode ended
    heavy_reset = config.boundaries == "unknown"
    collect_under_cond = (_on_cpu() or heavy_reset) if when_ended is None else when_ended
    memory = observe is not None  # an observer with frames gives saliency
    reset = jax.vmap(
        lambda d: loop_state(reset_from_draws(d, world, config, params, None, memory), options)
    )
    tables = loop_tables(tables, world.num_admissible, options)
    iterate = iteration(world, tables, config, params, options, policy, observe)
    take = lambda tree, idx: jax.tree.map(lambda x: x[idx], tree)  # noqa: E731
    src = jnp.arange(s_num, dtype=jnp.int32)
    slot_draws = take(draws, src)
    state = reset(slot_draws)
    rows = ("p", "seen", "known_map", "region")  # per-voxel rows: not kept in the results
    kept = lambda st: replace(st, **{k: getattr(st, k)[:, :0] for k in rows})  # noqa: E731
    final = jax.tree.map(lambda x: jnp.zeros((num + 1,) + x.shape[1:], x.dtype), kept(state))
    # with known boundaries every episode starts from the same uniform prior; with unknown ones
    # each from its own start position's map
    own_rows = config.boundaries == "unknown"
    prior_row = state.p[0]

    def body(carry):
        s, d, src, nxt, final = carry
        s = iterate(s, d)
        ended = s.done & (src < num)

        def collect(args):
            s, d, src, nxt, final = args
            final = jax.tree.map(
                lambda f, x: f.at[jnp.where(ended, src, num)].set(x), final, kept(s)
            )
            new_src = jnp.where(ended, nxt + jnp.cumsum(ended) - 1, src)
            new_src = jnp.where(ended & (new_src >= num), num, new_src)
            nxt = nxt + jnp.sum(ended, dtype=jnp.int32)
            refill = ended & (new_src < num)
            fresh_d = take(draws, jnp.minimum(new_src, num - 1))
            full = reset(fresh_d)
            fresh = kept(full)  # the rows apart: only refilled rows are written
            pick = lambda new, old: jnp.where(bcast(refill, old), new, old)  # noqa: E731
            starts = {
                "p": full.p if own_rows else prior_row,
                "seen": jnp.zeros_like(s.seen[0]),
                "known_map": full.known_map,
                "region": full.region,
            }
            written = {k: refill_rows(getattr(s, k), refill, starts[k], options.refill_rows)
                       for k in rows}  # fmt: skip
            return (
                replace(jax.tree.map(pick, fresh, kept(s)), **written),
                jax.tree.map(pick, fresh_d, d),
                new_src,
                nxt,
                final,
            )

        args = (s, d, src, nxt, final)
        if not collect_under_cond:  # a collect with nothing ended changes nothing
            return collect(args)
        return jax.lax.cond(jnp.any(ended), collect, lambda a: a, args)

    carry = (state, slot_draws, src, jnp.int32(s_num), final)
    out = jax.lax.while_loop(lambda c: jnp.any(c[2] < num), body, carry)
    return jax.tree.map(lambda x: x[:num], out[4])


def refill_rows(
    p: jax.Array, refill: jax.Array, row: jax.Array, rows_at_once: int | None = None
) -> jax.Array:
    """``p`` (f32[S, A]) with ``row`` written into the rows where ``refill`` (bool[S]):
    ``row`` f32[A] the same for each, or f32[S, A] each slot's own.  A row of length 0 (a
    state field that this run does not use) is returned as it is.

    The refilled rows are written ``rows_at_once`` at a time, in as many scatters as they need,
    so that the cost is that of the refilled rows; 0 selects over all S rows instead.  None
    (``ExecOptions.refill_rows``' default) is 0 on the CPU, where XLA fuses the select and its
    scatter pays for the dropped rows, and 256 elsewhere, where the select would read and write
    every belief whenever any episode ended."""
    if p.shape[-1] == 0:
        return p
    if rows_at_once is None:
        rows_at_once = 0 if _on_cpu() else 256
    per_slot = row.ndim == p.ndim
    if rows_at_once == 0:
        return jnp.where(refill[:, None], row if per_slot else row[None], p)
    num_s = p.shape[0]
    chunk = max(1, min(rows_at_once, num_s))
    padded = -(-num_s // chunk) * chunk
    idx = jnp.nonzero(refill, size=padded, fill_value=num_s)[0].astype(jnp.int32)

    def scatter(j, q):
        rows = jax.lax.dynamic_slice_in_dim(idx, j * chunk, chunk)
        if per_slot:
            block = row[jnp.minimum(rows, num_s - 1)]
        else:
            block = jnp.broadcast_to(row, (chunk,) + row.shape)
        return q.at[rows].set(block, mode="drop")  # num_s (no row) is dropped

    todo = -(-jnp.sum(refill, dtype=jnp.int32) // chunk)
    return jax.lax.fori_loop(0, todo, scatter, p)
