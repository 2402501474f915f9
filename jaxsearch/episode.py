"""Episodes: reset, step and ``run_episodes`` (the look-move loop on device, vmapped over episodes).

One episode (Ye & Tsotsos greedy search, as used by Rasouli & Tsotsos):

1. If the best view at the current position covers less than ``theta_move`` of the probability,
   move to the position whose union of influence ranges holds the most probability (travel along
   free space); the robot keeps its pan/tilt.
2. Look with the view maximizing E(f) = sum_i p_i b_i / t(f) (t includes the slew from the last
   view).  The truth decides: the target is detected when it is inside the view's influence range,
   faces the camera within ``facing_limit_rad`` and a uniform draw falls below the true b.
3. Otherwise update the belief by eq. (2).  Stop when found or when the action budget is spent.

Every random number an episode uses is drawn up front in :class:`Draws` from
``fold_in(key, episode_index)``, so an episode is reproducible from (seed, index) alone, independent
of batch size, chunking or device count, and the NumPy reference can replay the same draws.
"""

from __future__ import annotations

import collections
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import belief, geometry, planner, sensor, tile_kernel
from jaxsearch.config import ConfigError, Params, StaticConfig, check_compatible, pytree_dataclass
from jaxsearch.world import World


@pytree_dataclass
class Draws:
    """The random draws of one episode.

    Attributes:
        start_position: i32[] index of the robot's start position.
        target_index: i32[] admissible-voxel index of the voxel the target is centred in.
        target_yaw: f32[] heading (rad) of the target's front face.
        findable: bool[] whether the truth can detect the target from some position and view.
        detect_u: f32[max_actions] uniform draws deciding each look's detection.
    """

    start_position: jax.Array
    target_index: jax.Array
    target_yaw: jax.Array
    findable: jax.Array
    detect_u: jax.Array


@pytree_dataclass
class EpisodeState:
    """State of one episode (all arrays; vmapped over episodes).

    Attributes:
        p: f32[A] belief over admissible voxels; p_out: f32[] outside mass.
        position: i32[] current position index; pan, tilt: f32[] current view angles (rad).
        found, done: bool[]; actions, moves: i32[]; time_s, distance_m: f32[].
        just_moved: bool[] the last decision was a move (the next one is a look).
        view_log, position_log: i32[max_actions] view / position of each look (-1 unused).
        pending_view: i32[] a missed look whose eq. (2) update ``p`` still awaits (-1: none);
            pending_norm: f32[] its normalizer.  Only a loop that fuses the update into the
            Pallas scoring kernel defers it (:func:`defers_update`); p_out is updated at once.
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
    pending_view: jax.Array
    pending_norm: jax.Array


@pytree_dataclass
class EpisodeResult:
    """Per-episode outcome (each field has a leading episode axis when batched).

    ``moved`` is the paper's split: False = No Move (found or stopped before any move).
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


def true_detection(
    world: World,
    config: StaticConfig,
    params: Params,
    position: jax.Array,
    pan: jax.Array,
    tilt: jax.Array,
    target_index: jax.Array,
    target_yaw: jax.Array,
) -> jax.Array:
    """Ground-truth probability that a look detects the target; pan and tilt may be f32[V]
    arrays (one value per view) or scalars.  The truth's b (``params.truth``, line of sight from
    ``World.visible``) times the recognizer's facing rule."""
    target = world.admissible_centers[target_index]
    cam = planner.camera_positions(world, config)[position]
    axes = geometry.camera_axes(world.position_yaw[position], pan, tilt)  # (..., 3, 3)
    coords = jnp.einsum("...ij,j->...i", axes, target - cam, precision=jax.lax.Precision.HIGHEST)
    seen = jnp.broadcast_to(world.visible[position, target_index], coords.shape[:-1])
    b = sensor.detection_probability(coords, seen, params.truth, config.fov_h_rad, config.fov_v_rad)
    faces = sensor.faces_camera(target, target_yaw, cam, params.facing_limit_rad)
    return jnp.where(faces, b, 0.0)


def target_detectability(
    world: World,
    config: StaticConfig,
    params: Params,
    target_index: jax.Array,
    target_yaw: jax.Array,
) -> jax.Array:
    """Ground-truth detection probability of a target placement from every view, f32[P, V]."""
    angles = jnp.asarray(config.view_angles())
    return jax.vmap(
        lambda j: true_detection(
            world, config, params, j, angles[:, 0], angles[:, 1], target_index, target_yaw
        )
    )(jnp.arange(world.num_positions))


