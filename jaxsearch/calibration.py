"""Calibrating the sensor model's b to the pixel recognizer.

:func:`measure` renders the target in an empty hall (``HALL_MJCF``: floor and four textured
walls, and an occluder panel parked out of sight) at random distances, off-axis angles and
facing angles, runs the recognizer on every frame and returns one row per frame.
:func:`fit_profile` fits the documented plateau-Gaussian b (``jaxsearch.sensor``) and the facing
limit to those outcomes by maximum likelihood with optax:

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

Conditions (per sample): ``distance_m`` from the optical centre to the target's centre,
``off_axis_rad`` angle between the optical axis and the direction to the target's centre,
``facing_rad`` angle between the target's front normal and the horizontal direction to the
camera, ``elevation_rad`` and ``edge_m`` as in :class:`Conditions`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import geometry
from jaxsearch.config import DetectionProfile, Params
from jaxsearch.recognizer import TARGET_EDGE_M, Recognizer, RecognizerConfig

PROFILE_PATH = Path(__file__).parent / "data" / "rendered_profile.json"
FACING_WIDTH_RAD = math.radians(2.0)
HALL_SIZE_M = 12.0
OCCLUDER_HALF_M = (0.2, 0.02, 1.25)
"""Half sizes (m) of the hall's occluder: a panel 0.4 m wide, 4 cm thick and 2.5 m tall (as the
walls), its width across the line of sight.  It is parked under the floor (unseen) unless
:func:`sample_occlusions` stands it between the camera and the target."""
OCCLUDER_PARKED = (HALL_SIZE_M / 2, HALL_SIZE_M / 2, -10.0)

HALL_MJCF = f"""<mujoco model="calibration_hall">
  <asset>
    <material name="mat_floor" rgba="0.6 0.6 0.6 1"/>
    <material name="mat_wall" rgba="0.85 0.85 0.8 1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="{HALL_SIZE_M / 2} {HALL_SIZE_M / 2} 0.1"
          pos="{HALL_SIZE_M / 2} {HALL_SIZE_M / 2} 0" material="mat_floor"/>
    <geom name="wall1" type="box" size="0.05 {HALL_SIZE_M / 2} 1.25"
          pos="0.05 {HALL_SIZE_M / 2} 1.25" material="mat_wall"/>
    <geom name="wall2" type="box" size="0.05 {HALL_SIZE_M / 2} 1.25"
          pos="{HALL_SIZE_M - 0.05} {HALL_SIZE_M / 2} 1.25" material="mat_wall"/>
    <geom name="wall3" type="box" size="{HALL_SIZE_M / 2} 0.05 1.25"
          pos="{HALL_SIZE_M / 2} 0.05 1.25" material="mat_wall"/>
    <geom name="wall4" type="box" size="{HALL_SIZE_M / 2} 0.05 1.25"
          pos="{HALL_SIZE_M / 2} {HALL_SIZE_M - 0.05} 1.25" material="mat_wall"/>
    <geom name="occluder" type="box" size="{" ".join(map(str, OCCLUDER_HALF_M))}"
          pos="{" ".join(map(str, OCCLUDER_PARKED))}" rgba="0.45 0.42 0.4 1"/>
  </worldbody>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class Conditions:
    """Sampled viewing conditions, NumPy arrays of length N.

    Robot base (x, y, yaw) and tilt (rad; pan is 0), target centre f32[N, 3] and yaw, and the
    conditions distance_m, off_axis_rad, facing_rad (signed), elevation_rad (of the target seen
    from the camera) and edge_m (the target centre's clearance inside the frame's nearest side
    plane, :func:`jaxsearch.geometry.edge_clearance`).
    """

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    tilt: np.ndarray
    target_pos: np.ndarray
    target_yaw: np.ndarray
    distance_m: np.ndarray
    off_axis_rad: np.ndarray
    facing_rad: np.ndarray
    elevation_rad: np.ndarray
    edge_m: np.ndarray


