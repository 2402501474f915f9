"""Where an unknown-boundary step's time goes (issue 25's performance goal): each part of the
map update (the look's mapping, the region's growth, its admission of prior mass, the known
travel) timed alone over a batch, beside a whole loop iteration with known and with unknown
boundaries, all in one run on one machine.

    python experiments/unknown_step_cost.py [--scene office] [--voxel-mm 50] [--batch 64]

The states are those after ``--steps`` loop iterations from the batch's start (a realistic
map: the primary scan partly done).  The parts after the look's map (region growth, its flood
fill, the known floor and travel) are timed on the maps after each episode's next look (view 0),
so the flood fill has the look's new free voxels to grow into as in the loop (timed on the
states' own maps it converges at once: a region is its map's fixed point).  The admission is
timed with the region unchanged (its work does not depend on how many voxels join).
``experiments/profile_step.py`` shows what the whole iteration's kernels cost.  Prints a
Markdown table (ms per batch call, and the share of the unknown iteration) and XLA's own
estimate of each part's floating-point work (``compiled.cost_analysis()``: a count that does
not depend on the machine's load; a while loop's body counts once, and an elementwise producer
fused into two consumers twice)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench import machine  # noqa: E402
from profile_step import prepared  # noqa: E402

from jaxsearch import boundaries, sim  # noqa: E402
from jaxsearch import region as region_rules  # noqa: E402


def flops(fn, *args) -> float:
    """XLA's estimate of the floating-point operations of one call of jitted ``fn``."""
    cost = fn.lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost.get("flops", 0.0))


def timed(fn, *args, reps: int = 3) -> float:
    """Seconds per call of jitted ``fn`` (after one compiling call), the best of ``reps``."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scene", default="office")
    ap.add_argument("--voxel-mm", type=float, default=50.0)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--steps", type=int, default=6)
    a = ap.parse_args(argv)
    rows = []
    for kind in ("known", "unknown"):
        run = prepared(a.scene, a.voxel_mm, a.batch, kind, a.steps)
        rows.append((f"loop iteration, {kind} boundaries", run.step, (run.state, run.draws)))
    world, cfg, s, tables_u = run.world, run.config, run.state, run.tables
    params, options = run.params, run.options
    view = jnp.zeros((a.batch,), jnp.int32)

    @jax.jit
    def look(s):
        def one(st, v):
            seen = boundaries.look_seen(world, cfg, world.mapping.sees[st.position], st.position, v)
            return boundaries.mark(st.known_map, seen, world.occupancy)

        return jax.vmap(one)(s, view)

    looked = look(s)  # u8[E, N]: each episode's map after its next look
    region = jax.jit(jax.vmap(lambda st, k: boundaries.grow_region(
        k, st.region, st.within, st.visited, world)))  # fmt: skip
    admit = jax.jit(jax.vmap(lambda st: boundaries.admitted(
        st.p, st.p_out, st.region, st.region, world, params)))  # fmt: skip
    spheres = jax.jit(jax.vmap(lambda st: st.within | boundaries.sphere_of(
        world, params, st.position)))  # fmt: skip
    fill = jax.jit(jax.vmap(lambda st, k: region_rules.flood_fill(
        ((k == boundaries.FREE) & st.within).reshape(world.shape),
        st.region.reshape(world.shape))))  # fmt: skip
    scores = jax.jit(lambda st: sim.score_states(tables_u, st, options))
    travel = jax.jit(jax.vmap(lambda st, k: boundaries.known_travel(k, world, st.position)))
    floor = jax.jit(jax.vmap(lambda k: boundaries.known_floor(k, world)))
    rows += [
        ("look's map (frustum x lines of sight, mark)", look, (s,)),
        ("region growth after the look (flood fill within the spheres)", region, (s, looked)),
        ("the union of viewing spheres, one sphere added", spheres, (s,)),
        ("  a flood fill from the region alone, after the look", fill, (s, looked)),
        ("scoring (the views' products)", scores, (s,)),
        ("admission of prior mass", admit, (s,)),
        ("known floor after the look (inflation)", floor, (looked,)),
        ("known travel after the look (floor + geodesic field)", travel, (s, looked)),
    ]
    rows = [(name, timed(fn, *args), flops(fn, *args)) for name, fn, args in rows]
    unknown = rows[1][1]
    print(f"machine: {machine()}")
    print(f"{a.scene} at {a.voxel_mm:g} mm, batch {a.batch}, after {a.steps} iterations")
    print("| part | ms per batch call | share of the unknown iteration | XLA MFLOP per call |")
    print("| --- | ---: | ---: | ---: |")
    for name, sec, work in rows:
        print(f"| {name} | {1e3 * sec:.1f} | {sec / unknown:.2f} | {work / 1e6:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
