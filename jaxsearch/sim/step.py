"""One decision of one episode: the initial state, and what an action and its observation do.

``apply`` is the model's side of a step, the same for every policy and every observer: a move
drives to the chosen position (travel time over the free-space path), a look costs t(f) and,
when it misses, takes eq. (2) (:meth:`jaxsearch.viewtables.ViewTables.after_miss`) and, with a
frame and attention on, the saliency update (:func:`jaxsearch.belief.saliency_update`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch import belief, boundaries, planner, sensor
from jaxsearch.config import ConfigError, Params, StaticConfig, view_angles
from jaxsearch.types import Action, Draws, EpisodeState, Look, Observation, replace
from jaxsearch.world import World

__all__ = ["apply", "keeps_evidence", "look_of", "reset_from_draws", "widen"]


def reset_from_draws(
    draws: Draws,
    world: World,
    config: StaticConfig,
    params: Params,
    prior: tuple[jax.Array, jax.Array] | None = None,
    saliency_memory: bool = False,
) -> EpisodeState:
    """Initial state: the prior (default uniform over admissible voxels with ``params.p_out``
    outside; or ``prior = (p: f32[A], p_out: f32[])``), robot at its start looking ahead.
    ``saliency_memory`` (static): the episode's observer gives saliency, so that under
    ``config.saliency_rule`` "max" the state carries its evidence ``seen`` (zeros f32[A]);
    otherwise ``seen`` is f32[0]."""
    unknown = config.boundaries == "unknown"
    if unknown and prior is not None:
        raise ConfigError(
            "prior: unknown-boundary episodes start from the uniform prior over the grid "
            '(StaticConfig.boundaries = "unknown"); a given prior needs known boundaries'
        )
    if unknown:
        first = boundaries.start(world, config, params, draws.start_position)
        p, p_out = first.p, first.p_out
        maps = {
            "known_map": first.known,
            "region": first.region,
            "within": first.within,
            "visited": first.visited,
            "known_travel_m": first.travel,
        }
        maps.update(_map_summary(first.known, first.region, world))
    elif prior is None:
        p, p_out = belief.uniform_prior(world.num_admissible, params.p_out)
    else:
        p, p_out = (jnp.asarray(x, jnp.float32) for x in prior)
    if not unknown:
        free = jnp.sum(~world.occupancy, dtype=jnp.int32)
        maps = {
            "known_map": jnp.zeros((0,), jnp.uint8),
            "region": jnp.zeros((0,), bool),
            "within": jnp.zeros((0,), bool),
            "visited": jnp.zeros((0,), bool),
            "known_travel_m": jnp.zeros((0,), jnp.float32),
            "region_voxels": free,
            "map_known_fraction": jnp.float32(1.0),
        }
    empty = jnp.full((config.max_actions,), -1, jnp.int32)
    zero_f, zero_i = jnp.float32(0.0), jnp.int32(0)
    return EpisodeState(
        p=p,
        p_out=p_out,
        position=draws.start_position,
        pan=zero_f,
        tilt=zero_f,
        found=jnp.bool_(False),
        done=jnp.bool_(False),
        just_moved=jnp.bool_(False),
        actions=zero_i,
        moves=zero_i,
        time_s=zero_f,
        distance_m=zero_f,
        view_log=empty,
        position_log=empty,
        false_alarm=jnp.bool_(False),
        pending_view=jnp.int32(-1),
        pending_norm=jnp.float32(1.0),
        seen=jnp.zeros((p.shape[-1] if keeps_evidence(config, saliency_memory) else 0,)),
        scan_looks=zero_i,
        **maps,
    )


def _map_summary(known: jax.Array, region: jax.Array, world: World) -> dict:
    """The state's ``region_voxels`` and ``map_known_fraction`` of a map and region."""
    free = jnp.sum(known == boundaries.FREE, dtype=jnp.float32)
    return {
        "region_voxels": jnp.sum(region, dtype=jnp.int32),
        "map_known_fraction": free / jnp.maximum(world.mapping.free_voxels, 1),
    }


def _remap_after(
    state: EpisodeState,
    action: Action,
    obs: Observation,
    world: World,
    config: StaticConfig,
    params: Params,
) -> EpisodeState:
    """Unknown boundaries: the state with the map of ``action``: a look maps what it sees
    (``obs.mapped`` where its frame gave a map, else its lines of sight; it counts as a scan
    look while :func:`jaxsearch.boundaries.scanning`); a move maps the near field where the
    robot arrives and marks the position visited.  The region then grows and admits its new
    voxels' prior mass, and the known travel from where the robot then stands is recomputed
    (its position itself changes in :func:`apply`)."""
    here = jnp.where(action.move, action.position, state.position)
    arrived = boundaries.mark(
        state.known_map, boundaries.near_field(world, config, here), world.occupancy
    )
    if obs.mapped is None:
        if world.mapping.sees.shape[-1] == 0:
            raise ValueError(
                "World.mapping has no lines of sight (with_map(lines_of_sight=False)): its "
                "looks must map from their frames (Observation.mapped)"
            )
        sees = world.mapping.sees[state.position]
        look = boundaries.look_seen(world, config, sees, state.position, action.view)
        looked = boundaries.mark(state.known_map, look, world.occupancy)
    else:
        looked = jnp.where(obs.mapped > 0, obs.mapped, state.known_map)
    visited = state.visited.at[here].set(True)
    within = state.within | boundaries.sphere_of(world, params, here)  # a look: no change
    known = jnp.where(action.move, arrived, looked)
    grown = boundaries.grow_region(known, state.region, within, visited, world)
    p, p_out = boundaries.admitted(state.p, state.p_out, state.region, grown, world, params)
    scan = ~action.move & boundaries.scanning(state, world, config)
    return replace(
        state,
        known_map=known,
        region=grown,
        within=within,
        visited=visited,
        p=p,
        p_out=p_out,
        known_travel_m=boundaries.known_travel(known, world, here),
        scan_looks=state.scan_looks + scan,
        **_map_summary(known, grown, world),
    )


