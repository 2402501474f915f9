"""The memory-bandwidth floor of the abstract step, against what the loop achieves.

    python experiments/floor.py --scene office --slots 1024 4096 --tiles 128 256 --json F.json
    python experiments/floor.py --quick                        # CPU-sized

The floor (DESIGN.md section 4): a decision must at least read and write the episode's belief,
8 bytes per admissible voxel (f32).  Over the device's measured bandwidth BW (ten read + write
passes over one large buffer in a jitted loop, :func:`bandwidth`) that gives the fastest
possible rate,

    floor looks/s = BW / (8 A x decisions per look)

(a decision is a look or a move; both score the belief).  The script measures

* BW on the device;
* full runs: N = ``--rounds`` x S episodes streamed through S slots (``sim.run_stream``), and
  the same S episodes as one fixed batch (no refill, N = S), looks/s of each;
* one loop iteration at full occupancy (S busy slots, random beliefs), split into scoring
  (``planner.score_episodes``: the views' gathers at each position's stored voxels and the
  union products) and the whole iteration, with the bytes the scoring must read
  (each tile reads its position's compact table once, each belief is read once);

and prints the fraction of the floor achieved.  ``--json`` writes the records.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import planner, results, sim
from jaxsearch.config import SCORE_KERNELS, SCORE_PRECISIONS, ExecOptions, Params, StaticConfig
from jaxsearch.params import canonical_params
from jaxsearch.policies import GREEDY
from jaxsearch.scene_world import load_world

sys.path.insert(0, str(Path(__file__).parent))
from bench import (  # noqa: E402
    KERNEL_OPTIONS,
    add_kernel_options,
    bench_reference,
    kernel_options,
    machine,
    timed_twice,
)


def best_time(fn, *args, repeats: int = 5) -> float:
    """Smallest wall time (s) of ``fn(*args)`` over ``repeats`` calls after one warm-up."""
    return best_time_donated(fn, lambda: args, repeats)


def best_time_donated(fn, make_args, repeats: int = 5) -> float:
    """Smallest wall time (s) of ``fn(*make_args())`` over ``repeats`` calls after one warm-up,
    each on fresh arguments made (untimed) before it: for a ``fn`` that donates its arguments,
    which then updates its beliefs in place as the loop does, instead of copying them first."""
    jax.block_until_ready(fn(*make_args()))
    times = []
    for _ in range(repeats):
        args = jax.block_until_ready(make_args())
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return min(times)


def bandwidth(nbytes: int, passes: int = 10) -> float:
    """Measured device memory bandwidth (bytes/s) of an elementwise f32 pass (read + write),
    ``passes`` times over the same buffer inside one jitted loop, as the search loop's body
    sees it.

    A single ``x * 2`` into a fresh output measured 3.5x less on the 2-core CPU (7.9 against
    27.4 GB/s): a new host buffer pays a page fault per 4 KiB on first write, which a loop's
    reused buffers do not (BENCHMARKS.md)."""
    x = jnp.ones((nbytes // 4,), jnp.float32)
    loop = jax.jit(lambda v: jax.lax.fori_loop(0, passes, lambda i, y: y * 1.0001, v))
    return passes * 2 * nbytes / best_time(loop, x)


def kernel_record(options: ExecOptions) -> dict:
    """The kernel's settings of ``options``, for a record."""
    return {option: getattr(options, field) for option, field in KERNEL_OPTIONS.items()}


def run_rate(world, config, options, params, num: int, key) -> dict:
    """Looks/s, decisions per look of ``num`` episodes streamed through ``options.slots``."""
    prm = canonical_params(params)
    tables = sim.view_tables(world, config, prm, options)
    ids = jnp.arange(num, dtype=jnp.int32)
    res, _, run_s = timed_twice(
        lambda k: sim.run_with_tables(k, world, tables, prm, ids, config, options), key
    )
    looks = int(np.asarray(res.actions).sum())
    decisions = looks + int(np.asarray(res.moves).sum())
    return {"episodes": num, "looks_per_s": looks / run_s, "decisions_per_look": decisions / looks}


