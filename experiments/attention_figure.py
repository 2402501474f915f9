"""Draw the attention pipeline on one rendered frame (PNG): frame, AIM, backprojection, mask,
conspicuity, and the belief raised by the frame (max over height, top view).

    python experiments/attention_figure.py --out docs/attention_hall.png

The frame is the hall's (``jaxsearch.scenes.procedural.hall``) seen from its near end, the
target on the far table 4 m away.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import numpy as np

from jaxsearch import belief
from jaxsearch.calibration import rendered_params
from jaxsearch.config import AttentionParams, StaticConfig
from jaxsearch.params import canonical_params
from jaxsearch.rendered import RenderedSearch
from jaxsearch.scenes import resolve


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs/attention_hall.png"))
    a = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    search = RenderedSearch(resolve("hall"), StaticConfig())
    w = search.world
    centres = np.asarray(w.admissible_centers)
    target = int(np.argmin(np.linalg.norm(centres - np.array([5.45, 1.5, 0.9]), axis=1)))
    pos = int(np.argmin(np.linalg.norm(np.asarray(w.positions) - np.array([1.5, 1.5]), axis=1)))
    params = canonical_params(rendered_params().replace(attention=AttentionParams(enabled=True)))
    frame = jax.jit(search.frame)(pos, 0.0, 0.0, target, np.pi)
    maps = jax.tree.map(
        lambda x: np.asarray(x[0]), search.attention.maps(frame.rgb[None], params.attention)
    )
    sal = jax.jit(search.saliency)(frame, params)
    p, p_out = belief.uniform_prior(w.num_admissible, params.p_out)
    raised, _ = belief.saliency_update(p, p_out, sal, params.attention.kappa)
    grid = np.asarray(belief.to_grid(raised, w.admissible_index, w.shape)).max(axis=2)

    fig, ax = plt.subplots(2, 3, figsize=(12, 6.5))
    panels = [
        (np.asarray(frame.rgb), "rendered frame (160 x 120)"),
        (maps.aim, "AIM self-information (nats)"),
        (maps.hb, "backprojection of the target's colours"),
        (maps.mask, "AIM above its 80th percentile"),
        (maps.conspicuity, "conspicuity 0.4 AIM + 0.6 HB"),
    ]
    for axis, (img, title) in zip(ax.ravel(), panels, strict=False):
        axis.imshow(img, cmap=None if img.ndim == 3 else "magma")
        axis.set_title(title, fontsize=9)
        axis.axis("off")
    last = ax.ravel()[-1]
    extent = [float(w.origin[0]), float(w.origin[0]) + w.shape[0] * w.voxel_size,
              float(w.origin[1]), float(w.origin[1]) + w.shape[1] * w.voxel_size]  # fmt: skip
    last.imshow(grid.T, origin="lower", extent=extent, cmap="gray")
    obstacles = np.asarray(w.occupancy).any(axis=2)
    last.contourf(obstacles.T, levels=[0.5, 1], colors=["tab:green"], extent=extent, alpha=0.6)
    cam = np.asarray(w.positions)[pos]
    last.plot(*cam, "ys", markersize=8)
    last.plot(*centres[target, :2], "r+", markersize=10)
    last.set_title("belief after the saliency update (max over height)", fontsize=9)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}; voxels raised: {int((np.asarray(sal) > 0).sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
