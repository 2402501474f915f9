"""The policy comparison study (issue 27): every policy on the same placements, cell by cell.

A cell is a mode ("abstract"; "rendered", attention off; "rendered-attention") and a kind of
boundaries ("known", "unknown"); in each scene N placements (robot start, target voxel and yaw,
the study protocol of Table I) are drawn once per mode and searched by every policy of the
cell (``frontier`` only with unknown boundaries): placement i of a scene is episode i of its key
(:func:`jaxsearch.table1.scene_key`) for every policy, checked, so policies compare in pairs.
Chunked and resumable like Table I and II (one chunk file per scene, cell and 50 placements).

Outputs in OUT (default ``results/policies``): ``episodes.parquet`` (one row per episode and
policy; columns ``mode``, ``boundaries``, ``policy``), ``summary.json`` (per cell and policy:
success, actions / time / distance over found searches with 95% intervals, and each policy
paired against greedy; with the run's config, seeds, versions and device), ``policies.md`` (the
table) and ``survival.png`` (the share of placements found against search time, per policy,
one panel per cell).

    python experiments/policies.py --out results/policies --episodes 1000 --chunk 50 --resume

Defaults are CPU-sized (office1, 50 placements, the abstract cells): minutes on the 2-core VM.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

MODES = ("abstract", "rendered", "rendered-attention")
BOUNDARIES = ("known", "unknown")
KAPPA = 20.0  # Table I's attention gain, as Table II


@dataclasses.dataclass(frozen=True)
class AbstractSearch:
    """An abstract-mode search with the face of :class:`jaxsearch.rendered.RenderedSearch`
    that :func:`jaxsearch.table1.paired_chunks` uses: ``world``, ``config``, ``run`` and
    ``false_alarms`` (none: abstract detections are draws against the truth's b)."""

    world: Any
    config: Any
    policy: Any
    options: Any

    def run(self, key, params, num_episodes: int, first_episode: int = 0):
        from jaxsearch import sim

        return sim.run_episodes(
            key, self.world, self.config, params, num_episodes, first_episode=first_episode,
            options=self.options, policy=self.policy,
        )  # fmt: skip

    def false_alarms(self, result) -> np.ndarray:
        return np.zeros(len(np.asarray(result.found)), bool)


def cell_policies(boundaries: str, names: tuple[str, ...]) -> list:
    """The policies of a cell, in ``names``' order (frontier only with unknown boundaries)."""
    from jaxsearch import policies

    chosen = [policies.by_name(n) for n in names]
    return [p for p in chosen if getattr(p, "needs_boundaries", boundaries) == boundaries]


def cell_conditions(
    scene: str, mode: str, boundaries: str, names, max_actions: int, chunk: int, voxel_mm: float
):
    """The :class:`jaxsearch.table1.Condition` of each policy of a cell in ``scene``."""
    from jaxsearch import sim
    from jaxsearch.calibration import rendered_params
    from jaxsearch.config import ExecOptions, Params, StaticConfig
    from jaxsearch.table1 import Condition, condition_params

    config = StaticConfig(
        voxel_size_m=voxel_mm / 1000.0,
        max_actions=max_actions,
        placement="study",
        boundaries=boundaries,
    )
    options = ExecOptions(slots=chunk)
    marks = {"mode": mode, "boundaries": boundaries}
    chosen = cell_policies(boundaries, names)
    if mode == "abstract":
        from jaxsearch.scene_world import load_world

        world = sim.mapped_world(load_world(scene, config), config)
        return [
            Condition(
                AbstractSearch(world, config, p, options), Params(), {**marks, "policy": p.name}
            )
            for p in chosen
        ]
    from jaxsearch.rendered import RenderedSearch
    from jaxsearch.scene_world import voxelize
    from jaxsearch.scenes import load

    mjcf = load(scene)
    full = voxelize(mjcf, config)
    params = condition_params(rendered_params(), mode == "rendered-attention", KAPPA)
    return [
        Condition(
            RenderedSearch(mjcf, config, world=full, options=options, policy=p),
            params,
            {**marks, "policy": p.name},
        )
        for p in chosen
    ]


def run_study(
    out_dir: Path,
    episodes: int,
    scenes: tuple[str, ...] = ("office1",),
    modes: tuple[str, ...] = ("abstract",),
    boundaries: tuple[str, ...] = BOUNDARIES,
    names: tuple[str, ...] | None = None,
    seed: int = 0,
    chunk: int = 50,
    max_actions: int = 60,
    resume: bool = False,
    progress: bool = True,
    voxel_mm: float = 50.0,
) -> dict[str, Any]:
    """Run (or resume) the study and write its outputs; returns the summary."""
    from tqdm.auto import tqdm

    from jaxsearch import policies, results
    from jaxsearch.table1 import check_study, paired_chunks

    names = tuple(names or policies.POLICIES)
    for field, given, allowed in (("modes", modes, MODES), ("boundaries", boundaries, BOUNDARIES)):
        bad = [x for x in given if x not in allowed]
        if bad or not given:
            raise ValueError(f"{field} = {list(given)}; allowed any of {', '.join(allowed)}")
    for n in names:
        policies.by_name(n)  # a ConfigError naming the allowed ones
    scenes = check_study(out_dir, episodes, scenes, seed, chunk)
    chunk = min(chunk, episodes)
    out = Path(out_dir)
    fingerprint = {
        "experiment": "policies",
        "version": results.package_version(),
        "scenes": list(scenes),
        "episodes": episodes,
        "seed": seed,
        "chunk": chunk,
        "max_actions": max_actions,
        "voxel_mm": voxel_mm,
        "modes": list(modes),
        "boundaries": list(boundaries),
        "policies": list(names),
        "kappa": KAPPA,
    }
    folder = results.open_checkpoints(out / "chunks", fingerprint, resume)
    cells = [(m, b) for m in modes for b in boundaries]
    total = episodes * len(scenes) * sum(len(cell_policies(b, names)) for _, b in cells)
    parts = []
    with tqdm(total=total, unit="ep", disable=not progress, desc="policies") as bar:
        for mode, kind in cells:
            count = len(cell_policies(kind, names))
            chunks = folder / f"{mode}-{kind}"
            chunks.mkdir(exist_ok=True)
            for scene in scenes:

                def conditions_in(s, mode=mode, kind=kind):
                    return cell_conditions(s, mode, kind, names, max_actions, chunk, voxel_mm)

                parts += paired_chunks(
                    scene, conditions_in, count, chunks, episodes, chunk, seed, bar
                )
    cols = results.concat_columns(parts)
    return write_outputs(cols, out, fingerprint)


def summarize_study(cols: dict[str, np.ndarray], order=None) -> dict[str, Any]:
    """Per cell ("mode/boundaries") and policy (in ``order``, default as they come): success
    (Wilson 95%), actions, time and distance over found searches (95% intervals), and against
    greedy on the same placements: the mean time difference over placements both found and the
    share found faster."""
    from jaxsearch.results import mean_ci95, wilson_ci95

    out: dict[str, Any] = {}
    cells = sorted({(m, b) for m, b in zip(cols["mode"], cols["boundaries"], strict=True)})
    for mode, kind in cells:
        in_cell = (cols["mode"] == mode) & (cols["boundaries"] == kind)
        rows: dict[str, Any] = {}
        key = lambda m: np.char.add(cols["scene"][m].astype(str), cols["placement"][m].astype(str))  # noqa: E731
        base = in_cell & (cols["policy"] == "greedy")
        base_by = dict(zip(key(base), np.flatnonzero(base), strict=True))
        present = set(cols["policy"][in_cell])
        for name in [n for n in (order or dict.fromkeys(cols["policy"][in_cell])) if n in present]:
            mine = in_cell & (cols["policy"] == name)
            found = cols["found"][mine].astype(bool)
            row: dict[str, Any] = {
                "episodes": int(mine.sum()),
                "success": wilson_ci95(int(found.sum()), len(found)),
            }
            for metric in ("actions", "time_s", "distance_m"):
                row[metric] = mean_ci95(cols[metric][mine][found])
            idx = np.flatnonzero(mine)
            pair = np.array([base_by.get(k, -1) for k in key(mine)])
            ok = pair >= 0
            both = ok.copy()
            both[ok] = cols["found"][idx[ok]].astype(bool) & cols["found"][pair[ok]].astype(bool)
            dt = cols["time_s"][idx[both]] - cols["time_s"][pair[both]]
            row["vs_greedy"] = {
                "found_in_both": int(both.sum()),
                "time_s_minus_greedy": mean_ci95(dt),
                "faster_share": wilson_ci95(int((dt < 0).sum()), int(both.sum())),
            }
            rows[str(name)] = row
        out[f"{mode}/{kind}"] = rows
    return out


def format_study(summary: dict[str, Any], title: str) -> str:
    """Markdown: one table per cell, a row per policy."""
    from jaxsearch.results import format_ci

    lines = [f"# {title}", ""]
    for cell, rows in summary.items():
        lines += [
            f"## {cell}",
            "",
            "| policy | episodes | success | actions | time (s) | distance (m) | time - greedy (s) "
            "| faster than greedy |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for name, r in rows.items():
            vs = r["vs_greedy"]
            lines.append(
                f"| {name} | {r['episodes']} | {format_ci(r['success'], 100)} % "
                f"| {format_ci(r['actions'])} | {format_ci(r['time_s'])} "
                f"| {format_ci(r['distance_m'])} | {format_ci(vs['time_s_minus_greedy'])} "
                f"| {format_ci(vs['faster_share'], 100)} % |"
            )
        lines.append("")
    lines.append(
        "Means over found searches with 95% intervals; success with Wilson intervals; "
        "'time - greedy' and 'faster' over the placements both found."
    )
    return "\n".join(lines)


def plot_survival(cols: dict[str, np.ndarray], path: Path, order=None) -> None:
    """The share of placements found by each search time, per policy (in ``order``, each in
    the same colour in every panel), a panel per cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = sorted({(m, b) for m, b in zip(cols["mode"], cols["boundaries"], strict=True)})
    names = list(order or dict.fromkeys(cols["policy"]))
    fig, axes = plt.subplots(1, len(cells), figsize=(5 * len(cells), 4), squeeze=False)
    for ax, (mode, kind) in zip(axes[0], cells, strict=True):
        in_cell = (cols["mode"] == mode) & (cols["boundaries"] == kind)
        present = set(cols["policy"][in_cell])
        for name in [n for n in names if n in present]:
            mine = in_cell & (cols["policy"] == name)
            t = np.sort(cols["time_s"][mine][cols["found"][mine].astype(bool)])
            share = np.arange(1, len(t) + 1) / max(int(mine.sum()), 1)
            ax.step(np.concatenate([[0.0], t]), np.concatenate([[0.0], share]), where="post",
                    label=str(name), color=f"C{names.index(name) % 10}")  # fmt: skip
        ax.set(title=f"{mode}, {kind} boundaries", xlabel="search time (s)",
               ylabel="share of placements found", ylim=(0, 1))  # fmt: skip
        ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def write_outputs(cols: dict[str, np.ndarray], out: Path, fingerprint: dict) -> dict[str, Any]:
    """episodes.parquet, summary.json, policies.md and survival.png of finished results."""
    from jaxsearch import results

    order = np.lexsort((cols["placement"], cols["policy"], cols["scene"], cols["boundaries"],
                        cols["mode"]))  # fmt: skip
    cols = {k: v[order] for k, v in cols.items()}
    results.write_parquet(cols, out / "episodes.parquet")
    summary = summarize_study(cols, fingerprint["policies"])
    results.write_json(
        results.run_metadata(command="policies", run=fingerprint, summary=summary),
        out / "summary.json",
    )
    title = (
        f"Policies: {fingerprint['episodes']} placements x {len(fingerprint['scenes'])} scenes "
        f"({', '.join(fingerprint['scenes'])}), seed {fingerprint['seed']}, study placement, "
        f"{fingerprint['max_actions']} actions, {fingerprint['voxel_mm']:g} mm voxels"
    )
    table = format_study(summary, title)
    results.atomic_write(out / "policies.md", lambda p: Path(p).write_text(table + "\n"))
    plot_survival(cols, out / "survival.png", fingerprint["policies"])
    return summary


def main(argv: list[str] | None = None) -> int:
    from jaxsearch.cli.spec import POLICY_NAMES

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("results/policies"))
    ap.add_argument("--scenes", nargs="+", default=["office1"],
                    help="MJCF files, built-in scenes or sets (paperlike: office4-9)")  # fmt: skip
    ap.add_argument("--episodes", type=int, default=50, help="placements per scene (50)")
    ap.add_argument("--chunk", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-actions", type=int, default=60)
    ap.add_argument("--voxel-mm", type=float, default=50.0, help="voxel size (50, the paper's)")
    ap.add_argument("--modes", nargs="+", default=["abstract"], choices=MODES)
    ap.add_argument("--boundaries", nargs="+", default=list(BOUNDARIES), choices=BOUNDARIES)
    ap.add_argument("--policies", nargs="+", default=list(POLICY_NAMES), choices=POLICY_NAMES)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    a = ap.parse_args(argv)
    from jaxsearch.errors import SceneError

    try:
        run_study(
            a.out, a.episodes, tuple(a.scenes), tuple(a.modes), tuple(a.boundaries),
            tuple(a.policies), a.seed, a.chunk, a.max_actions, a.resume, not a.quiet, a.voxel_mm,
        )  # fmt: skip
    except (ValueError, FileExistsError, SceneError) as exc:
        print(f"policies: error: {exc}", file=sys.stderr)
        return 2
    print((a.out / "policies.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
