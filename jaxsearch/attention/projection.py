"""From salient pixels to voxels: the depth of each pixel gives a 3D point, points map to voxels.

For a frame (depth, intrinsics, camera pose) and a salient map s (f32[H, W] in [0, 1]):

1. each pixel with a known depth gives the world point it sees
   (:func:`jaxsearch.frame.frame_points`);
   points farther than ``max_range_m`` from the camera (the stereo camera's effective range,
   ``StaticConfig.max_range_m``) are dropped, as the paper's stereo could not place them;
2. the point falls in voxel floor((point - origin) / voxel_size); only target-admissible voxels
   (``World.admissible_index``) can hold the target, so points in other voxels are dropped;
3. a voxel whose centre is within the recognizer's range of the camera (distance <= ``d_max_m``
   of the robot's detection model) is ignored: the recognizer already looked there;
4. a voxel's saliency is the largest s of the pixels that land in it.

The result, f32[A] over the admissible voxels, feeds :func:`jaxsearch.belief.saliency_update`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.frame import Frame, frame_points
from jaxsearch.world import World


def pixel_voxels(frame: Frame, world: World, max_range_m: float | jax.Array) -> jax.Array:
    """Admissible-voxel index i32[H, W] of the point each pixel sees; -1 where the depth is
    unknown, the point is beyond ``max_range_m`` or its voxel is not admissible."""
    points = frame_points(frame)
    dist = jnp.linalg.norm(points - frame.cam_pos, axis=-1)
    ok = jnp.isfinite(dist) & (dist <= max_range_m)
    points = jnp.where(ok[..., None], points, world.origin)
    ijk = jnp.floor((points - world.origin) / world.voxel_size).astype(jnp.int32)
    shape = jnp.asarray(world.shape, jnp.int32)
    inside = jnp.all((ijk >= 0) & (ijk < shape), axis=-1)
    flat = (ijk[..., 0] * shape[1] + ijk[..., 1]) * shape[2] + ijk[..., 2]
    # voxel -> admissible index (-1 elsewhere): one gather per pixel instead of a binary search
    lookup = (
        jnp.full((int(np.prod(world.shape)),), -1, jnp.int32)
        .at[world.admissible_index]
        .set(jnp.arange(world.num_admissible, dtype=jnp.int32))
    )
    pos = lookup[jnp.where(inside, flat, 0)]
    return jnp.where(ok & inside & (pos >= 0), pos, -1)


def voxel_saliency(
    frame: Frame,
    salient: jax.Array,
    world: World,
    d_max_m: float | jax.Array,
    max_range_m: float | jax.Array,
) -> jax.Array:
    """Saliency f32[A] of the admissible voxels from a frame's salient map f32[H, W]: the
    largest value of the pixels in each voxel beyond the recognizer's range ``d_max_m``
    (0 for voxels no salient pixel reaches)."""
    vox = pixel_voxels(frame, world, max_range_m)
    safe = jnp.maximum(vox, 0)
    centre_dist = jnp.linalg.norm(world.admissible_centers[safe] - frame.cam_pos, axis=-1)
    value = jnp.where((vox >= 0) & (centre_dist > d_max_m), salient, 0.0)
    out = jnp.zeros((world.num_admissible,), jnp.float32)
    return out.at[safe.reshape(-1)].max(value.reshape(-1).astype(jnp.float32))
