"""Where to look, where to move, and travel distance along free space.

Visibility from a position does not depend on the belief, so the per-position, per-view detection
function over the admissible voxels is tabulated once per call (:func:`build_view_tables`); a step
then scores every view at the current position with one (V x A) matrix-vector product, and
where-to-move is one (P x A) matrix-vector product.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

from jaxsearch import geometry, sensor
from jaxsearch.config import DetectionProfile, Params, StaticConfig

if TYPE_CHECKING:
    from jaxsearch.world import World


@dataclasses.dataclass(frozen=True)
class ViewTables:
    """Per-position view geometry over the admissible voxels, one block of rows per position.

    Attributes:
        blocks: f32[P, 2 V + P, A].  In block j, rows [v] hold b of view v at position j (zero
            outside the influence range Psi), rows [V + v] the indicator of Psi for that view, and
            rows [2 V + k] the indicator of the union of all influence ranges at position k (the
            same in every block).  A belief at position j needs exactly block j: one product gives
            its view scores, coverages and where-to-move scores.
        num_positions, num_views: P and V (static).
    """

    blocks: jax.Array
    num_positions: int
    num_views: int

    def b(self, position: jax.Array, view: jax.Array) -> jax.Array:
        """Model detection function f32[A] of one view at one position."""
        return self.blocks[position, view]

    def b_position(self, position: jax.Array) -> jax.Array:
        """f32[V, A] detection function of every view at one position."""
        return self.blocks[position, : self.num_views]

    def union(self) -> jax.Array:
        """f32[P, A] indicator of the union of influence ranges at each position."""
        return self.blocks[0, 2 * self.num_views :]


jax.tree_util.register_dataclass(
    ViewTables, data_fields=["blocks"], meta_fields=["num_positions", "num_views"]
)


def camera_positions(world: World, config: StaticConfig) -> jax.Array:
    """Optical centres f32[P, 3] of the camera at every candidate position."""
    return geometry.camera_position(world.positions, config.camera_height_m)


@functools.partial(jax.jit, static_argnames=("voxel_size", "max_range", "samples"))
def visibility_table(
    occupancy: jax.Array,
    origin: jax.Array,
    voxel_size: float,
    cams: jax.Array,
    targets: jax.Array,
    max_range: float,
    samples: int,
) -> jax.Array:
    """bool[P, A] line of sight from each camera f32[P, 3] to each target point f32[A, 3].

    Targets farther than ``max_range`` (m) are reported not visible (no ray is marched).
    """

    def one(cam):
        vis = geometry.line_of_sight(occupancy, origin, voxel_size, cam, targets, samples)
        return vis & (jnp.linalg.norm(targets - cam, axis=-1) <= max_range)

    return jax.lax.map(one, cams)


def view_detection(
    world: World,
    config: StaticConfig,
    profile: DetectionProfile,
    cam: jax.Array,
    yaw: jax.Array,
    visible: jax.Array,
) -> jax.Array:
    """b for every view of the grid at one camera, f32[V, A]."""
    angles = jnp.asarray(config.view_angles())

    def per_view(pt):
        axes = geometry.camera_axes(yaw, pt[0], pt[1])
        coords = geometry.camera_coordinates(world.admissible_centers, cam, axes)
        return sensor.detection_probability(
            coords, visible, profile, config.fov_h_rad, config.fov_v_rad
        )

    return jax.vmap(per_view)(angles)


def build_view_tables(world: World, config: StaticConfig, profile: DetectionProfile) -> ViewTables:
    """Tabulate b, the influence ranges and their unions for all positions and views.

    Line of sight comes precomputed with the world (``World.visible``); this part depends on the
    (traced) detection profile and is cheap: elementwise over P x V x A.
    """
    cams = camera_positions(world, config)
    b = jax.lax.map(
        lambda args: view_detection(world, config, profile, *args),
        (cams, world.position_yaw, world.visible),
    )  # P, V, A
    inside = (b > 0.0).astype(jnp.float32)
    union = jnp.max(inside, axis=1)  # P, A
    num_p, num_v, num_a = b.shape
    blocks = jnp.concatenate([b, inside, jnp.broadcast_to(union, (num_p, num_p, num_a))], axis=1)
    return ViewTables(blocks=blocks, num_positions=num_p, num_views=num_v)


class Scores(NamedTuple):
    """Everything the planner reads off one product of a belief with its position's block.

    detect: f32[..., V] P_Psi(f) = sum_i p_i b_i (eq. 1) of each view at the current position;
    cover: f32[..., V] sum over Psi_f of p; union: f32[..., P] sum of p over the union of
    influence ranges at each position.
    """

    detect: jax.Array
    cover: jax.Array
    union: jax.Array


def _split(tables: ViewTables, rows: jax.Array) -> Scores:
    v = tables.num_views
    return Scores(detect=rows[..., :v], cover=rows[..., v : 2 * v], union=rows[..., 2 * v :])


def score_position(tables: ViewTables, position: jax.Array, p: jax.Array) -> Scores:
    """Scores of one belief p: f32[A] at one position (full f32 precision)."""
    rows = jnp.matmul(tables.blocks[position], p, precision=jax.lax.Precision.HIGHEST)
    return _split(tables, rows)


def score_episodes(
    tables: ViewTables, position: jax.Array, p: jax.Array, active: jax.Array, tile: int
) -> Scores:
    """Scores of a batch of beliefs, each against its own position's block (grouped product).

    Episodes are sorted by position and packed into tiles of ``tile`` episodes that share one
    position; each tile costs one (tile x A) @ (A x (2V + P)) product with its position's block,
    and empty tiles are skipped.  The work is that of the episodes' own blocks (plus padding of
    at most ``tile - 1`` episodes per position), not P times more as a product with every block
    would be.  Inactive (finished) episodes are not scored (their rows are zero).

    Args:
        position: i32[E]; p: f32[E, A]; active: bool[E]; tile: static tile size.
    Returns:
        Scores with leading axis E.
    """
    num_e, num_a = p.shape
    num_p = tables.num_positions
    rows_per = tables.blocks.shape[1]
    num_tiles = -(-num_e // tile) + num_p
    group = jnp.where(active, position, num_p).astype(jnp.int32)
    order = jnp.argsort(group, stable=True)
    sorted_group = group[order]
    counts = jnp.zeros(num_p + 1, jnp.int32).at[group].add(1)[:num_p]
    tiles_per = (counts + tile - 1) // tile
    first_tile = jnp.cumsum(tiles_per) - tiles_per
    first_rank = jnp.cumsum(counts) - counts
    live = sorted_group < num_p
    g = jnp.minimum(sorted_group, num_p - 1)
    rank = jnp.arange(num_e) - first_rank[g]
    tile_idx = jnp.where(live, first_tile[g] + rank // tile, num_tiles)
    lane = rank % tile
    tile_episode = (
        jnp.full((num_tiles, tile), num_e, jnp.int32).at[tile_idx, lane].set(order, mode="drop")
    )
    tile_position = jnp.full((num_tiles,), -1, jnp.int32).at[tile_idx].set(g, mode="drop")
    p_ext = jnp.concatenate([p, jnp.zeros((1, num_a), p.dtype)], axis=0)

    def one(t):
        pos, eps = tile_position[t], tile_episode[t]

        def work():
            block = jax.lax.dynamic_index_in_dim(tables.blocks, pos, keepdims=False)
            return jnp.matmul(p_ext[eps], block.T, precision=jax.lax.Precision.HIGHEST)

        return jax.lax.cond(pos >= 0, work, lambda: jnp.zeros((tile, rows_per), p.dtype))

    out = jax.lax.map(one, jnp.arange(num_tiles))
    rows = (
        jnp.zeros((num_e + 1, rows_per), p.dtype)
        .at[tile_episode.ravel()]
        .set(out.reshape(-1, rows_per))[:num_e]
    )
    return _split(tables, rows)


def score_all(tables: ViewTables, p: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(detect f32[P, V], cover f32[P, V], union f32[P]) of a belief p: f32[A] at every position."""
    rows = jnp.einsum("pra,a->pr", tables.blocks, p, precision=jax.lax.Precision.HIGHEST)
    s = _split(tables, rows)
    return s.detect, s.cover, s.union[0]


