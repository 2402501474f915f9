"""The tuning study (issue 26, item 5): planner fields tuned on training placements of each
scene, then the tuned and the default parameters compared in the hard simulator on held-out
placements of another seed, paired.

    python experiments/tune.py --out results/tuning                 # the paper-like offices
    python experiments/tune.py --scenes room --evaluate 256 --out /tmp/tuning   # a quick one

Each scene runs ``jaxsearch tune`` into OUT/<scene>/ (resumable: a scene whose folder holds a
finished evaluation is skipped, an interrupted one continues with --resume), then OUT/README
tables collects the held-out comparisons (``OUT/summary.md``) and the learning curves
(``OUT/curves.png``).  Abstract mode, known boundaries (what relaxed searches cover).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

PAPERLIKE = ("office4", "office5", "office6", "office7", "office8", "office9")


def tune_scene(scene: str, out: Path, a: argparse.Namespace) -> None:
    folder = out / scene
    if (folder / "evaluation.json").exists():
        print(f"{scene}: done, skipped", flush=True)
        return
    args = [
        sys.executable, "-m", "jaxsearch.cli", "tune", "--scene", scene,
        "--voxel-mm", str(a.voxel_mm), "--max-actions", str(a.max_actions),
        "--episodes", str(a.episodes), "--steps", str(a.steps), "--seed", str(a.seed),
        "--evaluate", str(a.evaluate), "--out", str(folder), "--quiet",
    ]  # fmt: skip
    if (folder / "tune.json").exists():
        args.append("--resume")
    print(f"{scene}: {' '.join(args[2:])}", flush=True)
    subprocess.run(args, check=True)


def summarize(out: Path, scenes: list[str]) -> str:
    """The held-out comparisons of every finished scene, as one Markdown table."""
    lines = [
        "| scene | training objective start -> best (step) | held-out success (%) default | "
        "tuned | diff (pts) | mean time (s) default | tuned | diff (s) | tuned fields |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def ci(x, scale=1.0):
        m, lo, hi = (v * scale for v in x)
        return f"{m:.1f} [{lo:.1f}, {hi:.1f}]"

    for scene in scenes:
        folder = out / scene
        if not (folder / "evaluation.json").exists():
            continue
        ev = json.loads((folder / "evaluation.json").read_text())
        steps = json.loads((folder / "tune.json").read_text())["steps"]
        meta = json.loads((folder / "run.json").read_text())
        best = steps[meta["best_step"]]
        start, tuned = ev["sets"]["start"], ev["sets"]["tuned"]
        fields = ", ".join(f"{f} {steps[0][f]:.3g} -> {best[f]:.3g}" for f in meta["fields"])
        lines.append(
            f"| {scene} | {steps[0]['objective']:.4f} -> {best['objective']:.4f} "
            f"({meta['best_step']}) | {ci(start['success'], 100)} | {ci(tuned['success'], 100)} "
            f"| {ci(tuned['success_diff'], 100)} | {ci(start['time_s'])} | "
            f"{ci(tuned['time_s'])} | {ci(tuned['time_s_diff'])} | {fields} |"
        )
    return "\n".join(lines)


def plot_curves(out: Path, scenes: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for scene in scenes:
        record = out / scene / "tune.json"
        if record.exists():
            steps = json.loads(record.read_text())["steps"]
            ax.plot([r["step"] for r in steps], [r["objective"] for r in steps], label=scene)
    ax.set_xlabel("step")
    ax.set_ylabel("training objective: exact mean P(found)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=list(PAPERLIKE))
    ap.add_argument("--voxel-mm", type=float, default=100.0)
    ap.add_argument("--max-actions", type=int, default=60)
    ap.add_argument("--episodes", type=int, default=128, help="training placements per scene")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--evaluate", type=int, default=3000, help="held-out placements per scene")
    ap.add_argument("--out", type=Path, default=Path("results/tuning"))
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    for scene in a.scenes:
        tune_scene(scene, a.out, a)
    table = summarize(a.out, a.scenes)
    (a.out / "summary.md").write_text(table + "\n")
    plot_curves(a.out, a.scenes)
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