def sample_conditions(
    seed: int,
    n: int,
    fov_h: float = math.radians(66.0),
    fov_v: float = math.radians(50.0),
    distance_range_m: tuple[float, float] = (0.3, 4.0),
    max_facing_rad: float = math.radians(90.0),
    camera_height_m: float = 0.72,
    min_facing_rad: float = 0.0,
    edge_share: float = 0.0,
) -> Conditions:
    """N random viewing conditions in the hall: the robot in the middle with random heading and
    a tilt of the view grid (-20, 0, 20 deg); the target's centre at a uniform distance and at
    uniform horizontal / vertical angles that keep its bounding sphere inside the frustum (where
    they can), at least its half edge above the floor; its front turned by a uniform facing
    angle from the camera, |facing| uniform in [min_facing_rad, max_facing_rad].  A share
    ``edge_share`` of the samples instead puts the centre anywhere inside the frustum, so that
    the cube can be cut off by the frame's edge (the calibration of b's edge term)."""
    rng = np.random.default_rng(seed)
    half = TARGET_EDGE_M / 2
    out: dict[str, list] = {k: [] for k in Conditions.__dataclass_fields__}
    tilts = np.radians([-20.0, 0.0, 20.0])
    while len(out["x"]) < n:
        yaw = rng.uniform(-math.pi, math.pi)
        tilt = float(rng.choice(tilts))
        d = rng.uniform(*distance_range_m)
        # angles inside the frustum, the target's bounding sphere kept inside it
        margin = math.asin(min(1.0, half * math.sqrt(3.0) / d))
        if rng.random() < edge_share:
            margin = 0.0
        ah = rng.uniform(-1, 1) * max(fov_h / 2 - margin, 0.0)
        av = rng.uniform(-1, 1) * max(fov_v / 2 - margin, 0.0)
        ray_cam = np.array([math.tan(ah), math.tan(av), 1.0])
        ray_cam /= np.linalg.norm(ray_cam)
        az, ct, st = yaw, math.cos(tilt), math.sin(tilt)
        ca, sa = math.cos(az), math.sin(az)
        right = np.array([sa, -ca, 0.0])
        up = np.array([-st * ca, -st * sa, ct])
        fwd = np.array([ct * ca, ct * sa, st])
        direction = ray_cam[0] * right + ray_cam[1] * up + ray_cam[2] * fwd
        base = np.array([HALL_SIZE_M / 2, HALL_SIZE_M / 2])
        cam = np.array([base[0], base[1], camera_height_m])
        target = cam + d * direction
        if target[2] < half + 0.01 or target[2] > 2.3:
            continue
        bearing = math.atan2(cam[1] - target[1], cam[0] - target[0])
        facing = rng.choice([-1.0, 1.0]) * rng.uniform(min_facing_rad, max_facing_rad)
        horiz = math.hypot(*(target[:2] - cam[:2]))
        out["x"].append(base[0])
        out["y"].append(base[1])
        out["yaw"].append(yaw)
        out["tilt"].append(tilt)
        out["target_pos"].append(target)
        out["target_yaw"].append(bearing + facing)
        out["distance_m"].append(d)
        out["off_axis_rad"].append(math.acos(np.clip(ray_cam[2], -1, 1)))
        out["facing_rad"].append(facing)
        out["elevation_rad"].append(math.atan2(target[2] - cam[2], horiz))
        out["edge_m"].append(d * ray_cam)  # camera frame (right, up, forward): edge below
    cam_coords = jnp.asarray(np.asarray(out["edge_m"], np.float32).reshape(-1, 3))
    out["edge_m"] = np.asarray(geometry.edge_clearance(cam_coords, fov_h, fov_v))
    return Conditions(**{k: np.asarray(v, np.float32) for k, v in out.items()})


@dataclasses.dataclass(frozen=True)
class Occluders:
    """Where the hall's occluder panel stands for each of N frames: centre f32[N, 3] (m) and
    yaw f32[N] (rad; the panel's width along the yawed x axis); :data:`OCCLUDER_PARKED` for a
    frame without it."""

    pos: np.ndarray
    yaw: np.ndarray


def sample_occlusions(
    seed: int,
    n: int,
    distance_range_m: tuple[float, float] = (0.9, 3.0),
    max_facing_rad: float = math.radians(45.0),
) -> tuple[Conditions, Occluders]:
    """N viewing conditions with the whole cube in the frame (:func:`sample_conditions`, facing
    within ``max_facing_rad``) and, for each, the occluder panel standing on the floor across
    the horizontal line of sight at a uniform 35-65% of the way to the target, shifted sideways
    by a uniform offset up to its half width plus the cube's apparent half diagonal there plus
    5 cm: the cube from wholly hidden to wholly seen, most often in part."""
    cond = sample_conditions(
        seed, n, distance_range_m=distance_range_m, max_facing_rad=max_facing_rad
    )
    rng = np.random.default_rng([seed, 1])
    cam = np.stack([cond.x, cond.y], axis=1)
    to_target = cond.target_pos[:, :2] - cam
    horiz = np.linalg.norm(to_target, axis=1)
    u = to_target / horiz[:, None]
    t = rng.uniform(0.35, 0.65, n)
    reach = OCCLUDER_HALF_M[0] + TARGET_EDGE_M / math.sqrt(2.0) * t + 0.05
    side = rng.uniform(-1.0, 1.0, n) * reach
    normal = np.stack([-u[:, 1], u[:, 0]], axis=1)
    xy = cam + u * (t * horiz)[:, None] + normal * side[:, None]
    pos = np.concatenate([xy, np.full((n, 1), OCCLUDER_HALF_M[2])], axis=1)
    yaw = np.arctan2(normal[:, 1], normal[:, 0])  # the panel's width across the line of sight
    return cond, Occluders(pos=pos.astype(np.float32), yaw=yaw.astype(np.float32))


