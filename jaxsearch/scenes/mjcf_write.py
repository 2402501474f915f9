"""Writing MJCF text: a procedural office as MJCF, and any scene's MJCF with its target as a
movable (mocap) body (reading and voxelizing: :mod:`jaxsearch.scenes.mjcf`)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

from jaxsearch.errors import SceneError
from jaxsearch.target import TARGET_EDGE_M

__all__ = ["spec_to_mjcf", "with_movable_target"]


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def spec_to_mjcf(spec, target: tuple[tuple[float, float, float], float] | None = None) -> str:
    """MJCF text of a procedural :class:`~jaxsearch.scenes.procedural.SceneSpec`.

    Boxes become static box geoms with one material for each colour of each kind
    (``mat_KIND``, then ``mat_KIND_2``, ... for a kind's further colours, as the distractors'
    salient ones); the floor is a plane; the search region is the ``search_region`` site;
    ``target = ((x, y, z), yaw)`` adds the target cube body centred at (x, y, z) with its
    front face (+x of the body) turned to ``yaw`` (rad).
    """
    root = ET.Element("mujoco", model=spec.name.replace(":", "_"))
    asset = ET.SubElement(root, "asset")
    material: dict[tuple[str, tuple], str] = {}
    for kind in sorted({b.kind for b in spec.boxes} | {"floor"}):
        colours = list(dict.fromkeys(tuple(b.rgba) for b in spec.boxes if b.kind == kind))
        for n, rgba in enumerate(colours or [(0.6, 0.6, 0.6, 1.0)]):
            name = f"mat_{kind}" if n == 0 else f"mat_{kind}_{n + 1}"
            material[kind, rgba] = name
            ET.SubElement(asset, "material", name=name, rgba=_fmt(rgba))
    ET.SubElement(asset, "material", name="mat_target", rgba="0.9 0.1 0.1 1")
    world = ET.SubElement(root, "worldbody")
    w, d, h = spec.size
    ET.SubElement(
        world,
        "geom",
        name="floor",
        type="plane",
        size=_fmt((w, d, 0.1)),
        pos=_fmt((w / 2, d / 2, 0)),
        material="mat_floor",
    )
    counts: dict[str, int] = {}
    for b in spec.boxes:
        counts[b.kind] = counts.get(b.kind, 0) + 1
        ET.SubElement(
            world,
            "geom",
            name=f"{b.kind}{counts[b.kind]}",
            type="box",
            size=_fmt(b.half_size),
            pos=_fmt(b.center),
            material=material[b.kind, tuple(b.rgba)],
        )
    ET.SubElement(
        world,
        "site",
        name="search_region",
        type="box",
        size=_fmt((w / 2, d / 2, h / 2)),
        pos=_fmt((w / 2, d / 2, h / 2)),
        rgba="0 0 0 0",
    )
    if target is not None:
        _add_target(world, *target)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def _add_target(world: ET.Element, pos, yaw: float, **body_attrs: str) -> None:
    """Append the target cube's body (front face +x turned to ``yaw`` rad) to a worldbody."""
    body = ET.SubElement(
        world,
        "body",
        name="target",
        pos=_fmt(pos),
        euler=_fmt((0, 0, math.degrees(yaw))),
        **body_attrs,
    )
    ET.SubElement(
        body,
        "geom",
        name="target_box",
        type="box",
        size=_fmt([TARGET_EDGE_M / 2] * 3),
        material="mat_target",
        contype="0",
        conaffinity="0",
    )


def with_movable_target(xml: str, pos=None, yaw: float | None = None) -> str:
    """The scene's MJCF with its ``target`` body (if any) replaced by a mocap body of the same
    name carrying the target cube, so that the target's pose is a per-frame input
    (``mocap_pos`` / ``mocap_quat``).  The default pose is ``pos``/``yaw`` (pass the scene's
    parsed target pose, :class:`Scene`), else parked 100 m below the floor (out of every
    view)."""
    root = ET.fromstring(xml)
    world = root.find("worldbody")
    if world is None:
        raise SceneError("scene MJCF has no <worldbody>")
    old = world.find("body[@name='target']")
    if old is not None:
        world.remove(old)
    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    if asset.find("material[@name='mat_target']") is None:
        ET.SubElement(asset, "material", name="mat_target", rgba="0.9 0.1 0.1 1")
    _add_target(world, pos if pos is not None else (0.0, 0.0, -100.0), yaw or 0.0, mocap="true")
    return ET.tostring(root, encoding="unicode")