TIE_RTOL = 1e-5


def first_best(scores: jax.Array, rtol: float = TIE_RTOL) -> jax.Array:
    """Index of the best score, treating scores within ``rtol`` (relative) of the maximum as tied
    and taking the lowest index among them, i32[].

    Scores that are equal in exact arithmetic (two positions whose unions hold the same voxels,
    symmetric views) come out a few ulps apart in float32 depending on summation order, which
    differs between devices and libraries; this makes such ties break the same way everywhere.
    """
    best = jnp.max(scores)
    tied = scores >= best - rtol * jnp.abs(best)
    return jnp.argmax(tied).astype(jnp.int32)


def view_utilities(detect: jax.Array, cost: jax.Array) -> jax.Array:
    """E(f) = P_Psi(f) / t(f) for the views of one position: f32[V] / f32[V]."""
    return detect / cost


def must_move(cover_here: jax.Array, params: Params) -> jax.Array:
    """The move rule: True when every view here covers less than theta_move (cover: f32[V])."""
    return jnp.max(cover_here) < params.theta_move


def move_scores(
    union_prob: jax.Array, travel_m: jax.Array, here: jax.Array, params: Params
) -> jax.Array:
    """Where-to-move score of every position, f32[P]; the current one gets -inf.

    Paper: Prob_Psi_j = sum of p over the union of influence ranges at j (``union_prob``, f32[P]).
    With ``params.move_by_cost`` it is divided by (travel time + one look's time).  Unreachable
    positions (infinite ``travel_m``) get -inf.
    """
    cost = sensor.travel_time(travel_m, params) + params.look_time_s
    score = jnp.where(params.move_by_cost, union_prob / cost, union_prob)
    score = jnp.where(jnp.isfinite(travel_m), score, -jnp.inf)
    return score.at[here].set(-jnp.inf)


