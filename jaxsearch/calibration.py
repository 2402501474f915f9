"""Calibrating the sensor model's b to the pixel recognizer.

:func:`measure` (:mod:`jaxsearch.calibration_hall`, re-exported here) renders the target in an
empty hall at random distances, off-axis angles and facing angles, runs the recognizer on every
frame and returns one row per frame.  :func:`fit_profile` fits the documented plateau-Gaussian
b (``jaxsearch.sensor``) and the facing limit to those outcomes by maximum likelihood with
optax:

    P(detected) = b(d, alpha, e, el) * sigmoid((facing_limit - |facing|) / FACING_WIDTH_RAD)

with the range [d_min, d_max] held at the recognizer's (a hard gate in both).  b's edge term
(e: the target centre's clearance inside the frame's nearest side plane; a cube near the edge
is cut off) and elevation term (el) are fitted too when the frames include targets placed
anywhere in the frame (``sample_conditions(edge_share=...)``, as ``experiments/calibrate.py``
does).  Partial occlusion is not in the model: b sees the voxel centre's line of sight only.
:func:`sample_occlusions` stands the occluder panel between camera and target so that it hides a
random part of the cube, and :func:`measure` then also returns the cube's visible fraction and
whether its centre is seen; ``experiments/calibrate.py`` reports the recognizer's rate against
the model's (b where the centre is seen, 0 where not) per visible fraction.
The fitted profile ships as ``jaxsearch/data/rendered_profile.json`` (written by
``experiments/calibrate.py``) and :func:`rendered_params` loads it: the default model of
rendered-mode episodes.

The conditions of each row are those of :class:`jaxsearch.calibration_hall.Conditions`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.calibration_hall import (
    HALL_MJCF,
    HALL_SIZE_M,
    OCCLUDER_HALF_M,
    OCCLUDER_PARKED,
    Conditions,
    Occluders,
    measure,
    sample_conditions,
    sample_occlusions,
)
from jaxsearch.config import DetectionProfile, Params
from jaxsearch.recognizer import TARGET_EDGE_M

__all__ = [
    "EDGE_TERMS",
    "FACING_WIDTH_RAD",
    "HALL_MJCF",
    "HALL_SIZE_M",
    "OCCLUDER_HALF_M",
    "OCCLUDER_PARKED",
    "PROFILE_PATH",
    "TARGET_EDGE_M",
    "Conditions",
    "Occluders",
    "detection_model",
    "fit_profile",
    "load_profile",
    "measure",
    "predicted_rates",
    "profile_from_fit",
    "rates_by_bin",
    "rendered_params",
    "sample_conditions",
    "sample_occlusions",
]

PROFILE_PATH = Path(__file__).parent / "data" / "rendered_profile.json"
FACING_WIDTH_RAD = math.radians(2.0)
EDGE_TERMS = ("edge_plateau_m", "sigma_edge_m", "elevation_plateau_rad", "sigma_elevation_rad")
"""The fitted values of b's edge and elevation terms (fitted when the rows have ``edge_m``)."""


def _unpack(raw: dict[str, jax.Array]) -> dict[str, jax.Array]:
    sp = jax.nn.softplus
    out = {
        "b_max": 0.001 + 0.998 * jax.nn.sigmoid(raw["b_max"]),
        "d_plateau_m": sp(raw["d_plateau_m"]),
        "sigma_d_m": 0.01 + sp(raw["sigma_d_m"]),
        "alpha_plateau_rad": sp(raw["alpha_plateau_rad"]),
        "sigma_alpha_rad": 0.005 + sp(raw["sigma_alpha_rad"]),
        "facing_limit_rad": sp(raw["facing_limit_rad"]),
    }
    if "edge_plateau_m" in raw:
        out["edge_plateau_m"] = sp(raw["edge_plateau_m"])
        out["sigma_edge_m"] = 0.005 + sp(raw["sigma_edge_m"])
        out["elevation_plateau_rad"] = (math.pi / 2) * jax.nn.sigmoid(raw["elevation_plateau_rad"])
        out["sigma_elevation_rad"] = 0.01 + sp(raw["sigma_elevation_rad"])
    return out


