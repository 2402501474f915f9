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
    """Per-position view geometry over the admissible voxels, stacked for one product per step.

    Attributes:
        scoring: f32[2 P V + P, A].  Rows [j V + v] hold b of view v at position j (zero outside
            the influence range Psi); rows [P V + j V + v] the indicator of Psi for that view; rows
            [2 P V + j] the indicator of the union of all influence ranges at position j.  One
            product ``scoring @ p`` gives every quantity the planner needs (vmapped over episodes
            it becomes a single matrix-matrix product).
        num_positions, num_views: P and V (static).
    """

    scoring: jax.Array
    num_positions: int
    num_views: int

    def b(self, position: jax.Array, view: jax.Array) -> jax.Array:
        """Model detection function f32[A] of one view at one position."""
        return self.scoring[position * self.num_views + view]

    def b_position(self, position: jax.Array) -> jax.Array:
        """f32[V, A] detection function of every view at one position."""
        v = self.num_views
        return jax.lax.dynamic_slice_in_dim(self.scoring, position * v, v, axis=0)

    def union(self) -> jax.Array:
        """f32[P, A] indicator of the union of influence ranges at each position."""
        return self.scoring[2 * self.num_positions * self.num_views :]


jax.tree_util.register_dataclass(
    ViewTables, data_fields=["scoring"], meta_fields=["num_positions", "num_views"]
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
    union = jnp.max(inside, axis=1)
    num_p, num_v, num_a = b.shape
    scoring = jnp.concatenate(
        [b.reshape(num_p * num_v, num_a), inside.reshape(num_p * num_v, num_a), union], axis=0
    )
    return ViewTables(scoring=scoring, num_positions=num_p, num_views=num_v)


class Scores(NamedTuple):
    """Everything the planner reads off one product with the belief.

    detect: f32[P, V] P_Psi(f) = sum_i p_i b_i (eq. 1); cover: f32[P, V] sum over Psi_f of p;
    union: f32[P] sum of p over the union of influence ranges at each position.
    """

    detect: jax.Array
    cover: jax.Array
    union: jax.Array


def score_all(tables: ViewTables, p: jax.Array) -> Scores:
    """Score every view at every position against the belief p: f32[A] (full f32 precision)."""
    num_p, num_v = tables.num_positions, tables.num_views
    s = jnp.matmul(tables.scoring, p, precision=jax.lax.Precision.HIGHEST)
    pv = num_p * num_v
    return Scores(
        detect=s[:pv].reshape(num_p, num_v),
        cover=s[pv : 2 * pv].reshape(num_p, num_v),
        union=s[2 * pv :],
    )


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
