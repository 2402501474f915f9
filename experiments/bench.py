"""Throughput benchmark: NumPy reference vs jaxsearch (one episode, batched), same run.

    python experiments/bench.py --quick                 # a few minutes on a 2-core CPU
    python experiments/bench.py --scenes room office --batches 1 64 1024 4096 --json bench.json

For every scene it measures, in one process:
  * the NumPy reference, one episode at a time (the same algorithm, same random draws);
  * jaxsearch with batch 1 and with each requested batch size, one ``run_episodes`` call each.
Compile time (first call) is reported apart from run time (a second call with a new key).
Rates are episode-steps (looks) per second and episodes per second; ``peak_bytes`` is XLA's
estimate of the call's device memory (arguments + outputs + temporaries), per episode in the table.

``--mode rendered`` runs rendered-mode episodes instead (a frame rendered and recognized per look,
``jaxsearch.rendered``) on MJCF scenes (default office1), and abstract mode on the same world with
the same calibrated params in the same run, so the cost of pixels is a ratio:

    python experiments/bench.py --mode rendered --scenes office1 --batches 256

Rendered mode runs each batch with attention off and on (``Params.attention.enabled``: AIM,
backprojection and the saliency update after every look) in the same run.

``--mode attention`` measures the attention pipeline alone (frame -> AIM, backprojection, fusion,
voxel saliency) in frames per second for batches of rendered 160 x 120 frames of office1, and
the NumPy reference AIM (``jaxsearch.reference.aim``, one frame at a time) in the same run:

    python experiments/bench.py --mode attention --batches 1 16 64
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import parallel, results, sim
from jaxsearch.config import (
    SCORE_KERNELS,
    SCORE_PRECISIONS,
    ConfigError,
    ExecOptions,
    Params,
    StaticConfig,
    view_angles,
)
from jaxsearch.params import canonical_params
from jaxsearch.reference import ReferenceSearch
from jaxsearch.scene_world import load_world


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


KERNEL_OPTIONS = {  # option: the ExecOptions field it sets
    "voxel_splits": "kernel_voxel_splits",
    "lanes": "kernel_lanes",
    "num_warps": "kernel_num_warps",
    "num_stages": "kernel_num_stages",
}


def add_kernel_options(ap: argparse.ArgumentParser) -> None:
    """The Pallas kernel's settings as options of the GPU scripts (:func:`kernel_options`):
    ``--voxel-splits``, ``--lanes``, ``--num-warps``, ``--num-stages``."""
    defaults = ExecOptions()
    for option, field in KERNEL_OPTIONS.items():
        ap.add_argument(
            "--" + option.replace("_", "-"),
            type=int,
            default=getattr(defaults, field),
            help=f"ExecOptions.{field} of the Pallas kernel (default {getattr(defaults, field)})",
        )


def kernel_options(a: argparse.Namespace) -> dict:
    """The ExecOptions fields of :func:`add_kernel_options`' options (checked by ExecOptions)."""
    fields = {field: getattr(a, option) for option, field in KERNEL_OPTIONS.items()}
    try:
        ExecOptions(**fields)
    except ConfigError as exc:
        raise SystemExit(str(exc)) from exc
    return fields


def bench_reference(world, config, params, episodes: int, key) -> dict:
    t0 = time.perf_counter()
    ref = ReferenceSearch(world, config, params)
    build_s = time.perf_counter() - t0
    draws = jax.tree.map(np.asarray, sim.draw_episodes(key, world, config, params, episodes))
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


def timed_twice(run, key):
    """(result, compile_s, run_s) of ``run``: the first call compiles (key ``fold_in(key, 0)``),
    the second runs (``fold_in(key, 1)``).  Both keys come from ``fold_in``: a key of another
    origin (``PRNGKey`` itself) made the timed call trace its draws again, once per process,
    which cost the first policy timed 0.16-0.23 s (CPU and H100)."""
    t0 = time.perf_counter()
    jax.block_until_ready(run(jax.random.fold_in(key, 0)))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = jax.block_until_ready(run(jax.random.fold_in(key, 1)))
    run_s = time.perf_counter() - t0
    return res, max(first - run_s, 0.0), run_s


