"""How many of the frames a rendered batch renders are looks: the loop's frame budget per
iteration against the episodes that look in it.

    python experiments/frame_use.py --slots 4096 --frames 1024 --chunks 1024 128 --json F

Runs office1's episodes (rendered mode's world, targets and calibrated params) with the
abstract observation, which makes the same kind of decisions as rendered mode without
rendering, one loop iteration at a time (``episode._iteration`` jitted, ``observe_slots`` =
``--frames``).  Each iteration records how many unfinished episodes look and how many of them
are served.  A loop that renders a fixed K frames per iteration (the loop before batches)
renders iterations x K frames; one that renders them in batches of c renders ceil(served / c)
x c.  The report is looks per rendered frame for each, the "utilization" of the frame work.
"""

from __future__ import annotations

import argparse
import sys

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import episode, results
from jaxsearch.calibration import rendered_params
from jaxsearch.config import StaticConfig
from jaxsearch.rendered import RenderedSearch
from jaxsearch.scenes import load


def served_per_iteration(scene: str, slots: int, frames: int, seed: int) -> dict:
    """Per loop iteration of ``slots`` episodes (a fixed batch, run to its end): the number of
    episodes that look (i32[T]) and the number served (at most ``frames``)."""
    config = StaticConfig(episode_chunk=slots)
    search = RenderedSearch(load(scene), config)
    world, params = search.world, episode.canonical_params(rendered_params())
    tables = episode.view_tables(world, config, params)
    ids = jnp.arange(slots, dtype=jnp.int32)
    draws = episode._draw_ids(
        jax.random.PRNGKey(seed), world, config, params, ids, search.candidates
    )
    hook = episode._abstract_hook(world, config)
    iterate = jax.jit(  # params as an argument: traced, as in a run
        lambda s, d, prm: episode._iteration(world, tables, config, prm, hook, frames)(s, d)
    )
    state = jax.vmap(lambda d: episode.reset_from_draws(d, world, config, params))(draws)

    @jax.jit
    def lookers(s, params):
        sc = episode.score_states(tables, s, config)
        move, _, _ = jax.vmap(lambda st, c: episode.plan(st, c, config, params))(s, sc)
        return jnp.sum(~s.done & ~move)

    looking = []
    while not bool(jnp.all(state.done)):
        looking.append(int(lookers(state, params)))
        state = iterate(state, draws, params)
    looking = np.asarray(looking)
    return {
        "looking": looking.tolist(),
        "served": np.minimum(looking, frames).tolist(),
        "looks": int(np.asarray(state.actions).sum()),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="office1")
    ap.add_argument("--slots", type=int, default=4096)
    ap.add_argument("--frames", type=int, default=1024)
    ap.add_argument("--chunks", type=int, nargs="*", default=[1024, 256, 128, 64])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    got = served_per_iteration(a.scene, a.slots, a.frames, a.seed)
    served = np.asarray(got["served"])
    looks = int(served.sum())
    assert looks == got["looks"], (looks, got["looks"])
    fixed = len(served) * a.frames  # the previous loop: K frames every iteration
    rows = [{"chunk": None, "frames_rendered": fixed, "utilization": looks / fixed}]
    print(f"fixed {a.frames} per iteration: {fixed} frames for {looks} looks, "
          f"utilization {looks / fixed:.3f}")  # fmt: skip
    for c in a.chunks:
        if a.frames % c:
            raise SystemExit(f"--chunks {c} must divide --frames {a.frames}")
        rendered = int((np.ceil(served / c) * c).sum())  # no chunk when nobody looks
        rows.append({"chunk": c, "frames_rendered": rendered, "utilization": looks / rendered})
        print(f"chunk {c}: {rendered} frames for {looks} looks, utilization {looks / rendered:.3f}")
    print(f"{len(served)} iterations, {int((served == a.frames).sum())} with every frame a look")
    if a.json:
        record = {"scene": a.scene, "slots": a.slots, "frames": a.frames, "seed": a.seed,
                  "iterations": len(served), "looks": looks, "rows": rows, **got}  # fmt: skip
        results.write_json(record, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
