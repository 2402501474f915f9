"""What a look shows of the occupancy: the robot's map in unknown-boundary search (the paper's
section V; issue 25).

In abstract mode the robot learns the obstacles by looking: a voxel is seen by a look when its
centre is inside the camera's frustum, within ``max_range_m`` of the optical centre, and the
segment from the optical centre to it passes through no occupied voxel but itself (sampled at
``num_samples`` evenly spaced interior points, as :func:`jaxsearch.geometry.line_of_sight`
samples occlusion rays).  A seen voxel becomes known free or known occupied; the others keep
what the map knew.  Pure and traceable; the voxels go in chunks (``lax.map``) so that a full
office grid never holds all its ray samples at once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch import geometry

__all__ = ["FREE", "OCCUPIED", "UNKNOWN", "in_view", "look_reveals", "sees_voxels"]

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
"""The map's values (u8): a voxel unknown, known free or known occupied."""


def sees_voxels(
    occupancy: jax.Array,
    origin: jax.Array,
    voxel_size: float,
    cam_pos: jax.Array,
    max_range_m: float,
    num_samples: int,
    chunk: int = 4096,
) -> jax.Array:
    """bool[X, Y, Z]: the voxels whose centres a camera at ``cam_pos`` (f32[3], m) has a line
    of sight to within ``max_range_m``, in any direction: the segment from the optical centre
    to the centre passes through no occupied voxel but the voxel itself (``num_samples``
    samples per ray, ``StaticConfig.ray_samples``).  ``occupancy``: bool[X, Y, Z], voxel
    (0, 0, 0) with its outer corner at ``origin``, edge ``voxel_size`` m; ``chunk`` (static):
    voxels per ``lax.map`` step."""
    shape = occupancy.shape
    n = shape[0] * shape[1] * shape[2]
    centres = geometry.voxel_centres(shape, origin, voxel_size)
    pad = -n % chunk
    centres = jnp.pad(centres, ((0, pad), (0, 0)), constant_values=jnp.inf)  # never seen
    own = jnp.pad(jnp.arange(n, dtype=jnp.int32), (0, pad), constant_values=-1)
    cam = jnp.asarray(cam_pos, jnp.float32)
    grid = jnp.asarray(shape)
    strides = jnp.asarray([shape[1] * shape[2], shape[2], 1], jnp.int32)
    occ_flat = occupancy.reshape(-1)
    frac = jnp.arange(1, num_samples + 1, dtype=jnp.float32) / (num_samples + 1)

    def seen(block):
        pts, ids = block
        near = jnp.sum((pts - cam) ** 2, axis=-1) <= max_range_m**2
        samples = cam + frac[None, :, None] * (pts - cam)[:, None, :]  # chunk, K, 3
        idx = geometry.point_to_voxel(samples, origin, voxel_size)
        inside = jnp.all((idx >= 0) & (idx < grid), axis=-1)
        flat = jnp.sum(jnp.clip(idx, 0, grid - 1) * strides, axis=-1)
        blocked = inside & occ_flat[flat] & (flat != ids[:, None])
        return near & ~jnp.any(blocked, axis=-1) & (ids >= 0)

    blocks = (centres.reshape(-1, chunk, 3), own.reshape(-1, chunk))
    return jax.lax.map(seen, blocks).reshape(-1)[:n].reshape(shape)


def in_view(
    shape: tuple[int, int, int],
    origin: jax.Array,
    voxel_size: float,
    cam_pos: jax.Array,
    cam_axes: jax.Array,
    fov_h: float,
    fov_v: float,
) -> jax.Array:
    """bool[X, Y, Z]: the voxels whose centres lie inside the frustum of a camera at
    ``cam_pos`` (f32[3], m) with axes ``cam_axes`` (f32[3, 3], rows right, up, forward) and
    fields of view ``fov_h``, ``fov_v`` (rad) (:func:`jaxsearch.geometry.in_frustum`)."""
    cam = jnp.asarray(cam_pos, jnp.float32)
    origin = jnp.asarray(origin, jnp.float32)
    # a grid's centres are separable: each camera coordinate is a sum of one term per axis
    # (the products of the 3 x 3 matmul, summed in its order), so no per-voxel matmul
    offsets = [origin[a] + (jnp.arange(n, dtype=jnp.float32) + 0.5) * voxel_size - cam[a]
               for a, n in enumerate(shape)]  # fmt: skip
    x, y, z = (offsets[a] * cam_axes[:, a][:, None] for a in range(3))  # each f32[3, n_a]
    coords = x[:, :, None, None] + y[:, None, :, None] + z[:, None, None, :]  # 3, X, Y, Z
    return geometry.in_frustum(jnp.moveaxis(coords, 0, -1), fov_h, fov_v)


def look_reveals(
    occupancy: jax.Array,
    origin: jax.Array,
    voxel_size: float,
    cam_pos: jax.Array,
    cam_axes: jax.Array,
    fov_h: float,
    fov_v: float,
    max_range_m: float,
    num_samples: int,
    chunk: int = 4096,
) -> tuple[jax.Array, jax.Array]:
    """(free, occupied), each bool[X, Y, Z]: the voxels a look from ``cam_pos`` (f32[3], m) with
    camera axes ``cam_axes`` (f32[3, 3], rows right, up, forward; ``geometry.camera_axes``) and
    fields of view ``fov_h``, ``fov_v`` (rad) sees, split by the true ``occupancy``
    (bool[X, Y, Z]): :func:`sees_voxels` inside the frustum (:func:`in_view`)."""
    shape = occupancy.shape
    sees = sees_voxels(occupancy, origin, voxel_size, cam_pos, max_range_m, num_samples, chunk)
    mask = sees & in_view(shape, origin, voxel_size, cam_pos, cam_axes, fov_h, fov_v)
    return mask & ~occupancy, mask & occupancy
