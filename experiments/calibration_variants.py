"""Other shapes for b's terms, refitted to the calibration's frames, one at a time and together.

    python experiments/calibrate.py --samples 8192 --out /tmp/cal/profile.json \
        --rows /tmp/cal/rows.parquet          # the shipped record's frames (seed 0), with rows
    python experiments/calibration_variants.py --rows /tmp/cal/rows.parquet

The shipped b (``jaxsearch.calibration.detection_model``) is a product of plateau-Gaussian
terms, hard range gates and a facing limit symmetric in the turn's sign.  Where its per-bin
rates miss the recognizer's by more than 5 points, three shapes could be why:

* ``signed_facing``: one facing limit for each sign of the turn (the coded front is not
  symmetric);
* ``soft_gate``: the near range gate a logistic in the true distance (the recognizer gates on
  its own estimate of the distance, which scatters), fitted on frames from 0.25 m;
* ``logistic_edge``: a logistic in the centre's clearance inside the frame instead of the
  plateau-Gaussian.

Each variant is fitted by maximum likelihood (optax Adam, from the shipped fit) to the same
frames (``--rows`` and its ``.occluded.parquet``) and reported as calibrate.py reports: per bin
of every condition with at least 100 frames, observed against predicted, the number of bins
more than 5 points off and more than 3 standard errors off, and the worst bins.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

VARIANTS = ("signed_facing", "soft_gate", "logistic_edge")
MIN_FRAMES = 100


def _calibrate_script():
    path = Path(__file__).resolve().parent / "calibrate.py"
    spec = importlib.util.spec_from_file_location("calibrate_script", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def variant_model(values, cols, variant, d_min, d_max):
    """P(detected) of the shipped form with the terms of ``variant`` (a tuple of VARIANTS
    names) replaced: the shipped terms neutralized in ``jaxsearch.calibration.detection_model``
    and the variant's multiplied in."""
    from jaxsearch import calibration as cal

    base = dict(values)
    d, facing = cols["distance_m"], cols["facing_rad"]
    gate_lo = d_min
    extra = 1.0
    if "signed_facing" in variant:
        base["facing_limit_rad"] = math.pi  # neutral: the sigmoid is 1 below pi
        limit = jnp.where(facing >= 0, values["facing_limit_rad"], values["facing_limit_neg_rad"])
        extra = extra * jax.nn.sigmoid((limit - jnp.abs(facing)) / values["facing_width_rad"])
    if "soft_gate" in variant:
        gate_lo = 0.0
        extra = extra * jax.nn.sigmoid((d - d_min) / values["gate_width_m"])
    if "logistic_edge" in variant:
        base["edge_plateau_m"] = 0.0  # neutral: the plateau covers every clearance >= 0
        extra = extra * jax.nn.sigmoid(
            (cols["edge_m"] - values["edge_mid_m"]) / values["edge_width_m"]
        )
    return cal.detection_model(base, cols, gate_lo, d_max) * extra


def _start(fit: dict, variant) -> dict[str, float]:
    start = {k: v for k, v in fit.items() if k not in ("nll", "nll_start")}
    if "signed_facing" in variant:
        start["facing_limit_neg_rad"] = fit["facing_limit_rad"]
    if "soft_gate" in variant:
        start["gate_width_m"] = 0.05
    if "logistic_edge" in variant:
        start["edge_mid_m"], start["edge_width_m"] = 0.1, 0.03
    return start


