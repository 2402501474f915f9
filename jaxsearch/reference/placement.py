"""Plain NumPy reference of the study placement (:mod:`jaxsearch.sim.placement`): the sites
voxel by voxel, straight from the occupancy grid, and the draw from given uniforms.

It shares no code with the JAX module: each site's rules are checked on the grid directly
(the column under and over the voxel, the voxels under the middle of the base, the obstacle
cells around it), not with the module's accumulated maxima and dilations."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["study_pick", "study_sites"]


def study_sites(
    occupancy: np.ndarray,
    origin: np.ndarray,
    voxel_size: float,
    admissible_index: np.ndarray,
    fits: np.ndarray,
    positions: np.ndarray,
    visible: np.ndarray,
    target_half_m: float,
    wall_gap_m: float,
    robot_radius_m: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """(site indices i64[K], furniture tops first, each class in admissible order; facings
    f64[K] in rad; the number of tops) of one scene (the rules of
    :mod:`jaxsearch.sim.placement`).  ``occupancy`` bool[X, Y, Z], ``origin`` (m) of voxel
    (0, 0, 0)'s outer corner, ``admissible_index`` i64[A] flat indices, ``fits`` bool[A],
    ``positions`` f64[P, 2] (m), ``visible`` bool[P, A]."""
    nx, ny, nz = occupancy.shape
    vs = voxel_size
    oz = float(origin[2])
    fit_set = {int(f) for f, ok in zip(admissible_index, fits, strict=True) if ok}
    r = max(int(round(target_half_m / vs)) - 1, 0)
    reach2 = ((target_half_m + wall_gap_m) / vs) ** 2
    low_k = max(int(math.floor((2 * target_half_m - oz) / vs)), 1)
    low = [(x, y) for x in range(nx) for y in range(ny) if occupancy[x, y, :low_k].any()]
    low = np.array(low, float).reshape(-1, 2)
    tops, floors = [], []
    for a, flat in enumerate(admissible_index):
        if not fits[a]:
            continue
        i, j, k = np.unravel_index(int(flat), occupancy.shape)
        if k > 0 and int(np.ravel_multi_index((i, j, k - 1), occupancy.shape)) in fit_set:
            continue  # not the lowest place in its column: the cube would float
        under = [kk for kk in range(k) if occupancy[i, j, kk]]
        support = under[-1] if under else -1
        if support >= 0 and oz + (support + 1) * vs > 1e-9:
            base_ok = all(
                0 <= i + dx < nx and 0 <= j + dy < ny and occupancy[i + dx, j + dy, support]
                for dx in range(-r, r + 1)
                for dy in range(-r, r + 1)
            )
            if base_ok:
                tops.append(a)
        else:
            over = occupancy[i, j, k + 1 :].any()
            near = len(low) and (((low - (i, j)) ** 2).sum(axis=1) <= reach2).any()
            xy = np.asarray(origin[:2], float) + (np.array([i, j]) + 0.5) * vs
            parked = min(math.dist(xy, p) for p in positions)
            if not over and near and parked >= robot_radius_m + target_half_m * math.sqrt(2):
                floors.append(a)
    sites = np.array(tops + floors, np.int64)
    centres = (
        np.asarray(origin, float)
        + (
            np.stack(np.unravel_index(np.asarray(admissible_index)[sites], occupancy.shape), 1)
            + 0.5
        )
        * vs
    )
    facing = np.empty(len(sites))
    for n, a in enumerate(sites):
        seers = positions[visible[:, a]]
        dx, dy = (seers if len(seers) else positions).mean(axis=0) - centres[n, :2]
        facing[n] = 0.0 if math.hypot(dx, dy) < vs / 2 else math.atan2(dy, dx)
    return sites, facing, len(tops)


def study_pick(
    sites: np.ndarray,
    facing: np.ndarray,
    num_top: int,
    top_share: float,
    spread_rad: float,
    u_class: float,
    u_site: float,
    u_yaw: float,
) -> tuple[int, float]:
    """(admissible index, yaw in [-pi, pi)) of one study draw from three uniforms in [0, 1).
    The site's position in its class is floor(u_site * n) with the product rounded to float32,
    as the JAX draw computes it, so that both pick the same site."""
    n_floor = len(sites) - num_top
    on_top = (u_class < top_share and num_top > 0) or n_floor == 0
    n = num_top if on_top else n_floor
    j = min(int(math.floor(np.float32(u_site) * np.float32(n))), n - 1)
    s = j if on_top else num_top + j
    yaw = float(facing[s]) + (2.0 * float(u_yaw) - 1.0) * spread_rad
    return int(sites[s]), (yaw + math.pi) % (2 * math.pi) - math.pi
