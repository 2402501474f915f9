"""How many rendered frames to render together on this machine: the table1 job's searches
(``jaxsearch table1``'s placements, attention off and on) for each ``frames_per_batch``.

    python experiments/frames_per_batch.py --scenes office1 office2 --values 1 2 4 8 16

For each scene and value, in one process: the first call (compile + run) and a second call
with the same placements (run only), attention off then on, and the actions taken (which do
not depend on the value up to float rounding of batched image operations).  The fastest value
on the 2-core CPU is ``jaxsearch.rendered.FRAMES_PER_BATCH["cpu"]`` (BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["office1"])
    ap.add_argument("--values", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    ap.add_argument("--placements", type=int, default=12, help="episodes per call (slots)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()

    from jaxsearch.calibration import rendered_params
    from jaxsearch.config import ExecOptions, StaticConfig
    from jaxsearch.rendered import RenderedSearch
    from jaxsearch.scenes import load
    from jaxsearch.table1 import condition_params, scene_key

    base, rows = rendered_params(), []
    print(f"backend {jax.default_backend()}, {a.placements} placements per call")
    print("scene    frames/batch  compile+run_s  off_run_s  on_run_s  actions off/on")
    for scene in a.scenes:
        key = scene_key(a.seed, scene)
        for value in a.values:
            if value > a.placements:
                print(f"{scene:8s} {value:12d}  skipped: more than the {a.placements} slots")
                continue
            options = ExecOptions(slots=a.placements, frames_per_batch=value)
            search = RenderedSearch(load(scene), StaticConfig(), options=options)
            times, actions = [], []
            for attention in (False, False, True):
                prm = condition_params(base, attention, 20.0)
                t0 = time.perf_counter()
                res = jax.block_until_ready(search.run(key, prm, a.placements))
                times.append(time.perf_counter() - t0)
                actions.append(int(np.asarray(res.actions).sum()))
            row = {"scene": scene, "frames_per_batch": value, "first_s": times[0],
                   "off_s": times[1], "on_s": times[2], "actions_off": actions[1],
                   "actions_on": actions[2]}  # fmt: skip
            rows.append(row)
            print(f"{scene:8s} {value:12d} {times[0]:14.1f} {times[1]:10.1f} {times[2]:9.1f}"
                  f"  {actions[1]}/{actions[2]}", flush=True)  # fmt: skip
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"backend": jax.default_backend(), "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
