"""Checks that a generated office is a usable search scene (independent of the World pipeline).

``check_office(spec, target, config)`` tests, analytically where possible:

* the target cube (half edge ``TARGET_HALF_M``, any yaw) intersects no obstacle and rests on
  the floor or on the top of an obstacle under it;
* every candidate robot position keeps the robot's disc (radius ``robot_radius_m``, up to
  ``robot_height_m``) clear of every obstacle to within half a voxel, checked by signed distance,
  not by the voxel map;
* some candidate position sees the target centre: line of sight through the occupancy grid and a
  distance within the recognizer range [d_min, d_max].
"""

from __future__ import annotations

import math

import numpy as np

from jaxsearch.config import DetectionProfile, StaticConfig
from jaxsearch.grids import floor_map
from jaxsearch.params import CAMERA_HEIGHT_M
from jaxsearch.reference import line_of_sight
from jaxsearch.scenes.mjcf import TARGET_HALF_M, occupancy_grid, scene_from_spec, signed_distance


def check_office(
    spec,
    target,
    config: StaticConfig,
    profile: DetectionProfile | None = None,
    camera_height_m: float = CAMERA_HEIGHT_M,
) -> dict:
    """Validity checks of a procedural spec with target pose ``((x, y, z), yaw)`` for a camera
    ``camera_height_m`` (m) up; a dict of bools (``target_free``, ``target_supported``,
    ``positions_free``, ``target_visible``) and counts."""

    profile = profile or DetectionProfile()
    scene = scene_from_spec(spec)
    (x, y, z), yaw = target
    c = np.array([[x, y, z]])
    half = TARGET_HALF_M
    dist = min(signed_distance(g, c)[0] for g in scene.obstacles)
    target_free = dist >= half - 1e-6  # no obstacle reaches into the cube's inscribed ball
    corners = np.array(
        [
            [x + sx * half * math.sqrt(2), y + sy * half * math.sqrt(2), z]
            for sx in (-1, 1)
            for sy in (-1, 1)
        ]
    )
    target_free &= all(min(signed_distance(g, corners)) > -1e-6 for g in scene.obstacles)
    bottom = z - half
    below = np.array([[x, y, bottom - 0.01]])
    supported = bottom < 1e-6 or any(signed_distance(g, below)[0] < 0 for g in scene.obstacles)
    occ, origin = occupancy_grid(scene, config.voxel_size_m)
    _, cells = floor_map(occ, config.voxel_size_m, config, float(origin[2]))
    pos = origin[:2] + (cells + 0.5) * config.voxel_size_m
    heights = np.linspace(0.0, config.robot_height_m, 6)
    clear = []
    for px, py in pos:
        pts = np.array([[px, py, h] for h in heights])
        clear.append(
            all(
                signed_distance(g, pts).min() > config.robot_radius_m - 0.5 * config.voxel_size_m
                for g in scene.obstacles
            )
        )
    cams = np.column_stack([pos, np.full(len(pos), camera_height_m)])
    d = np.linalg.norm(cams - c, axis=1)
    in_range = (d >= float(profile.d_min_m)) & (d <= float(profile.d_max_m))
    seen = [
        bool(line_of_sight(occ, origin, config.voxel_size_m, cam, c, config.ray_samples)[0])
        for cam in cams[in_range]
    ]
    return {
        "target_free": bool(target_free),
        "target_supported": bool(supported),
        "positions_free": bool(len(pos) > 0 and all(clear)),
        "target_visible": bool(any(seen)),
        "positions": int(len(pos)),
        "positions_seeing_target": int(sum(seen)),
    }
