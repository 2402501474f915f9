"""World: the static voxel grids of a scene (built once per scene, then shared by all episodes).

A :class:`World` is a pytree of arrays (traced, so a new scene of the same shape does not
recompile) with the voxel size and name as static metadata.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.config import StaticConfig
from jaxsearch.planner import geodesic_distance_field, visibility_table
from jaxsearch.scenes.mjcf import SceneError  # one error type for all scenes
from jaxsearch.scenes.procedural import SceneSpec

# StaticConfig fields that a World's grids depend on (checked again when episodes run)
WORLD_CONFIG_FIELDS = (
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
        built_with: the StaticConfig fields the grids depend on, as (name, value) pairs; static.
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
    ],
    meta_fields=["voxel_size", "name", "built_with"],
)


def admissible_mask(occupancy: np.ndarray, voxel_size: float, config: StaticConfig) -> np.ndarray:
    """Target-admissible voxels bool[X, Y, Z]: free, centre within the height band, and resting
    on a supporting surface (occupied voxel or the floor) at most ``support_band_m`` below."""
    _, _, nz = occupancy.shape
    z_idx = np.arange(nz)
    # highest occupied index strictly below each voxel (-1 = the floor)
    occ_idx = np.where(occupancy, z_idx[None, None, :], -1)
    below = np.maximum.accumulate(occ_idx, axis=2)
    below = np.concatenate([np.full(below.shape[:2] + (1,), -1), below[:, :, :-1]], axis=2)
    support_top = (below + 1) * voxel_size  # height of the surface under each voxel
    center_z = (z_idx + 0.5) * voxel_size
    gap = center_z[None, None, :] - support_top
    lo, hi = config.target_height_band_m
    band = (center_z >= lo) & (center_z <= hi)
    return ~occupancy & (gap <= config.support_band_m + 1e-9) & band[None, None, :]


def inflate(blocked: np.ndarray, radius_cells: float) -> np.ndarray:
    """Cells within ``radius_cells`` (centre to centre) of a blocked cell, bool[X, Y]."""
    out = blocked.copy()
    r = int(math.floor(radius_cells))
    nx, ny = blocked.shape
    for dx in range(-r, r + 1):
        for dy in range(-r, r + 1):
            if dx * dx + dy * dy > radius_cells**2 or (dx == 0 and dy == 0):
                continue
            src = blocked[max(0, -dx) : nx - max(0, dx), max(0, -dy) : ny - max(0, dy)]
            out[max(0, dx) : nx - max(0, -dx), max(0, dy) : ny - max(0, -dy)] |= src
    return out


def build_world(spec: SceneSpec, config: StaticConfig) -> World:
    """Voxelize a procedural scene and derive admissible voxels, floor map, positions, travel."""
    from jaxsearch.scenes import scene_from_spec, voxelize

    return voxelize(scene_from_spec(spec), config)


def floor_map(
    occupancy: np.ndarray, voxel_size: float, config: StaticConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(free bool[X, Y], lattice cells i32[P, 2]): floor cells where the robot's centre may stand
    and the candidate cells.  A cell is free when no occupied voxel below ``robot_height_m`` has
    its centre within ``robot_radius_m`` plus half a voxel, so the robot's disc clears every
    obstacle to within half a voxel (checked analytically in ``scenes.validate``)."""
    low = int(math.ceil(config.robot_height_m / voxel_size))
    blocked = occupancy[:, :, :low].any(axis=2)
    free = ~inflate(blocked, config.robot_radius_m / voxel_size + 0.5)
    return free, _lattice_cells(free, voxel_size, config.position_spacing_m)


def build_world_from_grid(
    occupancy: np.ndarray, origin: np.ndarray, voxel_size: float, config: StaticConfig, name: str
) -> World:
    """World from an occupancy grid bool[X, Y, Z] whose voxel (0,0,0) has its corner at origin."""
    occupancy = np.asarray(occupancy, dtype=bool)
    if abs(voxel_size - config.voxel_size_m) > 1e-9:
        raise SceneError(
            f"scene voxel size {voxel_size} m differs from StaticConfig.voxel_size_m = "
            f"{config.voxel_size_m} m"
        )
    adm = admissible_mask(occupancy, voxel_size, config)
    adm_index = np.flatnonzero(adm.ravel()).astype(np.int32)
    if adm_index.size == 0:
        raise SceneError(f"scene {name!r} has no target-admissible voxels")
    ijk = np.stack(np.unravel_index(adm_index, occupancy.shape), axis=-1)
    adm_centers = (origin + (ijk + 0.5) * voxel_size).astype(np.float32)

    free, cells = floor_map(occupancy, voxel_size, config)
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
    cams = np.column_stack([positions, np.full(len(positions), config.camera_height_m)])
    visible = visibility_table(
        jnp.asarray(occupancy),
        jnp.asarray(origin, jnp.float32),
        float(voxel_size),
        jnp.asarray(cams, jnp.float32),
        jnp.asarray(adm_centers),
        float(config.max_range_m),
        config.ray_samples,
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
        visible=visible,
        voxel_size=float(voxel_size),
        name=name,
        built_with=tuple((f, getattr(config, f)) for f in WORLD_CONFIG_FIELDS),
    )


def _lattice_cells(free: np.ndarray, voxel_size: float, spacing: float) -> np.ndarray:
    """Free floor cells on a lattice of the given spacing (m), i32[P, 2]."""
    nx, ny = free.shape
    step = max(1, int(round(spacing / voxel_size)))
    xs = np.arange(step // 2, nx, step)
    ys = np.arange(step // 2, ny, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    cells = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    return cells[free[cells[:, 0], cells[:, 1]]].astype(np.int32)


def load_world(name: str, config: StaticConfig) -> World:
    """World of a scene: a built-in procedural name (``room``, ``office``, ``floor``,
    ``random:SEED[:WxD]``), a built-in MJCF office, or a path to any MJCF file."""
    from jaxsearch.scenes import resolve, voxelize

    return voxelize(resolve(name), config)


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