def _inverse_softplus(y: float) -> float:
    return float(np.log(np.expm1(y)))


def detection_model(values, distance, off_axis, facing, d_min, d_max, edge=None, elevation=None):
    """P(detected) of the fitted form for condition arrays (see module doc); with ``edge`` (m)
    and ``elevation`` (rad) arrays and the :data:`EDGE_TERMS` in ``values``, times b's edge and
    elevation terms (as :func:`jaxsearch.sensor.falloff`)."""
    from jaxsearch.sensor import plateau_gaussian

    b = (
        values["b_max"]
        * plateau_gaussian(distance, values["d_plateau_m"], values["sigma_d_m"])
        * plateau_gaussian(off_axis, values["alpha_plateau_rad"], values["sigma_alpha_rad"])
    )
    if edge is not None and "edge_plateau_m" in values:
        b = b * plateau_gaussian(-edge, -values["edge_plateau_m"], values["sigma_edge_m"])
        b = b * plateau_gaussian(
            jnp.abs(elevation), values["elevation_plateau_rad"], values["sigma_elevation_rad"]
        )
    gate = (distance >= d_min) & (distance <= d_max)
    facing_ok = jax.nn.sigmoid((values["facing_limit_rad"] - jnp.abs(facing)) / FACING_WIDTH_RAD)
    return jnp.where(gate, b * facing_ok, 0.0)


def fit_profile(
    rows: dict[str, np.ndarray],
    d_min_m: float = 0.5,
    d_max_m: float = 3.0,
    steps: int = 1500,
    learning_rate: float = 0.05,
) -> dict[str, float]:
    """Maximum-likelihood fit (optax Adam) of b_max, d_plateau_m, sigma_d_m, alpha_plateau_rad,
    sigma_alpha_rad and facing_limit_rad to measured detections (samples inside the range only;
    outside it both the model and the recognizer's gate say 0), and the :data:`EDGE_TERMS` too
    when ``rows`` has ``edge_m`` and ``elevation_rad``.  Returns the fitted values and the final
    mean negative log-likelihood ``nll``."""
    import optax

    d = jnp.asarray(rows["distance_m"], jnp.float32)
    keep = (d >= d_min_m) & (d <= d_max_m)
    d = d[keep]
    a = jnp.asarray(rows["off_axis_rad"], jnp.float32)[keep]
    f = jnp.asarray(rows["facing_rad"], jnp.float32)[keep]
    y = jnp.asarray(rows["detected"], jnp.float32)[keep]
    edge_rows = "edge_m" in rows and "elevation_rad" in rows
    e = jnp.asarray(rows["edge_m"], jnp.float32)[keep] if edge_rows else None
    el = jnp.asarray(rows["elevation_rad"], jnp.float32)[keep] if edge_rows else None
    raw = {
        "b_max": jnp.float32(2.0),
        "d_plateau_m": jnp.float32(_inverse_softplus(1.5)),
        "sigma_d_m": jnp.float32(_inverse_softplus(1.0)),
        "alpha_plateau_rad": jnp.float32(_inverse_softplus(0.2)),
        "sigma_alpha_rad": jnp.float32(_inverse_softplus(0.3)),
        "facing_limit_rad": jnp.float32(_inverse_softplus(math.radians(45.0))),
    }
    if edge_rows:
        raw["edge_plateau_m"] = jnp.float32(_inverse_softplus(0.05))
        raw["sigma_edge_m"] = jnp.float32(_inverse_softplus(0.05))
        # start the plateaus low: a plateau above every sample has no gradient and never moves
        raw["elevation_plateau_rad"] = jnp.float32(-2.0)  # sigmoid: 0.12 of pi / 2 (0.19 rad)
        raw["sigma_elevation_rad"] = jnp.float32(_inverse_softplus(0.3))

    def nll(r):
        p = detection_model(_unpack(r), d, a, f, d_min_m, d_max_m, e, el)
        p = jnp.clip(p, 1e-6, 1 - 1e-6)
        return -jnp.mean(y * jnp.log(p) + (1 - y) * jnp.log1p(-p))

    opt = optax.adam(learning_rate)

    @jax.jit
    def train(r):
        def body(carry, _):
            r, state = carry
            loss, g = jax.value_and_grad(nll)(r)
            upd, state = opt.update(g, state, r)
            return (optax.apply_updates(r, upd), state), loss

        (r, _), losses = jax.lax.scan(body, (r, opt.init(r)), None, length=steps)
        return r, losses

    raw, losses = train(raw)
    values = {k: float(v) for k, v in _unpack(raw).items()}
    values["nll"] = float(nll(raw))
    values["nll_start"] = float(losses[0])
    return values