def iteration_times(world, config, options, params, slots: int, key) -> dict:
    """Seconds per loop iteration at full occupancy: scoring alone and the whole iteration."""
    prm = canonical_params(params)
    tables = sim.view_tables(world, config, prm, options)
    draws = sim.draw_episodes(key, world, config, prm, slots)
    state = jax.vmap(lambda d: sim.reset_from_draws(d, world, config, prm))(draws)
    p = -jnp.log(jax.random.uniform(key, (slots, world.num_admissible), minval=1e-12))
    p = p / jnp.sum(p, axis=1, keepdims=True)  # Dirichlet(1, ..., 1), without gamma's temporaries
    state = sim.EpisodeState(**{**vars(state), "p": 0.95 * p})
    tables, state = sim.loop_inputs(tables, state, options)  # as the loop runs them
    if sim.defers_update(options):  # the loop's mix: 1 / 1.65 of decisions are looks
        k1, k2 = jax.random.split(key)
        view = jax.random.randint(k1, (slots,), 0, tables.num_views)
        missed = jax.random.bernoulli(k2, 1 / 1.65, (slots,))
        state = sim.EpisodeState(
            **{**vars(state), "pending_view": jnp.where(missed, view, -1).astype(jnp.int32)}
        )
    tile = planner.score_tile(options, slots, tables.num_positions)
    score = jax.jit(lambda s: sim.score_states(tables, s, options))  # no pending misses
    # donated, so that its beliefs are updated in place as in the loop (not copied first)
    iterate = jax.jit(sim.iteration(world, tables, config, prm, options, GREEDY), donate_argnums=0)
    fresh_state = lambda: (jax.tree.map(jnp.copy, state), draws)  # noqa: E731
    pos = np.asarray(state.position)
    counts = np.bincount(pos, minlength=tables.num_positions)
    tiles = int(np.sum(-(-counts // tile)))
    if isinstance(tables, planner.SparseViewTables):  # a position's entries + the unions
        tile_bytes = tables.index[0].nbytes + tables.value[0].nbytes + tables.union_mask.nbytes
    else:  # a position's block
        tile_bytes = tables.blocks[0].nbytes
    return {
        "score_s": best_time(score, state),
        "iteration_s": best_time_donated(iterate, fresh_state),
        # each tile reads its position's tables once; each belief is read once
        "score_bytes": tiles * tile_bytes + slots * world.num_admissible * 4,
        "layout": sim.table_layout(world, config, options),
        "score_precision": options.score_precision,
        "score_kernel": options.score_kernel,
        **(kernel_record(options) if options.score_kernel != "xla" else {}),
        "update_in_kernel": sim.defers_update(options),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scene", default="office")
    ap.add_argument("--slots", nargs="+", type=int, default=[1024, 4096])
    ap.add_argument("--tiles", nargs="+", type=int, default=[128])
    ap.add_argument("--layouts", nargs="+", default=["auto"], choices=["auto", "sparse", "dense"])
    ap.add_argument(
        "--precisions",
        nargs="+",
        default=["highest"],
        choices=SCORE_PRECISIONS,
        help="ExecOptions.score_precision (bf16x3 needs a GPU)",
    )
    ap.add_argument(
        "--kernels",
        nargs="+",
        default=["xla"],
        choices=SCORE_KERNELS,
        help="ExecOptions.score_kernel ('pallas' needs a GPU)",
    )
    ap.add_argument("--rounds", type=int, default=4, help="streamed episodes per slot")
    ap.add_argument("--bandwidth-mib", type=int, default=2048)
    ap.add_argument(
        "--reference-episodes",
        type=int,
        default=0,
        help="also time the NumPy reference on this many episodes: the floor and the measured "
        "rate as multiples of it (in the same run)",
    )
    ap.add_argument("--quick", action="store_true", help="CPU sizes: slots 256, tile 32")
    ap.add_argument("--voxel-mm", type=float, default=50.0, help="StaticConfig.voxel_size_m in mm")
    ap.add_argument("--json", type=Path, default=None)
    add_kernel_options(ap)
    a = ap.parse_args(argv)
    kernel = kernel_options(a)
    if a.quick:
        a.slots, a.tiles, a.bandwidth_mib, a.rounds = [256], [32], 256, 2
    key = jax.random.PRNGKey(0)
    bw = bandwidth(a.bandwidth_mib << 20)
    print(f"machine: {machine()}\nmeasured bandwidth: {bw / 1e9:.0f} GB/s", flush=True)
    records = []
    config = StaticConfig(voxel_size_m=a.voxel_mm / 1000.0)
    world = load_world(a.scene, config)
    reference = None
    if a.reference_episodes > 0:
        reference = bench_reference(world, config, Params(), a.reference_episodes, key)
        print(f"reference: {reference['episode_steps_per_s']:.0f} looks/s", flush=True)
    grid = itertools.product(a.layouts, a.tiles, a.slots, a.precisions, a.kernels)
    for layout, tile, slots, precision, kernel_name in grid:
        options = ExecOptions(
            slots=slots,
            score_tile=tile,
            view_layout=layout,
            score_precision=precision,
            score_kernel=kernel_name,
            **kernel,
        )
        params = Params()
        try:
            fixed = run_rate(world, config, options, params, slots, key)
            streamed = run_rate(world, config, options, params, a.rounds * slots, key)
            it = iteration_times(world, config, options, params, slots, key)
        except jax.errors.JaxRuntimeError as exc:  # e.g. out of device memory: go on
            print(f"{layout}, slots {slots}, tile {tile}: {str(exc)[:200]}", flush=True)
            continue
        floor_bytes = 8 * world.num_admissible
        floor = bw / (floor_bytes * streamed["decisions_per_look"])
        rec = {
            "scene": a.scene,
            "admissible": world.num_admissible,
            "slots": slots,
            "tile": tile,
            "voxel_size_m": config.voxel_size_m,
            "bandwidth_Bps": bw,
            "fixed_looks_per_s": fixed["looks_per_s"],
            "streamed_looks_per_s": streamed["looks_per_s"],
            "streamed_episodes": streamed["episodes"],
            "decisions_per_look": streamed["decisions_per_look"],
            "floor_looks_per_s": floor,
            "fraction_of_floor": streamed["looks_per_s"] / floor,
            **it,
            "score_fraction_of_iteration": it["score_s"] / it["iteration_s"],
            "score_bandwidth_Bps": it["score_bytes"] / it["score_s"],
            "iteration_decisions_per_s": slots / it["iteration_s"],
        }
        if reference is not None:
            ref_rate = reference["episode_steps_per_s"]
            rec["reference_looks_per_s"] = ref_rate
            rec["floor_vs_reference"] = floor / ref_rate
            rec["streamed_vs_reference"] = streamed["looks_per_s"] / ref_rate
        records.append(rec)
        print(json.dumps(rec), flush=True)
        if a.json:  # after every record: a run cut off keeps what it measured
            results.write_json({"machine": machine(), "records": records}, a.json)
    print(
        "\n| layout | precision | kernel | slots | tile | fixed batch looks/s "
        "| streamed looks/s | floor looks/s | of floor | iteration ms | scoring share "
        "| scoring GB/s |"
    )
    print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in records:
        print(
            f"| {r['layout']} | {r['score_precision']} "
            f"| {r['score_kernel']} | {r['slots']} "
            f"| {r['tile']} "
            f"| {r['fixed_looks_per_s']:.0f} "
            f"| {r['streamed_looks_per_s']:.0f} | {r['floor_looks_per_s']:.3g} "
            f"| {r['fraction_of_floor']:.1%} | {1e3 * r['iteration_s']:.2f} "
            f"| {r['score_fraction_of_iteration']:.0%} | {r['score_bandwidth_Bps'] / 1e9:.0f} |"
        )
    if reference is not None:
        for r in records:
            print(
                f"reference {r['reference_looks_per_s']:.0f} looks/s (same run): the floor is "
                f"{r['floor_vs_reference']:.1f}x it, the streamed run "
                f"{r['streamed_vs_reference']:.1f}x ({r['layout']}, {r['slots']} slots)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
