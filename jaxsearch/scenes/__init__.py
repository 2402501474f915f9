"""Scenes: procedural offices and MJCF files, loaded into one :class:`Scene` type.

``load(path_or_name)`` reads any MJCF file (or a built-in MJCF office) and ``voxelize(scene,
config)`` turns a scene into the :class:`~jaxsearch.world.World` grids the simulator uses.
"""

from __future__ import annotations

from pathlib import Path

from jaxsearch.scenes.mjcf import Geom, Scene, SceneError, load, occupancy_grid, scene_from_xml
from jaxsearch.scenes.procedural import SceneSpec, builtin_scene, random_office

BUILTIN_DIR = Path(__file__).parent / "builtin"


def builtin_mjcf_path(name: str) -> Path | None:
    """Path of a built-in MJCF scene (``jaxsearch/scenes/builtin/NAME.xml``), or None."""
    path = BUILTIN_DIR / f"{name}.xml"
    return path if path.is_file() else None


def builtin_mjcf_names() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.xml"))


def scene_from_spec(spec: SceneSpec) -> Scene:
    """The :class:`Scene` of a procedural spec (its boxes as axis-aligned box geoms)."""
    eye = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    counts: dict[str, int] = {}
    geoms = []
    for b in spec.boxes:
        counts[b.kind] = counts.get(b.kind, 0) + 1
        geoms.append(Geom(f"{b.kind}{counts[b.kind]}", "box", b.half_size, b.center, eye, b.rgba))
    from jaxsearch.scenes.mjcf import spec_to_mjcf

    return Scene(spec.name, spec_to_mjcf(spec), tuple(geoms), (0.0, 0.0, 0.0), tuple(spec.size))


def resolve(name: str) -> Scene:
    """The scene of any name the commands accept: a built-in procedural scene (``room``,
    ``office``, ``floor``, ``random:SEED[:WxD]``), a built-in MJCF office, or an MJCF path."""
    from jaxsearch.scenes.procedural import BUILTIN

    if name in BUILTIN or name == "hall" or name.startswith("random:"):
        return scene_from_spec(builtin_scene(name))
    if builtin_mjcf_path(name) is not None or name.endswith(".xml"):
        return load(name)
    return scene_from_spec(builtin_scene(name))  # raises the unknown-scene error


def voxelize(scene: Scene, config):
    """The :class:`~jaxsearch.world.World` of a scene at ``config.voxel_size_m``.

    ``World.occupancy`` is bool[X, Y, Z] over the search region, ``World.origin`` the corner of
    voxel (0, 0, 0), ``World.voxel_size`` the edge; voxel (i, j, k) has its centre at
    origin + (index + 0.5) * voxel_size.
    """
    from jaxsearch.world import build_world_from_grid

    occ, origin = occupancy_grid(scene, config.voxel_size_m)
    return build_world_from_grid(occ, origin, config.voxel_size_m, config, scene.name)


__all__ = [
    "Geom",
    "Scene",
    "SceneError",
    "SceneSpec",
    "builtin_mjcf_names",
    "builtin_mjcf_path",
    "builtin_scene",
    "load",
    "random_office",
    "resolve",
    "scene_from_spec",
    "scene_from_xml",
    "voxelize",
]
