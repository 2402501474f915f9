"""The dense scoring of a full batch, XLA against the Pallas tile kernel (GPU).

    python experiments/tile_kernel_bench.py --scene office --slots 16384 --pad-to 0 64 --json F

Times one scoring of ``--slots`` random beliefs at random positions (each episode's own
position, as the loop scores them): :func:`jaxsearch.planner.score_episodes` in XLA (the loop
of tiles, all tiles at once, and all at once in ``--xla-precisions``), then the same scores
through :func:`jaxsearch.tile_kernel.gathered_tile_products` (the Pallas kernel) for
each precision and kernel setting, with each result's largest difference from XLA's float32
scores.  ``--pad-to 64`` also runs the kernel on copies of the beliefs and blocks padded to a
multiple of 64 voxels (aligned rows).  Also times the two pieces the kernel fuses (the tiles'
belief gather and one block's product over the whole batch) and the device's bandwidth.
``--interpret`` runs the kernel in Pallas's interpreter (any backend; for tests).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import episode, planner
from jaxsearch.config import KERNEL_PRECISIONS, Params, StaticConfig
from jaxsearch.tile_kernel import gathered_tile_products
from jaxsearch.world import load_world

sys.path.insert(0, str(Path(__file__).parent))
from bench import machine  # noqa: E402
from floor import bandwidth, best_time  # noqa: E402

LOOPED = 4  # kernel calls per timing of the in-place update


@functools.partial(jax.jit, static_argnums=0)
def looped(fn, q, b, pos, miss):
    """``LOOPED`` calls of ``fn`` (products, beliefs after the misses) in a loop that carries the
    beliefs, so that the kernel updates them in place (a single call that does not donate
    its beliefs has XLA copy them for the kernel's aliased output)."""

    def body(i, carry):
        q, acc = carry
        scores, q = fn(q, b, pos, miss)
        return q, acc + scores[0, 0]

    return jax.lax.fori_loop(0, LOOPED, body, (q, jnp.float32(0)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scene", default="office")
    ap.add_argument("--slots", type=int, default=16384)
    ap.add_argument("--tile", type=int, default=128)
    ap.add_argument("--precisions", nargs="+", default=list(KERNEL_PRECISIONS))
    ap.add_argument(
        "--settings",
        nargs="+",
        default=["64,64,4,3", "64,64,4,3,4", "64,64,4,3,8", "64,64,4,3,8,evict_first"],
        help="kernel settings rows_per_program,chunk,num_warps,num_stages[,voxel_splits"
        "[,belief_eviction]]",
    )
    ap.add_argument(
        "--misses",
        type=float,
        default=0.0,
        help="also time each setting with this fraction of the beliefs taking a pending miss's "
        "update in the kernel (the loop's is about 0.6), and XLA's update of them alone",
    )
    ap.add_argument("--xla-precisions", nargs="*", default=["tf32x3", "bf16x3"])
    ap.add_argument(
        "--pad-to",
        nargs="+",
        type=int,
        default=[0],
        help="also pad each belief row (and the blocks) to a multiple of N voxels (0: none)",
    )
    ap.add_argument("--bandwidth-mib", type=int, default=2048)
    ap.add_argument("--interpret", action="store_true", help="run the kernel interpreted (CPU)")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)

    config = StaticConfig(view_layout="dense")
    world = load_world(a.scene, config)
    prm = episode.canonical_params(Params())
    tables = episode.view_tables(world, config, prm)
    key = jax.random.key(0)
    e, num_a = a.slots, world.num_admissible
    p = -jnp.log(jax.random.uniform(key, (e, num_a), minval=1e-12))
    p = 0.95 * p / jnp.sum(p, axis=1, keepdims=True)
    position = jax.random.randint(jax.random.key(1), (e,), 0, tables.num_positions)
    active = jnp.ones(e, bool)
    tile = min(a.tile, e)
    records = []

    def record(name, seconds, err=None, **kw):
        r = {"name": name, "slots": e, "tile": tile, "ms": 1e3 * seconds, "max_abs_diff": err, **kw}
        records.append(r)
        print(json.dumps(r), flush=True)

    bw = bandwidth(a.bandwidth_mib << 20)
    print(json.dumps({"machine": machine(), "jax": jax.__version__, "bandwidth_GBps": bw / 1e9}))
    floor_s = 8 * e * num_a / bw
    record("floor: one read + write of every belief", floor_s)

    ref = None
    for at_once in (1, 0):
        fn = jax.jit(
            lambda q, pos, k=at_once: planner.score_episodes(tables, pos, q, active, tile, k)
        )
        out = fn(p, position)
        ref = (
            np.concatenate(
                [
                    np.asarray(out.detect),
                    np.asarray(out.cover),
                    np.asarray(out.union),
                    np.asarray(out.mass)[:, None],
                ],
                axis=1,
            )
            if ref is None
            else ref
        )
        record(f"xla score_episodes, tiles at once {at_once}", best_time(fn, p, position))
    for prec in a.xla_precisions:
        fn = jax.jit(
            lambda q, pos, prec=prec: planner.score_episodes(tables, pos, q, active, tile, 0, prec)
        )
        out = fn(p, position)
        err = float(np.max(np.abs(np.asarray(out.detect) - ref[:, : tables.num_views])))
        record(f"xla score_episodes, tiles at once 0, {prec}", best_time(fn, p, position), err)

    rows, tpos = jax.jit(lambda pos: planner.tile_layout(pos, active, tables.num_positions, tile))(
        position
    )
    gather = jax.jit(lambda q, r: q.at[r].get(mode="clip"))
    record("xla gather of the tiles' beliefs", best_time(gather, p, rows))
    one = jax.jit(lambda q: jnp.matmul(q, tables.blocks[0].T, precision="highest"))
    record("xla one block's product over the batch", best_time(one, p))
    k1, k2 = jax.random.split(jax.random.key(2))
    view = jax.random.randint(k1, (e,), 0, tables.num_views)
    miss = (
        jnp.where(jax.random.bernoulli(k2, a.misses, (e,)), view, -1).astype(jnp.int32),
        jnp.full((e,), 0.9, jnp.float32),
    )
    if a.misses > 0:  # the loop's update in XLA (what the kernel's misses replace)
        after = jax.jit(
            jax.vmap(
                lambda q, pos, v, n: jnp.where(v >= 0, tables.after_miss(q, 0.05, pos, v, n)[0], q)
            )
        )
        record("xla update of the missed beliefs", best_time(after, p, position, *miss))
    for pad in a.pad_to:
        cols = -(-num_a // pad) * pad if pad else num_a
        q_in = jnp.pad(p, ((0, 0), (0, cols - num_a)))
        blocks = jnp.pad(tables.blocks, ((0, 0), (0, 0), (0, cols - num_a)))
        for prec in a.precisions:
            for s in a.settings:
                lanes, chunk, warps, stages, *more = s.split(",")
                splits = int(more[0]) if more else 1
                eviction = more[1] if len(more) > 1 else None
                kw = {
                    "rows_per_program": int(lanes),
                    "chunk": int(chunk),
                    "voxel_splits": splits,
                    "precision": prec,
                    "interpret": a.interpret,
                    "num_warps": int(warps),
                    "num_stages": int(stages),
                    "belief_eviction": eviction,
                }

                def fn(q, b, pos, miss=None, kw=kw):
                    r, tp = planner.tile_layout(pos, active, tables.num_positions, tile)
                    out = gathered_tile_products(q, b, r, tp, miss, **kw)
                    if miss is None:
                        return planner.untile(out, r, e)
                    return planner.untile(out[0], r, e), out[1]

                fn = jax.jit(fn)
                name = f"kernel {prec}" + (f", voxels padded to {cols}" if cols != num_a else "")
                try:
                    got = np.asarray(fn(q_in, blocks, position))
                    err = float(np.max(np.abs(got - ref)))
                    seconds = best_time(fn, q_in, blocks, position)
                    record(name, seconds, err, setting=s)
                    if a.misses > 0:  # in a loop, as the search runs it: p updated in place
                        seconds = best_time(looped, fn, q_in, blocks, position, miss) / LOOPED
                        record(name + f", {a.misses:.0%} misses applied", seconds, setting=s)
                except Exception as ex:  # a setting Triton cannot compile: say so, go on
                    print(json.dumps({"name": name, "setting": s, "error": repr(ex)[:400]}))
    if a.json:
        a.json.write_text(json.dumps({"machine": machine(), "records": records}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