def draw_episode(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    candidates: jax.Array | None = None,
) -> Draws:
    """All random draws of one episode from its key.

    Start position uniform over the candidate positions; target voxel uniform over the admissible
    voxels (or over ``candidates``, i32[K] admissible indices, e.g. those where the rendered
    target cube fits) and yaw uniform in [-pi, pi).  With ``config.placement == "findable"`` up to
    ``config.placement_tries`` (voxel, yaw) pairs are drawn and the first one that the truth can
    detect from some position and view is kept (``Draws.findable`` records whether one was).
    """
    k_pos, k_tgt, k_yaw, k_det = jax.random.split(key, 4)
    tries = 1 if config.placement == "uniform" else config.placement_tries
    if candidates is None:
        idx = jax.random.randint(k_tgt, (tries,), 0, world.num_admissible, jnp.int32)
    else:
        pick_c = jax.random.randint(k_tgt, (tries,), 0, candidates.shape[0], jnp.int32)
        idx = jnp.asarray(candidates, jnp.int32)[pick_c]
    yaw = jax.random.uniform(k_yaw, (tries,), jnp.float32, -jnp.pi, jnp.pi)
    ok = jax.vmap(lambda i, y: jnp.any(target_detectability(world, config, params, i, y) > 0))(
        idx, yaw
    )
    pick = jnp.argmax(ok)
    return Draws(
        start_position=jax.random.randint(k_pos, (), 0, world.num_positions, jnp.int32),
        target_index=idx[pick],
        target_yaw=yaw[pick],
        findable=ok[pick],
        detect_u=jax.random.uniform(k_det, (config.max_actions,), jnp.float32),
    )


def placement_draws(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    start_position,
    target_index,
    target_yaw,
) -> Draws:
    """Draws for chosen placements (i32[E] start positions, i32[E] admissible target voxels,
    f32[E] target yaws in rad), with ``findable`` computed from the truth and fresh detection
    draws from ``key``: for studies that fix where the robot and the target are."""
    start = jnp.asarray(start_position, jnp.int32)
    target = jnp.asarray(target_index, jnp.int32)
    yaw = jnp.asarray(target_yaw, jnp.float32)
    n = start.shape[0]
    if target.shape != (n,) or yaw.shape != (n,):
        raise ConfigError(
            f"start_position, target_index and target_yaw need one value per episode; got "
            f"shapes {start.shape}, {target.shape}, {yaw.shape}"
        )
    if n and (int(start.min()) < 0 or int(start.max()) >= world.num_positions):
        raise ConfigError(f"start_position must lie in [0, {world.num_positions - 1}]")
    if n and (int(target.min()) < 0 or int(target.max()) >= world.num_admissible):
        raise ConfigError(f"target_index must lie in [0, {world.num_admissible - 1}]")
    prm = canonical_params(params)
    findable = jax.vmap(lambda i, y: jnp.any(target_detectability(world, config, prm, i, y) > 0))(
        target, yaw
    )
    return Draws(
        start_position=start,
        target_index=target,
        target_yaw=yaw,
        findable=findable,
        detect_u=jax.random.uniform(key, (n, config.max_actions), jnp.float32),
    )


def episode_key(key: jax.Array, episode: jax.Array) -> jax.Array:
    """The key of episode number ``episode`` of a run with base key ``key``."""
    return jax.random.fold_in(key, episode)


def _draw_ids(key, world, config, params, ids, candidates=None):
    """Draws of the episodes numbered ``ids`` (i32[E]) of a run with base key ``key``."""
    return jax.vmap(lambda e: draw_episode(episode_key(key, e), world, config, params, candidates))(
        ids
    )


@functools.partial(jax.jit, static_argnames=("config", "num_episodes"))
def _draw_many(key, world, params, first_episode, config, num_episodes):
    ids = first_episode + jnp.arange(num_episodes, dtype=jnp.int32)
    return _draw_ids(key, world, config, params, ids)


def draw_episodes(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes: int,
    first_episode: int = 0,
) -> Draws:
    """The draws of episodes first_episode .. first_episode + num_episodes - 1 of a run with base
    key ``key`` (exactly those :func:`run_episodes` uses), batched along a leading axis."""
    return _draw_many(key, world, canonical_params(params), first_episode, config, num_episodes)


def reset_from_draws(
    draws: Draws,
    world: World,
    config: StaticConfig,
    params: Params,
    prior: tuple[jax.Array, jax.Array] | None = None,
) -> EpisodeState:
    """Initial state: the prior (default uniform over admissible voxels with ``params.p_out``
    outside; or ``prior = (p: f32[A], p_out: f32[])``), robot at its start looking ahead."""
    if prior is None:
        p, p_out = belief.uniform_prior(world.num_admissible, params.p_out)
    else:
        p, p_out = (jnp.asarray(x, jnp.float32) for x in prior)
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
        pending_view=jnp.int32(-1),
        pending_norm=jnp.float32(1.0),
    )


def reset(
    key: jax.Array, world: World, config: StaticConfig, params: Params
) -> tuple[EpisodeState, Draws]:
    """Randomize robot start, target position and yaw; return the initial state and the draws."""
    draws = draw_episode(key, world, config, params)
    return reset_from_draws(draws, world, config, params), draws


