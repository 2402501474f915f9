"""From salient pixels to voxels: the depth of each pixel gives a 3D point, points map to voxels.

For a frame (depth, intrinsics, camera pose) and a salient map s (f32[H, W] in [0, 1]):

1. each pixel with a known depth gives the world point it sees
   (:func:`jaxsearch.frame.frame_points`);
   points farther than ``max_range_m`` from the camera (the stereo camera's effective range,
   ``StaticConfig.max_range_m``) are dropped, as the paper's stereo could not place them;
2. the point gives its pixel to a voxel where the target could be (``World.admissible_index``:
   in rendered mode only the voxels where the cube fits).  With the surface rule (a target
   half edge ``target_half_m`` given) the candidates are, in this order: the point ``target_half_m``
   farther along the ray (the centre of a target whose face the pixel shows) and that point
   lowered by half a voxel at a time down to ``target_half_m`` (the pixel may show the upper
   part of the face, as when a cube shows only over the edge of a chair or a table), the point
   raised by ``target_half_m`` plus half a voxel (a target standing on the surface the point
   lies on), the point itself, then the point stepped back towards the camera by half a voxel
   at a time up to
   :func:`reach_m` (a target in front of a wall or a cabinet side); the first candidate whose
   voxel floor((c - origin) / voxel_size) is admissible takes the pixel, and a pixel with none
   is dropped.  Without it (``target_half_m`` None) only the point's own voxel is tried: a
   surface point there mostly lands in voxels the target cannot occupy (the wall's or the
   table's own face);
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


def reach_m(target_half_m: float) -> float:
    """How far the surface rule steps back towards the camera (m): twice a target's horizontal
    half diagonal, so that a pixel on a wall still finds the voxels clear of it."""
    return 2.0 * float(target_half_m) * float(np.sqrt(2.0))


def candidate_offsets(voxel_size: float, target_half_m: float | None) -> np.ndarray:
    """f32[C, 2]: each candidate of a pixel's point as (distance along the ray away from the
    camera, height above the point), in the order they are tried (module docstring)."""
    if target_half_m is None:
        return np.zeros((1, 2), np.float32)
    h, step = float(target_half_m), voxel_size / 2.0
    back = -step * np.arange(0, int(np.floor(reach_m(h) / step)) + 1)
    lower = -step * np.arange(0, int(np.floor(h / step + 1e-6)) + 1)
    rows = [(h, dz) for dz in lower] + [(0.0, h + step)] + [(b, 0.0) for b in back]
    return np.asarray(rows, np.float32)


def pixel_voxels(
    frame: Frame,
    world: World,
    max_range_m: float | jax.Array,
    target_half_m: float | None = None,
) -> jax.Array:
    """Admissible-voxel index i32[H, W] that each pixel gives its saliency to; -1 where the
    depth is unknown, the point is beyond ``max_range_m`` or no candidate voxel is admissible.
    ``target_half_m`` (m, static): the surface rule's target half edge; None tries only the
    point's own voxel (module docstring)."""
    points = frame_points(frame)
    dist = jnp.linalg.norm(points - frame.cam_pos, axis=-1)
    ok = jnp.isfinite(dist) & (dist <= max_range_m)
    points = jnp.where(ok[..., None], points, world.origin)
    ray = (points - frame.cam_pos) / jnp.maximum(dist, 1e-6)[..., None]
    offsets = jnp.asarray(candidate_offsets(world.voxel_size, target_half_m))  # C, 2
    up = jnp.asarray([0.0, 0.0, 1.0], jnp.float32)
    cand = (
        points[None]
        + offsets[:, 0, None, None, None] * ray[None]
        + offsets[:, 1, None, None, None] * up
    )  # C, H, W, 3
    ijk = jnp.floor((cand - world.origin) / world.voxel_size).astype(jnp.int32)
    shape = jnp.asarray(world.shape, jnp.int32)
    inside = jnp.all((ijk >= 0) & (ijk < shape), axis=-1)
    flat = (ijk[..., 0] * shape[1] + ijk[..., 1]) * shape[2] + ijk[..., 2]
    # voxel -> admissible index (-1 elsewhere): one gather per candidate, not a binary search
    lookup = (
        jnp.full((int(np.prod(world.shape)),), -1, jnp.int32)
        .at[world.admissible_index]
        .set(jnp.arange(world.num_admissible, dtype=jnp.int32))
    )
    pos = jnp.where(inside, lookup[jnp.where(inside, flat, 0)], -1)  # C, H, W
    first = jnp.argmax(pos >= 0, axis=0)  # the first admissible candidate (0 when none)
    chosen = jnp.take_along_axis(pos, first[None], axis=0)[0]
    return jnp.where(ok & (chosen >= 0), chosen, -1)


def voxel_saliency(
    frame: Frame,
    salient: jax.Array,
    world: World,
    d_max_m: float | jax.Array,
    max_range_m: float | jax.Array,
    target_half_m: float | None = None,
) -> jax.Array:
    """Saliency f32[A] of the admissible voxels from a frame's salient map f32[H, W]: the
    largest value of the pixels given to each voxel (:func:`pixel_voxels`, with the surface
    rule when ``target_half_m`` is given) beyond the recognizer's range ``d_max_m`` (0 for
    voxels no salient pixel reaches)."""
    vox = pixel_voxels(frame, world, max_range_m, target_half_m)
    safe = jnp.maximum(vox, 0)
    centre_dist = jnp.linalg.norm(world.admissible_centers[safe] - frame.cam_pos, axis=-1)
    value = jnp.where((vox >= 0) & (centre_dist > d_max_m), salient, 0.0)
    out = jnp.zeros((world.num_admissible,), jnp.float32)
    return out.at[safe.reshape(-1)].max(value.reshape(-1).astype(jnp.float32))
