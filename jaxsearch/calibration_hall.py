"""The calibration hall and its frames: where the target (and an occluder) stand, rendered and
recognized (``jaxsearch.calibration`` fits b to the rows).

:func:`measure` renders the target in an empty hall (``HALL_MJCF``: floor and four textured
walls, and an occluder panel parked out of sight) at the conditions :func:`sample_conditions`
draws (random distances, off-axis angles, facing angles, elevations; a share with the centre
anywhere in the frame, so that its edge cuts the cube off), runs the recognizer on every frame
and returns one row per frame.  :func:`sample_occlusions` stands the occluder panel between
camera and target so that it hides a random part of the cube; :func:`measure` then also returns
the cube's visible fraction and whether its centre is seen.

Conditions (per sample): ``distance_m`` from the optical centre to the target's centre,
``off_axis_rad`` angle between the optical axis and the direction to the target's centre,
``facing_rad`` angle between the target's front normal and the horizontal direction to the
camera, ``elevation_rad`` and ``edge_m`` as in :class:`Conditions`.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import geometry
from jaxsearch.recognizer import TARGET_EDGE_M, Recognizer, RecognizerConfig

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
        probes = geometry.cube_probe_points(tpos[None], TARGET_EDGE_M / 2)[0]
        half = jnp.asarray(OCCLUDER_HALF_M, jnp.float32)
        points = jnp.concatenate([tpos[None], probes])
        clear = segments_miss_box(frame.cam_pos, points, opos, half, oyaw)
        lines = (clear[0], jnp.mean(clear[1:].astype(jnp.float32)))
        return recognizer(frame.rgb, frame.depth), seen / jnp.maximum(whole, 1), centre_seen, lines

    return jax.jit(jax.vmap(one))


def segments_miss_box(
    start: jax.Array, ends: jax.Array, centre: jax.Array, half: jax.Array, yaw: jax.Array
) -> jax.Array:
    """bool[K]: the segments from ``start`` f32[3] to each of ``ends`` f32[K, 3] (m) pass by
    the box of half sizes ``half`` f32[3] centred on ``centre`` and turned by ``yaw`` (rad)
    about z (the slab test in the box's frame; a segment touching it counts as blocked)."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    to_box = jnp.asarray([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    p0 = jnp.matmul(to_box, start - centre, precision=jax.lax.Precision.HIGHEST)
    p1 = jnp.matmul(ends - centre, to_box.T, precision=jax.lax.Precision.HIGHEST)
    step = p1 - p0
    tiny = jnp.where(step >= 0, 1e-12, -1e-12)
    inv = 1.0 / jnp.where(jnp.abs(step) < 1e-12, tiny, step)
    t1, t2 = (-half - p0) * inv, (half - p0) * inv
    enter = jnp.max(jnp.minimum(t1, t2), axis=-1)
    leave = jnp.min(jnp.maximum(t1, t2), axis=-1)
    return ~((leave >= enter) & (leave >= 0.0) & (enter <= 1.0))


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
    hides it, 0 when it is out of the frame), ``centre_seen`` (its centre's pixel shows it),
    ``centre_clear`` (the segment from the optical centre to the cube's centre misses the
    occluder) and ``probe_fraction`` (the share of the cube's eight probe points,
    :func:`jaxsearch.geometry.cube_probe_points`, whose segments miss it): the last two are
    what the search's model sees of a target, its voxel's line of sight and ``probes_seen``).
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
    cols["centre_clear"] = np.concatenate([p[3][0] for p in parts])
    cols["probe_fraction"] = np.concatenate([p[3][1] for p in parts]).astype(np.float32)
    return cols
