"""Search with unknown boundaries (the paper's section V; ``StaticConfig.boundaries``
"unknown"): the robot's map, its search region, the primary scan and where it may move.

The truth (target pose, true occupancy) is that of known-boundary search; only the robot's
knowledge is partial.  Per episode, of static shape (N = X * Y * Z voxels, C order):

* **The map** u8[N]: each voxel unknown (0), known free (1) or known occupied (2).  A look
  maps the voxels whose centres lie inside its frustum and within the stereo range
  (``StaticConfig.max_range_m``) with a line of sight from the optical centre
  (:func:`jaxsearch.known_map.sees_voxels`, tabulated per position in :class:`MapTables`).
  Where the robot stands it knows the near field (``StaticConfig.near_field_m``), which the
  camera cannot see.
* **The region** bool[N]: the known free voxels inside the union of the viewing spheres
  (``Params.viewing_radius_m``) of the positions visited so far that a 6-connected path of
  such voxels links to a visited camera (:func:`jaxsearch.region.flood_fill`).  It never
  passes an obstacle, nor unknown space: a door must be seen open.  The map and the region
  only grow.
* **The belief** over the admissible voxels is zero outside the region.  The prior is uniform
  over the grid's A admissible voxels with ``Params.p_out`` outside them, and every update
  scales the voxels outside the region together with p_out, so a voxel that joins the region
  takes exactly its prior share of p_out: p_out / (n_out + p_out0 A / (1 - p_out0)), n_out the
  admissible voxels still outside (:func:`admitted`).  sum p + p_out = 1 throughout.
* **Moves** go only to positions reachable over the known floor: cells whose robot disc
  (radius ``robot_radius_m`` plus half a voxel, up to ``robot_height_m``) is wholly known free,
  as :func:`jaxsearch.grids.floor_map` judges the true floor; travel is the shortest path over
  that floor (``known_travel_m``: infinite where unreachable).
* **The primary scan**: at the start position, before the look-move loop, up to
  ``StaticConfig.primary_scan_looks`` looks, each with the view whose frustum, within the
  stereo range, covers the most voxels that neither the near field nor an earlier scan view
  covered (ties: lowest index), until a view would cover none.  The robot chooses them before
  it has seen anything, so the choice uses geometry alone, not what the views will see (the
  scene's occupancy); the sequence depends only on the start position and is tabulated
  (``MapTables.scan_views``).  Its looks are ordinary looks: each can find the target and each
  updates the belief.

A look maps first, then its region grows and admits its new voxels, then eq. (2) takes the
miss over the region (so a voxel the look saw for the first time is updated by it).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import belief, disk_cache, geometry, known_map, region
from jaxsearch.config import Params, StaticConfig, ViewGeometry, view_angles
from jaxsearch.known_map import FREE, OCCUPIED, UNKNOWN
from jaxsearch.known_travel import known_floor, known_travel, travel_row
from jaxsearch.world import World

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "MapStart",
    "MapTables",
    "admitted",
    "camera_d2",
    "grow_region",
    "known_floor",
    "known_travel",
    "look_seen",
    "mark",
    "near_field",
    "scanning",
    "sphere_of",
    "start",
    "travel_row",
    "view_cover",
    "viewing_spheres",
    "with_scan",
    "with_map",
]


@dataclasses.dataclass(frozen=True)
class MapTables:
    """What the unknown-boundary episodes of one scene share (:func:`with_map` builds it).

    Attributes:
        sees: bool[P, N] line of sight from the camera at each position to each voxel centre of
            the grid within ``max_range_m`` (:func:`jaxsearch.known_map.sees_voxels`); bool[P, 0]
            where the looks map from depth frames instead (``with_map(lines_of_sight=False)``).
        scan_views: i32[P, K] the primary scan's views from each start position, K =
            ``primary_scan_looks``; -1 once no view would map anything new.
        free_voxels: i32[] the grid's truly free voxels (the denominator of the map's share).
        tilt_rad: f32[T] the view grid's tilts (rad) the scan and the looks' frustums are for
            (``Params.view.tilt_rad`` of the runs: checked when concrete).
    """

    sees: jax.Array
    scan_views: jax.Array
    free_voxels: jax.Array
    tilt_rad: jax.Array


jax.tree_util.register_dataclass(
    MapTables, data_fields=["sees", "scan_views", "free_voxels", "tilt_rad"], meta_fields=[]
)


def _built(world: World, name: str):
    return dict(world.built_with)[name]


def cameras(world: World) -> jax.Array:
    """f32[P, 3]: the optical centre at each position (m)."""
    height = _built(world, "camera_height_m")
    return geometry.camera_position(world.positions, height)


def with_map(
    world: World,
    config: StaticConfig,
    lines_of_sight: bool = True,
    view: ViewGeometry | None = None,
) -> World:
    """``world`` with the :class:`MapTables` of unknown-boundary search (``World.mapping``),
    for the views of ``config`` and ``view`` (default :class:`ViewGeometry`'s tilts) and
    ``config``'s primary scan.  The lines of sight (one ray per voxel and
    position) are cached on disk like ``World.visible``; ``lines_of_sight`` False leaves them
    out (``sees`` bool[P, 0]) for searches whose looks map from their frames' depth
    (:class:`jaxsearch.rendered.RenderedSearch`, a robot session)."""
    tilts = jnp.asarray((view or ViewGeometry()).tilt_rad, jnp.float32)
    scan = _scan_table(world, config, view_angles(config, tilts))
    free = jnp.int32(np.size(world.occupancy) - int(np.asarray(world.occupancy).sum()))
    if not lines_of_sight:
        empty = jnp.zeros((world.num_positions, 0), bool)
        return dataclasses.replace(world, mapping=MapTables(empty, scan, free, tilts))
    inputs = (
        np.asarray(world.occupancy),
        np.asarray(world.origin, np.float32),
        float(world.voxel_size),
        np.asarray(cameras(world)),
        float(config.max_range_m),
        config.ray_samples,
    )

    def compute():
        sees = _sees_table(*(jnp.asarray(x) for x in inputs[:2]), *inputs[2:3],
                           jnp.asarray(inputs[3]), *inputs[4:])  # fmt: skip
        return {"sees": np.asarray(sees).reshape(len(inputs[3]), -1)}

    sees = jnp.asarray(disk_cache.cached_arrays("map_sees", inputs, compute)["sees"])
    return dataclasses.replace(world, mapping=MapTables(sees, scan, free, tilts))


@functools.partial(jax.jit, static_argnames=("voxel_size", "max_range", "samples"))
def _sees_table(occupancy, origin, voxel_size, cams, max_range, samples) -> jax.Array:
    """bool[P, X, Y, Z]: :func:`jaxsearch.known_map.sees_voxels` from each camera."""
    return jax.lax.map(
        lambda cam: known_map.sees_voxels(occupancy, origin, voxel_size, cam, max_range, samples),
        cams,
    )


def _axes(world: World, angles: jax.Array, position, view) -> jax.Array:
    return geometry.camera_axes(world.position_yaw[position], angles[view, 0], angles[view, 1])


def look_seen(world: World, config: StaticConfig, sees_row: jax.Array, position, view) -> jax.Array:
    """bool[N]: the voxels a look from ``position`` (i32[]) with ``view`` (i32[]) maps: those
    of ``sees_row`` (bool[N], the position's lines of sight) inside the view's frustum (the
    view grid of the world's map tables, ``MapTables.tilt_rad``)."""
    angles = _map_angles(world, config)
    cam = cameras(world)[position]
    frustum = known_map.in_view(
        world.shape, world.origin, world.voxel_size, cam,
        _axes(world, angles, position, view), config.fov_h_rad, config.fov_v_rad,
    )  # fmt: skip
    return sees_row & frustum.reshape(-1)


def _map_angles(world: World, config: StaticConfig) -> jax.Array:
    """f32[V, 2]: the view grid of the world's map tables."""
    return view_angles(config, world.mapping.tilt_rad)


def near_field(world: World, config: StaticConfig, position) -> jax.Array:
    """bool[N]: the voxels the robot knows where it stands at ``position`` (i32[]): centres
    within ``config.near_field_m`` (horizontally) of it and below ``robot_height_m``."""
    nx, ny, nz = world.shape
    o, vs = world.origin, world.voxel_size
    xy = world.positions[position]
    dx = o[0] + (jnp.arange(nx, dtype=jnp.float32) + 0.5) * vs - xy[0]
    dy = o[1] + (jnp.arange(ny, dtype=jnp.float32) + 0.5) * vs - xy[1]
    z = o[2] + (jnp.arange(nz, dtype=jnp.float32) + 0.5) * vs
    near = dx[:, None] ** 2 + dy[None, :] ** 2 <= config.near_field_m**2  # X, Y
    low = z < _built(world, "robot_height_m")
    return (near[:, :, None] & low[None, None, :]).reshape(-1)


def mark(known: jax.Array, seen: jax.Array, occupancy: jax.Array) -> jax.Array:
    """u8[N]: the map ``known`` with the voxels of ``seen`` (bool[N]) known free or occupied
    as the true ``occupancy`` (bool[X, Y, Z]) says."""
    truth = jnp.where(occupancy.reshape(-1), OCCUPIED, FREE).astype(jnp.uint8)
    return jnp.where(seen, truth, known)


def _camera_voxels(world: World) -> jax.Array:
    """i32[P]: the flat index of each position's camera voxel (-1 outside the grid)."""
    shape = jnp.asarray(world.shape)
    idx = geometry.point_to_voxel(cameras(world), world.origin, world.voxel_size)
    inside = jnp.all((idx >= 0) & (idx < shape), axis=-1)
    flat = (idx[:, 0] * shape[1] + idx[:, 1]) * shape[2] + idx[:, 2]
    return jnp.where(inside, flat, -1)


def camera_d2(world: World) -> jax.Array:
    """f32[P, N]: the squared distance (m^2) from each position's camera to each voxel centre."""
    centres = geometry.voxel_centres(world.shape, world.origin, world.voxel_size)
    return jnp.sum((centres[None] - cameras(world)[:, None]) ** 2, axis=-1)


def viewing_spheres(world: World, params: Params) -> jax.Array:
    """bool[P, N]: the voxel centres within ``params.viewing_radius_m`` of each position's
    camera (its viewing sphere)."""
    return camera_d2(world) <= jnp.asarray(params.viewing_radius_m, jnp.float32) ** 2


def sphere_of(world: World, params: Params, position) -> jax.Array:
    """bool[N]: the viewing sphere of the camera at ``position`` (i32[]), the row of
    :func:`viewing_spheres`: under ``vmap`` over episodes the table does not depend on the
    episode, so it is computed once a call and each episode gathers its row."""
    return viewing_spheres(world, params)[position]


def grow_region(
    known: jax.Array, old: jax.Array, within: jax.Array, visited: jax.Array, world: World
) -> jax.Array:
    """bool[N]: the region for the map ``known`` (u8[N]): the known free voxels inside
    ``within`` (bool[N], the union of the ``visited`` positions' viewing spheres; visited:
    bool[P]) that known free voxels inside it connect to a visited camera, grown from the
    ``old`` region (bool[N]), and the old region itself: a region only grows, also where a depth
    frame relabels one of its voxels occupied (:mod:`jaxsearch.depth_map`; its mass stays, as
    the belief's everywhere in the region)."""
    cams = _camera_voxels(world)
    n = known.shape[0]
    seeds = old | jnp.zeros((n,), bool).at[jnp.where(cams >= 0, cams, n)].max(visited, mode="drop")
    passable = (known == FREE) & within
    grown = region.flood_fill(passable.reshape(world.shape), seeds.reshape(world.shape))
    return grown.reshape(-1) | old


def admitted(
    p: jax.Array,
    p_out: jax.Array,
    old: jax.Array,
    new: jax.Array,
    world: World,
    params: Params,
) -> tuple[jax.Array, jax.Array]:
    """(p', p_out'): the belief (f32[A], p_out f32[]) after the region grew from ``old`` to
    ``new`` (bool[N] each): each admissible voxel that joined takes its prior share of p_out
    (see the module docstring; :func:`jaxsearch.belief.admit_from_outside`)."""
    was = old[world.admissible_index]
    joining = new[world.admissible_index] & ~was
    num_a = jnp.float32(world.num_admissible)
    p0 = jnp.asarray(params.p_out, jnp.float32)
    outside = num_a - jnp.sum(was, dtype=jnp.float32) + p0 * num_a / (1.0 - p0)
    return belief.admit_from_outside(p, p_out, joining, outside)


@dataclasses.dataclass(frozen=True)
class MapStart:
    """An unknown-boundary episode's map state at its start position (no leading axis).

    Attributes:
        known: u8[N] the map (the near field); region: bool[N]; within: bool[N] the start's
        viewing sphere; visited: bool[P]; p: f32[A], p_out: f32[] the belief over the region;
        travel: f32[P] known travel (m).
    """

    known: jax.Array
    region: jax.Array
    within: jax.Array
    visited: jax.Array
    p: jax.Array
    p_out: jax.Array
    travel: jax.Array


def start(world: World, config: StaticConfig, params: Params, position) -> MapStart:
    """The map, region and belief of an episode that starts at ``position`` (i32[])."""
    n = int(np.prod(world.shape))
    known = mark(jnp.zeros((n,), jnp.uint8), near_field(world, config, position), world.occupancy)
    visited = jnp.zeros((world.num_positions,), bool).at[position].set(True)
    within = sphere_of(world, params, position)
    reg = grow_region(known, jnp.zeros((n,), bool), within, visited, world)
    p0 = jnp.zeros((world.num_admissible,), jnp.float32)
    p, p_out = admitted(p0, jnp.float32(1.0), jnp.zeros((n,), bool), reg, world, params)
    travel = known_travel(known, world, position)
    return MapStart(known, reg, within, visited, p, p_out, travel)


def scanning(state, world: World, config: StaticConfig) -> jax.Array:
    """bool[]: the episode's next look belongs to its primary scan (unknown boundaries): no
    move yet, every look so far a scan look, and the scan has a view left."""
    k = config.primary_scan_looks
    if config.boundaries != "unknown" or k == 0:
        return jnp.bool_(False)
    view = world.mapping.scan_views[state.position, jnp.minimum(state.scan_looks, k - 1)]
    return (
        (state.moves == 0)
        & (state.scan_looks == state.actions)
        & (state.scan_looks < k)
        & (view >= 0)
    )


def with_scan(state, action, world: World, config: StaticConfig):
    """The :class:`~jaxsearch.types.Action` of an episode (unbatched) with the primary scan
    first: while :func:`scanning`, a look with the scan's next view, whatever the policy
    decided; otherwise ``action``."""
    if config.boundaries != "unknown" or config.primary_scan_looks == 0:
        return action
    k = config.primary_scan_looks
    view = world.mapping.scan_views[state.position, jnp.minimum(state.scan_looks, k - 1)]
    scan = scanning(state, world, config)
    return type(action)(
        move=action.move & ~scan,
        position=action.position,
        view=jnp.where(scan, jnp.maximum(view, 0), action.view),
    )


def _scan_table(world: World, config: StaticConfig, angles: jax.Array) -> jax.Array:
    """i32[P, K]: the primary scan from each start position (see the module docstring), over
    the views (pan, tilt) of ``angles`` f32[V, 2]."""
    if config.primary_scan_looks == 0:
        return jnp.zeros((world.num_positions, 0), jnp.int32)
    return jnp.stack(
        [_scan_from(world, config, angles, jnp.int32(j)) for j in range(world.num_positions)]
    )


def view_cover(world: World, config: StaticConfig, angles: jax.Array, position, view) -> jax.Array:
    """bool[N]: the voxels whose centres lie inside the frustum of ``view`` (i32[], a row of
    ``angles`` f32[V, 2]) from ``position`` (i32[]) within the stereo range: what the look
    could map, occlusion aside."""
    cam = cameras(world)[position]
    centres = geometry.voxel_centres(world.shape, world.origin, world.voxel_size)
    near = jnp.sum((centres - cam) ** 2, axis=-1) <= config.max_range_m**2
    frustum = known_map.in_view(
        world.shape, world.origin, world.voxel_size, cam,
        _axes(world, angles, position, view), config.fov_h_rad, config.fov_v_rad,
    )  # fmt: skip
    return near & frustum.reshape(-1)


@functools.partial(jax.jit, static_argnames=("config",))
def _scan_from(world: World, config: StaticConfig, angles: jax.Array, position) -> jax.Array:
    """i32[K]: the primary scan from ``position``: each step the view that covers the most
    voxels not yet covered (:func:`view_cover`; the first of the largest), -1 once none covers
    anything new (from then on nothing changes, so every later step is -1 too)."""
    views = jnp.arange(angles.shape[0])
    cover = jax.vmap(lambda v: view_cover(world, config, angles, position, v))(views)  # V, N

    def step(covered, _):
        gain = jnp.sum(cover & ~covered[None], axis=1)
        view = jnp.argmax(gain).astype(jnp.int32)
        ok = gain[view] > 0
        covered = covered | (ok & cover[view])
        return covered, jnp.where(ok, view, -1)

    return jax.lax.scan(step, near_field(world, config, position), None,
                        length=config.primary_scan_looks)[1]  # fmt: skip
