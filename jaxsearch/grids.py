"""Grids derived from a scene's occupancy grid: target-admissible voxels, the robot's floor map
and its lattice of candidate positions (NumPy, on the host, once per scene).

A leaf module: the scenes' own checks (``jaxsearch.scenes.validate``) use the same floor map as
the :class:`~jaxsearch.world.World` without importing the world.
"""

from __future__ import annotations

import math

import numpy as np

from jaxsearch.config import StaticConfig

__all__ = ["admissible_mask", "floor_map", "inflate", "lattice_cells"]


def admissible_mask(
    occupancy: np.ndarray, voxel_size: float, config: StaticConfig, origin_z: float = 0.0
) -> np.ndarray:
    """Target-admissible voxels bool[X, Y, Z]: free, centre above the floor and within the
    height band, and resting on a supporting surface (an occupied voxel, or the floor at world
    z = 0) at most ``support_band_m`` below.  ``origin_z`` (m) is the world height of the grid's
    bottom face: a region may start below the floor, whose voxels then hold no target."""
    _, _, nz = occupancy.shape
    z_idx = np.arange(nz)
    # highest occupied index strictly below each voxel (-1 = none: the floor)
    occ_idx = np.where(occupancy, z_idx[None, None, :], -1)
    below = np.maximum.accumulate(occ_idx, axis=2)
    below = np.concatenate([np.full(below.shape[:2] + (1,), -1), below[:, :, :-1]], axis=2)
    # height of the surface under each voxel: the highest obstacle top below it, or the floor
    # (z = 0) when that is higher (nothing under the floor holds a target up)
    support_top = np.maximum(np.where(below >= 0, origin_z + (below + 1) * voxel_size, 0.0), 0.0)
    center_z = origin_z + (z_idx + 0.5) * voxel_size
    gap = center_z[None, None, :] - support_top
    lo, hi = config.target_height_band_m
    band = (center_z >= lo) & (center_z <= hi) & (center_z > 0.0)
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


def floor_map(
    occupancy: np.ndarray, voxel_size: float, config: StaticConfig, origin_z: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(free bool[X, Y], lattice cells i32[P, 2]): floor cells where the robot's centre may stand
    and the candidate cells.  A cell is free when no occupied voxel between the floor (world
    z = 0; the grid's bottom is at ``origin_z``) and ``robot_height_m`` has its centre within
    ``robot_radius_m`` plus half a voxel, so the robot's disc clears every obstacle to within
    half a voxel (checked analytically in ``scenes.validate``)."""
    first = max(0, int(math.floor(-origin_z / voxel_size + 1e-9)))
    low = int(math.ceil((config.robot_height_m - origin_z) / voxel_size))
    blocked = occupancy[:, :, first:low].any(axis=2)
    free = ~inflate(blocked, config.robot_radius_m / voxel_size + 0.5)
    return free, lattice_cells(free, voxel_size, config.position_spacing_m)


def lattice_cells(free: np.ndarray, voxel_size: float, spacing: float) -> np.ndarray:
    """Free floor cells on a lattice of the given spacing (m), i32[P, 2]."""
    nx, ny = free.shape
    step = max(1, int(round(spacing / voxel_size)))
    xs = np.arange(step // 2, nx, step)
    ys = np.arange(step // 2, ny, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    cells = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    return cells[free[cells[:, 0], cells[:, 1]]].astype(np.int32)
