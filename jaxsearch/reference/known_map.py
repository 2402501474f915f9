"""The NumPy oracle of :mod:`jaxsearch.known_map`: each voxel's ray sampled in float64."""

from __future__ import annotations

import numpy as np

from jaxsearch.reference.search import in_frustum


def look_reveals(occupancy, origin, voxel_size, cam_pos, cam_axes, fov_h, fov_v, max_range_m,
                 num_samples):  # fmt: skip
    """(free, occupied) bool[X, Y, Z]: the voxels the look sees, one voxel at a time."""
    occ = np.asarray(occupancy, bool)
    origin, cam = np.asarray(origin, np.float64), np.asarray(cam_pos, np.float64)
    axes = np.asarray(cam_axes, np.float64)
    seen = np.zeros(occ.shape, bool)
    frac = np.arange(1, num_samples + 1) / (num_samples + 1)
    for v in np.ndindex(occ.shape):
        c = origin + (np.asarray(v) + 0.5) * voxel_size
        x, y, z = axes @ (c - cam)
        if not in_frustum(x, y, z, fov_h, fov_v):
            continue
        if np.linalg.norm(c - cam) > max_range_m:
            continue
        idx = np.floor((cam + frac[:, None] * (c - cam) - origin) / voxel_size).astype(int)
        ok = np.all((idx >= 0) & (idx < occ.shape), axis=1)
        hits = [tuple(i) for i in idx[ok] if occ[tuple(i)] and tuple(i) != v]
        seen[v] = not hits
    return seen & ~occ, seen & occ
