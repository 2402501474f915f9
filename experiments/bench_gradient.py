"""What a gradient through whole searches costs: one gradient step against forward runs of the
same episodes, in one process.

    python experiments/bench_gradient.py                       # room at 100 mm, CPU, minutes
    python experiments/bench_gradient.py --scene office --voxel-mm 50 --batch 1024 --looks 60

For one scene, batch and budget it times (compile apart from run, each a second call with a
new key; :func:`bench.timed_twice`):

* ``forward``: the hard simulator, ``sim.run_with_tables`` (searches end at detection);
* ``all-miss``: ``sim.expected_with_tables``, the exact expected outcome (every look of the
  budget, in a while loop);
* ``relaxed``: ``sim.relaxed_with_tables``, the straight-through relaxed search's value;
* ``gradient``: value and gradient of mean P(found) - mean time / 1 h with respect to
  theta_move, the look time, the speed, the slew rate, p_out and the truth's b_max, view
  tables given;
* ``gradient+tables``: the same with the model's b_max and sigma_d too, the dense view
  tables built inside the differentiated function (``sim.relaxed_traced``'s way).

Each row gives the seconds, the ratio to ``forward`` and XLA's estimate of the call's device
memory per episode.  ``--json FILE`` keeps the records (written atomically).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench import machine, timed_twice  # noqa: E402

from jaxsearch import results, sim  # noqa: E402
from jaxsearch.config import ExecOptions, Params, StaticConfig  # noqa: E402
from jaxsearch.params import canonical_params, field_value, with_fields  # noqa: E402
from jaxsearch.policies import RELAXED  # noqa: E402
from jaxsearch.scene_world import load_world  # noqa: E402
from jaxsearch.viewtables import build_view_tables  # noqa: E402

FIELDS = (
    "theta_move",
    "look_time_s",
    "speed_m_per_s",
    "pan_time_s_per_rad",
    "p_out",
    "truth.b_max",
)
MODEL = ("model.b_max", "model.sigma_d_m")


def peak_bytes(fn, *args) -> int:
    """XLA's estimate of a jitted call's device memory (arguments + outputs + temporaries)."""
    mem = jax.jit(fn).lower(*args).compile().memory_analysis()
    if mem is None:
        return 0
    return int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="room")
    ap.add_argument("--voxel-mm", type=float, default=100.0)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--looks", type=int, default=30, help="StaticConfig.max_actions")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    config = StaticConfig(voxel_size_m=a.voxel_mm / 1000.0, max_actions=a.looks)
    world = load_world(a.scene, config)
    options = ExecOptions(slots=a.batch, view_layout="dense")
    base = canonical_params(Params())
    tables = sim.view_tables(world, config, base, options)
    episodes = jnp.arange(a.batch, dtype=jnp.int32)
    sites = sim.target_sites(world, config)
    x0 = jnp.asarray([field_value(base, f) for f in FIELDS + MODEL], jnp.float32)

    def objective(out):
        return jnp.mean(out.p_found) - jnp.mean(out.all_time_s) / 3600.0

    def grad_given_tables(key, x):
        def value(x):
            prm = with_fields(base, dict(zip(FIELDS, x[: len(FIELDS)], strict=True)))
            out = sim.relaxed_with_tables(
                key, world, tables, prm, episodes, config, options, RELAXED, sites
            )
            return objective(out)

        return jax.value_and_grad(value)(x)

    def grad_with_tables(key, x):
        def value(x):
            prm = with_fields(base, dict(zip(FIELDS + MODEL, x, strict=True)))
            tabs = build_view_tables(world, config, prm.model, prm.view)
            out = sim.relaxed_with_tables(
                key, world, tabs, prm, episodes, config, options, RELAXED, sites
            )
            return objective(out)

        return jax.value_and_grad(value)(x)

    calls = {
        "forward": lambda k: sim.run_with_tables(
            k, world, tables, base, episodes, config, options, candidates=sites
        ),
        "all-miss": lambda k: sim.expected_with_tables(
            k, world, tables, base, episodes, config, options, candidates=sites
        ),
        "relaxed": lambda k: sim.relaxed_with_tables(
            k, world, tables, base, episodes, config, options, RELAXED, sites
        ),
        "gradient": lambda k: jax.jit(grad_given_tables)(k, x0),
        "gradient+tables": lambda k: jax.jit(grad_with_tables)(k, x0),
    }
    key = jax.random.PRNGKey(a.seed)
    records = []
    for name, call in calls.items():
        res, compile_s, run_s = timed_twice(call, key)
        if name == "forward":
            steps = int(np.asarray(res.actions).sum())
        records.append({"call": name, "compile_s": compile_s, "run_s": run_s})
        if name.startswith("gradient"):
            assert np.isfinite(np.asarray(res[1])).all(), name
    peaks = {  # after the timings: lowering compiles, and would hide the compile time
        "gradient": peak_bytes(grad_given_tables, key, x0),
        "gradient+tables": peak_bytes(grad_with_tables, key, x0),
    }
    fwd = records[0]["run_s"]
    print(f"machine: {machine()}")
    print(
        f"{a.scene} at {a.voxel_mm:g} mm: {world.num_admissible} admissible voxels, "
        f"{a.batch} episodes, budget {a.looks} looks (the hard forward took {steps} looks)"
    )
    print("| call | run s | x forward | compile s | peak MB/episode |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for r in records:
        r.update(scene=a.scene, voxel_mm=a.voxel_mm, batch=a.batch, looks=a.looks)
        r["x_forward"] = r["run_s"] / fwd
        r["peak_bytes"] = peaks.get(r["call"], 0)
        mb = f"{r['peak_bytes'] / a.batch / 1e6:.1f}" if r["peak_bytes"] else "-"
        print(
            f"| {r['call']} | {r['run_s']:.2f} | {r['x_forward']:.1f} | "
            f"{r['compile_s']:.1f} | {mb} |"
        )
    if a.json is not None:
        results.write_json({"machine": machine(), "records": records}, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
