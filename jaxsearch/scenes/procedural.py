"""A seeded procedural office generator: rooms, walls with doorways, furniture boxes.

Scenes are lists of axis-aligned boxes inside a region [0, W] x [0, D] x [0, H] (metres).  Every box
is a static obstacle; supporting surfaces are the floor and the tops of boxes.  ``build_world``
(jaxsearch.world) turns a :class:`SceneSpec` into the voxel grids the simulator uses.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

WALL_THICKNESS_M = 0.1
DOOR_WIDTH_M = 1.0

# name: (size x, size y, height) in metres, colour (RGBA)
FURNITURE: dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]] = {
    "desk": ((1.4, 0.7, 0.75), (0.55, 0.40, 0.25, 1.0)),
    "table": ((0.9, 0.9, 0.72), (0.70, 0.55, 0.35, 1.0)),
    "shelf": ((1.0, 0.35, 1.8), (0.45, 0.30, 0.20, 1.0)),
    "cabinet": ((0.5, 0.5, 1.0), (0.60, 0.60, 0.65, 1.0)),
    "chair": ((0.45, 0.45, 0.45), (0.20, 0.20, 0.60, 1.0)),
}


@dataclasses.dataclass(frozen=True)
class Box:
    """An axis-aligned box obstacle: centre and half-size in metres, a kind and an RGBA colour."""

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    kind: str
    rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.center) - np.asarray(self.half_size)

    @property
    def hi(self) -> np.ndarray:
        return np.asarray(self.center) + np.asarray(self.half_size)


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    """A scene as boxes inside the search region [0, size[0]] x [0, size[1]] x [0, size[2]]."""

    name: str
    size: tuple[float, float, float]
    boxes: tuple[Box, ...]


def box_between(lo, hi, kind: str, rgba=(0.85, 0.85, 0.8, 1.0)) -> Box:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Box(tuple((lo + hi) / 2), tuple((hi - lo) / 2), kind, tuple(rgba))


def _overlaps(a_lo, a_hi, b: Box, margin: float) -> bool:
    return bool(np.all(a_lo < b.hi + margin) and np.all(a_hi > b.lo - margin))


def random_office(
    seed: int,
    size_m: tuple[float, float] = (6.0, 5.0),
    height_m: float = 2.0,
    name: str | None = None,
    attempt: int = 0,
) -> SceneSpec:
    """A random office: outer walls, maybe an interior wall with a doorway, and furniture.

    Deterministic in (``seed``, ``attempt``); ``attempt`` > 0 gives other layouts of the same
    seed (used to redraw a layout that leaves no valid target placement).  Furniture is placed
    against walls or free-standing with at least 0.1 m between pieces and a clear 0.9 m corridor
    through every doorway.
    """
    rng = np.random.default_rng(seed if attempt == 0 else [seed, attempt])
    w, d = float(size_m[0]), float(size_m[1])
    if w < 2.0 or d < 2.0 or height_m < 1.0:
        raise ValueError(
            f"random_office size_m = {size_m!r}, height_m = {height_m}: need >= 2 m x 2 m x 1 m"
        )
    t = WALL_THICKNESS_M
    h = height_m
    walls = [
        box_between((0, 0, 0), (t, d, h), "wall"),
        box_between((w - t, 0, 0), (w, d, h), "wall"),
        box_between((t, 0, 0), (w - t, t, h), "wall"),
        box_between((t, d - t, 0), (w - t, d, h), "wall"),
    ]
    keepout: list[Box] = []
    if w >= 5.0 and rng.random() < 0.7:
        # interior wall along y at x = xw with a doorway
        xw = float(rng.uniform(0.4, 0.6) * w)
        door_c = float(rng.uniform(t + 0.2 + DOOR_WIDTH_M / 2, d - t - 0.2 - DOOR_WIDTH_M / 2))
        y0, y1 = door_c - DOOR_WIDTH_M / 2, door_c + DOOR_WIDTH_M / 2
        walls.append(box_between((xw - t / 2, t, 0), (xw + t / 2, y0, h), "wall"))
        walls.append(box_between((xw - t / 2, y1, 0), (xw + t / 2, d - t, h), "wall"))
        keepout.append(box_between((xw - 1.0, y0, 0), (xw + 1.0, y1, h), "keepout"))
    boxes: list[Box] = list(walls)
    area = w * d
    n_items = int(rng.integers(3, 5) + area // 8)
    kinds = list(FURNITURE)
    placed = 0
    for _ in range(400):
        if placed >= n_items:
            break
        kind = kinds[int(rng.integers(len(kinds)))]
        (sx, sy, sz), rgba = FURNITURE[kind]
        if rng.random() < 0.5:
            sx, sy = sy, sx
        if rng.random() < 0.6:  # against a wall
            side = int(rng.integers(4))
            if side == 0:
                x0, y0 = t, rng.uniform(t, d - t - sy)
            elif side == 1:
                x0, y0 = w - t - sx, rng.uniform(t, d - t - sy)
            elif side == 2:
                x0, y0 = rng.uniform(t, w - t - sx), t
            else:
                x0, y0 = rng.uniform(t, w - t - sx), d - t - sy
        else:
            x0, y0 = rng.uniform(t + 0.5, w - t - sx - 0.5), rng.uniform(t + 0.5, d - t - sy - 0.5)
        lo = np.array([x0, y0, 0.0])
        hi = lo + np.array([sx, sy, sz])
        walls_only = [b for b in boxes if b.kind != "wall"]
        if any(_overlaps(lo, hi, b, 0.1) for b in walls_only + keepout):
            continue
        if any(_overlaps(lo, hi, b, -1e-6) for b in boxes if b.kind == "wall"):
            continue
        boxes.append(box_between(lo, hi, kind, rgba))
        placed += 1
    boxes += _distractors(rng, [b for b in boxes if b.kind in ("desk", "table", "cabinet")])
    return SceneSpec(name or f"random:{seed}", (w, d, h), tuple(boxes))


# colours of distractor objects: muted ones and a few salient ones
MUTED = [
    (0.55, 0.5, 0.45, 1.0),
    (0.4, 0.45, 0.5, 1.0),
    (0.6, 0.6, 0.55, 1.0),
    (0.35, 0.3, 0.3, 1.0),
]
SALIENT = [(0.95, 0.85, 0.05, 1.0), (0.05, 0.75, 0.2, 1.0), (0.95, 0.3, 0.75, 1.0)]


def _distractors(rng: np.random.Generator, tops: list[Box]) -> list[Box]:
    """Small boxes of varied colours on furniture tops (about one in four salient)."""
    out: list[Box] = []
    for top in tops:
        for _ in range(int(rng.integers(0, 3))):
            sx, sy, sz = rng.uniform(0.08, 0.25), rng.uniform(0.08, 0.25), rng.uniform(0.05, 0.3)
            lo, hi = top.lo, top.hi
            if hi[0] - lo[0] < sx or hi[1] - lo[1] < sy:
                continue
            x = rng.uniform(lo[0], hi[0] - sx)
            y = rng.uniform(lo[1], hi[1] - sy)
            blo = np.array([x, y, hi[2]])
            bhi = blo + np.array([sx, sy, sz])
            if any(_overlaps(blo, bhi, b, 0.02) for b in out):
                continue
            palette = SALIENT if rng.random() < 0.25 else MUTED
            rgba = palette[int(rng.integers(len(palette)))]
            out.append(box_between(blo, bhi, "distractor", rgba))
    return out


BUILTIN: dict[str, dict] = {
    "room": {"seed": 11, "size_m": (4.0, 3.0)},
    "office": {"seed": 7, "size_m": (6.0, 5.0)},
    "floor": {"seed": 3, "size_m": (10.0, 8.0), "height_m": 2.5},
}


def hall() -> SceneSpec:
    """A 6.5 x 3 x 2 m hall for far-target studies: a table at the far end (x = 5.0 .. 5.9 m),
    grey cabinets and a desk along the walls of the near half.  A target on the far table is
    4 - 5 m from the near end: beyond the recognizer's 3 m, within the stereo camera's 5 m."""
    w, d, h, t = 6.5, 3.0, 2.0, WALL_THICKNESS_M
    boxes = [
        box_between((0, 0, 0), (t, d, h), "wall"),
        box_between((w - t, 0, 0), (w, d, h), "wall"),
        box_between((t, 0, 0), (w - t, t, h), "wall"),
        box_between((t, d - t, 0), (w - t, d, h), "wall"),
        box_between((5.0, 1.05, 0), (5.9, 1.95, 0.72), "table", FURNITURE["table"][1]),
        box_between((1.0, t, 0), (1.5, t + 0.5, 1.0), "cabinet", FURNITURE["cabinet"][1]),
        box_between((2.6, d - t - 0.7, 0), (4.0, d - t, 0.75), "desk", FURNITURE["desk"][1]),
        box_between((3.2, t, 0), (3.7, t + 0.5, 1.0), "cabinet", FURNITURE["cabinet"][1]),
    ]
    return SceneSpec("hall", (w, d, h), tuple(boxes))


def hall_far_placements(world, candidates, rng: np.random.Generator, n: int):
    """n far-target placements in the :func:`hall`: (start positions i64[n] at its near end,
    x < 1.6 m; target voxels i64[n] on the far table's top among ``candidates`` (admissible
    indices where the cube fits); yaws f64[n], the front turned to the near end +- 0.5 rad)."""
    cand = np.asarray(candidates)
    c = np.asarray(world.admissible_centers)[cand]
    on_table = (
        (c[:, 0] > 5.05)
        & (c[:, 0] < 5.85)
        & (c[:, 1] > 1.2)
        & (c[:, 1] < 1.8)
        & (c[:, 2] > 0.72)
        & (c[:, 2] < 0.95)
    )
    starts = np.nonzero(np.asarray(world.positions)[:, 0] < 1.6)[0]
    if not on_table.any() or starts.size == 0:
        raise ValueError(f"world {world.name!r} is not the hall at 50 mm voxels")
    return rng.choice(starts, n), rng.choice(cand[on_table], n), np.pi + rng.uniform(-0.5, 0.5, n)


def builtin_scene(name: str) -> SceneSpec:
    """A built-in procedural scene by name.

    Names: ``room`` (4 x 3 x 2 m), ``office`` (6 x 5 x 2 m), ``floor`` (10 x 8 x 2.5 m),
    ``hall`` (6.5 x 3 x 2 m, :func:`hall`), or ``random:SEED`` / ``random:SEED:WxD`` for a
    generated office of that seed (and size in m).
    """
    if name == "hall":
        return hall()
    if name in BUILTIN:
        return random_office(name=name, **BUILTIN[name])
    if name.startswith("random:"):
        parts = name.split(":")
        try:
            seed = int(parts[1])
            size = (6.0, 5.0)
            if len(parts) > 2:
                wx, dy = parts[2].lower().split("x")
                size = (float(wx), float(dy))
        except (ValueError, IndexError) as exc:
            raise ValueError(f"scene {name!r}: expected random:SEED or random:SEED:WxD") from exc
        if not all(math.isfinite(v) and 2.0 <= v <= 200.0 for v in size):
            raise ValueError(
                f"scene {name!r}: width and depth {size[0]} x {size[1]} m; allowed finite "
                "values in [2, 200] m"
            )
        return random_office(seed, size, name=name)
    known = ", ".join(sorted([*BUILTIN, "hall"]))
    raise ValueError(f"unknown scene {name!r}; procedural scenes: {known}, random:SEED[:WxD]")
