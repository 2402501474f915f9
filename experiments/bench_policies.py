"""Decision cost of each policy: episode-steps per second of the same episodes, in one process.

    python experiments/bench_policies.py                                   # CPU, minutes
    python experiments/bench_policies.py --scene office --voxel-mm 50 --batch 4096   # GPU

Every policy of ``jaxsearch.policies.POLICIES`` that runs with ``--boundaries`` (frontier
needs unknown ones), and lookahead at the --lookahead H x W settings, runs the same
``--batch`` abstract episodes (``sim.run_episodes``, compile apart from run:
:func:`bench.timed_twice`); the table gives looks per second, the ratio to the first row's
(greedy's by default), and success and mean looks, which differ because the policies do.
``--policies`` names the registered ones to run, in that order; ``--per-episode`` adds, for
each lookahead setting, the same policy decided episode by episode (``decide`` vmapped, the
loops' path before ``decide_batch``): the same decisions, so the ratio is the grouping's.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench import machine, timed_twice  # noqa: E402

from jaxsearch import policies, results, sim  # noqa: E402
from jaxsearch.config import ExecOptions, Params, StaticConfig  # noqa: E402
from jaxsearch.scene_world import load_world  # noqa: E402


@dataclasses.dataclass(frozen=True)
class PerEpisode:
    """``inner`` without its ``decide_batch``: the loop vmaps its ``decide``."""

    inner: policies.Lookahead
    needs_tables = True

    @property
    def name(self) -> str:
        return self.inner.name + "-per-episode"

    def decide(self, *args, **kwargs):
        return self.inner.decide(*args, **kwargs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="office")
    ap.add_argument("--voxel-mm", type=float, default=100.0)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--looks", type=int, default=60, help="StaticConfig.max_actions")
    ap.add_argument("--lookahead", nargs="*", default=["2x4", "3x8"], help="H x W settings")
    ap.add_argument("--policies", nargs="*", default=None, help="names in order (default: all)")
    ap.add_argument("--per-episode", action="store_true", help="lookahead also per episode")
    ap.add_argument("--boundaries", default="known", choices=["known", "unknown"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    config = StaticConfig(
        voxel_size_m=a.voxel_mm / 1000.0, max_actions=a.looks, boundaries=a.boundaries
    )
    world = sim.mapped_world(load_world(a.scene, config), config)
    options = ExecOptions(slots=a.batch)
    names = policies.POLICIES if a.policies is None else a.policies  # in the order given
    todo = {  # those that run with these boundaries (frontier: unknown only)
        n: policies.by_name(n)
        for n in names
        if getattr(policies.by_name(n), "needs_boundaries", a.boundaries) == a.boundaries
    }
    for hw in a.lookahead:
        h, w = (int(x) for x in hw.split("x"))
        pol = policies.Lookahead(h, w)
        todo[pol.name] = pol
        if a.per_episode:
            todo[PerEpisode(pol).name] = PerEpisode(pol)
    print(f"machine: {machine()}")
    print(
        f"{a.scene} at {a.voxel_mm:g} mm, {a.boundaries} boundaries, {a.batch} episodes, "
        f"budget {a.looks} looks"
    )
    print("| policy | looks/s | x first | compile s | success | mean looks |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |", flush=True)
    records = []
    for name, pol in todo.items():  # each row as it comes, the JSON rewritten after each
        run = lambda k, pol=pol: sim.run_episodes(  # noqa: E731
            k, world, config, Params(), a.batch, 0, options, pol
        )
        res, compile_s, run_s = timed_twice(run, jax.random.PRNGKey(a.seed))
        looks = int(np.asarray(res.actions).sum())
        r = {
            "policy": name, "looks_per_s": looks / run_s, "run_s": run_s,
            "compile_s": compile_s, "success": float(np.asarray(res.found).mean()),
            "mean_looks": looks / a.batch,
        }  # fmt: skip
        r["x_first"] = r["looks_per_s"] / (records[0] if records else r)["looks_per_s"]
        records.append(r)
        print(
            f"| {r['policy']} | {r['looks_per_s']:.0f} | {r['x_first']:.2f} | "
            f"{r['compile_s']:.1f} | {r['success']:.3f} | {r['mean_looks']:.1f} |",
            flush=True,
        )
        if a.json is not None:
            results.write_json({"machine": machine(), "records": records}, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
