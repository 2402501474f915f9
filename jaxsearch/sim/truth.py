"""The simulated truth: what a look would detect, given where the target really is.

The truth is kept apart from the robot's model: ``params.truth`` is the detection function the
world applies, ``params.model`` the one the robot believes (they are equal by default; a
mismatch is a study variable).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch import geometry, sensor
from jaxsearch.config import Params, StaticConfig, view_angles
from jaxsearch.types import Draws, Look, Observation
from jaxsearch.viewtables import camera_positions
from jaxsearch.world import World, seen_fraction

__all__ = ["abstract_observation", "target_detectability", "true_detection"]


def true_detection(
    world: World,
    config: StaticConfig,
    params: Params,
    position: jax.Array,
    pan: jax.Array,
    tilt: jax.Array,
    target_index: jax.Array,
    target_yaw: jax.Array,
    edges: tuple[str, float] | None = None,
) -> jax.Array:
    """Ground-truth probability that a look detects the target; pan and tilt (rad) may be f32[V]
    arrays (one value per view) or scalars.  The truth's b (``params.truth``, line of sight from
    ``World.visible``, the hidden share from ``World.probes_seen``) times the recognizer's facing
    rule; ``edges`` (mode, sharpness) relaxes b's frustum and range edges
    (:func:`jaxsearch.sensor.detection_probability_relaxed`; None: hard)."""
    target = world.admissible_centers[target_index]
    cam = camera_positions(world, params.view)[position]
    axes = geometry.camera_axes(world.position_yaw[position], pan, tilt)  # (..., 3, 3)
    coords = jnp.einsum("...ij,j->...i", axes, target - cam, precision=jax.lax.Precision.HIGHEST)
    seen = jnp.broadcast_to(world.visible[position, target_index], coords.shape[:-1])
    rise = jnp.broadcast_to(target[2] - cam[2], seen.shape)
    share = seen_fraction(world)
    if share is not None:
        share = jnp.broadcast_to(share[position, target_index], seen.shape)
    fov_h, fov_v = config.fov_h_rad, config.fov_v_rad
    if edges is None:
        b = sensor.detection_probability(coords, seen, params.truth, fov_h, fov_v, rise, share)
    else:
        b = sensor.detection_probability_relaxed(
            coords, seen, params.truth, fov_h, fov_v, rise, share, *edges
        )[0]
    faces = sensor.faces_camera(target, target_yaw, cam, params.facing_limit_rad)
    return jnp.where(faces, b, 0.0)


def target_detectability(
    world: World,
    config: StaticConfig,
    params: Params,
    target_index: jax.Array,
    target_yaw: jax.Array,
) -> jax.Array:
    """Ground-truth detection probability of a target placement from every view, f32[P, V]."""
    angles = view_angles(config, params)
    return jax.vmap(
        lambda j: true_detection(
            world, config, params, j, angles[:, 0], angles[:, 1], target_index, target_yaw
        )
    )(jnp.arange(world.num_positions))


def abstract_observation(
    world: World, config: StaticConfig, params: Params, draws: Draws, look: Look
) -> Observation:
    """Abstract mode's observation: the look finds the target when its uniform draw
    ``draws.detect_u[look.index]`` falls below the truth's detection probability; no frame, so
    no saliency."""
    b_true = true_detection(
        world, config, params, look.position, look.pan, look.tilt, draws.target_index,
        draws.target_yaw,
    )  # fmt: skip
    return Observation(found=draws.detect_u[look.index] < b_true)