def abstract_observation(
    world: World,
    config: StaticConfig,
    params: Params,
    draws: Draws,
    position: jax.Array,
    pan: jax.Array,
    tilt: jax.Array,
    look: jax.Array,
) -> jax.Array:
    """Abstract mode: the look ``look`` (i32[]) finds the target when its uniform draw falls
    below the truth's detection probability (:func:`true_detection`)."""
    b_true = true_detection(
        world, config, params, position, pan, tilt, draws.target_index, draws.target_yaw
    )
    return draws.detect_u[look] < b_true


def plan(
    state: EpisodeState, scores: planner.Scores, config: StaticConfig, params: Params
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The decision :func:`step` takes: (move: bool[], view: i32[], cost: f32[V]) with cost the
    t(f) of every view from the current pan and tilt (with the saliency time when
    ``params.attention.enabled``)."""
    angles = jnp.asarray(config.view_angles())
    move = ~state.just_moved & planner.must_move(scores.cover, params)
    cost = sensor.look_cost(
        state.pan, state.tilt, angles[:, 0], angles[:, 1], params, params.attention.enabled
    )
    view = planner.first_best(planner.view_utilities(scores.detect, cost))
    return move, view, cost


def _abstract_hook(world: World, config: StaticConfig):
    """The abstract observation as an ``observe`` hook."""
    return lambda d, pos, pan, tilt, look, prm: abstract_observation(
        world, config, prm, d, pos, pan, tilt, look
    )


def step(
    state: EpisodeState,
    draws: Draws,
    scores: planner.Scores,
    world: World,
    tables: planner.Tables,
    config: StaticConfig,
    params: Params,
    observe=None,
    found: jax.Array | None = None,
    saliency: jax.Array | None = None,
    norm: jax.Array | None = None,
    defer_update: bool = False,
) -> EpisodeState:
    """Advance one episode by one decision, given its scores at the current position.

    ``observe(draws, position, pan, tilt, look_index, params)`` decides whether a look finds the
    target: it returns bool[], or (bool[], saliency f32[A]) with the attention pipeline's voxel
    saliency of the look's frame.  The default is the abstract truth
    (:func:`abstract_observation`); rendered mode passes the recognizer's verdict on a rendered
    frame (``jaxsearch.rendered``).  ``found`` (bool[]) and ``saliency``, when given, are those
    outputs computed beforehand (``observe`` is then unused).

    After an unsuccessful look the belief takes eq. (2) and, when ``params.attention.enabled``
    and a saliency is given, the saliency update (:func:`jaxsearch.belief.saliency_update`).
    ``norm`` (f32[]), when given, is eq. (2)'s normalizer for the look this step takes
    (:func:`miss_normalizers`); otherwise it is summed over the belief.  ``defer_update``
    (static; needs ``norm`` and no saliency) leaves ``p`` as it is and records the miss in
    ``pending_view`` / ``pending_norm`` for the next scoring pass to apply
    (:func:`jaxsearch.planner.score_episodes_after_misses`); p_out takes its update at once.

    The decision is a move when the best view here covers less than ``theta_move`` (and the robot
    did not just arrive); otherwise it is a look.  A move is always followed by a look from the
    new position, so the sequence of looks equals "move if needed, then look" per action.
    Finished episodes are returned unchanged.
    """
    angles = jnp.asarray(config.view_angles())
    here = state.position

    move, view, cost = plan(state, scores, config, params)

    # where to move next
    travel = world.travel_distance_m[here]
    best = planner.first_best(planner.move_scores(scores.union, travel, here, params))
    dist = travel[best]
    moved = EpisodeState(
        **{
            **vars(state),
            "position": best,
            "just_moved": jnp.bool_(True),
            "moves": state.moves + 1,
            "time_s": state.time_s + sensor.travel_time(dist, params),
            "distance_m": state.distance_m + dist,
        }
    )

    # where to look next
    pan, tilt = angles[view, 0], angles[view, 1]

    # the truth decides
    if found is None:
        look = observe or _abstract_hook(world, config)
        out = look(draws, here, pan, tilt, state.actions, params)
        found, saliency = out if isinstance(out, tuple) else (out, None)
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
    if saliency is not None:
        saliency = widen(saliency, p_new.shape[-1])  # the loop's beliefs may be padded
        raised = belief.saliency_update(p_new, p_out_new, saliency, params.attention.kappa)
        on = params.attention.enabled
        p_new = jnp.where(on, raised[0], p_new)
        p_out_new = jnp.where(on, raised[1], p_out_new)
    actions = state.actions + 1
    looked = EpisodeState(
        **{
            **vars(state),
            "p": state.p if defer_update else jnp.where(found, state.p, p_new),
            "p_out": jnp.where(found, state.p_out, p_out_new),
            "pan": pan,
            "tilt": tilt,
            "found": found,
            "done": found | (actions >= config.max_actions),
            "just_moved": jnp.bool_(False),
            "actions": actions,
            "time_s": state.time_s + cost[view],
            "view_log": state.view_log.at[state.actions].set(view),
            "position_log": state.position_log.at[state.actions].set(here),
            **deferred,
        }
    )
    nxt = jax.tree.map(lambda m, lk: jnp.where(move, m, lk), moved, looked)
    return jax.tree.map(lambda old, new: jnp.where(state.done, old, new), state, nxt)


def run_batch(
    draws: Draws,
    world: World,
    tables: planner.Tables,
    config: StaticConfig,
    params: Params,
    prior: tuple[jax.Array, jax.Array] | None = None,
    live: jax.Array | None = None,
    observe=None,
    observe_slots: int | None = None,
    observe_chunk: int | None = None,
) -> EpisodeState:
    """Run a batch of episodes (leading axis E on every ``draws`` field) to the end, on device.

    One ``lax.while_loop`` iteration scores every unfinished episode against its own position
    (:func:`planner.score_episodes`) and advances each by one decision; finished episodes are
    masked.  ``prior`` optionally gives per-episode priors (p: f32[E, A], p_out: f32[E]); ``live``
    (bool[E]) marks padding episodes as already finished; ``observe`` as in :func:`step`.
    A loop that defers its updates (:func:`defers_update`) applies the last misses after it ends,
    so the returned beliefs are those of the update at once.

    ``observe_slots`` (K, static) bounds the observations made per iteration: at most K of the
    episodes that look this iteration are observed (lowest index first) and advanced; the other
    lookers wait, unchanged, for a later iteration (their decision is a pure function of their
    state, so it will be the same).  Results are identical for every K; an expensive
    ``observe`` (a rendered frame) then runs K times per iteration instead of E times, which
    saves the frames that finished or moving episodes would otherwise render.

    ``observe_chunk`` (c, static, default K) observes the served episodes c at a time, in a
    loop of ceil(served / c) trips, so that an iteration in which few episodes look (the end of
    a batch) costs a few chunks, not K observations.  Results are identical for every c, given
    the same observations (a GPU's float rounding in a rendered observation can differ with the
    batch shape, which flipped 2-3 of about 97 000 looks on the H100: BENCHMARKS.md).
    """
    reset = jax.vmap(lambda d, pr: reset_from_draws(d, world, config, params, pr))
    state = reset(draws, prior)
    if live is not None:
        state = EpisodeState(**{**vars(state), "done": state.done | ~live})
    num_a = state.p.shape[-1]
    tables, state = loop_inputs(tables, state, config)
    iterate = _iteration(world, tables, config, params, observe, observe_slots, observe_chunk)
    final = jax.lax.while_loop(lambda s: jnp.any(~s.done), lambda s: iterate(s, draws), state)
    if defers_update(config, observe):  # the last misses
        final = apply_pending(tables, final)
    return EpisodeState(**{**vars(final), "p": final.p[:, :num_a]})


def score_states(
    tables: planner.Tables, state: EpisodeState, config: StaticConfig
) -> planner.Scores:
    """The scores of every unfinished episode of a batch (leading axis E) at its position, as
    the loop takes them: :func:`jaxsearch.planner.score_episodes` with ``config``'s tile, tiles
    at once, precision and kernel (for a Pallas kernel, ``tables`` and ``state`` as
    :func:`loop_inputs` gives them)."""
    return planner.score_episodes(
        tables,
        state.position,
        state.p,
        ~state.done,
        min(config.score_tile, state.p.shape[0]),
        config.score_tiles_at_once,
        config.score_precision,
        config.score_kernel,
    )


def defers_update(config: StaticConfig, observe=None) -> bool:
    """Whether the search loop defers each miss's eq. (2) update to the next iteration's scoring
    pass, where the Pallas kernel applies it as it reads the belief
    (:func:`score_states_after_misses`): with a Pallas ``score_kernel`` and no ``observe`` hook
    (abstract mode; a rendered look's saliency update needs the updated belief at once)."""
    return config.score_kernel != "xla" and observe is None


def score_states_after_misses(
    tables: planner.Tables, state: EpisodeState, config: StaticConfig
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
        min(config.score_tile, state.p.shape[0]),
        config.score_precision,
        config.score_kernel,
    )
    cleared = jnp.full_like(state.pending_view, -1)
    return scores, EpisodeState(**{**vars(state), "p": p, "pending_view": cleared})


def apply_pending(tables: planner.Tables, state: EpisodeState) -> EpisodeState:
    """A batch's state (leading axis E) with every pending miss applied to its belief (in XLA;
    the end of a loop that defers them)."""

    def one(st):
        view = jnp.maximum(st.pending_view, 0)
        p_new, _ = tables.after_miss(st.p, st.p_out, st.position, view, st.pending_norm)
        return jnp.where(st.pending_view >= 0, p_new, st.p)

    cleared = jnp.full_like(state.pending_view, -1)
    return EpisodeState(**{**vars(state), "p": jax.vmap(one)(state), "pending_view": cleared})


def loop_width(num_admissible: int, config: StaticConfig) -> int:
    """Voxels per belief inside the search loop: A, or with a Pallas scoring kernel A rounded up
    to a multiple of ``tile_kernel.VOXEL_MULTIPLE`` (aligned rows; the padding voxels hold no
    probability and are in no table)."""
    if config.score_kernel == "xla":
        return num_admissible
    m = tile_kernel.VOXEL_MULTIPLE
    return -(-num_admissible // m) * m


def widen(x: jax.Array, width: int) -> jax.Array:
    """``x`` (..., A) padded with zeros along its last axis to ``width`` voxels."""
    extra = width - x.shape[-1]
    return x if extra == 0 else jnp.pad(x, [(0, 0)] * (x.ndim - 1) + [(0, extra)])


def loop_tables(
    tables: planner.Tables, num_admissible: int, config: StaticConfig
) -> planner.Tables:
    """The tables the search loop scores with: unchanged with XLA's scoring; with a Pallas
    kernel, padded to :func:`loop_width` voxels."""
    width = loop_width(num_admissible, config)
    return tables if width == num_admissible else planner.pad_voxels(tables, width)


def loop_state(state: EpisodeState, config: StaticConfig) -> EpisodeState:
    """The state the search loop runs on: its beliefs widened to :func:`loop_width` voxels."""
    width = loop_width(state.p.shape[-1], config)
    return EpisodeState(**{**vars(state), "p": widen(state.p, width)})


def loop_inputs(
    tables: planner.Tables, state: EpisodeState, config: StaticConfig
) -> tuple[planner.Tables, EpisodeState]:
    """(:func:`loop_tables`, :func:`loop_state`): the loop's results are the same either way;
    :func:`run_batch` returns the beliefs cut back to A."""
    return loop_tables(tables, state.p.shape[-1], config), loop_state(state, config)


MIN_MISS_FRACTION = 0.05


def miss_normalizers(
    tables: planner.Tables, state: EpisodeState, scores: planner.Scores, view: jax.Array
) -> jax.Array:
    """Eq. (2)'s normalizer p_out + sum_i p_i (1 - b_i) for each episode's look, f32[E].

    It is p_out + (sum_i p_i - P_Psi(f)), and both sums are columns of the scores already
    computed (``Scores.mass``, ``Scores.detect``), so the update then needs no pass of its own
    over the belief (on the 2-core CPU the office ran 1.3x and the room 1.7x faster, with the
    same looks; BENCHMARKS.md).  The difference loses digits only when the normalizer is small
    against sum p, so it is used while the normalizer is at least ``MIN_MISS_FRACTION`` of sum p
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


def _iteration(world, tables, config, params, observe=None, observe_slots=None, observe_chunk=None):
    """One loop iteration of a batch, ``(state, draws) -> state`` (leading axis E on both):
    score every unfinished episode at its position and advance it by one decision (at most
    ``observe_slots`` observations, ``observe_chunk`` at a time, see :func:`run_batch`).  When
    the loop defers its updates (:func:`defers_update`), the scoring pass first applies the
    previous iteration's misses, and the step records its own for the next."""
    angles = jnp.asarray(config.view_angles())
    defer = defers_update(config, observe)
    stepped = jax.vmap(
        lambda s, d, sc, f, sal, n: step(
            s, d, sc, world, tables, config, params, observe, found=f, saliency=sal, norm=n
        )
    )
    advance = jax.vmap(
        lambda s, d, sc, n: step(
            s, d, sc, world, tables, config, params, observe, norm=n, defer_update=defer
        )
    )

    def iterate(s, draws):
        if defer:
            sc, s = score_states_after_misses(tables, s, config)
        else:
            sc = score_states(tables, s, config)
        move, view, _ = jax.vmap(lambda st, cs: plan(st, cs, config, params))(s, sc)
        norm = miss_normalizers(tables, s, sc, view)
        if observe_slots is None or observe is None:
            return advance(s, draws, sc, norm)
        num_e = s.p.shape[0]
        k = min(observe_slots, num_e)
        c = min(observe_chunk or k, k)
        looking = ~s.done & ~move
        served = looking & (jnp.cumsum(looking) <= k)
        num_chunks = -(-k // c)
        slots = jnp.nonzero(served, size=num_chunks * c, fill_value=0)[0]
        valid = jnp.arange(num_chunks * c) < jnp.sum(served)

        def look(idx):
            return jax.vmap(observe, in_axes=(0, 0, 0, 0, 0, None))(
                jax.tree.map(lambda x: x[idx], draws),
                s.position[idx],
                angles[view[idx], 0],
                angles[view[idx], 1],
                s.actions[idx],
                params,
            )

        gave_saliency = []  # set while the loop body is traced (once): no second trace

        def observe_chunk_j(j, acc):
            """Observe the j-th c served episodes; padding repeats episode 0 and is dropped."""
            idx = jax.lax.dynamic_slice_in_dim(slots, j * c, c)
            ok = jax.lax.dynamic_slice_in_dim(valid, j * c, c)
            out = look(idx)
            gave_saliency.append(isinstance(out, tuple))
            seen, sal_c = out if gave_saliency[-1] else (out, None)
            found_acc = acc[0].at[idx].max((seen & ok).astype(jnp.int32))
            if sal_c is None:
                return found_acc, acc[1]
            # saliency is >= 0, so a max keeps the served value over the padding's zeros
            return found_acc, acc[1].at[idx].max(jnp.where(ok[:, None], sal_c, 0.0))

        # the frames' saliency is over the A voxels (step widens it to padded beliefs)
        acc0 = (jnp.zeros(num_e, jnp.int32), jnp.zeros((num_e, world.num_admissible), jnp.float32))
        todo = -(-jnp.sum(served) // c)  # the chunks that hold a served episode
        found_i, sal_acc = jax.lax.fori_loop(0, todo, observe_chunk_j, acc0)
        found = found_i > 0
        sal = sal_acc if gave_saliency[-1] else None
        new = stepped(s, draws, sc, found, sal, norm)
        wait = looking & ~served
        return jax.tree.map(lambda old, nw: jnp.where(_bcast(wait, old), old, nw), s, new)

    return iterate


def run_stream(
    draws: Draws,
    world: World,
    tables: planner.Tables,
    config: StaticConfig,
    params: Params,
    slots: int,
    observe=None,
    observe_slots: int | None = None,
    observe_chunk: int | None = None,
) -> EpisodeState:
    """Run N episodes (leading axis N on every ``draws`` field) through ``slots`` (S, static)
    concurrent slots, refilling each slot with the next episode as soon as its episode ends.

    The same as :func:`run_batch` on all N at once, episode by episode (each episode's decisions
    are a pure function of its draws), but the loop keeps S episodes busy until the last S:
    a fixed batch runs until its longest episode ends, with finished slots idle (in the default
    office 43% of slot-iterations did work, in the room 10%; BENCHMARKS.md).  Memory is that of
    S episodes plus the N final states (without beliefs).

    The collection of ended episodes and the refill run under a ``lax.cond`` on whether any
    episode ended where ``COLLECT_UNDER_COND_CPU`` (on the CPU) or ``COLLECT_UNDER_COND``
    (elsewhere) is set, read when traced; otherwise in every iteration.  On a GPU the cond's
    predicate is one more device-to-host copy, and a wait of the host, per iteration, and with
    many slots nearly every iteration has an ended episode.  Both ways give the same results.

    Returns:
        The final EpisodeState of each episode, leading axis N, in the order of ``draws``,
        without the beliefs (``p`` is f32[N, 0]: N final beliefs need not fit in memory).
    """
    num = draws.start_position.shape[0]
    s_num = min(slots, num)
    on_cpu = jax.default_backend() == "cpu"
    collect_under_cond = COLLECT_UNDER_COND_CPU if on_cpu else COLLECT_UNDER_COND
    reset = jax.vmap(lambda d: loop_state(reset_from_draws(d, world, config, params), config))
    tables = loop_tables(tables, world.num_admissible, config)
    iterate = _iteration(world, tables, config, params, observe, observe_slots, observe_chunk)
    take = lambda tree, idx: jax.tree.map(lambda x: x[idx], tree)  # noqa: E731
    src = jnp.arange(s_num, dtype=jnp.int32)
    slot_draws = take(draws, src)
    state = reset(slot_draws)
    kept = lambda st: EpisodeState(**{**vars(st), "p": st.p[:, :0]})  # noqa: E731
    final = jax.tree.map(lambda x: jnp.zeros((num + 1,) + x.shape[1:], x.dtype), kept(state))
    prior_row = state.p[0]  # every episode starts from the same uniform prior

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
            fresh = kept(reset(fresh_d))  # the beliefs apart: only refilled rows are written
            pick = lambda new, old: jnp.where(_bcast(refill, old), new, old)  # noqa: E731
            p = refill_rows(s.p, refill, prior_row)
            return (
                EpisodeState(**{**vars(jax.tree.map(pick, fresh, kept(s))), "p": p}),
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


REFILL_ROWS = 256  # rows per scatter of a refill (0: a select over every row)
REFILL_ROWS_CPU = 0  # on the CPU
COLLECT_UNDER_COND = False  # run_stream collects only in iterations where an episode ended
COLLECT_UNDER_COND_CPU = True  # on the CPU


def refill_rows(
    p: jax.Array, refill: jax.Array, row: jax.Array, rows_at_once: int | None = None
) -> jax.Array:
    """``p`` (f32[S, A]) with ``row`` (f32[A]) written into the rows where ``refill`` (bool[S]).

    The refilled rows are written ``rows_at_once`` at a time, in as many scatters as they need,
    so that the cost is that of the refilled rows; 0 selects over all S rows instead.  The
    default, read when traced, is ``REFILL_ROWS`` (256), or ``REFILL_ROWS_CPU`` (0) on the CPU.
    On an H100 the select read and wrote every belief whenever any episode ended (nearly every
    iteration at 16384 slots), a pass as large as the scoring's read, and the scatters streamed
    1.76x more looks/s.  On the 2-core CPU a scatter of 256 rows cost more than the select
    (1.5-3.9 against 0.2-1.0 ms per iteration at 1024 x 17 329, ``experiments/refill_bench.py``:
    XLA's CPU scatter pays for the dropped rows), and the room streamed slower with the scatters
    in three runs of three (BENCHMARKS.md)."""
    if rows_at_once is None:
        rows_at_once = REFILL_ROWS_CPU if jax.default_backend() == "cpu" else REFILL_ROWS
    if rows_at_once == 0:
        return jnp.where(refill[:, None], row[None], p)
    num_s = p.shape[0]
    chunk = max(1, min(rows_at_once, num_s))
    padded = -(-num_s // chunk) * chunk
    idx = jnp.nonzero(refill, size=padded, fill_value=num_s)[0].astype(jnp.int32)
    block = jnp.broadcast_to(row, (chunk,) + row.shape)

    def scatter(j, q):
        rows = jax.lax.dynamic_slice_in_dim(idx, j * chunk, chunk)
        return q.at[rows].set(block, mode="drop")  # num_s (no row) is dropped

    todo = -(-jnp.sum(refill, dtype=jnp.int32) // chunk)
    return jax.lax.fori_loop(0, todo, scatter, p)


def _bcast(mask: jax.Array, like: jax.Array) -> jax.Array:
    """bool[E] reshaped to broadcast against an array with leading axis E."""
    return mask.reshape(mask.shape + (1,) * (like.ndim - 1))


def run_episode(
    draws: Draws,
    world: World,
    tables: planner.Tables,
    config: StaticConfig,
    params: Params,
    prior: tuple[jax.Array, jax.Array] | None = None,
) -> EpisodeState:
    """Run one episode (unbatched ``draws``) to the end; a batch of one of :func:`run_batch`."""
    batched = jax.tree.map(lambda x: x[None], draws)
    prior_b = None if prior is None else tuple(jnp.asarray(x)[None] for x in prior)
    final = run_batch(batched, world, tables, config, params, prior_b)
    return jax.tree.map(lambda x: x[0], final)


def _result(episode: jax.Array, draws: Draws, final: EpisodeState) -> EpisodeResult:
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
    )


@functools.partial(jax.jit, static_argnames=("config", "observe", "observe_slots", "observe_chunk"))
def _run_with_tables(
    key,
    world,
    tables,
    params,
    episodes,
    config,
    candidates=None,
    observe=None,
    observe_slots=None,
    observe_chunk=None,
):
    """Episodes ``episodes`` (i32[N]) streamed through ``config.episode_chunk`` slots
    (:func:`run_stream`)."""
    num = episodes.shape[0]
    chunk = min(config.episode_chunk, num)
    num_chunks = -(-num // chunk)
    padded = jnp.concatenate([episodes, jnp.zeros((num_chunks * chunk - num,), jnp.int32)])
    drawn = jax.lax.map(  # in chunks: a placement's draw has temporaries of its own
        lambda ids: _draw_ids(key, world, config, params, ids, candidates),
        padded.reshape(num_chunks, chunk),
    )
    draws = jax.tree.map(lambda x: x.reshape((num_chunks * chunk,) + x.shape[2:])[:num], drawn)
    final = run_stream(
        draws,
        world,
        tables,
        config,
        params,
        config.episode_chunk,
        observe=observe,
        observe_slots=observe_slots,
        observe_chunk=observe_chunk,
    )
    return jax.vmap(_result)(episodes, draws, final)


@functools.partial(jax.jit, static_argnames=("config",))
def _run(key, world, params, episodes, config):
    """Tables and episodes in one traced function (for vmapping over params, e.g. sweeps)."""
    tables = planner.build_view_tables(world, config, params.model)
    return _run_with_tables(key, world, tables, params, episodes, config)


_build_dense = jax.jit(planner.build_view_tables, static_argnames=("config",))
_TABLE_CACHE: collections.OrderedDict = collections.OrderedDict()


def table_layout(world: World, config: StaticConfig) -> str:
    """The view-table layout ``config.view_layout`` resolves to for ``world``: "auto" is
    "dense" while the dense blocks (P x (2V + P + 1) x A f32) fit
    ``config.dense_tables_max_bytes``, and always "dense" for a Pallas scoring kernel."""
    if config.score_kernel != "xla":  # the config refuses "sparse" with it
        return "dense"
    if config.view_layout != "auto":
        return config.view_layout
    num_p, num_v = world.num_positions, int(config.view_angles().shape[0])
    dense_bytes = 4 * num_p * (2 * num_v + num_p + 1) * world.num_admissible
    return "dense" if dense_bytes <= config.dense_tables_max_bytes else "sparse"


def view_tables(world: World, config: StaticConfig, params: Params) -> planner.Tables:
    """The view tables of (world, config, params.model) in the layout ``config.view_layout``
    (:func:`planner.build_sparse_view_tables` or :func:`planner.build_view_tables`), cached for
    the last few combinations.

    The key is the world object's identity (the cache keeps it alive), the config and the model
    profile's values, so repeated small calls do not rebuild the tables.
    """
    model = canonical_params(params).model
    values = tuple(float(x) for x in jax.tree.leaves(model))
    key = (id(world), config, values)
    hit = _TABLE_CACHE.get(key)
    if hit is not None and hit[0] is world:
        _TABLE_CACHE.move_to_end(key)
        return hit[1]
    if table_layout(world, config) == "dense":
        tables = _build_dense(world, config=config, profile=model)
    else:
        tables = planner.build_sparse_view_tables(world, config, model)
    _TABLE_CACHE[key] = (world, tables)
    while len(_TABLE_CACHE) > 4:
        _TABLE_CACHE.popitem(last=False)
    return tables


def _check_inputs(world: World, config: StaticConfig, params: Params) -> None:
    if not isinstance(config, StaticConfig):
        raise ConfigError(f"config must be a StaticConfig, got {type(config).__name__}")
    if not isinstance(params, Params):
        raise ConfigError(f"params must be a Params, got {type(params).__name__}")
    for name, built in world.built_with:
        now = getattr(config, name)
        if built != now:
            raise ConfigError(
                f"the world was built with StaticConfig.{name} = {built!r} but the run uses "
                f"{now!r}; build the world with the same config"
            )
    check_compatible(config, params)
    planner.check_score_kernel(config.score_kernel)  # first: a kernel off a GPU says so
    planner.check_score_precision(config.score_precision)


def canonical_params(params: Params) -> Params:
    """Params with every leaf a concrete f32 (bool for switches) array, so that new values of any
    Python or NumPy type reuse the same compilation."""

    def conv(x):
        if isinstance(x, (bool, np.bool_)) or np.dtype(getattr(x, "dtype", float)) == np.bool_:
            return jnp.asarray(x, bool)
        return jnp.asarray(x, jnp.float32)

    return jax.tree.map(conv, params)


def check_abstract_run(
    world: World, config: StaticConfig, params: Params, num_episodes, first_episode
) -> None:
    """The checks of an abstract-mode run's arguments (ConfigError naming the field)."""
    _check_inputs(world, config, params)
    if not isinstance(num_episodes, (int, np.integer)) or num_episodes < 1:
        raise ConfigError(f"num_episodes = {num_episodes!r} must be an int >= 1")
    if not isinstance(first_episode, (int, np.integer)) or first_episode < 0:
        raise ConfigError(f"first_episode = {first_episode!r} must be an int >= 0")
    enabled = params.attention.enabled
    if not isinstance(enabled, jax.core.Tracer) and bool(np.any(enabled)):
        raise ConfigError(
            "Params.attention.enabled = True needs frames: abstract episodes have no images; "
            "run rendered episodes (jaxsearch.rendered.RenderedSearch, or jaxsearch run "
            "--mode rendered --attention)"
        )


def run_episodes(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes: int,
    first_episode: int = 0,
) -> EpisodeResult:
    """Run ``num_episodes`` independent randomized episodes in one call.

    Episode i (counting from ``first_episode``) uses ``fold_in(key, i)``, so splitting a run into
    chunks with the matching ``first_episode`` gives exactly the same episodes.  Compiles once per
    (world shapes, config, num_episodes); new keys, params and first_episode reuse the compilation.

    Returns an :class:`EpisodeResult` whose fields have a leading axis of length ``num_episodes``.
    """
    check_abstract_run(world, config, params, num_episodes, first_episode)
    episodes = jnp.arange(num_episodes, dtype=jnp.int32) + jnp.int32(first_episode)
    params = canonical_params(params)
    tables = view_tables(world, config, params)
    return _run_with_tables(key, world, tables, params, episodes, config)