def _record(res, batch: int, compile_s: float, run_s: float, peak: int) -> dict:
    steps = int(np.asarray(res.actions).sum())
    return {
        "impl": "jaxsearch",
        "batch": batch,
        "episodes": batch,
        "episode_steps_per_s": steps / run_s,
        "episodes_per_s": batch / run_s,
        "compile_s": compile_s,
        "peak_bytes": peak,
        "run_s": run_s,
        "steps": steps,
    }


def run_options(a: argparse.Namespace, batch: int) -> ExecOptions:
    """The ExecOptions of a batch from the command line's scoring options."""
    return ExecOptions(
        slots=min(batch, a.chunk),
        score_tile=a.tile,
        view_layout=a.layout,
        score_precision=a.score_precision,
        score_kernel=a.score_kernel,
    )


def bench_jax(world, config, options, params, batch: int, key, devices: int = 1) -> dict:
    if devices == 1:
        run = lambda k: sim.run_episodes(k, world, config, params, batch, 0, options)  # noqa: E731
    else:  # the episodes split over local devices (jaxsearch.parallel)
        run = lambda k: parallel.run_episodes_sharded(  # noqa: E731
            k, world, config, params, batch, 0, devices, options
        )
    res, compile_s, run_s = timed_twice(run, key)
    eps = jnp.arange(batch, dtype=jnp.int32)
    prm = canonical_params(params)
    tables = sim.view_tables(world, config, prm, options)  # the function timed above
    lowered = sim.run_with_tables.lower(key, world, tables, prm, eps, config, options)
    mem = lowered.compile().memory_analysis()
    peak = 0
    if mem is not None:
        peak = int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
    return _record(res, batch, compile_s, run_s, peak)


def main_attention(a, key, device) -> list[dict]:
    """Frames per second of the attention pipeline (and the NumPy reference AIM)."""
    from jaxsearch import reference
    from jaxsearch.attention.aim import DEFAULT_BINS, DEFAULT_BLUR_SIGMA_PX
    from jaxsearch.calibration import rendered_params
    from jaxsearch.config import AttentionParams
    from jaxsearch.rendered import RenderedSearch
    from jaxsearch.scenes import load

    scene = a.scenes[0] if a.scenes != ["room", "office"] else "office1"
    search = RenderedSearch(load(scene), StaticConfig())
    w = search.world
    prm = canonical_params(rendered_params().replace(attention=AttentionParams(enabled=True)))
    angles = np.asarray(view_angles(search.config, prm))
    n = max(a.batches)
    rng = np.random.default_rng(a.seed)
    pos = rng.integers(0, w.num_positions, n)
    view = rng.integers(0, len(angles), n)
    frames = jax.jit(
        jax.vmap(
            lambda p, pa, ti: search.renderer.render(
                w.positions[p, 0], w.positions[p, 1], w.position_yaw[p], pa, ti
            )
        )
    )(jnp.asarray(pos), jnp.asarray(angles[view, 0]), jnp.asarray(angles[view, 1]))
    att = search.attention
    pipeline = jax.jit(jax.vmap(
        lambda f: att.frame_saliency(f, w, prm.attention, prm.model.d_max_m, 5.0)
    ))  # fmt: skip
    common = {
        "scene": scene,
        "voxels": int(np.prod(w.shape)),
        "admissible": w.num_admissible,
        "positions": w.num_positions,
        "mode": "attention-pipeline",
        "attention": True,
        "device": device,
        "image": "160x120",
        "filters": int(att.filters.shape[0]),
    }
    records = []
    ref_frames = min(a.reference_frames, n)
    if ref_frames > 0:
        rgb = np.asarray(frames.rgb)
        filters = np.asarray(att.filters)
        t0 = time.perf_counter()
        for i in range(ref_frames):
            reference.aim(rgb[i], filters, DEFAULT_BINS, DEFAULT_BLUR_SIGMA_PX)
        run_s = time.perf_counter() - t0
        records.append({**common, "impl": "reference", "batch": 1, "device": "numpy-cpu",
                        "frames_per_s": ref_frames / run_s, "compile_s": 0.0, "run_s": run_s,
                        "what": "AIM only"})  # fmt: skip
    for batch in a.batches:
        sub = jax.tree.map(lambda x, b=batch: x[:b], frames)
        t0 = time.perf_counter()
        jax.block_until_ready(pipeline(sub))
        first = time.perf_counter() - t0
        reps = max(1, int(np.ceil(2.0 / max(first, 1e-3))))
        t0 = time.perf_counter()
        for _ in range(reps):
            jax.block_until_ready(pipeline(sub))
        run_s = (time.perf_counter() - t0) / reps
        records.append({**common, "impl": "jaxsearch", "batch": batch,
                        "frames_per_s": batch / run_s, "compile_s": max(first - run_s, 0.0),
                        "run_s": run_s, "what": "AIM + HB + fusion + voxels"})  # fmt: skip
        print(f"attention batch {batch}: {batch / run_s:.1f} frames/s", file=sys.stderr)
    return records


