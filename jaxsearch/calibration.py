"""Calibrating the sensor model's b to the pixel recognizer.

:func:`measure` (:mod:`jaxsearch.calibration_hall`, re-exported here) renders the target in an
empty hall at random distances, off-axis angles and facing angles, runs the recognizer on every
frame and returns one row per frame.  :func:`fit_profile` fits the documented plateau-Gaussian
b (``jaxsearch.sensor``) and the facing limit to those outcomes by maximum likelihood with
optax:

    P(detected) = b(d, alpha, e, el, h) * [centre seen]
                  * sigmoid((facing_limit - |facing|) / facing_width)

with the range [d_min, d_max] held at the recognizer's (a hard gate in both).  b's near-range
term is always fitted; its edge term (e: the target centre's clearance inside the frame's
nearest side plane; a cube near the edge is cut off) and elevation term (el, looking down
scaled apart from looking up) when the frames include targets placed anywhere in the frame
(``sample_conditions(edge_share=...)``); its hidden term (h: the share of the cube's eight probe
points, :func:`jaxsearch.geometry.cube_probe_points`, that the occluder hides) when frames with
the occluder panel are included (:func:`sample_occlusions`: it hides a random part of the cube;
:func:`measure` returns the probes' ``probe_fraction`` seen and ``centre_clear``, the centre's
line of sight, both exact against the panel, beside the pixels' ``visible_fraction``).
``experiments/calibrate.py`` fits all of them and reports the recognizer's rate against the
model's per bin of every condition, the hidden share and the visible fraction included.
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
    "HIDDEN_TERMS",
    "NEAR_TERMS",
    "PROFILE_TERMS",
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
    "model_columns",
    "predicted_rates",
    "profile_from_fit",
    "rates_by_bin",
    "rendered_params",
    "sample_conditions",
    "sample_occlusions",
]

PROFILE_PATH = Path(__file__).parent / "data" / "rendered_profile.json"
FACING_WIDTH_RAD = math.radians(2.0)
EDGE_TERMS = (
    "edge_plateau_m",
    "sigma_edge_m",
    "elevation_plateau_rad",
    "sigma_elevation_rad",
    "elevation_down_scale",
)
"""The fitted values of b's edge and elevation terms (fitted when the rows have ``edge_m``)."""
NEAR_TERMS = ("near_plateau_m", "sigma_near_m")
"""The fitted values of b's near-range term (always fitted)."""
HIDDEN_TERMS = ("hidden_rate",)
"""The fitted values of b's hidden term (fitted when the rows have ``probe_fraction``)."""
PROFILE_TERMS = EDGE_TERMS + NEAR_TERMS + HIDDEN_TERMS
"""Every fitted value beyond distance and off-axis angle that goes into the DetectionProfile."""


def _unpack(raw: dict[str, jax.Array]) -> dict[str, jax.Array]:
    sp = jax.nn.softplus
    out = {
        "b_max": 0.001 + 0.998 * jax.nn.sigmoid(raw["b_max"]),
        "d_plateau_m": sp(raw["d_plateau_m"]),
        "sigma_d_m": 0.01 + sp(raw["sigma_d_m"]),
        "alpha_plateau_rad": sp(raw["alpha_plateau_rad"]),
        "sigma_alpha_rad": 0.005 + sp(raw["sigma_alpha_rad"]),
        "facing_limit_rad": sp(raw["facing_limit_rad"]),
        "facing_width_rad": 0.002 + sp(raw["facing_width_rad"]),
        "near_plateau_m": sp(raw["near_plateau_m"]),
        "sigma_near_m": 0.01 + sp(raw["sigma_near_m"]),
    }
    if "edge_plateau_m" in raw:
        out["edge_plateau_m"] = sp(raw["edge_plateau_m"])
        out["sigma_edge_m"] = 0.005 + sp(raw["sigma_edge_m"])
        out["elevation_plateau_rad"] = (math.pi / 2) * jax.nn.sigmoid(raw["elevation_plateau_rad"])
        out["sigma_elevation_rad"] = 0.01 + sp(raw["sigma_elevation_rad"])
        out["elevation_down_scale"] = 0.05 + sp(raw["elevation_down_scale"])
    if "hidden_rate" in raw:
        out["hidden_rate"] = sp(raw["hidden_rate"])
    return out


def _inverse_softplus(y: float) -> float:
    return float(np.log(np.expm1(y)))


