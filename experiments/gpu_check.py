"""GPU correctness check: jaxsearch on the accelerator vs the NumPy reference, same draws.

    python experiments/gpu_check.py --episodes 200
    python experiments/gpu_check.py --attention     # the attention pipeline instead

Runs ``run_episodes`` on the default JAX device and replays every episode in the NumPy reference
(on the host); prints how many episodes took identical action sequences and outcomes, and checks
that nothing is NaN/inf.  ``--attention`` compares AIM on the device with the NumPy reference on
real photo crops, backprojection with OpenCV, and the pop-out rate on fresh search arrays.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import numpy as np

from jaxsearch import sim
from jaxsearch.config import SCORE_KERNELS, SCORE_PRECISIONS, ExecOptions, Params, StaticConfig
from jaxsearch.reference import ReferenceSearch
from jaxsearch.scene_world import load_world

sys.path.insert(0, str(Path(__file__).parent))
from bench import add_kernel_options, kernel_options  # noqa: E402


def check_attention(seed: int) -> int:
    import cv2
    import jax.numpy as jnp
    import skimage.data

    from jaxsearch import reference
    from jaxsearch.attention import aim as aim_mod
    from jaxsearch.attention import aim_saliency, search_arrays
    from jaxsearch.attention import backprojection as bp
    from jaxsearch.attention.basis import load_basis

    rng = np.random.default_rng(seed)
    filters = load_basis()[0]
    photo = skimage.data.astronaut().astype(np.float32) / 255
    close = []
    for _ in range(4):
        r, c = rng.integers(0, 512 - 96, 2)
        crop = photo[r : r + 96, c : c + 128]
        got = np.asarray(aim_saliency(crop))
        want = reference.aim(crop, filters, aim_mod.DEFAULT_BINS, aim_mod.DEFAULT_BLUR_SIGMA_PX)
        close.append(float((np.abs(got - want) <= 1e-3 * np.abs(want).max()).mean()))
    img = rng.uniform(0.02, 1, (120, 160, 3)).astype(np.float32)
    hist = np.asarray(bp.target_histogram(jnp.asarray(img[40:80, 60:100]), 16), np.float32)
    chroma = np.ascontiguousarray(np.asarray(bp.chromaticity(jnp.asarray(img))[0], np.float32))
    ours = np.asarray(bp.backproject_histogram(jnp.asarray(img), jnp.asarray(hist)))
    cv = cv2.calcBackProject(
        [chroma], [0, 1, 2], cv2.Mat(hist, wrap_channels=False), [0, 1, 0, 1, 0, 1], 1
    )
    hb_err = float(np.abs(ours - cv).max())
    rates = {}
    for kind in search_arrays.KINDS:
        arrays = [search_arrays.search_array(rng, kind) for _ in range(200)]
        maps = np.asarray(aim_saliency(np.stack([x[0] for x in arrays])))
        rates[kind] = float(
            np.mean(
                [
                    search_arrays.nearest_item(cs, *np.unravel_index(m.argmax(), m.shape)) == k
                    for m, (_, cs, k) in zip(maps, arrays, strict=True)
                ]
            )
        )
    ok = min(close) > 0.98 and hb_err < 1e-6 and min(rates.values()) >= 0.95
    print(
        f"device {jax.devices()[0]}: AIM pixels within 1e-3 of the NumPy reference "
        f"{[round(x, 4) for x in close]}; backprojection vs OpenCV max error {hb_err:.2g}; "
        f"pop-out over 200 arrays each {rates}; ok={ok}"
    )
    return 0 if ok else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="room")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--slots",
        type=int,
        default=ExecOptions().slots,
        help="ExecOptions.slots: fewer than --episodes streams them (slots refilled)",
    )
    ap.add_argument("--attention", action="store_true", help="check the attention pipeline")
    ap.add_argument(
        "--score-precision", default="highest", choices=SCORE_PRECISIONS, help="of the scoring"
    )
    ap.add_argument("--score-kernel", default="xla", choices=SCORE_KERNELS, help="of the scoring")
    add_kernel_options(ap)
    a = ap.parse_args(argv)
    kernel = kernel_options(a)
    if a.attention:
        return check_attention(a.seed)
    config, params = StaticConfig(max_actions=40), Params()
    options = ExecOptions(
        slots=a.slots, score_precision=a.score_precision, score_kernel=a.score_kernel, **kernel
    )
    world = load_world(a.scene, config)
    key = jax.random.PRNGKey(a.seed)
    res = {
        k: np.asarray(v)
        for k, v in vars(
            sim.run_episodes(key, world, config, params, a.episodes, 0, options)
        ).items()
    }
    draws = jax.tree.map(np.asarray, sim.draw_episodes(key, world, config, params, a.episodes))
    ref = ReferenceSearch(world, config, params)
    same = 0
    for i in range(a.episodes):
        out = ref.replay(draws, i)
        k = res["actions"][i]
        same += (
            out.views == res["view_log"][i][:k].tolist()
            and out.positions == res["position_log"][i][:k].tolist()
            and out.found == bool(res["found"][i])
        )
    finite = all(np.isfinite(res[k]).all() for k in ("time_s", "distance_m", "final_p_out"))
    print(
        f"device {jax.devices()[0]}, score_precision {a.score_precision}, "
        f"score_kernel {a.score_kernel}, {a.slots} slots: "
        f"{same}/{a.episodes} episodes identical to the reference; "
        f"finite={finite}"
    )
    return 0 if same == a.episodes and finite else 1


if __name__ == "__main__":
    sys.exit(main())
