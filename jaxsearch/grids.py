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
