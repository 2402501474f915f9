"""World: the static voxel grids of a scene (built once per scene, then shared by all episodes).

A :class:`World` is a pytree of arrays (traced, so a new scene of the same shape does not
recompile) with the voxel size and name as static metadata.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import disk_cache, geometry
from jaxsearch.config import StaticConfig
from jaxsearch.errors import SceneError, check_range
from jaxsearch.grids import admissible_mask, floor_map
from jaxsearch.params import CAMERA_HEIGHT_M

# what a World's grids depend on, in World.built_with's order (checked again when episodes run):
# StaticConfig fields, and the camera height its lines of sight are marched from
# (Params.view.camera_height_m)
WORLD_FIELDS = (
    "voxel_size_m",
    "camera_height_m",
    "max_range_m",
    "robot_radius_m",
    "robot_height_m",
    "position_spacing_m",
    "support_band_m",
    "target_height_band_m",
)


@dataclasses.dataclass(frozen=True)
class World:
    """Static grids of one scene.

    Attributes:
        occupancy: bool[X, Y, Z] obstacle voxels.
        origin: f32[3] world coordinates (m) of the outer corner of voxel (0, 0, 0).
        admissible_index: i32[A] flat (C-order) indices of the target-admissible voxels.
        admissible_centers: f32[A, 3] their centres (m).
        floor_free: bool[X, Y] cells where the robot's centre may stand (inflated by its radius).
        positions: f32[P, 2] candidate robot positions (m), all mutually reachable.
        position_yaw: f32[P] heading (rad) the robot parks with at each position.
        travel_distance_m: f32[P, P] free-space path length between positions (m).
        visible: bool[P, A] line of sight from the camera at each position to each admissible
            voxel (ray marched once per scene; False beyond ``max_range_m``).
        voxel_size: edge of a voxel (m); static.
        name: scene name; static.
        built_with: what the grids depend on, as (name, value) pairs; static: the StaticConfig
            fields, and ``camera_height_m``, the camera height (m) the lines of sight are
            marched from (a run's ``Params.view.camera_height_m`` must equal it).
        probes_seen: u8[P, A] how many of the eight probe points of a target cube centred on
            each voxel (:func:`jaxsearch.geometry.cube_probe_points`) the camera at each
            position has a line of sight to, counted where ``visible`` holds (0 elsewhere), for
            b's hidden term; None in a world built without them (:func:`with_probes` adds
            them): every target whose centre is seen then counts as wholly seen.
        mapping: the :class:`jaxsearch.boundaries.MapTables` of unknown-boundary search, or
            None in a world built without them (:func:`jaxsearch.boundaries.with_map` adds
            them).
    """

    occupancy: jax.Array
    origin: jax.Array
    admissible_index: jax.Array
    admissible_centers: jax.Array
    floor_free: jax.Array
    positions: jax.Array
    position_yaw: jax.Array
    travel_distance_m: jax.Array
    visible: jax.Array
    voxel_size: float
    name: str
    built_with: tuple
    probes_seen: jax.Array | None = None
    mapping: object | None = None

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self.occupancy.shape)

    @property
    def num_admissible(self) -> int:
        return int(self.admissible_index.shape[0])

    @property
    def num_positions(self) -> int:
        return int(self.positions.shape[0])


jax.tree_util.register_dataclass(
    World,
    data_fields=[
        "occupancy",
        "origin",
        "admissible_index",
        "admissible_centers",
        "floor_free",
        "positions",
        "position_yaw",
        "travel_distance_m",
        "visible",
        "probes_seen",
        "mapping",
    ],
    meta_fields=["voxel_size", "name", "built_with"],
)


def build_world_from_grid(
    occupancy: np.ndarray,
    origin: np.ndarray,
    voxel_size: float,
    config: StaticConfig,
    name: str,
    camera_height_m: float = CAMERA_HEIGHT_M,
) -> World:
    """World from an occupancy grid bool[X, Y, Z] whose voxel (0,0,0) has its corner at origin,
    its lines of sight marched from a camera ``camera_height_m`` (m) above each position."""
    _check_camera_height(camera_height_m)
    occupancy = np.asarray(occupancy, dtype=bool)
    if abs(voxel_size - config.voxel_size_m) > 1e-9:
        raise SceneError(
            f"scene voxel size {voxel_size} m differs from StaticConfig.voxel_size_m = "
            f"{config.voxel_size_m} m"
        )
    adm = admissible_mask(occupancy, voxel_size, config, float(origin[2]))
    adm_index = np.flatnonzero(adm.ravel()).astype(np.int32)
    if adm_index.size == 0:
        raise SceneError(f"scene {name!r} has no target-admissible voxels")
    ijk = np.stack(np.unravel_index(adm_index, occupancy.shape), axis=-1)
    adm_centers = (origin + (ijk + 0.5) * voxel_size).astype(np.float32)

    free, cells = floor_map(occupancy, voxel_size, config, float(origin[2]))
    if len(cells) == 0:
        raise SceneError(
            f"scene {name!r} has no free floor for the robot (radius {config.robot_radius_m} m)"
        )
    dist = np.asarray(
        geodesic_distance_field(jnp.asarray(free), jnp.asarray(cells, jnp.int32), voxel_size)
    )
    travel = dist[:, cells[:, 0], cells[:, 1]]
    reach = np.isfinite(travel)
    keep = reach[int(np.argmax(reach.sum(axis=1)))]
    cells, travel = cells[keep], travel[np.ix_(keep, keep)]
    positions = origin[:2] + (cells + 0.5) * voxel_size
    cams = np.column_stack([positions, np.full(len(positions), camera_height_m)])
    vis_inputs = (
        occupancy,
        np.asarray(origin, np.float32),
        float(voxel_size),
        cams.astype(np.float32),
        adm_centers,
        float(config.max_range_m),
        config.ray_samples,
    )
    visible = disk_cache.cached(  # the slowest part of a world (a ray per voxel and position)
        "visibility", vis_inputs, lambda: visibility_table(*vis_inputs)
    )
    return World(
        occupancy=jnp.asarray(occupancy),
        origin=jnp.asarray(origin, jnp.float32),
        admissible_index=jnp.asarray(adm_index),
        admissible_centers=jnp.asarray(adm_centers),
        floor_free=jnp.asarray(free),
        positions=jnp.asarray(positions, jnp.float32),
        position_yaw=jnp.zeros(len(cells), jnp.float32),
        travel_distance_m=jnp.asarray(travel, jnp.float32),
        visible=jnp.asarray(visible),
        voxel_size=float(voxel_size),
        name=name,
        built_with=tuple(
            (f, float(camera_height_m) if f == "camera_height_m" else getattr(config, f))
            for f in WORLD_FIELDS
        ),
    )


def _check_camera_height(camera_height_m: float) -> None:
    """ConfigError unless a world's camera height is a number in (0, 10] m."""
    check_range("world", "camera_height_m", camera_height_m, 0.0, 10.0, lo_open=True)


