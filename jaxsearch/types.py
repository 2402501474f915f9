"""The pytrees of an episode: its draws, its state, a decision, a look, an observation, a result.

Every field is an array (traced); a batch carries a leading episode axis E on every field.
"""

from __future__ import annotations

import jax

from jaxsearch.params import pytree_dataclass

__all__ = [
    "Action",
    "Draws",
    "EpisodeResult",
    "EpisodeState",
    "Look",
    "Observation",
    "replace",
    "result_of",
]


def replace(tree, **changes):
    """A copy of a pytree dataclass with some fields changed (no validation: traced values)."""
    return type(tree)(**{**vars(tree), **changes})


@pytree_dataclass
class Draws:
    """The random draws of one episode (all of them, drawn up front from its key).

    Attributes:
        start_position: i32[] index of the robot's start position.
        target_index: i32[] admissible-voxel index of the voxel the target is centred in.
        target_yaw: f32[] heading (rad) of the target's front face.
        findable: bool[] whether the truth can detect the target from some position and view.
        detect_u: f32[max_actions] uniform draws deciding each look's detection.
        policy_u: f32[2 max_actions, 2] uniform draws for a policy that draws its decisions
            (:class:`jaxsearch.policies.Random`; row d for decision d), or None where there
            are none (a robot's session).
    """

    start_position: jax.Array
    target_index: jax.Array
    target_yaw: jax.Array
    findable: jax.Array
    detect_u: jax.Array
    policy_u: jax.Array | None = None


@pytree_dataclass
class EpisodeState:
    """State of one episode.

    Attributes:
        p: f32[A] belief over admissible voxels (the search loop may pad it with zeros).
        p_out: f32[] the mass outside the region; sum(p) + p_out = 1.
        position: i32[] current candidate position; pan, tilt: f32[] current view angles (rad).
        found, done: bool[]; actions (looks so far), moves: i32[]; time_s (s), distance_m (m):
            f32[] the costs so far.
        just_moved: bool[] the last decision was a move (the next one is a look).
        view_log, position_log: i32[max_actions] view / position of each look (-1 unused).
        false_alarm: bool[] the detection that ended the episode was not on the target (only
            observers that can tell set it: :attr:`Observation.on_target`).
        pending_view: i32[] a missed look whose eq. (2) update ``p`` still awaits (-1: none);
            pending_norm: f32[] its normalizer.  Only the loop that fuses the update into the
            Pallas scoring kernel defers it (``jaxsearch.sim.scoring.defers_update``); p_out
            is updated at once.
        seen: f32[A] the saliency evidence each voxel has been raised by so far (the largest
            saliency any frame gave it; ``StaticConfig.saliency_rule`` "max"), or f32[0] in
            episodes without frames (abstract mode) and under the "product" rule.
        known_map: u8[N] the robot's map of the grid's N voxels (unknown boundaries,
            :mod:`jaxsearch.boundaries`: 0 unknown, 1 free, 2 occupied); region: bool[N] its
            search region; within: bool[N] the union of the viewing spheres of the positions
            it has stood at (the region's bound, carried so that a step adds one sphere);
            visited: bool[P] the positions it has stood at; known_travel_m:
            f32[P] the path (m) from its position to each position over the known floor (inf:
            unreachable).  Each has length 0 with known boundaries.
        scan_looks: i32[] looks of the primary scan so far (0 with known boundaries).
        region_voxels: i32[] voxels in the search region (known boundaries: the grid's free
            voxels); map_known_fraction: f32[] the share of the grid's free voxels the robot
            knows to be free (1 with known boundaries).
    """

    p: jax.Array
    p_out: jax.Array
    position: jax.Array
    pan: jax.Array
    tilt: jax.Array
    found: jax.Array
    done: jax.Array
    just_moved: jax.Array
    actions: jax.Array
    moves: jax.Array
    time_s: jax.Array
    distance_m: jax.Array
    view_log: jax.Array
    position_log: jax.Array
    false_alarm: jax.Array
    pending_view: jax.Array
    pending_norm: jax.Array
    seen: jax.Array
    known_map: jax.Array
    region: jax.Array
    within: jax.Array
    visited: jax.Array
    known_travel_m: jax.Array
    scan_looks: jax.Array
    region_voxels: jax.Array
    map_known_fraction: jax.Array


