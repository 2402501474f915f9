"""What AIM costs per 160 x 120 frame with the shipped basis against another one (``--basis``),
measured interleaved in one process (best of ``--rounds``), frames ``--batch`` at a time.

    python experiments/aim_basis_cost.py --basis OLD.npy [--batch 2] [--rounds 20]

The frames are crops of scikit-image's photographs; the spectrum is frozen as rendered mode
freezes it.  Prints ms per frame for each basis and their ratio.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.attention import aim
from jaxsearch.attention.basis import load_basis


def main() -> None:
    import skimage.data

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--basis", required=True, help="the other aim_basis .npy")
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=20)
    a = ap.parse_args()
    photos = [skimage.data.astronaut(), skimage.data.coffee(), skimage.data.chelsea()]
    frames = np.stack([p[i * 10 : i * 10 + 120, :160, :3] for i, p in enumerate(photos * 2)])
    frames = jnp.asarray(frames[: a.batch].astype(np.float32) / 255)
    banks = {"shipped": load_basis()[0], "other": load_basis(a.basis)[0]}
    runs = {}
    for name, f in banks.items():
        spectrum = aim.frozen_spectrum(f, 120, 160)
        fj = jnp.asarray(f)
        runs[name] = lambda fj=fj, s=spectrum: aim.aim_batch(frames, fj, 64, 3.0, spectrum=s)
        jax.block_until_ready(runs[name]())
    best = dict.fromkeys(banks, float("inf"))
    for _ in range(a.rounds):
        for name, run in runs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(run())
            best[name] = min(best[name], (time.perf_counter() - t0) / a.batch * 1e3)
    for name, f in banks.items():
        print(f"{name}: {f.shape[0]} filters of {f.shape[1]} px, {best[name]:.2f} ms per frame")
    print(f"ratio other / shipped: {best['other'] / best['shipped']:.2f}x")


if __name__ == "__main__":
    main()