def camera_height(world: World) -> float:
    """The camera height (m) the world's lines of sight were marched from."""
    return float(dict(world.built_with)["camera_height_m"])


def target_clearance(world: World, half_m: float) -> np.ndarray:
    """bool[A]: admissible voxels where a cube of half edge ``half_m`` centred on the voxel
    centre, at any yaw, stays above the floor and clear of obstacles (no occupied voxel centre
    within +-half_m * sqrt(2) horizontally and +-half_m vertically).  Rendered mode draws
    targets from these, so that the rendered cube never sinks into furniture."""
    occ = np.asarray(world.occupancy)
    vs = world.voxel_size
    r_h = int(np.floor(half_m * np.sqrt(2.0) / vs + 0.5))
    r_v = int(np.floor(half_m / vs + 0.5))
    padded = np.pad(occ, ((r_h, r_h), (r_h, r_h), (r_v, r_v))).astype(np.int32)
    s = np.pad(padded.cumsum(0).cumsum(1).cumsum(2), ((1, 0), (1, 0), (1, 0)))
    a0, b0, c0 = np.unravel_index(np.asarray(world.admissible_index), occ.shape)
    a1, b1, c1 = a0 + 2 * r_h + 1, b0 + 2 * r_h + 1, c0 + 2 * r_v + 1
    count = (
        s[a1, b1, c1]
        - s[a0, b1, c1]
        - s[a1, b0, c1]
        - s[a1, b1, c0]
        + s[a0, b0, c1]
        + s[a0, b1, c0]
        + s[a1, b0, c0]
        - s[a0, b0, c0]
    )
    above_floor = np.asarray(world.admissible_centers)[:, 2] >= half_m
    return (count == 0) & above_floor


