"""The NumPy oracle of :mod:`jaxsearch.region`: a breadth-first search, one grid at a time."""

from __future__ import annotations

from collections import deque

import numpy as np


def sphere_mask(shape, origin, voxel_size, centre, radius_m) -> np.ndarray:
    """bool[X, Y, Z]: voxel centres within ``radius_m`` of ``centre`` (float64)."""
    idx = np.indices(shape).reshape(3, -1).T
    centres = np.asarray(origin, np.float64) + (idx + 0.5) * voxel_size
    inside = np.linalg.norm(centres - np.asarray(centre, np.float64), axis=1) <= radius_m
    return inside.reshape(shape)


def flood_fill(passable, seeds) -> np.ndarray:
    """bool[X, Y, Z]: passable voxels 6-connected through passable voxels to a passable seed."""
    passable = np.asarray(passable, bool)
    out = np.asarray(seeds, bool) & passable
    todo = deque(map(tuple, np.argwhere(out)))
    steps = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    while todo:
        v = todo.popleft()
        for s in steps:
            n = (v[0] + s[0], v[1] + s[1], v[2] + s[2])
            if all(0 <= n[a] < passable.shape[a] for a in range(3)) and passable[n] and not out[n]:
                out[n] = True
                todo.append(n)
    return out


def viewing_region(passable, origin, voxel_size, camera, radius_m) -> np.ndarray:
    """The sphere's voxels connected through passable voxels inside it to the camera's voxel."""
    passable = np.asarray(passable, bool)
    inside = sphere_mask(passable.shape, origin, voxel_size, camera, radius_m)
    idx = np.floor((np.asarray(camera, np.float64) - origin) / voxel_size).astype(int)
    seeds = np.zeros(passable.shape, bool)
    if all(0 <= idx[a] < passable.shape[a] for a in range(3)):
        seeds[tuple(idx)] = True
    return flood_fill(passable & inside, seeds)
