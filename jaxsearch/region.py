"""The search region of unknown-boundary search (the paper's section V; issue 25): the voxels of
a viewing sphere that free space connects to the camera.

The robot does not know the region's exterior boundaries.  Its region starts as the viewing
sphere of its first position and grows by the sphere of each position it visits, but never past
an obstacle: a voxel joins only when a 6-connected path of passable voxels inside the sphere
links it to the camera's voxel (walls are not crossed; a door must be seen open).  These are
the region's two pure rules, for one grid of static shape bool[X, Y, Z]; which voxels count as
passable (those the robot's map knows to be free) is the caller's.  Batched with ``vmap`` over
episodes like every other per-episode array.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch import geometry

__all__ = ["flood_fill", "sphere_mask", "viewing_region"]


def sphere_mask(
    shape: tuple[int, int, int],
    origin: jax.Array,
    voxel_size: float,
    centre: jax.Array,
    radius_m: float | jax.Array,
) -> jax.Array:
    """bool[X, Y, Z]: the voxels whose centres lie within ``radius_m`` (m) of ``centre``
    (f32[3], m) in a grid of ``shape`` whose voxel (0, 0, 0) has its outer corner at ``origin``
    (f32[3], m) and whose voxels have edge ``voxel_size`` (m)."""
    centres = geometry.voxel_centres(shape, origin, voxel_size)
    d2 = jnp.sum((centres - jnp.asarray(centre, jnp.float32)) ** 2, axis=-1).reshape(shape)
    return d2 <= jnp.asarray(radius_m, jnp.float32) ** 2


def _grow(mask: jax.Array) -> jax.Array:
    """``mask`` and its 6 face neighbours (no wrap at the grid's faces)."""
    out = mask
    for axis in range(3):
        pad = [(0, 0)] * 3
        pad[axis] = (1, 1)
        padded = jnp.pad(mask, pad)
        n = mask.shape[axis]
        lower = jax.lax.slice_in_dim(padded, 0, n, axis=axis)
        upper = jax.lax.slice_in_dim(padded, 2, n + 2, axis=axis)
        out = out | lower | upper
    return out


def flood_fill(passable: jax.Array, seeds: jax.Array) -> jax.Array:
    """bool[X, Y, Z]: the voxels of ``passable`` that a 6-connected path of ``passable`` voxels
    links to a voxel of ``seeds & passable`` (bool[X, Y, Z] each).  Grows one face step at a
    time until nothing changes (a ``lax.while_loop``: as many steps as the longest path, no
    host round trip); jit- and vmap-safe."""
    passable = jnp.asarray(passable, bool)
    start = jnp.asarray(seeds, bool) & passable

    def body(carry):
        filled, _ = carry
        grown = _grow(filled) & passable
        return grown, jnp.any(grown != filled)

    filled, _ = jax.lax.while_loop(lambda c: c[1], body, (start, jnp.any(start)))
    return filled


def viewing_region(
    passable: jax.Array,
    origin: jax.Array,
    voxel_size: float,
    camera: jax.Array,
    radius_m: float | jax.Array,
) -> jax.Array:
    """bool[X, Y, Z]: the viewing sphere of a camera at ``camera`` (f32[3], m) of radius
    ``radius_m``, kept to the voxels that passable voxels inside the sphere connect to the
    camera's own voxel (``passable``: bool[X, Y, Z]).  Empty when the camera's voxel is not
    passable or lies outside the grid."""
    shape = passable.shape
    inside = sphere_mask(shape, origin, voxel_size, camera, radius_m)
    idx = geometry.point_to_voxel(jnp.asarray(camera, jnp.float32), origin, voxel_size)
    in_grid = jnp.all((idx >= 0) & (idx < jnp.asarray(shape)))
    idx = jnp.clip(idx, 0, jnp.asarray(shape) - 1)
    seed = jnp.zeros(shape, bool).at[idx[0], idx[1], idx[2]].set(in_grid)
    return flood_fill(passable & inside, seed)
