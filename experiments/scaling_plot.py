"""Scaling curves from bench.py JSON files: cost against episodes and against voxels (log-log).

    python experiments/scaling_plot.py benchmarks/cpu-*.json benchmarks/h100-*.json \\
        --out docs/scaling.png

Left: episode-steps/s against the batch (episodes in one call), one line per scene and
device, the NumPy reference as a dashed level.  Right: the cost of one episode-step (s,
the inverse rate) at the largest batch that every scene of a device was run at, against the
scene's admissible voxels, beside the reference's.  Only abstract-mode records are used.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def load(paths: list[Path]) -> list[dict]:
    out = []
    for path in paths:
        doc = json.loads(path.read_text())
        if "records" not in doc:
            continue  # not a bench.py file
        device = doc["machine"].split("|")[0].strip()
        for r in doc["records"]:
            if r.get("mode", "abstract") == "abstract" and not r.get("attention"):
                out.append({**r, "machine": device})
    return out


def plot(records: list[dict], out: Path) -> None:
    fig, (ax_e, ax_v) = plt.subplots(1, 2, figsize=(11, 4.2))
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        groups.setdefault((r["machine"], r["scene"]), []).append(r)
    for (dev, scene), rs in sorted(groups.items()):
        jax_rs = sorted((r for r in rs if r["impl"] == "jaxsearch"), key=lambda r: r["batch"])
        ref = [r for r in rs if r["impl"] == "reference"]
        line = ax_e.plot(
            [r["batch"] for r in jax_rs],
            [r["episode_steps_per_s"] for r in jax_rs],
            "o-",
            label=f"{scene}, {dev}",
        )[0]
        if ref:
            ax_e.axhline(ref[0]["episode_steps_per_s"], ls="--", lw=0.8, color=line.get_color())
    ax_e.set(xscale="log", yscale="log", xlabel="episodes per call", ylabel="episode-steps / s")
    ax_e.set_title("throughput against batch (dashed: NumPy reference)")
    ax_e.legend(fontsize=7)
    by_impl: dict[str, list[tuple[int, float]]] = {}
    shared: dict[str, set[int]] = {}  # per device: the batches every scene was run at
    for (dev, _scene), rs in groups.items():
        batches = {r["batch"] for r in rs if r["impl"] == "jaxsearch"}
        shared[dev] = shared[dev] & batches if dev in shared else batches
    for (dev, _scene), rs in groups.items():
        for impl in ("jaxsearch", "reference"):
            sel = [r for r in rs if r["impl"] == impl]
            if impl == "jaxsearch" and shared[dev]:
                sel = [r for r in sel if r["batch"] == max(shared[dev])]
            if sel:
                best = max(sel, key=lambda r: r["batch"])
                label = (
                    f"jaxsearch batch {best['batch']}, {dev}"
                    if impl == "jaxsearch"
                    else f"NumPy reference (host of {dev})"
                )
                by_impl.setdefault(label, []).append(
                    (best["admissible"], 1.0 / best["episode_steps_per_s"])
                )
    for label, pts in sorted(by_impl.items()):
        pts.sort()
        ax_v.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=label)
    ax_v.set(xscale="log", yscale="log", xlabel="admissible voxels", ylabel="s per episode-step")
    ax_v.set_title("cost against grid size")
    ax_v.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("json", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("docs/scaling.png"))
    a = ap.parse_args(argv)
    records = load(a.json)
    if not records:
        raise SystemExit("no abstract-mode records in the given files")
    plot(records, a.out)
    print(f"wrote {a.out} ({len(records)} records)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
