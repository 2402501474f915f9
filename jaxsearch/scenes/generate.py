"""Generated offices: a random office with a valid target, written as MJCF (the built-in
offices come from here: ``python -m jaxsearch.scenes.make_builtin``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from jaxsearch.config import StaticConfig
from jaxsearch.errors import SceneError
from jaxsearch.scenes.mjcf import TARGET_HALF_M
from jaxsearch.scenes.mjcf_write import spec_to_mjcf
from jaxsearch.scenes.procedural import random_office
from jaxsearch.scenes.validate import check_office

__all__ = ["office_with_target", "place_target", "write_office_mjcf"]


def place_target(spec, seed: int, accept=None) -> tuple[tuple[float, float, float], float]:
    """A random target pose resting on a supporting surface (floor or furniture top) of a spec,
    not intersecting any box, with uniform yaw.  Deterministic in ``seed``.  ``accept(pose)``
    (optional) rejects poses, e.g. ones that no candidate robot position can see."""
    rng = np.random.default_rng(seed)
    w, d, _ = spec.size
    tops = [b for b in spec.boxes if b.kind not in ("wall",) and b.hi[2] < 1.9]
    half = TARGET_HALF_M
    for _ in range(2000):
        if tops and rng.random() < 0.7:
            b = tops[int(rng.integers(len(tops)))]
            lo, hi = b.lo, b.hi
            if hi[0] - lo[0] < 2 * half or hi[1] - lo[1] < 2 * half:
                continue
            x = rng.uniform(lo[0] + half, hi[0] - half)
            y = rng.uniform(lo[1] + half, hi[1] - half)
            z = hi[2] + half
        else:
            x, y, z = rng.uniform(0.2, w - 0.2), rng.uniform(0.2, d - 0.2), half
        c = np.array([x, y, z])
        reach = np.array([half * math.sqrt(2), half * math.sqrt(2), half])  # any yaw
        if any(
            np.all(np.abs(c - np.asarray(b.center)) < np.asarray(b.half_size) + reach - 1e-6)
            for b in spec.boxes
        ):
            continue
        pose = (float(x), float(y), float(z)), float(rng.uniform(-math.pi, math.pi))
        if accept is None or accept(pose):
            return pose
    raise SceneError(f"scene {spec.name!r}: found no free supporting surface for the target")


def office_with_target(
    seed: int, size_m: tuple[float, float], config=None, name: str | None = None
):
    """A random office spec and a target pose that passes every check of
    :func:`jaxsearch.scenes.validate.check_office` (free, supported, seen from a candidate
    position within the recognizer range).  Deterministic in ``seed``."""
    config = config or StaticConfig()
    for attempt in range(20):
        spec = random_office(seed, size_m, name=name or f"random:{seed}", attempt=attempt)

        def accept(pose, spec=spec):
            r = check_office(spec, pose, config)
            return r["target_free"] and r["target_supported"] and r["target_visible"]

        try:
            target = place_target(spec, seed + 1 + attempt, accept)
        except SceneError:
            continue  # this layout leaves no valid placement (e.g. no free floor): redraw it
        if check_office(spec, target, config)["positions_free"]:
            return spec, target
    raise SceneError(f"random office {seed} {size_m}: no valid layout in 20 attempts")


def write_office_mjcf(
    seed: int, size_m: tuple[float, float], path: Path, name: str | None = None
) -> Path:
    """Generate a random office (walls, doorway, furniture, distractors) with a valid target on a
    supporting surface, and write it as MJCF.  Deterministic in ``seed``."""
    spec, target = office_with_target(seed, size_m, name=name or Path(path).stem)
    xml = spec_to_mjcf(spec, target)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(xml)
    return path
