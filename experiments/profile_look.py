"""Where a rendered look's time goes: each stage timed alone on a batch of frames.

    python experiments/profile_look.py --frames 1024 --json profile.json
    python experiments/profile_look.py --frames 16 --unroll 2 4 --old-tree build/old

Renders ``--frames`` looks of office1 from random positions and views (the target placed at a
random admissible voxel), then times, each as its own jitted call on the whole batch: the render,
the recognizer, and the attention pipeline's stages (AIM's filter responses, its histogram
self-information, its blur, backprojection, fusion, pixels to voxels), and the whole pipeline.
``--unroll`` adds the recognizer traced with more templates per loop step, ``--old-tree DIR``
the recognizer of another checkout (e.g. ``git archive REV jaxsearch | tar -x -C DIR``).
Each call is compiled first and then timed as the median of ``--reps`` runs.  The stages are
separate kernels here, so their sum can exceed the fused pipeline's time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import episode, recognizer, results
from jaxsearch.attention import aim, backprojection, fusion, projection
from jaxsearch.calibration import rendered_params
from jaxsearch.config import AttentionParams, StaticConfig
from jaxsearch.rendered import RenderedSearch
from jaxsearch.scenes import load


def timed(fn, *args, reps: int) -> tuple[float, float]:
    """(compile s, median run s) of the jitted ``fn(*args)``."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        runs.append(time.perf_counter() - t0)
    run = float(np.median(runs))
    return max(first - run, 0.0), run