def restrict(world: World, keep) -> World:
    """The world whose admissible voxels are only those where ``keep`` (bool[A]) holds: the
    belief, the targets drawn and the visibility table then cover those voxels alone (the
    others hold no probability, so no update can ever give them any).  Indices into the result
    are positions among the kept voxels, in the original order."""
    keep = np.asarray(keep)
    if keep.shape != (world.num_admissible,) or keep.dtype != bool:
        raise ValueError(
            f"keep has shape {keep.shape} and dtype {keep.dtype}; expected bool "
            f"({world.num_admissible},), one per admissible voxel"
        )
    if not keep.any():
        raise SceneError(f"scene {world.name!r}: no admissible voxel is kept")
    idx = np.flatnonzero(keep)
    return dataclasses.replace(
        world,
        admissible_index=world.admissible_index[idx],
        admissible_centers=world.admissible_centers[idx],
        visible=world.visible[:, idx],
        probes_seen=None if world.probes_seen is None else world.probes_seen[:, idx],
    )


NUM_PROBES = 8


def seen_fraction(world: World) -> jax.Array | None:
    """f32[P, A]: the share of each voxel's probe points seen from each position
    (``probes_seen`` / 8), or None for a world without probes."""
    if world.probes_seen is None:
        return None
    return world.probes_seen.astype(jnp.float32) / NUM_PROBES


def with_probes(world: World, half_m: float, chunk: int = 8192) -> World:
    """``world`` with ``probes_seen`` for a target cube of half edge ``half_m`` (m): the eight
    probes' lines of sight, marched as ``visible`` is (the camera height and ray samples the
    world was built with) and only where ``visible`` holds (elsewhere b is 0 whatever the probes
    say, and the count is 0); ``chunk`` pairs of position and voxel at a time.  Cached on disk
    like ``visible``."""
    built = dict(world.built_with)
    samples = int(math.ceil(built["max_range_m"] / (0.5 * world.voxel_size)))
    cams = np.column_stack(
        [np.asarray(world.positions), np.full(world.num_positions, built["camera_height_m"])]
    ).astype(np.float32)
    probes = np.asarray(geometry.cube_probe_points(world.admissible_centers, half_m))
    visible = np.asarray(world.visible)
    inputs = (
        np.asarray(world.occupancy),
        np.asarray(world.origin, np.float32),
        float(world.voxel_size),
        cams,
        probes,
        visible,
        samples,
    )

    def count() -> np.ndarray:
        pos, vox = np.nonzero(visible)
        n = -(-len(pos) // chunk) * chunk if len(pos) else 0
        pos, vox = np.resize(pos, n), np.resize(vox, n)  # pad by repeating: one compilation
        seen = _pair_probes_seen(
            *(jnp.asarray(x) for x in inputs[:2]), inputs[2],
            jnp.asarray(cams[pos].reshape(-1, chunk, 3)),
            jnp.asarray(probes[vox].reshape(-1, chunk, NUM_PROBES, 3)), samples,
        )  # fmt: skip
        out = np.zeros(visible.shape, np.uint8)
        out[pos, vox] = np.asarray(seen).reshape(-1)
        return out

    seen = disk_cache.cached("probes", inputs, count)
    return dataclasses.replace(world, probes_seen=jnp.asarray(seen, jnp.uint8))


@functools.partial(jax.jit, static_argnames=("voxel_size", "samples"))
def _pair_probes_seen(occupancy, origin, voxel_size, cams, probes, samples) -> jax.Array:
    """u8[C, K]: how many of the probes f32[C, K, 8, 3] each camera f32[C, K, 3] sees."""

    def one(cam, pts):
        return geometry.line_of_sight(occupancy, origin, voxel_size, cam, pts, samples).sum()

    per_chunk = jax.vmap(one)
    return jax.lax.map(lambda a: per_chunk(*a), (cams, probes)).astype(jnp.uint8)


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
