"""Where one loop iteration's device time goes, kernel by kernel: a profile of a batch's search
loop iteration (``jaxsearch.sim.iteration``; greedy, or ``--policy``) traced by
``jax.profiler``, each kernel's time summed over ``--reps`` calls and named by the source lines
of the operations fused into it.

    python experiments/profile_step.py [--scene office] [--voxel-mm 50] [--batch 64]
        [--boundaries unknown] [--policy greedy] [--top 25] [--out DIR]

The states are those after ``--steps`` iterations from the batch's start, as in
``experiments/unknown_step_cost.py`` (which times each part alone; this shows what the whole
iteration runs, fusions duplicated into several consumers included).  Prints a Markdown table:
kernel, ms per iteration, share of the kernels' total, launches per iteration, and the source
lines (file, function, line) of the operations XLA fused into the kernel.  ``--out`` keeps the trace
(``perfetto_trace.json.gz``, for ui.perfetto.dev) and the compiled HLO beside it.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench import machine  # noqa: E402

from jaxsearch import policies, sim  # noqa: E402
from jaxsearch.config import ExecOptions, Params, StaticConfig  # noqa: E402
from jaxsearch.params import canonical_params  # noqa: E402
from jaxsearch.scene_world import load_world  # noqa: E402
from jaxsearch.types import Draws  # noqa: E402
from jaxsearch.world import World  # noqa: E402

# host-side events of the runtime, not kernels: dropped from the CPU backend's trace
_RUNTIME = re.compile(r"^\$|Thunk|PjRt|PjitFunction|Execute|Await|Allocate|Parse|Handle inputs")


class Prepared(NamedTuple):
    """A batch mid-search: the jitted loop iteration ``step(state, draws) -> state`` and the
    state after some iterations, with what built them."""

    step: Callable
    state: sim.EpisodeState
    draws: Draws
    world: World
    config: StaticConfig
    params: Params
    options: ExecOptions
    tables: object


def prepared(
    scene: str, voxel_mm: float, batch: int, boundaries: str, steps: int, policy: str = "greedy"
) -> Prepared:
    """A batch of ``batch`` episodes of ``policy`` (a registered name) in ``scene`` after
    ``steps`` loop iterations (seed 0, the canonical default params)."""
    base = StaticConfig(voxel_size_m=voxel_mm / 1000.0)
    cfg = base.replace(boundaries=boundaries)
    params = canonical_params(Params())
    options = ExecOptions(slots=batch)
    world = sim.mapped_world(load_world(scene, base), cfg)
    tables = sim.view_tables(world, cfg, params, options)
    ids = jnp.arange(batch, dtype=jnp.int32)
    draws = sim.draw_ids(jax.random.PRNGKey(0), world, cfg, params, ids)
    state = jax.vmap(lambda d: sim.reset_from_draws(d, world, cfg, params))(draws)
    step = jax.jit(sim.iteration(world, tables, cfg, params, options, policies.by_name(policy)))
    for _ in range(steps):
        state = step(state, draws)
    state = jax.block_until_ready(state)
    return Prepared(step, state, draws, world, cfg, params, options, tables)


def _frames(hlo_text: str) -> dict[str, str]:
    """stack_frame_id -> "file.py:function:line" of the frame, from the HLO text's tables."""
    tables: dict[str, dict[str, str]] = {}
    table = None
    for line in hlo_text.splitlines():
        if line in ("FileNames", "FunctionNames", "FileLocations", "StackFrames"):
            table = tables.setdefault(line, {})
        elif table is not None and re.match(r"^\d+ ", line):
            key, value = line.split(" ", 1)
            table[key] = value
        elif table is not None and line.strip():
            table = None
    files, funcs = tables.get("FileNames", {}), tables.get("FunctionNames", {})
    locs = {}
    for key, value in tables.get("FileLocations", {}).items():
        f = re.search(r"file_name_id=(\d+) function_name_id=(\d+) line=(\d+)", value)
        if f:
            name = Path(files.get(f.group(1), "?").strip('"')).name
            locs[key] = f"{name}:{funcs.get(f.group(2), '?').strip(chr(34))}:{f.group(3)}"
    frames = {}
    for key, value in tables.get("StackFrames", {}).items():
        f = re.search(r"file_location_id=(\d+)", value)
        frames[key] = locs.get(f.group(1), "?") if f else "?"
    return frames