@functools.lru_cache(maxsize=4)
def _measure_fn(
    recognizer_config: RecognizerConfig, width: int, height: int, fov_h: float, occluded: bool
):
    """The jitted, vmapped render-and-recognize of the hall, one per setting: repeated
    :func:`measure` calls reuse its compilation.  Each frame also gives the target's visible
    fraction (its pixels with the occluder, over those without it: a second frame, rendered
    only when ``occluded``) and whether its centre's pixel shows it."""
    from jaxsearch.render import Renderer
    from jaxsearch.scenes import scene_from_xml

    renderer = Renderer(scene_from_xml(HALL_MJCF, "calibration_hall"), width, height, fov_h)
    recognizer = Recognizer(recognizer_config, renderer.intrinsics, width, height)
    panel, target = renderer.box_geom("occluder"), renderer.target_geom
    parked = jnp.asarray(OCCLUDER_PARKED, jnp.float32)

    def one(x, y, yaw, tilt, tpos, tyaw, opos, oyaw):
        frame, geoms = renderer.render_with_geoms(
            x, y, yaw, 0.0, tilt, tpos, tyaw, boxes=((panel, opos, oyaw),)
        )
        free = geoms
        if occluded:
            _, free = renderer.render_with_geoms(
                x, y, yaw, 0.0, tilt, tpos, tyaw, boxes=((panel, parked, 0.0),)
            )
        seen, whole = jnp.sum(geoms == target), jnp.sum(free == target)
        # the target centre's pixel (x right, y up, z forward; frame.pixel_rays inverted)
        c = jnp.matmul(frame.cam_axes, tpos - frame.cam_pos, precision=jax.lax.Precision.HIGHEST)
        fx, fy, cx, cy = (frame.intrinsics[i] for i in range(4))
        col = jnp.clip(jnp.floor(cx + fx * c[0] / c[2]).astype(jnp.int32), 0, width - 1)
        row = jnp.clip(jnp.floor(cy - fy * c[1] / c[2]).astype(jnp.int32), 0, height - 1)
        centre_seen = geoms[row, col] == target
        return recognizer(frame.rgb, frame.depth), seen / jnp.maximum(whole, 1), centre_seen

    return jax.jit(jax.vmap(one))


def measure(
    conditions: Conditions,
    recognizer_config: RecognizerConfig | None = None,
    width: int = 160,
    height: int = 120,
    fov_h: float = math.radians(66.0),
    chunk: int = 128,
    progress: bool = False,
    occluders: Occluders | None = None,
) -> dict[str, np.ndarray]:
    """Render every condition in the hall and recognize; a dict of columns (the conditions plus
    ``detected``, ``score``, the recognizer's ``estimated_distance_m``, the cube's
    ``visible_fraction`` (its pixels over those it has without the occluder; 1 when nothing
    hides it, 0 when it is out of the frame) and ``centre_seen`` (its centre's pixel shows it)).
    ``occluders``: where the occluder panel stands per frame (:func:`sample_occlusions`);
    parked out of sight when None."""
    rc = recognizer_config or RecognizerConfig()
    run = _measure_fn(rc, width, height, float(fov_h), occluders is not None)
    n = len(conditions.x)
    if occluders is None:
        occluders = Occluders(
            pos=np.tile(np.asarray(OCCLUDER_PARKED, np.float32), (n, 1)),
            yaw=np.zeros(n, np.float32),
        )
    if len(occluders.pos) != n:
        raise ValueError(f"occluders: {len(occluders.pos)} given for {n} conditions")
    columns = {
        **{f: getattr(conditions, f) for f in ("x", "y", "yaw", "tilt", "target_pos")},
        "target_yaw": conditions.target_yaw,
        "occluder_pos": occluders.pos,
        "occluder_yaw": occluders.yaw,
    }
    parts = []
    starts = range(0, n, chunk)
    if progress:
        from tqdm import tqdm

        starts = tqdm(starts, desc="calibration frames", unit="chunk")
    for s in starts:
        idx = np.arange(s, s + chunk) % n  # pad the last chunk: one compilation
        args = [jnp.asarray(v[idx]) for v in columns.values()]
        res = jax.device_get(run(*args))
        keep = min(chunk, n - s)
        parts.append(jax.tree.map(lambda a, keep=keep: np.asarray(a)[:keep], res))
    cols = {k: v for k, v in dataclasses.asdict(conditions).items() if k != "target_pos"}
    cols["target_z"] = conditions.target_pos[:, 2]
    cols["detected"] = np.concatenate([p[0].detected for p in parts])
    cols["score"] = np.concatenate([p[0].score for p in parts])
    cols["estimated_distance_m"] = np.concatenate([p[0].distance_m for p in parts])
    cols["visible_fraction"] = np.concatenate([p[1] for p in parts]).astype(np.float32)
    cols["centre_seen"] = np.concatenate([p[2] for p in parts])
    return cols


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
