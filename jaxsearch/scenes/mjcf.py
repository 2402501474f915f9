"""Scenes as MJCF (MuJoCo XML): loading any MJCF file and voxelizing it (writing MJCF text:
:mod:`jaxsearch.scenes.mjcf_write`).

Convention for any user MJCF (also in the README):

* static geoms (attached to the world body) other than the floor plane are obstacles; the floor
  plane is a plane geom at z = 0 with normal +z;
* the search region is a box site named ``search_region`` (axis aligned) if present, else the
  bounding box of the static obstacle geoms;
* a body named ``target``, if present, gives the target's true pose (position and yaw);
* geoms of other bodies (the robot, the target) are not obstacles;
* supported obstacle types: box, sphere, capsule, ellipsoid, plane.  A static cylinder, mesh,
  height field or SDF geom is an error that names the geom (mjx.ray cannot cast against
  cylinders, so the renderer could not see it either): model it with boxes or capsules.

Voxelization (:func:`occupancy_grid`) is analytic, by signed distance to each primitive in its own
frame.  A voxel is occupied when a geom comes closer than half a voxel edge to the voxel centre,
i.e. when the geom overlaps the voxel's inscribed ball.  So a thin wall never vanishes (a 1 cm
wall in 5 cm voxels still marks the voxels it passes through), faces that lie on voxel faces are
exact, and other faces grow by at most half a voxel.  The ellipsoid's distance is the usual
first-order approximation, whose sign is exact.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from jaxsearch.errors import SceneError
from jaxsearch.scenes.mjcf_write import spec_to_mjcf
from jaxsearch.scenes.procedural import SceneSpec
from jaxsearch.target import TARGET_EDGE_M

SUPPORTED = ("plane", "sphere", "capsule", "ellipsoid", "box")
TARGET_HALF_M = TARGET_EDGE_M / 2  # the target cube (jaxsearch.recognizer)


@dataclasses.dataclass(frozen=True)
class Geom:
    """A static obstacle primitive (MuJoCo conventions: ``size`` are half-sizes / radii)."""

    name: str
    type: str
    size: tuple[float, float, float]
    pos: tuple[float, float, float]
    rot: tuple[tuple[float, float, float], ...]  # 3 x 3, geom frame -> world
    rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)


@dataclasses.dataclass(frozen=True)
class Scene:
    """A loaded scene: its MJCF text, obstacle geoms, search region and (optional) target pose."""

    name: str
    xml: str
    obstacles: tuple[Geom, ...]
    region_lo: tuple[float, float, float]
    region_hi: tuple[float, float, float]
    target_pos: tuple[float, float, float] | None = None
    target_yaw: float | None = None


def _mj():
    import mujoco

    return mujoco


def _is_floor(type_name: str, pos: np.ndarray, rot: np.ndarray) -> bool:
    return type_name == "plane" and abs(pos[2]) < 1e-9 and np.allclose(rot[:, 2], [0, 0, 1])


def scene_from_xml(
    xml: str, name: str, base_dir: Path | None = None, source: str | None = None
) -> Scene:
    """Parse MJCF text with MuJoCo and extract obstacles, region and target (see module doc).
    ``source`` (the file, when there is one) is what an error names; default the name."""
    mujoco = _mj()
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        what = source or repr(name)
        detail = " ".join(str(exc).split())  # MuJoCo's message spans lines
        raise SceneError(f"scene {what}: MuJoCo could not load it: {detail}") from exc
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    obstacles = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != 0:
            continue
        gname = model.geom(g).name or f"geom{g}"
        type_name = mujoco.mjtGeom(model.geom_type[g]).name.removeprefix("mjGEOM_").lower()
        pos = np.array(data.geom_xpos[g])
        rot = np.array(data.geom_xmat[g]).reshape(3, 3)
        if type_name not in SUPPORTED:
            raise SceneError(
                f"scene {name!r}: static geom {gname!r} has type {type_name}, which jaxsearch "
                f"cannot voxelize or render (mjx.ray has no cylinders); supported: "
                f"{', '.join(SUPPORTED)}. Model it with boxes or capsules."
            )
        if _is_floor(type_name, pos, rot):
            continue
        obstacles.append(
            Geom(
                gname,
                type_name,
                tuple(float(x) for x in model.geom_size[g]),
                tuple(float(x) for x in pos),
                tuple(tuple(float(x) for x in row) for row in rot),
                _geom_rgba(model, g),
            )
        )
    if model.nsite and "search_region" in [model.site(i).name for i in range(model.nsite)]:
        site = model.site("search_region")
        if site.type[0] != mujoco.mjtGeom.mjGEOM_BOX:
            raise SceneError(f"scene {name!r}: site 'search_region' must be a box")
        rot = np.array(data.site("search_region").xmat).reshape(3, 3)
        if not np.allclose(np.abs(rot), np.eye(3), atol=1e-9):
            raise SceneError(f"scene {name!r}: site 'search_region' must be axis aligned")
        c, h = np.array(data.site("search_region").xpos), np.abs(rot) @ np.array(site.size)
        lo, hi = c - h, c + h
    else:
        finite = [g for g in obstacles if g.type != "plane"]
        if not finite:
            raise SceneError(f"scene {name!r}: no obstacles and no 'search_region' site")
        lo, hi = _bounds(finite)
        lo[2] = min(lo[2], 0.0)
    target_pos = target_yaw = None
    names = [model.body(i).name for i in range(model.nbody)]
    if "target" in names:
        target_pos = tuple(float(x) for x in data.body("target").xpos)
        xmat = np.array(data.body("target").xmat).reshape(3, 3)
        target_yaw = float(math.atan2(xmat[1, 0], xmat[0, 0]))
        centre = np.array([target_pos])
        inside = [g.name for g in obstacles if signed_distance(g, centre)[0] < TARGET_HALF_M - 1e-6]
        if inside:
            raise SceneError(
                f"scene {name!r}: the target cube at {tuple(round(v, 3) for v in target_pos)} "
                f"reaches into {', '.join(inside)}; move it clear of obstacles"
            )
    lo_t, hi_t = tuple(float(x) for x in lo), tuple(float(x) for x in hi)
    return Scene(name, xml, tuple(obstacles), lo_t, hi_t, target_pos, target_yaw)


def _bounds(geoms: list[Geom]) -> tuple[np.ndarray, np.ndarray]:
    los, his = [], []
    for g in geoms:
        rot = np.array(g.rot)
        size = np.array(g.size)
        if g.type == "box":
            half = size
        elif g.type == "sphere":
            half = np.full(3, size[0])
        elif g.type == "capsule":
            half = np.array([size[0], size[0], size[1] + size[0]])
        else:  # ellipsoid
            half = size
        ext = np.abs(rot) @ half if g.type != "sphere" else half
        los.append(np.array(g.pos) - ext)
        his.append(np.array(g.pos) + ext)
    return np.min(los, axis=0), np.max(his, axis=0)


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
    return Scene(spec.name, spec_to_mjcf(spec), tuple(geoms), (0.0, 0.0, 0.0), tuple(spec.size))


def load(path_or_name: str | Path) -> Scene:
    """Load a scene from an MJCF file path or a built-in name (``office1`` ... see BUILTIN_MJCF)."""
    path = builtin_mjcf_path(str(path_or_name)) or Path(path_or_name)
    if not path.exists():
        raise SceneError(f"no scene file or built-in scene named {str(path_or_name)!r}")
    try:
        xml = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"scene {path}: cannot be read as MJCF text ({exc})") from exc
    return scene_from_xml(xml, path.stem, path.parent, source=str(path))


def signed_distance(geom: Geom, points: np.ndarray) -> np.ndarray:
    """Signed distance f64[N] (m) from points f64[N, 3] to a primitive (negative inside)."""
    local = (points - np.array(geom.pos)) @ np.array(geom.rot)
    s = np.array(geom.size)
    if geom.type == "box":
        q = np.abs(local) - s
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        return outside + np.minimum(q.max(axis=-1), 0.0)
    if geom.type == "sphere":
        return np.linalg.norm(local, axis=-1) - s[0]
    if geom.type == "capsule":
        z = np.clip(local[:, 2], -s[1], s[1])
        seg = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=-1)
        return np.linalg.norm(local - seg, axis=-1) - s[0]
    if geom.type == "ellipsoid":
        k0 = np.linalg.norm(local / s, axis=-1)
        k1 = np.linalg.norm(local / (s * s), axis=-1)
        return np.where(k1 > 0, k0 * (k0 - 1.0) / np.maximum(k1, 1e-12), -s.min())
    if geom.type == "plane":
        return local[:, 2]
    raise SceneError(f"geom {geom.name!r}: unsupported type {geom.type}")


def grid_shape(scene: Scene, voxel_size: float) -> tuple[int, int, int]:
    """Voxels per axis covering the search region (rounded up unless within 1e-6 of a whole)."""
    ext = (np.array(scene.region_hi) - np.array(scene.region_lo)) / voxel_size
    return tuple(int(round(e)) if abs(e - round(e)) < 1e-6 else int(math.ceil(e)) for e in ext)


BYTES_PER_VOXEL = 48
"""Host memory that building a World takes per voxel of its grid (the occupancy, the
admissible mask's int64 temporaries, the geoms' distance blocks), an upper estimate."""


def physical_memory_bytes() -> int:
    """This machine's physical memory (bytes)."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_grid_size(scene: Scene, voxel_size: float, memory_bytes: int | None = None) -> int:
    """The grid's voxel count; SceneError with the numbers and what to change when building
    its World would take more than half of ``memory_bytes`` (default this machine's memory),
    instead of a MemoryError minutes later."""
    shape = grid_shape(scene, voxel_size)
    voxels = math.prod(shape)
    need = voxels * BYTES_PER_VOXEL
    limit = (memory_bytes or physical_memory_bytes()) // 2
    if need > limit:
        size = " x ".join(
            f"{h - lo:g}" for lo, h in zip(scene.region_lo, scene.region_hi, strict=True)
        )
        raise SceneError(
            f"scene {scene.name!r}: its {size} m region at {voxel_size * 1000:g} mm voxels is "
            f"{voxels:.3g} voxels, about {need / 2**30:.1f} GiB to build, more than half of this "
            f"machine's {2 * limit / 2**30:.1f} GiB; use coarser voxels (--voxel-mm) or a "
            "smaller region"
        )
    return voxels


