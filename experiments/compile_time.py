"""Trace and compile time of a rendered run, apart: where the first call's seconds go.

    python experiments/compile_time.py --slots 4096 --json compile.json
    PYTHONPATH=build/old python experiments/compile_time.py   # the tree in build/old

Lowers (traces) and then compiles the jitted rendered-mode run of ``--scene`` (default office1)
at ``--slots`` episodes, without running it, and reports the two times.  With
PYTHONPATH pointing at another checkout it measures that tree (a tree whose RenderedSearch has
no ``frames_per_batch`` is run without one).  ``bench.py``'s compile column is the first
call's time less a run, so it holds both of these.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import jax.numpy as jnp

from jaxsearch import episode, results
from jaxsearch.calibration import rendered_params
from jaxsearch.config import StaticConfig
from jaxsearch.rendered import RenderedSearch
from jaxsearch.scenes import load


def measure(scene: str, slots: int) -> dict:
    """{"trace_s", "compile_s", ...} of the rendered run of ``slots`` episodes of ``scene``."""
    config = StaticConfig(episode_chunk=slots)
    search = RenderedSearch(load(scene), config)
    params = episode.canonical_params(rendered_params())
    tables = episode.view_tables(search.world, config, params)
    ids = jnp.arange(slots, dtype=jnp.int32)
    kwargs = {"observe": search.observe, "observe_slots": search.frames_per_iteration}
    batch = getattr(search, "frames_per_batch", None)
    if batch is not None:
        kwargs["observe_chunk"] = batch
    t0 = time.perf_counter()
    lowered = episode._run_with_tables.lower(
        jax.random.PRNGKey(0), search.world, tables, params, ids, config, search.candidates,
        **kwargs,
    )  # fmt: skip
    t1 = time.perf_counter()
    lowered.compile()
    t2 = time.perf_counter()
    return {
        "scene": scene,
        "slots": slots,
        "frames_per_iteration": search.frames_per_iteration,
        "frames_per_batch": batch,
        "templates": len(search.recognizer.bank),
        "trace_s": t1 - t0,
        "compile_s": t2 - t1,
        "device": str(jax.devices()[0].device_kind),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="office1")
    ap.add_argument("--slots", type=int, default=256)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    rec = measure(a.scene, a.slots)
    print(
        f"{rec['scene']} at {rec['slots']} slots on {rec['device']}: "
        f"trace {rec['trace_s']:.2f} s, compile {rec['compile_s']:.2f} s"
    )
    if a.json:
        results.write_json({"records": [rec]}, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
