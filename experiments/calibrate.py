"""Calibrate the sensor model's b to the rendered recognizer and ship the fit.

    python experiments/calibrate.py                    # 4096 frames, writes the shipped profile
    python experiments/calibrate.py --samples 256 --out /tmp/profile.json --plot /tmp/cal.png
    python experiments/calibrate.py --template jaxsearch/data/target_template.npy  # only that

Renders the target in the empty calibration hall at random distances, off-axis angles and facing
angles (``jaxsearch.calibration.sample_conditions``; half the frames with the target's centre
anywhere in the frame, so that the frame's edge can cut it off: ``--edge-share``), runs the
recognizer on every frame.  A second set of ``--occluded-samples`` frames (their own draws)
stands an occluder panel between camera and target (``jaxsearch.calibration.sample_occlusions``).
It fits the plateau-Gaussian b with its near-range, edge, elevation and hidden terms and the
facing limit and width by maximum likelihood (optax Adam) to both sets, and writes a JSON
record: the fit, the recognizer's settings, observed and predicted detection rates per distance /
off-axis / facing / edge-clearance / elevation bin of the first set, and per hidden share of the
probe points and per visible fraction of the cube (pixels) of the occluded set, the seed, sample
counts, versions and date.  ``--plot`` draws observed against predicted rates as PNG.  The
frames are written nowhere; the rows go to ``--rows`` (Parquet) if asked, the occluded set's
beside them (``NAME.occluded.parquet``).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import platform
import sys
from pathlib import Path

import numpy as np


def summarize(rows: dict, fit: dict, rc) -> dict:
    """Rates over the calibration's key conditions, and observed against predicted detection
    rates per bin of every condition (``predicted``: the fitted model's mean P over the bin)."""
    from jaxsearch import calibration as cal

    pred = cal.predicted_rates(fit, rows, rc.d_min_m, rc.d_max_m)
    d = rows["distance_m"]
    f = np.abs(rows["facing_rad"])
    in_range = (d >= rc.d_min_m) & (d <= rc.d_max_m)
    facing = f <= math.radians(45.0)
    det = rows["detected"].astype(bool)
    rate = lambda m: float(det[m].mean()) if m.any() else float("nan")  # noqa: E731
    deg = np.radians
    half = cal.TARGET_EDGE_M / 2
    whole = rows["edge_m"] >= half * math.sqrt(3.0)  # the cube's bounding sphere in the frame
    return {
        "in_range_and_facing_45": {  # the whole cube in the frame
            "n": int((in_range & facing & whole).sum()),
            "rate": rate(in_range & facing & whole),
        },
        "in_range_facing_45_cut_by_the_edge": {  # the centre within half an edge of it
            "n": int((in_range & facing & (rows["edge_m"] < half)).sum()),
            "rate": rate(in_range & facing & (rows["edge_m"] < half)),
        },
        "facing_beyond_55": {"n": int((f > deg(55)).sum()), "rate": rate(f > deg(55))},
        "beyond_range": {
            "n": int(((d > rc.d_max_m + 0.1) | (d < rc.d_min_m - 0.1)).sum()),
            "rate": rate((d > rc.d_max_m + 0.1) | (d < rc.d_min_m - 0.1)),
        },
        **{f"by_{col}": cal.rates_by_bin(rows, col, edges, where, pred)
           for col, edges, where in bins(rows, rc)},
    }  # fmt: skip


VISIBLE_EDGES = np.array([0.0, 1e-3, 0.25, 0.5, 0.75, 0.9, 0.999, 1.001])
"""Bins of the cube's visible fraction in the occlusion report (wholly hidden, ..., whole)."""
PROBE_EDGES = np.arange(-0.5, 9.0) / 8
"""Bins of the share of the eight probe points seen: one per count, 0 to 8."""


def occlusion_report(occ_rows: dict, fit: dict, rc) -> dict:
    """The recognizer's detection rate against the model's P per share of the cube's probe
    points seen (what the model knows) and per visible fraction of its pixels (the truth), over
    the occluded frames."""
    from jaxsearch import calibration as cal

    pred = cal.predicted_rates(fit, occ_rows, rc.d_min_m, rc.d_max_m)
    seen = occ_rows["centre_seen"].astype(bool)
    vf = occ_rows["visible_fraction"]
    part = (vf > 1e-3) & (vf < 0.999)
    return {
        "n": int(len(vf)),
        "partly_hidden": {
            "n": int(part.sum()),
            "rate": float(occ_rows["detected"][part].mean()) if part.any() else float("nan"),
            "predicted": float(pred[part].mean()) if part.any() else float("nan"),
            "centre_seen": float(seen[part].mean()) if part.any() else float("nan"),
        },
        "by_probe_fraction": cal.rates_by_bin(occ_rows, "probe_fraction", PROBE_EDGES,
                                              occ_rows["centre_clear"], pred),
        "by_visible_fraction": cal.rates_by_bin(occ_rows, "visible_fraction", VISIBLE_EDGES,
                                                None, pred),
    }  # fmt: skip


def bins(rows: dict, rc) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(column, bin edges, rows counted) of the report: each condition over the rows in range
    (and facing within 45 deg, but for the facing itself)."""
    d, f = rows["distance_m"], np.abs(rows["facing_rad"])
    in_range = (d >= rc.d_min_m) & (d <= rc.d_max_m)
    facing = f <= math.radians(45.0)
    deg = np.radians
    return [
        ("distance_m", np.arange(0.25, 4.01, 0.25), facing),
        ("off_axis_rad", deg(np.arange(0, 41, 5)), in_range & facing),
        ("facing_rad", deg(np.arange(-90, 91, 10)), in_range),
        ("edge_m", np.array([0.0, 0.025, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.5, 1.0, 2.0]),
         in_range & facing),
        ("elevation_rad", deg(np.arange(-50, 51, 10)), in_range & facing),
    ]  # fmt: skip


def plot(rows: dict, fit: dict, rc, path: Path, occ_rows: dict | None = None) -> None:
    """Observed (recognizer) against predicted (fitted b) detection rates per bin, one panel
    per condition (bins of at least 20 frames), and one per visible fraction of the occluded
    frames when given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxsearch import calibration as cal

    pred = cal.predicted_rates(fit, rows, rc.d_min_m, rc.d_max_m)
    det = rows["detected"].astype(float)
    labels = {
        "distance_m": ("distance to target centre (m)", 1.0),
        "off_axis_rad": ("off-axis angle (deg)", 180 / math.pi),
        "facing_rad": ("facing angle (deg)", 180 / math.pi),
        "edge_m": ("clearance inside the frame edge (m)", 1.0),
        "elevation_rad": ("elevation (deg)", 180 / math.pi),
    }
    panels = [(rows, det, pred, *spec) for spec in bins(rows, rc)]
    if occ_rows is not None:
        labels["probe_fraction"] = ("probe points seen (occluder, centre seen)", 1.0)
        labels["visible_fraction"] = ("visible fraction of the cube (occluder)", 1.0)
        occ_det = occ_rows["detected"].astype(float)
        occ_pred = cal.predicted_rates(fit, occ_rows, rc.d_min_m, rc.d_max_m)
        clear = occ_rows["centre_clear"].astype(bool)
        every = np.ones(len(occ_det), bool)
        panels.append((occ_rows, occ_det, occ_pred, "probe_fraction", PROBE_EDGES, clear))
        panels.append((occ_rows, occ_det, occ_pred, "visible_fraction", VISIBLE_EDGES, every))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8))
    for ax, (rws, hits, model, col, edges, where) in zip(axes, panels, strict=True):
        label, scale = labels[col]
        v = rws[col]
        centres, measured, fitted = [], [], []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            sel = where & (v >= lo) & (v < hi)
            if sel.sum() >= 20:
                centres.append(0.5 * (lo + hi) * scale)
                measured.append(hits[sel].mean())
                fitted.append(model[sel].mean())
        ax.plot(centres, measured, "o", label="recognizer (rendered)")
        ax.plot(centres, fitted, "-", label="fitted b (predicted)")
        ax.set_xlabel(label)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if col == "edge_m":
            ax.set_xscale("symlog", linthresh=0.1)
    axes[0].set_ylabel("detection rate")
    axes[0].legend(loc="lower left")
    title = f"recognizer calibration ({len(det)} rendered frames"
    if occ_rows is not None:
        title += f"; {len(occ_rows['detected'])} with an occluder: last two panels"
    fig.suptitle(title + ")")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from jaxsearch import calibration as cal
    from jaxsearch.recognizer import RecognizerConfig
    from jaxsearch.results import atomic_write, write_parquet

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=4096)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=cal.PROFILE_PATH)
    parser.add_argument("--plot", type=Path, default=None)
    parser.add_argument(
        "--rows", type=Path, default=None, help="write the per-frame rows (Parquet)"
    )
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument(
        "--edge-share",
        type=float,
        default=0.5,
        help="share of frames with the target's centre anywhere in the frame (cut off by its "
        "edge), for b's edge term (default 0.5)",
    )
    parser.add_argument(
        "--occluded-samples",
        type=int,
        default=2048,
        help="frames with an occluder hiding part of the cube, for b's hidden term and the "
        "occlusion report (0: none; default 2048)",
    )
    parser.add_argument(
        "--template",
        type=Path,
        default=None,
        help="only render the target's template for backprojection (.npy) and exit",
    )
    args = parser.parse_args(argv)
    if args.template is not None:
        from jaxsearch.rendered import target_template

        template = target_template()

        def save(tmp):
            with open(tmp, "wb") as fh:
                np.save(fh, template)

        atomic_write(args.template, save)
        print(f"wrote {args.template}: template {template.shape}")
        return 0
    if args.samples < 16:
        parser.error(f"--samples = {args.samples} must be >= 16")
    if args.occluded_samples < 0:
        parser.error(f"--occluded-samples = {args.occluded_samples} must be >= 0")

    import jax
    import optax

    rc = RecognizerConfig()
    if not 0.0 <= args.edge_share <= 1.0:
        parser.error(f"--edge-share = {args.edge_share} must be in [0, 1]")
    conditions = cal.sample_conditions(args.seed, args.samples, edge_share=args.edge_share)
    rows = cal.measure(conditions, rc, progress=sys.stderr.isatty())
    occ_rows = None
    if args.occluded_samples > 0:
        cond, occ = cal.sample_occlusions(args.seed + 1, args.occluded_samples)
        occ_rows = cal.measure(cond, rc, progress=sys.stderr.isatty(), occluders=occ)
    both = rows if occ_rows is None else {k: np.concatenate([rows[k], occ_rows[k]]) for k in rows}
    fit = cal.fit_profile(both, rc.d_min_m, rc.d_max_m, steps=args.steps)
    record = {
        "fit": fit,
        "recognizer": dataclasses.asdict(rc),
        "summary": summarize(rows, fit, rc),
        "occlusion": occlusion_report(occ_rows, fit, rc) if occ_rows is not None else None,
        "samples": args.samples,
        "occluded_samples": args.occluded_samples,
        "seed": args.seed,
        "command": "python experiments/calibrate.py " + " ".join(argv or sys.argv[1:]),
        "date": datetime.date.today().isoformat(),
        "versions": {
            "jax": jax.__version__,
            "optax": optax.__version__,
            "python": platform.python_version(),
        },
    }
    atomic_write(args.out, lambda tmp: Path(tmp).write_text(json.dumps(record, indent=1)))
    if args.rows is not None:
        write_parquet({k: np.asarray(v) for k, v in rows.items()}, args.rows)
        if occ_rows is not None:
            occ_path = args.rows.with_suffix(".occluded.parquet")
            write_parquet({k: np.asarray(v) for k, v in occ_rows.items()}, occ_path)
    if args.plot is not None:
        plot(rows, fit, rc, args.plot, occ_rows)
    s = record["summary"]
    print("fit: " + ", ".join(f"{k}={v:.4g}" for k, v in fit.items()))
    print(f"facing limit {math.degrees(fit['facing_limit_rad']):.1f} deg")
    keys = ("in_range_and_facing_45", "in_range_facing_45_cut_by_the_edge", "facing_beyond_55",
            "beyond_range")  # fmt: skip
    for key in keys:
        print(f"{key}: rate {s[key]['rate']:.3f} over {s[key]['n']} frames")
    if record["occlusion"] is not None:
        for b in record["occlusion"]["by_probe_fraction"]:
            print(f"probes seen {b['lo'] * 8 + 0.5:.0f}/8: rate {b['rate']:.3f}, model "
                  f"{b['predicted']:.3f} over {b['n']} frames")  # fmt: skip
        for b in record["occlusion"]["by_visible_fraction"]:
            print(f"visible {b['lo']:.3f}-{b['hi']:.3f}: rate {b['rate']:.3f}, model "
                  f"{b['predicted']:.3f} over {b['n']} frames")  # fmt: skip
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
