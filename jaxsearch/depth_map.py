"""What a depth frame shows of the occupancy: the robot's map in rendered mode and on the real
robot (unknown-boundary search, :mod:`jaxsearch.boundaries`).

Each pixel with a depth is a ray from the optical centre to the surface it hit.  The voxels the
ray passes through before the surface become known free (free space carved along the ray), the
voxel of the surface point known occupied.  A ray is cut at the stereo range ``max_range_m``:
past it nothing is marked, and a surface beyond it carves free space up to it only.  A pixel
without depth (NaN: no stereo match, or no geometry) marks nothing.  Within one frame an
occupied mark wins over a free one (a ray grazing the surface voxel of its neighbour).

The ray is sampled every ``voxel_size / 2`` m from the optical centre; a sample counts as free
when it is at least half a voxel short of the surface, so that the surface voxel itself is not
carved; the end point is taken a hundredth of a voxel past the surface (:data:`INTO_SURFACE`),
so that a surface on a voxel face marks the voxel behind it.  Pure and traceable: the same
function maps rendered frames and real camera frames.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxsearch import geometry
from jaxsearch.boundaries import FREE, OCCUPIED
from jaxsearch.frame import Frame

__all__ = ["INTO_SURFACE", "frame_map"]

HIGHEST = jax.lax.Precision.HIGHEST  # float32 on a GPU too (its default is TF32 products)

INTO_SURFACE = 0.01
"""How far past the measured surface (in voxel edges) a ray's end point is placed."""


def frame_map(
    frame: Frame,
    shape: tuple[int, int, int],
    origin: jax.Array,
    voxel_size: float,
    max_range_m: float,
) -> jax.Array:
    """u8[N]: the map of one frame over the grid (N = X * Y * Z, C order; voxel (0, 0, 0) with
    its outer corner at ``origin`` (f32[3], m), edge ``voxel_size`` m): FREE where a ray passed
    through, OCCUPIED where one ended, 0 (nothing learned) elsewhere.  ``frame.depth`` f32[H, W]
    is z-depth (m; NaN unknown); ``shape``, ``voxel_size`` and ``max_range_m`` are static."""
    fx, fy, cx, cy = (frame.intrinsics[i] for i in range(4))
    h, w = frame.depth.shape
    u = jnp.arange(w, dtype=jnp.float32) + 0.5
    v = jnp.arange(h, dtype=jnp.float32) + 0.5
    ray_cam = jnp.stack(
        [
            jnp.broadcast_to(((u - cx) / fx)[None, :], (h, w)),
            jnp.broadcast_to((-(v - cy) / fy)[:, None], (h, w)),
            jnp.ones((h, w), jnp.float32),
        ],
        axis=-1,
    ).reshape(-1, 3)
    along = jnp.linalg.norm(ray_cam, axis=-1)  # metres of ray per metre of z-depth
    dirs = jnp.matmul(ray_cam / along[:, None], frame.cam_axes, precision=HIGHEST)  # unit, world
    depth = frame.depth.reshape(-1)
    has = jnp.isfinite(depth) & (depth > 0)
    length = jnp.where(has, depth * along, 0.0)  # m along the ray to the surface
    step = voxel_size / 2
    samples = int(math.ceil(max_range_m / step))
    t = (jnp.arange(samples, dtype=jnp.float32) + 0.5) * step
    free = has[:, None] & (t[None] <= jnp.minimum(length[:, None] - step, max_range_m))
    points = frame.cam_pos + t[None, :, None] * dirs[:, None, :]  # M, S, 3
    n = shape[0] * shape[1] * shape[2]
    free_idx = jnp.where(free, _flat(points, shape, origin, voxel_size), n)
    hit = has & (length <= max_range_m)
    # a hair into the surface: a face on a voxel boundary (the floor at z = 0, a wall seen from
    # its far side) belongs to the voxel behind it, not to the free one in front
    surface = frame.cam_pos + (length + voxel_size * INTO_SURFACE)[:, None] * dirs
    hit_idx = jnp.where(hit, _flat(surface, shape, origin, voxel_size), n)
    out = jnp.zeros((n,), jnp.uint8)
    out = out.at[free_idx.reshape(-1)].max(jnp.uint8(FREE), mode="drop")
    return out.at[hit_idx].max(jnp.uint8(OCCUPIED), mode="drop")


def _flat(points: jax.Array, shape, origin, voxel_size) -> jax.Array:
    """i32[...]: the C-order flat index of each point's voxel, N where outside the grid."""
    idx = geometry.point_to_voxel(points, origin, voxel_size)
    grid = jnp.asarray(shape)
    inside = jnp.all((idx >= 0) & (idx < grid), axis=-1)
    flat = (idx[..., 0] * shape[1] + idx[..., 1]) * shape[2] + idx[..., 2]
    return jnp.where(inside, flat, shape[0] * shape[1] * shape[2])