def print_attention_table(records: list[dict]) -> None:
    ref = next((r for r in records if r["impl"] == "reference"), None)
    print(f"machine: {machine()}")
    print("| scene | impl | what | batch | frames/s | vs reference AIM | compile s |")
    print("| --- | --- | --- | ---: | ---: | ---: | ---: |")
    for r in records:
        ratio = r["frames_per_s"] / ref["frames_per_s"] if ref else float("nan")
        print(
            f"| {r['scene']} | {r['impl']} | {r['what']} | {r['batch']} | "
            f"{r['frames_per_s']:.1f} | {ratio:.1f}x | {r['compile_s']:.1f} |"
        )


def bench_rendered(search, params, batch: int, key) -> dict:
    res, compile_s, run_s = timed_twice(lambda k: search.run(k, params, batch), key)
    return {
        **_record(res, batch, compile_s, run_s, 0),
        "found_rate": float(np.asarray(res.found).mean()),
        "false_alarms": int(search.false_alarms(res).sum()),
    }


def main_rendered(a, key, device) -> list[dict]:
    from jaxsearch.attention import AttentionConfig
    from jaxsearch.calibration import rendered_params
    from jaxsearch.config import AttentionParams
    from jaxsearch.recognizer import RecognizerConfig
    from jaxsearch.rendered import RenderedSearch
    from jaxsearch.scenes import load

    params = rendered_params()
    recognizer_config = RecognizerConfig(template_unroll=a.template_unroll)
    records = []
    for name in a.scenes:
        for batch in a.batches:
            cfg = StaticConfig()
            options = run_options(a, batch).replace(
                frames_per_iteration=a.frames, frames_per_batch=a.frames_per_batch
            )
            search = RenderedSearch(
                load(name),
                cfg,
                recognizer_config,
                options=options,
                attention_config=AttentionConfig(aim_histogram=a.aim_histogram),
            )
            w = search.world
            layout = sim.table_layout(w, cfg, search.options)
            common = {
                "scene": name,
                "voxels": int(np.prod(w.shape)),
                "admissible": w.num_admissible,
                "positions": w.num_positions,
                "attention": False,
                "device": device,
                "tile": a.tile,
                "layout": layout,
                "score_precision": a.score_precision,
                "score_kernel": a.score_kernel,
                "frames_per_iteration": search.options.frames_per_iteration,
                "frames_per_batch": search.options.frames_per_batch,
                "image": f"{cfg.image_width}x{cfg.image_height}",
                "templates": len(search.recognizer.bank),
                "aim_histogram": a.aim_histogram,
                "template_unroll": a.template_unroll,
            }
            rec = bench_rendered(search, params, batch, key)
            records.append({**common, "mode": "rendered", **rec})
            write_records(a.json, records)
            print(
                f"{name}: rendered batch {batch}: {rec['episodes_per_s']:.2f} eps/s",
                file=sys.stderr,
            )
            on = params.replace(attention=AttentionParams(enabled=True))
            rec_on = bench_rendered(search, on, batch, key)
            records.append({**common, "mode": "rendered", **rec_on, "attention": True})
            write_records(a.json, records)
            print(
                f"{name}: rendered + attention batch {batch}: "
                f"{rec_on['episodes_per_s']:.2f} eps/s, {rec_on['episode_steps_per_s']:.1f} "
                f"looks/s ({rec['episode_steps_per_s'] / rec_on['episode_steps_per_s']:.2f}x "
                "slower per look than without)",
                file=sys.stderr,
            )
            abstract = bench_jax(w, cfg, params, batch, key)
            records.append({**common, "mode": "abstract", **abstract})
            write_records(a.json, records)
            ratio = abstract["episode_steps_per_s"] / rec["episode_steps_per_s"]
            print(f"{name}: abstract/rendered steps/s = {ratio:.1f}", file=sys.stderr)
    return records


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="room + office, batches 1 and 1024")
    ap.add_argument("--scenes", nargs="+", default=["room", "office"])
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 64, 1024, 4096])
    ap.add_argument("--reference-episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=4096, help="ExecOptions.slots cap")
    ap.add_argument(
        "--tile",
        type=lambda v: v if v == "auto" else int(v),
        default="auto",
        help="ExecOptions.score_tile: an int or auto (default)",
    )
    ap.add_argument(
        "--layout",
        choices=("auto", "sparse", "dense"),
        default="auto",
        help="ExecOptions.view_layout",
    )
    ap.add_argument(
        "--score-precision",
        default="highest",
        choices=SCORE_PRECISIONS,
        help="ExecOptions.score_precision (bf16x3 needs a GPU)",
    )
    ap.add_argument(
        "--score-kernel",
        default="xla",
        choices=SCORE_KERNELS,
        help="ExecOptions.score_kernel ('pallas' needs a GPU)",
    )
    ap.add_argument(
        "--frames",
        type=int,
        default=None,
        help="rendered: most frames per loop iteration (default E)",
    )
    ap.add_argument(
        "--frames-per-batch",
        type=int,
        default=None,
        help="rendered: frames rendered together (default rendered.default_frames_per_batch())",
    )
    ap.add_argument(
        "--aim-histogram",
        default="auto",
        help="rendered: AttentionConfig.aim_histogram (aim.HISTOGRAMS)",
    )
    ap.add_argument(
        "--template-unroll",
        type=int,
        default=1,
        help="rendered: RecognizerConfig.template_unroll (templates per traced loop step)",
    )
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument(
        "--devices", type=int, default=1, help="local devices to split episodes over (abstract)"
    )
    ap.add_argument("--mode", choices=("abstract", "rendered", "attention"), default="abstract")
    ap.add_argument("--reference-frames", type=int, default=4, help="NumPy AIM frames (attention)")
    ap.add_argument(
        "--boundaries",
        choices=("known", "unknown", "both"),
        default="known",
        help="abstract: StaticConfig.boundaries; both: each batch with known and with unknown "
        "boundaries in the same run, and their ratio",
    )
    ap.add_argument("--voxel-mm", type=float, default=50.0, help="StaticConfig.voxel_size_m in mm")
    a = ap.parse_args(argv)
    if a.quick:
        a.batches = [1, 1024]
        a.reference_episodes = min(a.reference_episodes, 50)
    config = StaticConfig(voxel_size_m=a.voxel_mm / 1000.0)
    params = Params()
    key = jax.random.PRNGKey(a.seed)
    records = []
    device = str(
        jax.devices()[0].device_kind if hasattr(jax.devices()[0], "device_kind") else "cpu"
    )
    if a.mode == "attention":
        if a.batches == [1, 64, 1024, 4096]:
            a.batches = [1, 16, 64]
        records = main_attention(a, key, device)
        print_attention_table(records)
        write_records(a.json, records)
        return 0
    if a.mode == "rendered":
        if a.scenes == ["room", "office"]:
            a.scenes = ["office1"]
        if a.batches == [1, 64, 1024, 4096]:
            a.batches = [256]
        records = main_rendered(a, key, device)
        print_table(records)
        write_records(a.json, records)
        return 0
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
            "score_precision": a.score_precision,
            "score_kernel": a.score_kernel,
        }
        if a.reference_episodes > 0:
            rec = bench_reference(world, config, params, a.reference_episodes, key)
            records.append({**common, **rec, "device": "numpy-cpu"})
            write_records(a.json, records)
            print(f"{name}: reference {rec['episode_steps_per_s']:.0f} steps/s", file=sys.stderr)
        kinds = ("known", "unknown") if a.boundaries == "both" else (a.boundaries,)
        for batch in a.batches:
            options = run_options(a, batch)
            for kind in kinds:  # the same batch with each, one after the other
                cfg = config.replace(boundaries=kind)
                here = sim.mapped_world(world, cfg)
                rec = bench_jax(here, cfg, options, params, batch, key, a.devices)
                layout = sim.table_layout(here, cfg, options)
                records.append(
                    {**common, **rec, "devices": a.devices, "layout": layout, "boundaries": kind}
                )
                write_records(a.json, records)
                print(
                    f"{name}: jaxsearch {kind} batch {batch}: "
                    f"{rec['episode_steps_per_s']:.0f} steps/s",
                    file=sys.stderr,
                )
    print_table(records)
    print_boundary_ratios(records)
    write_records(a.json, records)
    return 0