# --------------------------------------------------------------------------------------------
# Travel distance along free space
# --------------------------------------------------------------------------------------------

_NEIGHBOURS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


def _shift(a: jax.Array, dx: int, dy: int, fill) -> jax.Array:
    """out[x, y] = a[x + dx, y + dy], ``fill`` outside the grid."""
    nx, ny = a.shape
    padded = jnp.pad(a, 1, constant_values=fill)
    return jax.lax.dynamic_slice(padded, (1 + dx, 1 + dy), (nx, ny))


def geodesic_distance_field(free: jax.Array, sources: jax.Array, cell_size: float) -> jax.Array:
    """Shortest free-space path length (m) from each source cell to every cell, f32[S, X, Y].

    The floor map ``free`` (bool[X, Y]) is an 8-connected graph with edge lengths 1 and sqrt(2)
    cells; a diagonal step needs both orthogonal neighbours free (no corner cutting).  Computed by
    Bellman-Ford relaxation on the grid (``lax.while_loop`` until nothing changes); unreachable or
    blocked cells get +inf.  ``sources``: i32[S, 2] cell indices.
    """
    free = jnp.asarray(free, bool)
    inf = jnp.float32(jnp.inf)
    steps = []
    for dx, dy in _NEIGHBOURS:
        ok = _shift(free, dx, dy, False)
        if dx and dy:
            ok = ok & _shift(free, dx, 0, False) & _shift(free, 0, dy, False)
        steps.append((dx, dy, ok & free, math.hypot(dx, dy) * cell_size))

    def one(src):
        d0 = jnp.full(free.shape, inf).at[src[0], src[1]].set(0.0)
        d0 = jnp.where(free, d0, inf)

        def relax(d):
            best = d
            for dx, dy, ok, w in steps:
                best = jnp.minimum(best, jnp.where(ok, _shift(d, dx, dy, inf) + w, inf))
            return best

        def body(carry):
            d, _ = carry
            new = relax(d)
            return new, jnp.any(new < d)

        d, _ = jax.lax.while_loop(lambda c: c[1], body, (d0, jnp.bool_(True)))
        return d

    return jax.jit(jax.vmap(one))(jnp.asarray(sources, jnp.int32))
