"""A scene's :class:`~jaxsearch.world.World`: voxelize an MJCF or procedural scene.

The join between the scenes (``jaxsearch.scenes``, which never import the world) and the core
(``jaxsearch.world``, which never imports the scenes).
"""

from __future__ import annotations

from jaxsearch.config import StaticConfig
from jaxsearch.params import CAMERA_HEIGHT_M
from jaxsearch.scenes import Scene, SceneSpec, occupancy_grid, resolve, scene_from_spec
from jaxsearch.world import World, build_world_from_grid

__all__ = ["build_world", "load_world", "voxelize"]


def voxelize(scene: Scene, config: StaticConfig, camera_height_m: float = CAMERA_HEIGHT_M) -> World:
    """The World of a scene at ``config.voxel_size_m``, its lines of sight marched from a
    camera ``camera_height_m`` (m) above each candidate position (``Params.view.camera_height_m``
    of the runs in it).

    ``World.occupancy`` is bool[X, Y, Z] over the search region, ``World.origin`` the corner of
    voxel (0, 0, 0), ``World.voxel_size`` the edge; voxel (i, j, k) has its centre at
    origin + (index + 0.5) * voxel_size.
    """
    occ, origin = occupancy_grid(scene, config.voxel_size_m)
    return build_world_from_grid(
        occ, origin, config.voxel_size_m, config, scene.name, camera_height_m
    )


def build_world(
    spec: SceneSpec, config: StaticConfig, camera_height_m: float = CAMERA_HEIGHT_M
) -> World:
    """The World of a procedural scene spec (:func:`voxelize`)."""
    return voxelize(scene_from_spec(spec), config, camera_height_m)


def load_world(name: str, config: StaticConfig, camera_height_m: float = CAMERA_HEIGHT_M) -> World:
    """World of a scene: a built-in procedural name (``room``, ``office``, ``floor``,
    ``random:SEED[:WxD]``), a built-in MJCF office, or a path to any MJCF file
    (:func:`voxelize`)."""
    return voxelize(resolve(name), config, camera_height_m)
