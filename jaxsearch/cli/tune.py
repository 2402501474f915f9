"""``jaxsearch tune``: planner parameters tuned by gradient, then judged on held-out placements."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from jaxsearch.config import ConfigError, num_views

__all__ = ["cmd_tune", "plot_curve"]


def plot_curve(steps: list[dict], best_step: int, objective: str, path: Path) -> None:
    """The learning curve (objective against step, the best step marked) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxsearch import results

    fig, ax = plt.subplots(figsize=(6, 3.5))
    x = [r["step"] for r in steps]
    y = [r["objective"] for r in steps]
    ax.plot(x, y, marker=".")
    ax.axvline(best_step, color="grey", linestyle=":", label=f"best: step {best_step}")
    label = "mean P(found)" if objective == "found" else "- mean expected time (h)"
    ax.set_xlabel("step")
    ax.set_ylabel(f"training objective: {label}")
    ax.legend()
    fig.tight_layout()
    results.atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def cmd_tune(a: argparse.Namespace) -> int:
    from jaxsearch import results, sim, tuning
    from jaxsearch.cli.flags import config_and_params
    from jaxsearch.cli.run import build_world
    from jaxsearch.config import config_to_dict, params_to_dict
    from jaxsearch.policies import RelaxedGreedy

    t0 = time.perf_counter()
    if a.evaluate < 0:
        raise ConfigError(f"--evaluate = {a.evaluate}; allowed 0 (none) or more placements")
    sim.check_seed(a.seed)
    eval_seed = a.seed + 1 if a.eval_seed is None else a.eval_seed
    sim.check_seed(eval_seed)
    if eval_seed == a.seed and a.evaluate:
        raise ConfigError(f"--eval-seed = {eval_seed}: held-out placements need another seed")
    policy = RelaxedGreedy(a.temperature, a.relaxation)
    out = Path(a.out)
    results.check_writable(out / "tune.json")
    record = out / "tune.json"
    if record.exists() and not a.resume:
        raise ConfigError(f"--out {out} holds a tuning record (tune.json): --resume continues it")
    config, params, options = config_and_params(a)
    world = build_world(a.scene, config, float(params.view.camera_height_m))
    print(
        f"scene {world.name}: {world.num_admissible} admissible voxels, {world.num_positions} "
        f"positions, {num_views(config, params)} views; tuning {', '.join(a.fields)} on "
        f"{a.episodes} placements (seed {a.seed}), {a.steps} steps of {a.optimizer}"
    )
    res = tuning.tune(
        world, config, params, tuple(a.fields), episodes=a.episodes, seed=a.seed,
        steps=a.steps, objective=a.objective, optimizer=a.optimizer,
        learning_rate=a.learning_rate, policy=policy, options=options, record=record,
        progress=not a.quiet,
    )  # fmt: skip
    tuning.write_params(res.params, out / "params.json")
    tuning.write_params(res.last, out / "params-last.json")
    plot_curve(res.steps, res.best_step, a.objective, out / "curve.png")
    first, best = res.steps[0], res.steps[res.best_step]
    print(
        f"training objective: {first['objective']:.4f} at the start, {best['objective']:.4f} "
        f"at the best step ({res.best_step}); "
        + ", ".join(f"{f} {first[f]:.4g} -> {best[f]:.4g}" for f in a.fields)
    )
    evaluation = None
    if a.evaluate:
        evaluation = tuning.evaluate(
            world, config, {"start": params, "tuned": res.params}, episodes=a.evaluate,
            seed=eval_seed, options=options,
        )  # fmt: skip
        table = tuning.format_evaluation(evaluation)
        results.write_json(evaluation, out / "evaluation.json")
        results.atomic_write(out / "evaluation.md", lambda tmp: Path(tmp).write_text(table + "\n"))
        print(table)
    results.write_json(
        results.run_metadata(
            command="tune", scene=a.scene, world=world.name,
            config=config_to_dict(config), params=params_to_dict(params),
            tuned=params_to_dict(res.params), best_step=res.best_step,
            fields=list(a.fields), seed=a.seed, eval_seed=eval_seed if a.evaluate else None,
            evaluate=a.evaluate, relaxation=a.relaxation, temperature=a.temperature,
        ),
        out / "run.json",
    )  # fmt: skip
    took = time.perf_counter() - t0
    print(f"\nwrote {out}/ (tune.json, params.json, curve.png, run.json) in {took:.0f} s")
    return 0
