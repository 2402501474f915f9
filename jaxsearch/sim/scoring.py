"""The search loop's scoring of a batch: every unfinished episode at its own position, the
normalizers of its looks, and the Pallas kernel's deferred updates and padded rows.

Each decision scores every view and position of every unfinished episode
(:func:`jaxsearch.planner.score_episodes`).  With a Pallas ``ExecOptions.score_kernel`` the
loop defers each miss's eq. (2) to the next iteration's scoring pass, which applies it as it
reads the belief (:func:`score_states_after_misses`), and pads the beliefs to aligned rows.
None of this changes a decision.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch import planner, tile_kernel
from jaxsearch.config import ExecOptions
from jaxsearch.sim.step import widen
from jaxsearch.types import EpisodeState, replace

__all__ = [
    "MIN_MISS_FRACTION",
    "apply_pending",
    "defers_update",
    "loop_inputs",
    "loop_state",
    "loop_tables",
    "loop_width",
    "miss_normalizers",
    "score_states",
    "score_states_after_misses",
]


def score_states(
    tables: planner.Tables, state: EpisodeState, options: ExecOptions
) -> planner.Scores:
    """The scores of every unfinished episode of a batch (leading axis E) at its position
    (:func:`jaxsearch.planner.score_episodes`; for a Pallas kernel, ``tables`` and ``state`` as
    :func:`loop_inputs` gives them)."""
    return planner.score_episodes(tables, state.position, state.p, ~state.done, options)


def defers_update(options: ExecOptions, observe=None) -> bool:
    """Whether the search loop defers each miss's eq. (2) update to the next iteration's scoring
    pass, where the Pallas kernel applies it as it reads the belief
    (:func:`score_states_after_misses`): with a Pallas ``score_kernel`` and the abstract
    observation (``observe`` None; a rendered look's saliency update needs the updated belief
    at once)."""
    return options.score_kernel != "xla" and observe is None


def score_states_after_misses(
    tables: planner.Tables, state: EpisodeState, options: ExecOptions
) -> tuple[planner.Scores, EpisodeState]:
    """(Scores, state): every pending miss of a batch applied to its belief, and the scores of
    the unfinished episodes' beliefs after it, in one kernel pass
    (:func:`jaxsearch.planner.score_episodes_after_misses`); the state has no pending miss.
    A finished episode's last miss is applied too."""
    pending = state.pending_view >= 0
    scores, p = planner.score_episodes_after_misses(
        tables,
        state.position,
        state.p,
        ~state.done | pending,
        state.pending_view,
        state.pending_norm,
        options,
    )
    return scores, replace(state, p=p, pending_view=jnp.full_like(state.pending_view, -1))


def apply_pending(tables: planner.Tables, state: EpisodeState) -> EpisodeState:
    """A batch's state (leading axis E) with every pending miss applied to its belief (in XLA;
    the end of a loop that defers them)."""

    def one(st):
        view = jnp.maximum(st.pending_view, 0)
        p_new, _ = tables.after_miss(st.p, st.p_out, st.position, view, st.pending_norm)
        return jnp.where(st.pending_view >= 0, p_new, st.p)

    cleared = jnp.full_like(state.pending_view, -1)
    return replace(state, p=jax.vmap(one)(state), pending_view=cleared)


def loop_width(num_admissible: int, options: ExecOptions) -> int:
    """Voxels per belief inside the search loop: A, or with a Pallas scoring kernel A rounded up
    to a multiple of ``tile_kernel.VOXEL_MULTIPLE`` (aligned rows; the padding voxels hold no
    probability and are in no table)."""
    if options.score_kernel == "xla":
        return num_admissible
    m = tile_kernel.VOXEL_MULTIPLE
    return -(-num_admissible // m) * m


def loop_tables(
    tables: planner.Tables, num_admissible: int, options: ExecOptions
) -> planner.Tables:
    """The tables the search loop scores with: unchanged with XLA's scoring; with a Pallas
    kernel, padded to :func:`loop_width` voxels."""
    width = loop_width(num_admissible, options)
    return tables if width == num_admissible else planner.pad_voxels(tables, width)


def loop_state(state: EpisodeState, options: ExecOptions) -> EpisodeState:
    """The state the search loop runs on: its beliefs widened to :func:`loop_width` voxels."""
    width = loop_width(state.p.shape[-1], options)
    seen = state.seen if state.seen.shape[-1] == 0 else widen(state.seen, width)
    return replace(state, p=widen(state.p, width), seen=seen)


def loop_inputs(
    tables: planner.Tables, state: EpisodeState, options: ExecOptions
) -> tuple[planner.Tables, EpisodeState]:
    """(:func:`loop_tables`, :func:`loop_state`): the loop's results are the same either way;
    the loops return the beliefs cut back to A."""
    return loop_tables(tables, state.p.shape[-1], options), loop_state(state, options)


MIN_MISS_FRACTION = 0.05


def miss_normalizers(
    tables: planner.Tables, state: EpisodeState, scores: planner.Scores, view: jax.Array
) -> jax.Array:
    """Eq. (2)'s normalizer p_out + sum_i p_i (1 - b_i) for each episode's look, f32[E].

    It is p_out + (sum_i p_i - P_Psi(f)), and both sums are columns of the scores already
    computed (``Scores.mass``, ``Scores.detect``), so the update then needs no pass of its own
    over the belief.  The difference loses digits only when the normalizer is small against
    sum p, so it is used while the normalizer is at least ``MIN_MISS_FRACTION`` of sum p
    (always, with the default p_out = 0.05).  Where some unfinished episode's is smaller, the
    whole batch sums its normalizers directly: one more pass over the beliefs in that
    iteration.

    Args:
        state: leading axis E; scores: the scores of those beliefs; view: i32[E] each look.
    """
    detect = jnp.take_along_axis(scores.detect, view[:, None], axis=1)[:, 0]
    miss = scores.mass - detect
    from_scores = state.p_out + miss
    unsure = ~(from_scores >= MIN_MISS_FRACTION * scores.mass) & ~state.done

    def direct():
        summed = jax.vmap(tables.miss_normalizer)(state.p, state.p_out, state.position, view)
        return jnp.where(unsure, summed, from_scores)

    return jax.lax.cond(jnp.any(unsure), direct, lambda: from_scores)