def fit_variant(rows, fit, variant, d_min, d_max, steps):
    """(values, nll): the variant fitted to ``rows`` from the shipped ``fit``."""
    import optax

    from jaxsearch import calibration as cal

    lo = 0.25 if "soft_gate" in variant else d_min
    keep = (rows["distance_m"] >= lo) & (rows["distance_m"] <= d_max)
    cols = {k: v[keep] for k, v in cal.model_columns(rows).items()}
    y = jnp.asarray(rows["detected"], jnp.float32)[keep]
    start = _start(fit, variant)
    bounded = {"b_max": 1.0, "elevation_plateau_rad": math.pi / 2}  # in (0, hi): logit

    def to_raw(k, v):
        if k in bounded:
            return math.log(v / (bounded[k] - v))
        return math.log(math.expm1(max(v, 1e-4)))  # softplus inverse

    def unpack(raw):
        return {
            k: bounded[k] * jax.nn.sigmoid(r) if k in bounded else 1e-3 + jax.nn.softplus(r)
            for k, r in raw.items()
        }

    raw = {k: jnp.float32(to_raw(k, v)) for k, v in start.items()}

    def nll(r):
        p = jnp.clip(variant_model(unpack(r), cols, variant, d_min, d_max), 1e-6, 1 - 1e-6)
        return -jnp.mean(y * jnp.log(p) + (1 - y) * jnp.log1p(-p))

    opt = optax.adam(0.02)

    @jax.jit
    def train(r):
        def body(carry, _):
            r, state = carry
            grads = jax.grad(nll)(r)
            upd, state = opt.update(grads, state, r)
            return (optax.apply_updates(r, upd), state), None

        (r, _), _ = jax.lax.scan(body, (r, opt.init(r)), None, length=steps)
        return r

    raw = train(raw)
    return {k: float(v) for k, v in unpack(raw).items()}, float(nll(raw))


def bin_report(rows, pred, script, rc) -> list[dict]:
    """Observed against predicted per bin of calibrate.py's report (bins of >= 100 frames),
    worst first."""
    det = rows["detected"].astype(bool)
    out = []
    for col, edges, where in script.bins(rows, rc):
        v = rows[col]
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            m = where & (v >= lo) & (v < hi)
            n = int(m.sum())
            if n < MIN_FRAMES:
                continue
            obs, p = float(det[m].mean()), float(pred[m].mean())
            se = math.sqrt(max(obs * (1 - obs), 1.0 / n) / n)
            out.append({"condition": col, "lo": float(lo), "hi": float(hi), "n": n,
                        "observed": obs, "predicted": p, "z": abs(obs - p) / se})  # fmt: skip
    return sorted(out, key=lambda b: -abs(b["observed"] - b["predicted"]))


def main(argv: list[str] | None = None) -> int:
    import pyarrow.parquet as pq

    from jaxsearch import calibration as cal
    from jaxsearch.recognizer import RecognizerConfig
    from jaxsearch.results import write_json

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=Path, required=True, help="calibrate.py --rows output")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--json", type=Path, default=None)
    a = parser.parse_args(argv)
    read = lambda p: {k: np.asarray(v) for k, v in pq.read_table(p).to_pydict().items()}  # noqa: E731
    rows = read(a.rows)
    occluded = a.rows.with_suffix(".occluded.parquet")
    both = rows
    if occluded.exists():
        occ = read(occluded)
        both = {k: np.concatenate([rows[k], occ[k]]) for k in rows}
    rc, script = RecognizerConfig(), _calibrate_script()
    shipped = cal.load_profile()["fit"]
    record = {"rows": str(a.rows), "frames": int(len(both["detected"])), "variants": {}}
    variants = [()] + [(v,) for v in VARIANTS] + [VARIANTS]
    for variant in variants:
        values, nll = fit_variant(both, shipped, variant, rc.d_min_m, rc.d_max_m, a.steps)
        cols = cal.model_columns(rows)
        pred = np.asarray(variant_model(values, cols, variant, rc.d_min_m, rc.d_max_m))
        report = bin_report(rows, pred, script, rc)
        name = "+".join(variant) or "shipped form, refitted"
        off5 = sum(abs(b["observed"] - b["predicted"]) > 0.05 for b in report)
        off3se = sum(b["z"] > 3 for b in report)
        record["variants"][name] = {
            "values": values,
            "nll": nll,
            "bins": report,
            "bins_over_5_points": off5,
            "bins_over_3_se": off3se,
        }
        print(f"{name}: nll {nll:.5f}; of {len(report)} bins, {off5} more than 5 points off, "
              f"{off3se} more than 3 standard errors")  # fmt: skip
        for b in report[:3]:
            print(f"    {b['condition']} [{b['lo']:.3f}, {b['hi']:.3f}) n={b['n']}: observed "
                  f"{b['observed']:.3f}, model {b['predicted']:.3f} (z {b['z']:.1f})")  # fmt: skip
    if a.json is not None:
        write_json(record, a.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
