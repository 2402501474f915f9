"""What one rendered look costs on this machine, by stage: render, recognize, and attention's
saliency (AIM, backprojection, fusion, projection to voxels), per frame, for each scene; and
the saliency again with the projection's "point" rule instead of the default "surface" rule
(``AttentionConfig.projection``), to show what the surface rule's candidates cost.

    python experiments/look_costs.py [--scenes office1 office2 office3] [--batch 2]

Frames are made ``--batch`` at a time (rendered mode's CPU default is 2) from random candidate
positions, views and target placements; each stage is jitted alone and timed over ``--rounds``
batches after a first call that compiles.  Prints ms per frame and each stage's share of a look
with attention.
"""

from __future__ import annotations

import argparse
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np


def _per_frame_ms(fn, args_list, batch: int) -> float:
    jax.block_until_ready(fn(*args_list[0]))
    t0 = time.perf_counter()
    for args in args_list:
        jax.block_until_ready(fn(*args))
    return (time.perf_counter() - t0) / (len(args_list) * batch) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["office1", "office2", "office3"])
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()

    from jaxsearch.attention import AttentionConfig
    from jaxsearch.calibration import rendered_params
    from jaxsearch.config import AttentionParams, ExecOptions, StaticConfig
    from jaxsearch.rendered import RenderedSearch
    from jaxsearch.scenes import load

    params = rendered_params().replace(attention=AttentionParams(enabled=True))
    rng = np.random.default_rng(a.seed)
    print(f"backend {jax.default_backend()}, {a.batch} frames per batch; ms per frame")
    print(
        "| scene | render | recognize | saliency | share render / recognize / saliency "
        "| saliency, point rule |"
    )
    print("| --- | ---: | ---: | ---: | --- | ---: |")
    for scene in a.scenes:
        search = RenderedSearch(load(scene), StaticConfig(), options=ExecOptions(slots=a.batch))
        world, n = search.world, a.batch
        looks = [
            (
                jnp.asarray(rng.integers(0, world.num_positions, n), jnp.int32),
                jnp.asarray(rng.uniform(-np.pi, np.pi, n), jnp.float32),
                jnp.asarray(rng.uniform(-0.5, 0.2, n), jnp.float32),
                search.candidates[rng.integers(0, search.candidates.shape[0], n)],
                jnp.asarray(rng.uniform(0, 2 * np.pi, n), jnp.float32),
            )
            for _ in range(a.rounds)
        ]
        render = jax.jit(jax.vmap(search.frame))
        frames = [(render(*look),) for look in looks]
        recognize = jax.jit(jax.vmap(search.recognize))
        saliency = jax.jit(jax.vmap(functools.partial(search.saliency, params=params)))
        point = RenderedSearch(
            search.scene, StaticConfig(), world=world, options=ExecOptions(slots=a.batch),
            attention_config=AttentionConfig(projection="point"),
        )  # fmt: skip
        point_saliency = jax.jit(jax.vmap(functools.partial(point.saliency, params=params)))
        ms = [
            _per_frame_ms(render, looks, n),
            _per_frame_ms(recognize, frames, n),
            _per_frame_ms(saliency, frames, n),
        ]
        share = " / ".join(f"{100 * x / sum(ms):.0f}%" for x in ms)
        pt = _per_frame_ms(point_saliency, frames, n)
        print(
            f"| {scene} | {ms[0]:.1f} | {ms[1]:.1f} | {ms[2]:.1f} | {share} | {pt:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
