"""Scenes: procedural offices and MJCF files, loaded into one :class:`Scene` type.

``load(path_or_name)`` reads any MJCF file (or a built-in MJCF office);
:func:`jaxsearch.scene_world.voxelize` turns a scene into the World grids the simulator uses
(the scenes never import the world).
"""

from __future__ import annotations

from jaxsearch.scenes.mjcf import (
    BUILTIN_DIR,
    Geom,
    Scene,
    SceneError,
    builtin_mjcf_names,
    builtin_mjcf_path,
    load,
    occupancy_grid,
    scene_from_spec,
    scene_from_xml,
)
from jaxsearch.scenes.procedural import BUILTIN, SceneSpec, builtin_scene, random_office


def resolve(name: str) -> Scene:
    """The scene of any name the commands accept: a built-in procedural scene (``room``,
    ``office``, ``floor``, ``random:SEED[:WxD]``), a built-in MJCF office, or an MJCF path."""
    if name in BUILTIN or name == "hall" or name.startswith("random:"):
        return scene_from_spec(builtin_scene(name))
    if builtin_mjcf_path(name) is not None or name.endswith(".xml"):
        return load(name)
    known = ", ".join(sorted([*BUILTIN, "hall", *builtin_mjcf_names()]))
    raise SceneError(
        f"unknown scene {name!r}; built-in scenes: {known}, random:SEED[:WxD], or an MJCF "
        "file (.xml)"
    )


__all__ = [
    "BUILTIN_DIR",
    "Geom",
    "Scene",
    "SceneError",
    "SceneSpec",
    "builtin_mjcf_names",
    "builtin_mjcf_path",
    "builtin_scene",
    "load",
    "occupancy_grid",
    "random_office",
    "resolve",
    "scene_from_spec",
    "scene_from_xml",
]