def print_boundary_ratios(records: list[dict]) -> None:
    """Unknown-boundary episode-steps per second over known-boundary ones, per scene and
    batch measured with both in the run."""
    rate = {
        (r["scene"], r["batch"], r.get("boundaries")): r["episode_steps_per_s"]
        for r in records
        if r["impl"] == "jaxsearch"
    }
    for (scene, batch, kind), unknown in rate.items():
        known = rate.get((scene, batch, "known"))
        if kind == "unknown" and known:
            print(
                f"{scene} batch {batch}: unknown boundaries {unknown:.0f} episode-steps/s, "
                f"{unknown / known:.3f}x the known-boundary rate"
            )


def write_records(path: Path | None, records: list[dict]) -> None:
    """The benchmark's JSON: {"machine": ..., "records": [...]} (nothing when path is None).

    Written after every record, so a run that is cut off keeps what it measured."""
    if path is not None:  # atomic: a run cut off mid-way leaves the last complete file
        results.write_json({"machine": machine(), "records": records}, path)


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
        ratio = f"{r['episode_steps_per_s'] / base['episode_steps_per_s']:.2f}x" if base else "-"
        attention = " + attention" if r.get("attention") else ""
        unknown = " unknown boundaries" if r.get("boundaries") == "unknown" else ""
        print(
            f"| {r['scene']} | {r['voxels']} | {r['admissible']} | "
            f"{r['impl']} {r.get('mode', '')}{attention}{unknown} | {r['batch']} | "
            f"{r['episode_steps_per_s']:.0f} | {r['episodes_per_s']:.1f} | {ratio} | "
            f"{r['compile_s']:.1f} | {r['peak_bytes'] / max(r['batch'], 1) / 1e6:.1f} |"
        )


if __name__ == "__main__":
    sys.exit(main())