def rates_by_bin(
    rows: dict[str, np.ndarray],
    column: str,
    edges: np.ndarray,
    where: np.ndarray | None = None,
    predicted: np.ndarray | None = None,
) -> list[dict[str, float]]:
    """Detection rate per bin of ``column`` (optionally only rows where ``where``), and the
    mean of ``predicted`` (the model's P(detected) per row) over the same rows when given."""
    values = np.asarray(rows[column])
    det = np.asarray(rows["detected"], bool)
    mask = np.ones_like(det) if where is None else np.asarray(where, bool)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = mask & (values >= lo) & (values < hi)
        n = int(sel.sum())
        row = {"lo": float(lo), "hi": float(hi), "n": n, "rate": float(det[sel].mean()) if n else 0}
        if predicted is not None:
            row["predicted"] = float(np.asarray(predicted)[sel].mean()) if n else 0.0
        out.append(row)
    return out


def predicted_rates(values: dict[str, float], rows: dict[str, np.ndarray], d_min, d_max):
    """The fitted model's P(detected) f32[N] for every measured row (:func:`detection_model`,
    with the edge and elevation terms where the rows have them)."""
    col = lambda k: jnp.asarray(rows[k], jnp.float32) if k in rows else None  # noqa: E731
    p = detection_model(
        values, col("distance_m"), col("off_axis_rad"), col("facing_rad"), d_min, d_max,
        col("edge_m"), col("elevation_rad"),
    )  # fmt: skip
    return np.asarray(p)


def profile_from_fit(values: dict[str, float], d_min_m: float, d_max_m: float):
    """(DetectionProfile, facing_limit_rad) of fitted values."""
    profile = DetectionProfile(
        b_max=values["b_max"],
        d_min_m=d_min_m,
        d_max_m=d_max_m,
        d_plateau_m=values["d_plateau_m"],
        sigma_d_m=values["sigma_d_m"],
        alpha_plateau_rad=values["alpha_plateau_rad"],
        sigma_alpha_rad=values["sigma_alpha_rad"],
        **{k: values[k] for k in EDGE_TERMS if k in values},  # else the terms' neutral defaults
    )
    return profile, values["facing_limit_rad"]


def load_profile(path: Path | str = PROFILE_PATH) -> dict:
    """The calibration record (JSON) shipped with the package, or one written elsewhere."""
    return json.loads(Path(path).read_text())


def rendered_params(path: Path | str = PROFILE_PATH, **changes) -> Params:
    """Default Params of rendered-mode episodes: model (and truth, which rendered mode uses only
    to place targets where they can be found) = the calibrated profile, facing limit = the
    calibrated one.  ``changes`` override other fields."""
    record = load_profile(path)
    rc = record["recognizer"]
    profile, facing = profile_from_fit(record["fit"], rc["d_min_m"], rc["d_max_m"])
    return Params(model=profile, truth=profile, facing_limit_rad=facing).replace(**changes)
