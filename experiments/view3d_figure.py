"""docs/view3d.png: one step of a `jaxsearch view` recording, drawn with matplotlib from the
entities read back out of the .rrd (Rerun's own reader, ``rerun.chunk.RrdReader``).

The Rerun viewer needs a display and a GPU, which the build machine lacks, so this is not a
screenshot of it: it draws what the recording holds at one action (the obstacles' surface
voxels, the belief voxels coloured by p, the raised voxels, the camera's frustum).

    jaxsearch view --scene office1 --episode 2 --attention --out search.rrd
    python experiments/view3d_figure.py search.rrd --action 8 --out docs/view3d.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def entities(path) -> dict[str, list]:
    import rerun.chunk as rc

    out: dict[str, list] = {}
    for chunk in rc.RrdReader(path).stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def at(batches, name: str, action: int | None):
    """The component's latest value at or before ``action`` (static: action None)."""
    best, when = None, -1
    for b in batches:
        if name not in b.schema.names:
            continue
        times = b.column("action").to_pylist() if "action" in b.schema.names else [None] * len(b)
        for t, v in zip(times, b.column(name).to_pylist(), strict=True):
            if t is None or (action is not None and when < t <= action):
                best, when = v, -1 if t is None else t
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd")
    ap.add_argument("--action", type=int, default=5)
    ap.add_argument("--out", default="docs/view3d.png")
    a = ap.parse_args()
    ents = entities(a.rrd)
    fig = plt.figure(figsize=(8, 6), dpi=110)
    ax = fig.add_subplot(projection="3d")
    obst = np.asarray(at(ents["/world/obstacles"], "Boxes3D:centers", None))
    ax.scatter(*obst.T, s=1, c="0.65", alpha=0.25, depthshade=False)
    belief = np.asarray(at(ents["/world/belief"], "Points3D:positions", a.action))
    colors = np.asarray(at(ents["/world/belief"], "Points3D:colors", a.action), np.uint32)
    rgb = np.stack([(colors >> s) & 255 for s in (24, 16, 8)], axis=1) / 255.0
    ax.scatter(*belief.T, s=4, c=rgb, depthshade=False)
    raised = at(ents.get("/world/raised", []), "Points3D:positions", a.action)
    if raised:
        ax.scatter(*np.asarray(raised).T, s=6, c="darkorange", depthshade=False)
    pos = np.ravel(at(ents["/world/camera"], "Transform3D:translation", a.action))
    rot = np.asarray(at(ents["/world/camera"], "Transform3D:mat3x3", a.action)).reshape(3, 3).T
    k = np.asarray(at(ents["/world/camera"], "Pinhole:image_from_camera", None)).reshape(3, 3).T
    w, h = np.ravel(at(ents["/world/camera"], "Pinhole:resolution", None))
    corners = [(0, 0), (w, 0), (w, h), (0, h), (0, 0)]
    far = [pos + rot @ np.linalg.solve(k, [u, v, 1.0]) * 1.2 for u, v in corners]
    for p in far[:4]:
        ax.plot(*np.stack([pos, p]).T, c="crimson", lw=1)
    ax.plot(*np.stack(far).T, c="crimson", lw=1)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect(np.ptp(obst, axis=0))
    ax.view_init(elev=35, azim=-60)
    what = "belief by p, raised voxels orange, frustum red"
    ax.set_title(f"{Path(a.rrd).name}: action {a.action} ({what})")
    fig.tight_layout()
    fig.savefig(a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
