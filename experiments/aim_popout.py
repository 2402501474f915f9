"""How often AIM's maximum lands on the singleton of synthetic search arrays (issue 24 item 7).

    python experiments/aim_popout.py [--arrays 40] [--seed 0]

Families: ``search_array`` colour and orientation singletons (the project's own), and
``dense_orientation_array`` cardinal and diagonal (dense grids of equal bars, one turned by 90
degrees; varied grid, spacing, bar size, contrast, background and jitter).  Prints the hit rate
of each family with the shipped basis and density estimate.
"""

from __future__ import annotations

import argparse

import jax.numpy as jnp
import numpy as np

from jaxsearch.attention import search_arrays as sa
from jaxsearch.attention.aim import aim_saliency


def hit_rate(arrays) -> float:
    hits = 0
    for img, centres, single in arrays:
        m = np.asarray(aim_saliency(jnp.asarray(img)))
        hits += sa.nearest_item(centres, *np.unravel_index(m.argmax(), m.shape)) == single
    return hits / len(arrays)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arrays", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    families = {
        "colour (search_array)": lambda: sa.search_array(rng, "colour"),
        "orientation (search_array)": lambda: sa.search_array(rng, "orientation"),
        "dense cardinal": lambda: sa.dense_orientation_array(rng, diagonal=False),
        "dense diagonal": lambda: sa.dense_orientation_array(rng, diagonal=True),
    }
    for name, make in families.items():
        print(f"{name}: {hit_rate([make() for _ in range(a.arrays)]):.0%} of {a.arrays}")


if __name__ == "__main__":
    main()
