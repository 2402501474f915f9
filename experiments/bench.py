"""Throughput benchmark: NumPy reference vs jaxsearch (one episode, batched), same run.

    python experiments/bench.py --quick                 # a few minutes on a 2-core CPU
    python experiments/bench.py --scenes room office --batches 1 64 1024 4096 --json bench.json

For every scene it measures, in one process:
  * the NumPy reference, one episode at a time (the same algorithm, same random draws);
  * jaxsearch with batch 1 and with each requested batch size, one ``run_episodes`` call each.
Compile time (first call) is reported apart from run time (a second call with a new key).
Rates are episode-steps (looks) per second and episodes per second; ``peak_bytes`` is XLA's
estimate of the call's device memory (arguments + outputs + temporaries), per episode in the table.

Only abstract mode with attention off exists so far (rendered mode and attention are later issues).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import episode
from jaxsearch.config import Params, StaticConfig
from jaxsearch.reference import ReferenceSearch
from jaxsearch.world import load_world


def machine() -> str:
    dev = jax.devices()[0]
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{dev.platform}:{getattr(dev, 'device_kind', dev)} | host {cpu} x{os.cpu_count()}"


def bench_reference(world, config, params, episodes: int, key) -> dict:
    t0 = time.perf_counter()
    ref = ReferenceSearch(world, config, params)
    build_s = time.perf_counter() - t0
    draws = jax.tree.map(np.asarray, episode.draw_episodes(key, world, config, params, episodes))
    steps = 0
    t0 = time.perf_counter()
    for i in range(episodes):
        steps += ref.replay(draws, i).actions
    run_s = time.perf_counter() - t0
    return {
        "impl": "reference",
        "batch": 1,
        "episodes": episodes,
        "episode_steps_per_s": steps / run_s,
        "episodes_per_s": episodes / run_s,
        "compile_s": build_s,  # table construction, the reference's one-off cost
        "peak_bytes": int(sum(b.nbytes for b in ref.b) * 2 + ref.union.nbytes),
        "run_s": run_s,
        "steps": steps,
    }


def bench_jax(world, config, params, batch: int, key) -> dict:
    t0 = time.perf_counter()
    jax.block_until_ready(episode.run_episodes(key, world, config, params, batch))
    compile_s = time.perf_counter() - t0
    key2 = jax.random.fold_in(key, 1)
    t0 = time.perf_counter()
    res = jax.block_until_ready(episode.run_episodes(key2, world, config, params, batch))
    run_s = time.perf_counter() - t0
    compile_s -= run_s  # first call = compile + one run
    steps = int(np.asarray(res.actions).sum())
    eps = jnp.arange(batch, dtype=jnp.int32)
    prm = episode.canonical_params(params)
    tables = episode.view_tables(world, config, prm)  # the function timed above
    lowered = episode._run_with_tables.lower(key, world, tables, prm, eps, config)
    mem = lowered.compile().memory_analysis()
    peak = 0
    if mem is not None:
        peak = int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
    return {
        "impl": "jaxsearch",
        "batch": batch,
        "episodes": batch,
        "episode_steps_per_s": steps / run_s,
        "episodes_per_s": batch / run_s,
        "compile_s": max(compile_s, 0.0),
        "peak_bytes": peak,
        "run_s": run_s,
        "steps": steps,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="room + office, batches 1 and 1024")
    ap.add_argument("--scenes", nargs="+", default=["room", "office"])
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 64, 1024, 4096])
    ap.add_argument("--reference-episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=4096, help="StaticConfig.episode_chunk cap")
    ap.add_argument("--tile", type=int, default=32, help="StaticConfig.score_tile")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.quick:
        a.batches = [1, 1024]
        a.reference_episodes = min(a.reference_episodes, 50)
    config = StaticConfig()
    params = Params()
    key = jax.random.PRNGKey(a.seed)
    records = []
    device = str(
        jax.devices()[0].device_kind if hasattr(jax.devices()[0], "device_kind") else "cpu"
    )
    for name in a.scenes:
        world = load_world(name, config)
        voxels = int(np.prod(world.shape))
        common = {
            "scene": name,
            "voxels": voxels,
            "admissible": world.num_admissible,
            "positions": world.num_positions,
            "mode": "abstract",
            "attention": False,
            "device": device,
            "tile": a.tile,
        }
        if a.reference_episodes > 0:
            rec = bench_reference(world, config, params, a.reference_episodes, key)
            records.append({**common, **rec, "device": "numpy-cpu"})
            print(f"{name}: reference {rec['episode_steps_per_s']:.0f} steps/s", file=sys.stderr)
        for batch in a.batches:
            cfg = config.replace(episode_chunk=min(batch, a.chunk), score_tile=a.tile)
            rec = bench_jax(world, cfg, params, batch, key)
            records.append({**common, **rec})
            print(
                f"{name}: jaxsearch batch {batch}: {rec['episode_steps_per_s']:.0f} steps/s",
                file=sys.stderr,
            )
    print_table(records)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"machine": machine(), "records": records}, indent=2) + "\n")
    return 0


def print_table(records: list[dict]) -> None:
    ref = {r["scene"]: r for r in records if r["impl"] == "reference"}
    print(f"machine: {machine()}")
    print(
        "| scene | voxels | admissible | impl | batch | episode-steps/s | episodes/s | "
        "vs reference | compile s | peak MB/episode |"
    )
    print("| --- | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in records:
        base = ref.get(r["scene"])
        ratio = r["episode_steps_per_s"] / base["episode_steps_per_s"] if base else float("nan")
        print(
            f"| {r['scene']} | {r['voxels']} | {r['admissible']} | {r['impl']} | {r['batch']} | "
            f"{r['episode_steps_per_s']:.0f} | {r['episodes_per_s']:.1f} | {ratio:.2f}x | "
            f"{r['compile_s']:.1f} | {r['peak_bytes'] / max(r['batch'], 1) / 1e6:.1f} |"
        )


if __name__ == "__main__":
    sys.exit(main())
