"""Calibrate the sensor model's b to the rendered recognizer and ship the fit.

    python experiments/calibrate.py                    # 4096 frames, writes the shipped profile
    python experiments/calibrate.py --samples 256 --out /tmp/profile.json --plot /tmp/cal.png
    python experiments/calibrate.py --template jaxsearch/data/target_template.npy  # only that

Renders the target in the empty calibration hall at random distances, off-axis angles and facing
angles (``jaxsearch.calibration.sample_conditions``), runs the recognizer on every frame, fits the
plateau-Gaussian b and the facing limit by maximum likelihood (optax Adam), and writes a JSON
record: the fit, the recognizer's settings, detection rates per distance / facing / off-axis /
elevation bin, the seed, sample count, versions and date.  ``--plot`` draws measured rates
against the fitted model as PNG.  The frames are written nowhere; the rows go to ``--rows``
(Parquet) if asked.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np


def summarize(rows: dict, fit: dict, rc) -> dict:
    from jaxsearch import calibration as cal

    d = rows["distance_m"]
    f = np.abs(rows["facing_rad"])
    in_range = (d >= rc.d_min_m) & (d <= rc.d_max_m)
    facing = f <= math.radians(45.0)
    det = rows["detected"].astype(bool)
    rate = lambda m: float(det[m].mean()) if m.any() else float("nan")  # noqa: E731
    deg = np.radians
    return {
        "in_range_and_facing_45": {
            "n": int((in_range & facing).sum()),
            "rate": rate(in_range & facing),
        },
        "facing_beyond_55": {"n": int((f > deg(55)).sum()), "rate": rate(f > deg(55))},
        "beyond_range": {
            "n": int(((d > rc.d_max_m + 0.1) | (d < rc.d_min_m - 0.1)).sum()),
            "rate": rate((d > rc.d_max_m + 0.1) | (d < rc.d_min_m - 0.1)),
        },
        "by_distance_m": cal.rates_by_bin(rows, "distance_m", np.arange(0.25, 4.01, 0.25), facing),
        "by_facing_rad": cal.rates_by_bin(
            rows, "facing_rad", deg(np.arange(-90, 91, 10)), in_range
        ),
        "by_off_axis_rad": cal.rates_by_bin(
            rows, "off_axis_rad", deg(np.arange(0, 41, 5)), in_range & facing
        ),
        "by_elevation_rad": cal.rates_by_bin(
            rows, "elevation_rad", deg(np.arange(-50, 51, 10)), in_range & facing
        ),
    }


def plot(rows: dict, fit: dict, rc, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import jax.numpy as jnp
    import matplotlib.pyplot as plt

    from jaxsearch import calibration as cal

    d, a, f = rows["distance_m"], rows["off_axis_rad"], rows["facing_rad"]
    det = rows["detected"].astype(float)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    specs = [
        ("distance_m", np.arange(0.25, 4.01, 0.25), "distance to target centre (m)", 1.0),
        ("off_axis_rad", np.radians(np.arange(0, 41, 5)), "off-axis angle (deg)", 180 / math.pi),
        ("facing_rad", np.radians(np.arange(-90, 91, 10)), "facing angle (deg)", 180 / math.pi),
    ]
    model = np.asarray(
        cal.detection_model(
            fit, jnp.asarray(d), jnp.asarray(a), jnp.asarray(f), rc.d_min_m, rc.d_max_m
        )
    )
    other = {
        "distance_m": np.abs(f) <= math.radians(45),
        "off_axis_rad": (np.abs(f) <= math.radians(45)) & (d >= rc.d_min_m) & (d <= rc.d_max_m),
        "facing_rad": (d >= rc.d_min_m) & (d <= rc.d_max_m),
    }
    for ax, (col, edges, label, scale) in zip(axes, specs, strict=True):
        v, m = rows[col], other[col]
        centres, measured, fitted = [], [], []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            sel = m & (v >= lo) & (v < hi)
            if sel.sum() >= 3:
                centres.append(0.5 * (lo + hi) * scale)
                measured.append(det[sel].mean())
                fitted.append(model[sel].mean())
        ax.plot(centres, measured, "o", label="recognizer (rendered)")
        ax.plot(centres, fitted, "-", label="fitted b")
        ax.set_xlabel(label)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("detection rate")
    axes[0].legend(loc="lower left")
    fig.suptitle(f"recognizer calibration ({len(d)} rendered frames)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from jaxsearch import calibration as cal
    from jaxsearch.recognizer import RecognizerConfig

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
        "--template",
        type=Path,
        default=None,
        help="only render the target's template for backprojection (.npy) and exit",
    )
    args = parser.parse_args(argv)
    if args.template is not None:
        from jaxsearch.rendered import target_template

        template = target_template()
        fd, tmp = tempfile.mkstemp(dir=args.template.parent, suffix=".npy")
        with os.fdopen(fd, "wb") as fh:
            np.save(fh, template)
        os.chmod(tmp, 0o644)
        os.replace(tmp, args.template)
        print(f"wrote {args.template}: template {template.shape}")
        return 0
    if args.samples < 16:
        parser.error(f"--samples = {args.samples} must be >= 16")

    import jax
    import optax

    rc = RecognizerConfig()
    conditions = cal.sample_conditions(args.seed, args.samples)
    rows = cal.measure(conditions, rc, progress=sys.stderr.isatty())
    fit = cal.fit_profile(rows, rc.d_min_m, rc.d_max_m, steps=args.steps)
    record = {
        "fit": fit,
        "recognizer": dataclasses.asdict(rc),
        "summary": summarize(rows, fit, rc),
        "samples": args.samples,
        "seed": args.seed,
        "command": "python experiments/calibrate.py " + " ".join(argv or sys.argv[1:]),
        "date": datetime.date.today().isoformat(),
        "versions": {
            "jax": jax.__version__,
            "optax": optax.__version__,
            "python": platform.python_version(),
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=args.out.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(record, fh, indent=1)
    os.replace(tmp, args.out)
    if args.rows is not None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table({k: np.asarray(v) for k, v in rows.items()}), args.rows)
    if args.plot is not None:
        plot(rows, fit, rc, args.plot)
    s = record["summary"]
    print("fit: " + ", ".join(f"{k}={v:.4g}" for k, v in fit.items()))
    print(f"facing limit {math.degrees(fit['facing_limit_rad']):.1f} deg")
    for key in ("in_range_and_facing_45", "facing_beyond_55", "beyond_range"):
        print(f"{key}: rate {s[key]['rate']:.3f} over {s[key]['n']} frames")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