def detection_model(values, cols, d_min, d_max):
    """P(detected) of the fitted form (see module doc) for condition columns ``cols`` (a dict
    of arrays of one shape: ``distance_m``, ``off_axis_rad``, ``facing_rad``; with
    ``edge_m`` and ``elevation_rad`` the edge and elevation terms, with ``probe_fraction`` the
    hidden term, with ``centre_clear`` a gate on the centre's line of sight), each term applied
    where ``values`` holds it (as :func:`jaxsearch.sensor.falloff`)."""
    from jaxsearch.sensor import plateau_gaussian as g

    d, facing = cols["distance_m"], cols["facing_rad"]
    b = values["b_max"] * g(d, values["d_plateau_m"], values["sigma_d_m"])
    b = b * g(cols["off_axis_rad"], values["alpha_plateau_rad"], values["sigma_alpha_rad"])
    if "near_plateau_m" in values:
        b = b * g(-d, -values["near_plateau_m"], values["sigma_near_m"])
    if "edge_m" in cols and "edge_plateau_m" in values:
        el = cols["elevation_rad"]
        steep = jnp.where(el >= 0.0, el, -values.get("elevation_down_scale", 1.0) * el)
        b = b * g(-cols["edge_m"], -values["edge_plateau_m"], values["sigma_edge_m"])
        b = b * g(steep, values["elevation_plateau_rad"], values["sigma_elevation_rad"])
    if "probe_fraction" in cols and "hidden_rate" in values:
        b = b * jnp.exp(-values["hidden_rate"] * (1.0 - cols["probe_fraction"]))
    gate = (d >= d_min) & (d <= d_max)
    if "centre_clear" in cols:
        gate = gate & cols["centre_clear"]
    width = values.get("facing_width_rad", FACING_WIDTH_RAD)
    facing_ok = jax.nn.sigmoid((values["facing_limit_rad"] - jnp.abs(facing)) / width)
    return jnp.where(gate, b * facing_ok, 0.0)


def model_columns(rows: dict[str, np.ndarray]) -> dict[str, jax.Array]:
    """The columns of measured ``rows`` that :func:`detection_model` reads, as JAX arrays."""
    names = ("distance_m", "off_axis_rad", "facing_rad", "edge_m", "elevation_rad",
             "probe_fraction")  # fmt: skip
    cols = {k: jnp.asarray(rows[k], jnp.float32) for k in names if k in rows}
    if "edge_m" in cols and "elevation_rad" not in cols:
        raise ValueError("rows: edge_m without elevation_rad; the edge term needs both")
    if "centre_clear" in rows:
        cols["centre_clear"] = jnp.asarray(rows["centre_clear"], bool)
    return cols


def fit_profile(
    rows: dict[str, np.ndarray],
    d_min_m: float = 0.5,
    d_max_m: float = 3.0,
    steps: int = 1500,
    learning_rate: float = 0.05,
) -> dict[str, float]:
    """Maximum-likelihood fit (optax Adam) of b_max, d_plateau_m, sigma_d_m, the near-range
    term, alpha_plateau_rad, sigma_alpha_rad, facing_limit_rad and facing_width_rad to measured
    detections (samples inside the range only; outside it both the model and the recognizer's
    gate say 0), the :data:`EDGE_TERMS` too when ``rows`` has ``edge_m`` and ``elevation_rad``,
    and the :data:`HIDDEN_TERMS` when it has ``probe_fraction``.  Returns the fitted values and
    the final mean negative log-likelihood ``nll``."""
    import optax

    keep = np.asarray((rows["distance_m"] >= d_min_m) & (rows["distance_m"] <= d_max_m), bool)
    cols = {k: v[keep] for k, v in model_columns(rows).items()}
    y = jnp.asarray(rows["detected"], jnp.float32)[keep]
    raw = {
        "b_max": jnp.float32(2.0),
        "d_plateau_m": jnp.float32(_inverse_softplus(1.5)),
        "sigma_d_m": jnp.float32(_inverse_softplus(1.0)),
        "alpha_plateau_rad": jnp.float32(_inverse_softplus(0.2)),
        "sigma_alpha_rad": jnp.float32(_inverse_softplus(0.3)),
        "facing_limit_rad": jnp.float32(_inverse_softplus(math.radians(45.0))),
        "facing_width_rad": jnp.float32(_inverse_softplus(FACING_WIDTH_RAD)),
        # a plateau above every sample has no gradient and never moves: start them inside
        "near_plateau_m": jnp.float32(_inverse_softplus(d_min_m + 0.1)),
        "sigma_near_m": jnp.float32(_inverse_softplus(0.2)),
    }
    if "edge_m" in cols:
        raw["edge_plateau_m"] = jnp.float32(_inverse_softplus(0.05))
        raw["sigma_edge_m"] = jnp.float32(_inverse_softplus(0.05))
        raw["elevation_plateau_rad"] = jnp.float32(-2.0)  # sigmoid: 0.12 of pi / 2 (0.19 rad)
        raw["sigma_elevation_rad"] = jnp.float32(_inverse_softplus(0.3))
        raw["elevation_down_scale"] = jnp.float32(_inverse_softplus(0.95))
    if "probe_fraction" in cols:
        raw["hidden_rate"] = jnp.float32(_inverse_softplus(1.0))

    def nll(r):
        p = detection_model(_unpack(r), cols, d_min_m, d_max_m)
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
    with each term the rows have the columns for)."""
    return np.asarray(detection_model(values, model_columns(rows), d_min, d_max))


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
        **{k: values[k] for k in PROFILE_TERMS if k in values},  # else the terms' neutral defaults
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