def keeps_evidence(config: StaticConfig, saliency_memory: bool) -> bool:
    """Whether an episode's state carries its saliency evidence ``seen`` (f32[A]): its observer
    gives saliency and the rule is "max"."""
    return bool(saliency_memory) and config.saliency_rule == "max"


def look_of(state: EpisodeState, action: Action, config: StaticConfig, params: Params) -> Look:
    """The look an action takes from the state's position (meaningful when it is no move): its
    pan and tilt (rad) from the view grid (:func:`jaxsearch.config.view_angles`)."""
    angles = view_angles(config, params)
    return Look(state.position, angles[action.view, 0], angles[action.view, 1], state.actions)


def widen(x: jax.Array, width: int) -> jax.Array:
    """``x`` (..., A) padded with zeros along its last axis to ``width`` voxels."""
    extra = width - x.shape[-1]
    return x if extra == 0 else jnp.pad(x, [(0, 0)] * (x.ndim - 1) + [(0, extra)])


def apply(
    state: EpisodeState,
    action: Action,
    obs: Observation,
    world: World,
    tables,
    config: StaticConfig,
    params: Params,
    norm: jax.Array | None = None,
    defer_update: bool = False,
) -> EpisodeState:
    """The state after ``action`` and, for a look, its observation ``obs``.

    A move adds the travel over free space and leaves the belief; a look adds its t(f), logs its
    view and position, and on a miss updates the belief by eq. (2) and, when ``obs`` carries a
    saliency and ``params.attention.enabled``, by the saliency update.  With unknown boundaries
    the action first maps (:func:`_remap_after`; travel is over the known floor).  The episode
    is done when found or when the action budget is spent.  A finished episode is returned
    unchanged.

    Args:
        tables: the view tables (``jaxsearch.sim.view_tables``).
        norm: f32[] eq. (2)'s normalizer of this look when the caller has it (the loop reads it
            off the scores: ``jaxsearch.sim.scoring.miss_normalizers``); otherwise it is summed
            over the belief.
        defer_update: (static; needs ``norm`` and no saliency) the search loop of the Pallas
            kernel: ``p`` stays as it is and the miss is recorded in ``pending_view`` /
            ``pending_norm`` for the next scoring pass to apply; p_out takes its update at once.
    """
    dist = boundaries.travel_row(state, world)[action.position]
    now = state
    if config.boundaries == "unknown":  # first, map what the look sees or where the robot stands
        now = _remap_after(state, action, obs, world, config, params)
        norm = None  # the region's new voxels are not in the scores' sums
    moved = replace(
        now,
        position=action.position,
        just_moved=jnp.bool_(True),
        moves=state.moves + 1,
        time_s=state.time_s + sensor.travel_time(dist, params),
        distance_m=state.distance_m + dist,
    )
    looked = _after_look(now, action.view, obs, tables, config, params, norm, defer_update)
    nxt = jax.tree.map(lambda m, lk: jnp.where(action.move, m, lk), moved, looked)
    return jax.tree.map(lambda old, new: jnp.where(state.done, old, new), state, nxt)


def _after_look(state, view, obs, tables, config, params, norm, defer_update) -> EpisodeState:
    """The state after a look with ``view`` that observed ``obs`` (see :func:`apply`)."""
    angles = view_angles(config, params)
    here, found, saliency = state.position, obs.found, obs.saliency
    cost = planner.look_costs(state.pan, state.tilt, config, params)
    deferred = {}
    if defer_update:
        if norm is None or saliency is not None:
            raise ValueError("defer_update needs norm and takes no saliency")
        p_new, p_out_new = None, state.p_out / norm  # p waits for the next scoring pass
        deferred = {
            "pending_view": jnp.where(found, state.pending_view, view),
            "pending_norm": jnp.where(found, state.pending_norm, norm),
        }
    else:
        p_new, p_out_new = tables.after_miss(state.p, state.p_out, here, view, norm)
    seen = state.seen
    if saliency is not None:
        saliency = widen(saliency, p_new.shape[-1])  # the loop's beliefs may be padded
        if config.saliency_rule == "max":
            if seen.shape[-1] != p_new.shape[-1]:
                raise ValueError(
                    "saliency_rule 'max' needs the state's evidence: reset the episode with "
                    "reset_from_draws(..., saliency_memory=True)"
                )
            raised = belief.saliency_update_bounded(
                p_new, p_out_new, saliency, seen, params.attention.kappa
            )
        else:
            raised = belief.saliency_update(p_new, p_out_new, saliency, params.attention.kappa)
        on = params.attention.enabled
        p_new = jnp.where(on, raised[0], p_new)
        p_out_new = jnp.where(on, raised[1], p_out_new)
        if config.saliency_rule == "max":
            seen = jnp.where(on & ~found, raised[2], seen)
    actions = state.actions + 1
    false_alarm = state.false_alarm if obs.on_target is None else found & ~obs.on_target
    return replace(
        state,
        p=state.p if defer_update else jnp.where(found, state.p, p_new),
        p_out=jnp.where(found, state.p_out, p_out_new),
        pan=angles[view, 0],
        tilt=angles[view, 1],
        found=found,
        false_alarm=false_alarm,
        done=found | (actions >= config.max_actions),
        just_moved=jnp.bool_(False),
        actions=actions,
        time_s=state.time_s + cost[view],
        view_log=state.view_log.at[state.actions].set(view),
        position_log=state.position_log.at[state.actions].set(here),
        seen=seen,
        **deferred,
    )