def responses_conv(images: jax.Array, filters: jax.Array) -> jax.Array:
    """Candidate: aim.responses by lax.conv (cuDNN on a GPU) instead of FFT."""
    p = filters.shape[1]
    pad = p // 2
    padded = jnp.pad(images, ((0, 0), (pad, p - 1 - pad), (pad, p - 1 - pad), (0, 0)), "reflect")
    kernel = jnp.transpose(filters, (1, 2, 3, 0))  # P, P, 3, K (HWIO)
    return jax.lax.conv_general_dilated(
        padded,
        kernel,
        (1, 1),
        "VALID",
        dimension_numbers=("NHWC", "HWIO", "NHWC"),
        precision=jax.lax.Precision.HIGHEST,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="office1")
    ap.add_argument("--frames", type=int, default=256)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--unroll",
        type=int,
        nargs="*",
        default=[],
        help="also time the recognizer with recognizer.TEMPLATE_UNROLL = each of these",
    )
    ap.add_argument("--json", default=None)
    ap.add_argument(
        "--old-tree",
        default=None,
        help="a checkout of an earlier jaxsearch: also time its recognizer on the same frames",
    )
    a = ap.parse_args(argv)

    search = RenderedSearch(load(a.scene), StaticConfig())
    w, att = search.world, search.attention
    prm = episode.canonical_params(
        rendered_params().replace(attention=AttentionParams(enabled=True))
    )
    angles = np.asarray(search.config.view_angles())
    rng = np.random.default_rng(a.seed)
    n = a.frames
    pos = jnp.asarray(rng.integers(0, w.num_positions, n), jnp.int32)
    view = rng.integers(0, len(angles), n)
    pan, tilt = jnp.asarray(angles[view, 0]), jnp.asarray(angles[view, 1])
    tgt = jnp.asarray(rng.choice(np.asarray(search.candidates), n), jnp.int32)
    yaw = jnp.asarray(rng.uniform(-np.pi, np.pi, n), jnp.float32)

    render = jax.jit(jax.vmap(search.frame))
    frames = jax.block_until_ready(render(pos, pan, tilt, tgt, yaw))
    rgb = frames.rgb
    c = att.config
    bins, sigma = c.aim_bins, c.blur_sigma_px
    resp = jax.jit(aim.responses)(rgb, att.filters)
    info = jax.jit(jax.vmap(lambda r: aim.self_information(r, bins, "scatter")))(resp)
    aim_map = jax.jit(lambda x: aim.gaussian_blur(x, sigma))(info)
    hb = jax.jit(jax.vmap(lambda im: backprojection.backproject_histogram(im, att.histogram)))(rgb)
    salient = jax.jit(lambda m, h: fusion.fuse(m, h, prm.attention)[2])(aim_map, hb)

    def unrolled(k):  # the recognizer traced with TEMPLATE_UNROLL = k
        fn = jax.jit(jax.vmap(search.recognize))

        def call(f):
            before, recognizer.TEMPLATE_UNROLL = recognizer.TEMPLATE_UNROLL, k
            try:
                return fn(f)
            finally:
                recognizer.TEMPLATE_UNROLL = before

        return call

    stages = {
        "render": (render, (pos, pan, tilt, tgt, yaw)),
        "recognizer": (jax.jit(jax.vmap(search.recognize)), (frames,)),
        **{f"recognizer (unroll {k})": (unrolled(k), (frames,)) for k in a.unroll},
        "aim responses (FFT)": (jax.jit(aim.responses), (rgb, att.filters)),
        **{
            f"aim self-information ({way})": (
                jax.jit(jax.vmap(lambda r, way=way: aim.self_information(r, bins, way))),
                (resp,),
            )
            for way in aim.HISTOGRAMS
        },
        "aim responses (conv)": (jax.jit(responses_conv), (rgb, att.filters)),
        "quantile (sort)": (
            jax.jit(lambda m: jnp.quantile(m.reshape(n, -1), prm.attention.mask_quantile, axis=-1)),
            (aim_map,),
        ),
        "quantile (fusion.quantile)": (
            jax.jit(lambda m: fusion.quantile(m.reshape(n, -1), prm.attention.mask_quantile)[0]),
            (aim_map,),
        ),
        "aim blur": (jax.jit(lambda x: aim.gaussian_blur(x, sigma)), (info,)),
        "backprojection": (
            jax.jit(jax.vmap(lambda im: backprojection.backproject_histogram(im, att.histogram))),
            (rgb,),
        ),
        "fusion": (jax.jit(lambda m, h: fusion.fuse(m, h, prm.attention)), (aim_map, hb)),
        "fusion: normalize only": (jax.jit(fusion.normalize), (aim_map,)),
        "pixels to voxels": (
            jax.jit(
                jax.vmap(lambda f, s: projection.voxel_saliency(f, s, w, prm.model.d_max_m, 5.0))
            ),
            (frames, salient),
        ),
        "whole pipeline": (
            jax.jit(
                jax.vmap(lambda f: att.frame_saliency(f, w, prm.attention, prm.model.d_max_m, 5.0))
            ),
            (frames,),
        ),
    }
    if a.old_tree:
        import importlib.util
        from pathlib import Path

        path = Path(a.old_tree) / "jaxsearch" / "recognizer.py"
        spec = importlib.util.spec_from_file_location("old_recognizer", path)
        old = importlib.util.module_from_spec(spec)
        sys.modules["old_recognizer"] = old
        spec.loader.exec_module(old)
        old_rec = old.Recognizer(old.RecognizerConfig(), search.renderer.intrinsics, 160, 120)
        old_fn = jax.jit(jax.vmap(lambda f: old_rec(f.rgb, f.depth)))
        stages["recognizer (old tree)"] = (old_fn, (frames,))
    # the candidates must agree with what they replace (on a few frames: eager and small)
    few = min(n, 16)
    want_q = jnp.quantile(aim_map[:few].reshape(few, -1), prm.attention.mask_quantile, axis=-1)
    got_q = fusion.quantile(aim_map[:few].reshape(few, -1), prm.attention.mask_quantile)[0]
    checks = {
        "quantile - jnp.quantile, max abs": float(jnp.max(jnp.abs(want_q - got_q))),
        "self-information ways, max abs diff from scatter": {
            way: float(
                jnp.max(
                    jnp.abs(
                        info[:few]
                        - jax.vmap(lambda r, w=way: aim.self_information(r, bins, w))(resp[:few])
                    )
                )
            )
            for way in aim.HISTOGRAMS
        },
        "conv responses max abs diff": float(
            jnp.max(jnp.abs(resp[:few] - responses_conv(rgb[:few], att.filters)))
        ),
        "responses max abs": float(jnp.max(jnp.abs(resp))),
    }
    print(checks, file=sys.stderr)
    device = str(jax.devices()[0].device_kind)
    records = []
    for name, (fn, args) in stages.items():
        try:
            compile_s, run_s = timed(fn, *args, reps=a.reps)
        except Exception as err:  # one failing stage (out of memory) must not lose the rest
            print(f"{name}: failed: {type(err).__name__}: {str(err)[:300]}", file=sys.stderr)
            records.append({"stage": name, "frames": n, "error": repr(err)[:500]})
            continue
        rec = {
            "stage": name,
            "frames": n,
            "run_s": run_s,
            "us_per_frame": 1e6 * run_s / n,
            "compile_s": compile_s,
            "device": device,
        }
        records.append(rec)
        print(f"{name:28s} {rec['us_per_frame']:9.1f} us/frame  compile {compile_s:5.1f} s",
              file=sys.stderr)  # fmt: skip
        if a.json:
            results.write_json({"scene": a.scene, "checks": checks, "records": records}, a.json)
    print(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