def op_names(hlo_text: str, most: int = 3) -> dict[str, str]:
    """Each HLO instruction's name (dots and dashes as underscores, as kernels are named) -> the
    source lines (``file:function:line``, the innermost traced frame) of its fused
    computation's instructions, at most ``most`` distinct ones, joined."""
    frames = _frames(hlo_text)
    comps: dict[str, list[str]] = {}
    current = None
    for line in hlo_text.splitlines():
        head = re.match(r"^(?:ENTRY )?%?([\w.-]+) .*\{$", line)
        if head:
            current = comps.setdefault(head.group(1), [])
        elif current is not None:
            current.append(line)
    names = {}
    for lines in comps.values():
        for line in lines:
            m = re.match(r"\s*(?:ROOT )?%([\w.-]+) = .*?(?:calls=%([\w.-]+))?.*", line)
            if not m:
                continue
            where = []
            for sub in comps.get(m.group(2) or "", [line]):
                for frame in re.findall(r"stack_frame_id=(\d+)", sub):
                    loc = frames.get(frame, "?")
                    if loc not in where:
                        where.append(loc)
            names[re.sub(r"[.-]", "_", m.group(1))] = "; ".join(where[:most])
    return names


def kernel_times(trace_dir: Path) -> dict[str, list[float]]:
    """(name -> [total us, launches]) of the device's kernels in the newest ``jax.profiler``
    trace under ``trace_dir``: the events of the GPU streams where there is a GPU, else the CPU
    backend's fused computations."""
    path = max(trace_dir.glob("**/perfetto_trace.json.gz"), key=lambda f: f.stat().st_mtime)
    events = json.load(gzip.open(path))
    events = events["traceEvents"] if isinstance(events, dict) else events
    procs = {e["pid"]: e["args"]["name"] for e in events
             if e.get("ph") == "M" and e.get("name") == "process_name"}  # fmt: skip
    gpu = any("GPU" in name for name in procs.values())
    totals: dict[str, list[float]] = collections.defaultdict(lambda: [0.0, 0])
    for e in events:
        if e.get("ph") != "X":
            continue
        proc = procs.get(e["pid"], "")
        if (gpu and "GPU" not in proc) or (not gpu and _RUNTIME.search(e["name"])):
            continue
        totals[e["name"]][0] += e.get("dur", 0.0)
        totals[e["name"]][1] += 1
    return totals


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scene", default="office")
    ap.add_argument("--voxel-mm", type=float, default=50.0)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--boundaries", choices=("known", "unknown"), default="unknown")
    ap.add_argument("--policy", default="greedy", choices=policies.POLICIES)
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--out", type=Path, default=None, help="keep the trace and HLO here")
    a = ap.parse_args(argv)
    step, state, draws = prepared(a.scene, a.voxel_mm, a.batch, a.boundaries, a.steps, a.policy)[:3]
    hlo = step.lower(state, draws).compile().as_text()
    out = a.out or Path(tempfile.mkdtemp(prefix="profile_step-"))
    out.mkdir(parents=True, exist_ok=True)
    (out / "iteration.hlo.txt").write_text(hlo)
    jax.block_until_ready(step(state, draws))
    with jax.profiler.trace(str(out), create_perfetto_trace=True):
        for _ in range(a.reps):
            jax.block_until_ready(step(state, draws))
    totals = kernel_times(out)
    names = op_names(hlo)
    whole = sum(t for t, _ in totals.values()) or 1.0
    print(f"machine: {machine()}")
    per_call = whole / 1e3 / a.reps
    print(f"{a.scene} at {a.voxel_mm:g} mm, {a.boundaries} boundaries, {a.policy}, "
          f"batch {a.batch}, after {a.steps} iterations; "
          f"kernels {per_call:.1f} ms per iteration")  # fmt: skip
    print("| kernel | ms per iteration | share | launches per iteration | source (innermost) |")
    print("| --- | ---: | ---: | ---: | --- |")
    ranked = sorted(totals.items(), key=lambda kv: -kv[1][0])[: a.top]
    for name, (us, n) in ranked:
        ops = names.get(re.sub(r"[.-]", "_", name), "")
        print(f"| {name} | {us / 1e3 / a.reps:.2f} | {us / whole:.3f} | {n / a.reps:g} | {ops} |")
    print(f"trace and HLO: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
