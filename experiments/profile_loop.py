"""Where the abstract loop's time goes: its streamed rate, then a kernel profile of the same run.

    python experiments/profile_loop.py --scene office --slots 1024 --json F.json
    python experiments/profile_loop.py --slots 16384 --rounds 2 --score-kernel pallas \
        --score-precision bf16x3 --tile 128                    # the GPU's fastest scoring

Streams ``--rounds`` x S episodes through S slots (``episode._run_with_tables``, the tables as an
argument, as ``bench.py`` times it), reports looks/s of a second call, and profiles a third
under ``jax.profiler.trace``.  The trace is read back with ``jax.profiler.ProfileData``.  On the
CPU each XLA kernel's time is summed over the threads that ran it (thread time, so on a 2-core
CPU about twice the wall time), and the wrappers that only contain other kernels (thunk
executors, loops, conds, waits) are left out.  On a GPU only the kernels on the device's
streams are read (GPU time; the wall time they leave idle is the launches' and the host's).
Kernel names are XLA's (``ynn_fusion`` is a product, on the CPU; ``kernel`` is the Pallas one).
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import episode, results
from jaxsearch.config import SCORE_KERNELS, SCORE_PRECISIONS, Params, StaticConfig
from jaxsearch.world import load_world

sys.path.insert(0, str(Path(__file__).parent))
from bench import add_kernel_options, kernel_settings, machine, set_kernel_options  # noqa: E402

# events that only wrap other kernels (their time is the kernels' inside them, or waiting)
WRAPPERS = ("ThunkExecutor", "SlinkyThreadPool", "while", "cond", "$")


def kernel_times(trace_dir: Path) -> dict[str, dict]:
    """{kernel name: {"thread_s": summed duration, "calls": count}} from a profiler trace (the
    CPU's threads, or a GPU's streams)."""
    (path,) = trace_dir.glob("**/*.xplane.pb")
    data = jax.profiler.ProfileData.from_file(str(path))
    gpu = [p for p in data.planes if p.name.startswith("/device:GPU")]
    total: collections.Counter = collections.Counter()
    calls: collections.Counter = collections.Counter()
    for plane in gpu or data.planes:
        for line in plane.lines:
            if (gpu and "Stream" not in line.name) or line.name == "python":
                continue
            for ev in line.events:
                if not gpu and ev.name.startswith(WRAPPERS):
                    continue
                name = ev.name.split(".")[0]  # fusion.3 and fusion.7: one kind of kernel
                total[name] += ev.duration_ns * 1e-9
                calls[name] += 1
    return {k: {"thread_s": v, "calls": calls[k]} for k, v in total.most_common()}


def print_table(kernels: dict[str, dict], top: int) -> None:
    in_kernels = sum(k["thread_s"] for k in kernels.values()) or 1.0
    print("| kernel | s | share | calls |\n| --- | ---: | ---: | ---: |")
    for name, k in list(kernels.items())[:top]:
        print(
            f"| {name[:80]} | {k['thread_s']:.3f} | {k['thread_s'] / in_kernels:.0%} "
            f"| {k['calls']} |"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scene", default="office")
    ap.add_argument("--slots", type=int, default=1024)
    ap.add_argument("--rounds", type=int, default=4, help="streamed episodes per slot")
    ap.add_argument("--layout", default="dense", choices=["auto", "sparse", "dense"])
    ap.add_argument("--tile", type=int, default=StaticConfig().score_tile)
    ap.add_argument("--score-kernel", default="xla", choices=SCORE_KERNELS)
    ap.add_argument("--score-precision", default="highest", choices=SCORE_PRECISIONS)
    ap.add_argument("--top", type=int, default=12, help="kernels to print")
    ap.add_argument("--json", type=Path, default=None)
    add_kernel_options(ap)
    a = ap.parse_args(argv)
    set_kernel_options(a)
    config = StaticConfig(
        episode_chunk=a.slots,
        view_layout=a.layout,
        score_tile=a.tile,
        score_kernel=a.score_kernel,
        score_precision=a.score_precision,
    )
    world = load_world(a.scene, config)
    params = episode.canonical_params(Params())
    tables = episode.view_tables(world, config, params)
    ids = jnp.arange(a.rounds * a.slots, dtype=jnp.int32)
    run = jax.jit(lambda k, t: episode._run_with_tables(k, world, t, params, ids, config))
    key = jax.random.PRNGKey(0)
    jax.block_until_ready(run(key, tables))  # compile
    t0 = time.perf_counter()
    res = jax.block_until_ready(run(jax.random.fold_in(key, 1), tables))
    run_s = time.perf_counter() - t0
    looks = int(np.asarray(res.actions).sum())
    with tempfile.TemporaryDirectory() as tmp:
        with jax.profiler.trace(tmp):
            jax.block_until_ready(run(jax.random.fold_in(key, 1), tables))
        kernels = kernel_times(Path(tmp))
    in_kernels = sum(k["thread_s"] for k in kernels.values())
    print(f"machine: {machine()}")
    print(
        f"{a.scene}, {a.slots} slots, {len(ids)} episodes: {looks / run_s:.0f} looks/s "
        f"({run_s:.3f} s); {in_kernels:.3f} s of kernel time"
    )
    print_table(kernels, a.top)
    if a.json:
        rec = {
            "scene": a.scene,
            "slots": a.slots,
            "episodes": len(ids),
            "looks": looks,
            "looks_per_s": looks / run_s,
            "run_s": run_s,
            "score_kernel": a.score_kernel,
            "score_precision": a.score_precision,
            "tile": a.tile,
            **(kernel_settings() if a.score_kernel != "xla" else {}),
            "kernels": kernels,
        }
        results.write_json({"machine": machine(), "records": [rec]}, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