@pytree_dataclass
class Action:
    """A policy's decision for one episode: move, or look.

    Attributes:
        move: bool[] True: drive to ``position`` (the next decision is a look from there);
            False: look from the current position with ``view``.
        position: i32[] the position to move to (ignored for a look).
        view: i32[] the view index to look with (ignored for a move).
    """

    move: jax.Array
    position: jax.Array
    view: jax.Array


@pytree_dataclass
class Look:
    """Where a look is taken from: what an observer needs to produce its observation.

    Attributes:
        position: i32[] candidate position; pan, tilt: f32[] view angles (rad);
        index: i32[] the look's number in its episode (0 for the first).
    """

    position: jax.Array
    pan: jax.Array
    tilt: jax.Array
    index: jax.Array


@pytree_dataclass
class Observation:
    """What a look observed, whatever produced it (the abstract truth, a rendered frame and the
    recognizer, a real camera frame).

    Attributes:
        found: bool[] the recognizer detected the target.
        saliency: f32[A] voxel saliency of the look's frame for the saliency update, or None
            (no frame: abstract mode).
        on_target: bool[] the detection was on the target (rendered mode: the best match's
            centre pixel shows the target cube), or None where the observer cannot tell (the
            abstract truth detects only the target; a real camera has no ground truth).
        mapped: u8[N] what the look's frame showed of the occupancy (unknown boundaries:
            :func:`jaxsearch.depth_map.frame_map`; 0 nothing, 1 free, 2 occupied), or None
            (abstract mode maps by its lines of sight, :func:`jaxsearch.boundaries.look_seen`).
    """

    found: jax.Array
    saliency: jax.Array | None = None
    on_target: jax.Array | None = None
    mapped: jax.Array | None = None


@pytree_dataclass
class EpisodeResult:
    """Per-episode outcome (each field has a leading episode axis when batched).

    ``moved`` is the paper's split: False = No Move (found or stopped before any move).
    ``false_alarm``: found, but the detection was not on the target (rendered mode; False
    where the observer cannot tell).  ``primary_scan_looks``, ``region_voxels_final`` and
    ``map_known_fraction_final`` are those of unknown-boundary search
    (:class:`EpisodeState`'s ``scan_looks``, ``region_voxels``, ``map_known_fraction``).
    """

    episode: jax.Array
    found: jax.Array
    actions: jax.Array
    time_s: jax.Array
    distance_m: jax.Array
    moves: jax.Array
    moved: jax.Array
    start_position: jax.Array
    target_index: jax.Array
    target_yaw: jax.Array
    findable: jax.Array
    final_p_out: jax.Array
    view_log: jax.Array
    position_log: jax.Array
    false_alarm: jax.Array
    primary_scan_looks: jax.Array
    region_voxels_final: jax.Array
    map_known_fraction_final: jax.Array


def result_of(episode: jax.Array, draws: Draws, final: EpisodeState) -> EpisodeResult:
    """The result of one finished episode (number ``episode``)."""
    return EpisodeResult(
        episode=episode,
        found=final.found,
        actions=final.actions,
        time_s=final.time_s,
        distance_m=final.distance_m,
        moves=final.moves,
        moved=final.moves > 0,
        start_position=draws.start_position,
        target_index=draws.target_index,
        target_yaw=draws.target_yaw,
        findable=draws.findable,
        final_p_out=final.p_out,
        view_log=final.view_log,
        position_log=final.position_log,
        false_alarm=final.false_alarm,
        primary_scan_looks=final.scan_looks,
        region_voxels_final=final.region_voxels,
        map_known_fraction_final=final.map_known_fraction,
    )
