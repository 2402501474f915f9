"""Episodes: draws, state, decide/observe/apply, the loop on device, and the entry points.

One episode (Ye & Tsotsos greedy search, as used by Rasouli & Tsotsos): the policy decides to
look (a view at the current position) or move (to another position); a look is observed (the
abstract truth, a rendered frame and the recognizer, or a real camera frame) and applied to
the belief (eq. (2) after a miss, the saliency update with attention on).  Every random number
an episode uses is drawn up front (:class:`Draws`) from ``fold_in(key, episode_index)``.

Modules, bottom up: :mod:`~jaxsearch.types` (the pytrees), :mod:`~jaxsearch.sim.truth`
(what a look would detect), :mod:`~jaxsearch.sim.draws`, :mod:`~jaxsearch.sim.step` (reset and
``apply``), :mod:`~jaxsearch.sim.scoring` (the batch's scores), :mod:`~jaxsearch.sim.loop`
(one iteration, ``run_batch``), :mod:`~jaxsearch.sim.stream` (slots refilled as episodes end),
:mod:`~jaxsearch.sim.run` (entry points).
"""

from jaxsearch.sim.draws import (
    MAX_SEED,
    check_seed,
    draw_episode,
    draw_episodes,
    draw_ids,
    episode_key,
    placement_draws,
    run_key,
)
from jaxsearch.sim.expected import ExpectedOutcome, expected_outcomes, expected_with_tables
from jaxsearch.sim.loop import iteration, run_batch
from jaxsearch.sim.relaxed import (
    check_relaxed,
    relaxed_outcomes,
    relaxed_traced,
    relaxed_with_tables,
)
from jaxsearch.sim.run import (
    DEFAULT_OPTIONS,
    check_abstract_run,
    check_episodes,
    check_map,
    check_policy,
    check_run,
    mapped_world,
    run_episode,
    run_episodes,
    run_traced,
    run_with_tables,
    table_layout,
    target_sites,
    view_tables,
)
from jaxsearch.sim.scoring import (
    apply_pending,
    defers_update,
    loop_inputs,
    loop_width,
    miss_normalizers,
    score_states,
    score_states_after_misses,
)
from jaxsearch.sim.step import apply, look_of, reset_from_draws, widen
from jaxsearch.sim.stream import refill_rows, run_stream
from jaxsearch.sim.truth import abstract_observation, target_detectability, true_detection
from jaxsearch.types import (
    Action,
    Draws,
    EpisodeResult,
    EpisodeState,
    Look,
    Observation,
    result_of,
)

__all__ = [
    "DEFAULT_OPTIONS",
    "MAX_SEED",
    "Action",
    "Draws",
    "EpisodeResult",
    "EpisodeState",
    "ExpectedOutcome",
    "Look",
    "Observation",
    "abstract_observation",
    "apply",
    "apply_pending",
    "check_abstract_run",
    "check_episodes",
    "check_map",
    "check_seed",
    "check_policy",
    "check_relaxed",
    "check_run",
    "defers_update",
    "draw_episode",
    "expected_outcomes",
    "expected_with_tables",
    "draw_episodes",
    "draw_ids",
    "episode_key",
    "iteration",
    "look_of",
    "loop_inputs",
    "loop_width",
    "mapped_world",
    "miss_normalizers",
    "placement_draws",
    "refill_rows",
    "relaxed_outcomes",
    "relaxed_traced",
    "relaxed_with_tables",
    "reset_from_draws",
    "result_of",
    "run_batch",
    "run_episode",
    "run_episodes",
    "run_key",
    "run_stream",
    "run_traced",
    "run_with_tables",
    "score_states",
    "score_states_after_misses",
    "table_layout",
    "target_sites",
    "target_detectability",
    "true_detection",
    "view_tables",
    "widen",
]