def occupancy_grid(scene: Scene, voxel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """(occupancy bool[X, Y, Z], origin f64[3]) of the scene's obstacles over its search region
    (refused first when it would not fit: :func:`check_grid_size`)."""
    check_grid_size(scene, voxel_size)
    shape = grid_shape(scene, voxel_size)
    origin = np.array(scene.region_lo, np.float64)
    axes = [origin[a] + (np.arange(shape[a]) + 0.5) * voxel_size for a in range(3)]
    occ = np.zeros(shape, bool)
    thresh = 0.5 * voxel_size - 1e-9
    for g in scene.obstacles:
        # only voxels near the geom's bounding box need a distance
        if g.type == "plane":
            sl = tuple(slice(0, n) for n in shape)
        else:
            lo, hi = _bounds([g])
            sl = tuple(
                slice(
                    max(0, int(np.floor((lo[a] - origin[a]) / voxel_size)) - 1),
                    min(shape[a], int(np.ceil((hi[a] - origin[a]) / voxel_size)) + 1),
                )
                for a in range(3)
            )
        sub = np.meshgrid(*[axes[a][sl[a]] for a in range(3)], indexing="ij")
        pts = np.stack([c.ravel() for c in sub], axis=-1)
        if len(pts) == 0:
            continue
        near = signed_distance(g, pts) < thresh
        occ[sl] |= near.reshape(sub[0].shape)
    return occ, origin


# --------------------------------------------------------------------------------------------
# Writing MJCF
# --------------------------------------------------------------------------------------------


def _geom_rgba(model, g: int) -> tuple[float, float, float, float]:
    """The colour geom ``g`` is drawn with: its material's, if it has one (as the renderer)."""
    mat = int(model.geom_matid[g])
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return tuple(float(x) for x in rgba)
