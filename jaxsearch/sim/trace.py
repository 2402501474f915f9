"""One abstract episode decision by decision, for pictures and 3D recordings.

:func:`abstract_trace` steps the search loop's own iteration (:func:`jaxsearch.sim.loop.
iteration`, a batch of one, jitted once) from Python and keeps the state after each decision,
so its decisions are those of :func:`jaxsearch.sim.run_episodes` for the same seed and episode
(tested).  The rendered counterpart is :meth:`jaxsearch.rendered.RenderedSearch.trace`; both
give the same keys.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.config import DEFAULT_OPTIONS, ExecOptions, Params, StaticConfig
from jaxsearch.policies import GREEDY, Policy
from jaxsearch.sim.draws import draw_ids, run_key
from jaxsearch.sim.loop import iteration
from jaxsearch.sim.run import abstract_inputs
from jaxsearch.sim.step import reset_from_draws
from jaxsearch.world import World

TRACE_KEYS = (
    "p", "p_out", "position", "pan", "tilt", "actions", "found", "time_s", "known_map", "region",
)  # fmt: skip


def trace_entry(state, moved: bool, saliency) -> dict:
    """The trace's dict for a state (unbatched) after a decision: :data:`TRACE_KEYS` as NumPy
    values, ``moved_now`` and ``saliency`` f32[A]."""
    out = {k: np.asarray(getattr(state, k)) for k in TRACE_KEYS}
    return {**out, "moved_now": bool(moved), "saliency": np.asarray(saliency)}


def abstract_trace(
    world: World,
    config: StaticConfig,
    params: Params,
    seed: int,
    episode: int,
    policy: Policy = GREEDY,
    options: ExecOptions = DEFAULT_OPTIONS,
) -> list[dict]:
    """Episode ``episode`` of the abstract run with ``seed``, as a list of the states after each
    decision (:func:`trace_entry`; ``saliency`` is zeros: abstract looks have no frames)."""
    # the XLA scoring: no deferred misses, so each state's p is current
    options = dataclasses.replace(options, score_kernel="xla", score_precision="highest")
    world, params, ids, tables, sites = abstract_inputs(
        world, config, params, 1, episode, options, policy
    )
    draws = draw_ids(run_key(seed), world, config, params, ids, sites)
    state = jax.vmap(lambda d: reset_from_draws(d, world, config, params, None, False))(draws)
    step = jax.jit(iteration(world, tables, config, params, options, policy))
    zeros = jnp.zeros((world.num_admissible,), jnp.float32)
    out = []
    while not bool(state.done[0]):
        moves = int(state.moves[0])
        state = step(state, draws)
        one = jax.tree.map(lambda x: x[0], state)
        out.append(trace_entry(one, int(one.moves) > moves, zeros))
    return out
