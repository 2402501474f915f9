"""How often AIM's maximum lands on the singleton of synthetic search arrays (issue 24 item 7).

    python experiments/aim_popout.py [--arrays 200] [--seed 0] [--basis PATH.npy]

Families: ``search_array`` colour singletons (hue a third of the wheel away, and near the
complement: 0.25-0.75 of it) and orientation singletons (the project's own), and
``dense_orientation_array`` cardinal and diagonal (dense grids of equal bars, one turned by 90
degrees; varied grid, spacing, bar size, contrast, background and jitter).  Prints the hit rate
of each family with the shipped basis (or ``--basis``, e.g. an older bank) and the default
density estimate.
"""

from __future__ import annotations

import argparse

import jax.numpy as jnp
import numpy as np

from jaxsearch.attention import search_arrays as sa
from jaxsearch.attention.aim import aim_saliency
from jaxsearch.attention.basis import load_basis


def hit_rate(arrays, filters) -> float:
    hits = 0
    for img, centres, single in arrays:
        m = np.asarray(aim_saliency(jnp.asarray(img), filters))
        hits += sa.nearest_item(centres, *np.unravel_index(m.argmax(), m.shape)) == single
    return hits / len(arrays)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arrays", type=int, default=200, help="arrays per family")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--basis", default=None, help="an aim_basis .npy (default: the shipped one)")
    a = ap.parse_args()
    filters, meta = load_basis(a.basis)
    print(f"basis: {filters.shape[0]} filters of {filters.shape[1]} x {filters.shape[2]} x 3")
    rng = np.random.default_rng(a.seed)
    families = {
        "colour, a third of the wheel": lambda: sa.search_array(rng, "colour"),
        "colour, near the complement": lambda: sa.search_array(
            rng, "colour", near_complementary=True
        ),
        "orientation (search_array)": lambda: sa.search_array(rng, "orientation"),
        "dense cardinal": lambda: sa.dense_orientation_array(rng, diagonal=False),
        "dense diagonal": lambda: sa.dense_orientation_array(rng, diagonal=True),
    }
    for name, make in families.items():
        rate = hit_rate([make() for _ in range(a.arrays)], filters)
        print(f"{name}: {rate:.1%} of {a.arrays}")


if __name__ == "__main__":
    main()
