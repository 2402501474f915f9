"""The renderer's ray casting: ``jaxsearch.raycast.cast`` against ``mjx.ray`` on the same scene.

    python experiments/raycast_speed.py --scenes office1 office2 office3 --json out.json

For each scene, in one process: both casters cast the pixel rays of the same frames (160 x 120,
random poses at the scene's candidate positions, ``--frames`` frames 2 at a time as the CPU
search renders them, ``lax.map``), after MJX forward kinematics of the camera for ``mjx.ray``
(as the former renderer did) and the analytic camera pose for ``cast``.  Printed: the first
call (trace + compile + run), the time per frame after it, and the share of pixels on which the
two agree about the hit geom.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np


def timed(fn, *args, repeats: int = 5):
    """(first call s, mean s of ``repeats`` further calls, output)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(fn(*args))
    return first, (time.perf_counter() - t0) / repeats, out


def scene_row(scene_name: str, frames: int, seed: int) -> dict:
    """Both casters on ``frames`` random frames of one scene: first-call and per-frame times."""
    from jaxsearch import raycast
    from jaxsearch.config import StaticConfig
    from jaxsearch.render import Renderer
    from jaxsearch.scene_world import voxelize
    from jaxsearch.scenes import load
    from jaxsearch.scenes.mjcf_write import with_movable_target
    from jaxsearch.scenes.robot import RobotKinematics, mjx_module

    mjx = mjx_module()
    scene = load(scene_name)
    world = voxelize(scene, StaticConfig())
    renderer = Renderer(scene)
    kin = RobotKinematics(with_movable_target(scene.xml, scene.target_pos, scene.target_yaw))
    rng = np.random.default_rng(seed)
    xy = np.asarray(world.positions)[rng.integers(world.num_positions, size=frames)]
    angles = [rng.uniform(-np.pi, np.pi, (frames, 2)), rng.uniform(-0.5, 0.3, frames)]
    poses = jnp.asarray(np.column_stack([xy, *angles]), jnp.float32)

    def rays(axes):
        dirs = renderer._rays @ axes
        return dirs / jnp.linalg.norm(dirs, axis=-1, keepdims=True)

    def with_mjx(p):
        d = kin.data(*p)
        cam, xmat = d.cam_xpos[kin.eye_id], d.cam_xmat[kin.eye_id]
        axes = jnp.stack([xmat[:, 0], xmat[:, 1], -xmat[:, 2]])
        ray = jax.vmap(lambda v: mjx.ray(kin.model, d, cam, v, bodyexclude=kin.robot_body_ids))
        return ray(rays(axes))

    def with_cast(p):
        cam, axes = renderer.camera_pose(*p)
        return raycast.cast(renderer.primitives, cam, rays(axes))

    results = {}
    for name, one in (("mjx", with_mjx), ("cast", with_cast)):
        fn = jax.jit(lambda ps, one=one: jax.lax.map(one, ps, batch_size=2))
        results[name] = timed(fn, poses)
    hits = [np.asarray(results[k][2][1]) for k in ("mjx", "cast")]
    return {
        "scene": scene_name,
        "geoms": sum(int(g.active.sum()) for g in renderer.primitives),
        **{f"{k}_first_s": v[0] for k, v in results.items()},
        **{f"{k}_ms_per_frame": 1e3 * v[1] / frames for k, v in results.items()},
        "agree": float(np.mean(hits[0] == hits[1])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["office1", "office2", "office3"])
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    rows = []
    print(f"backend {jax.default_backend()}, {a.frames} frames of 160 x 120 per call")
    print("scene    geoms  mjx_first_s  cast_first_s  mjx_ms/frame  cast_ms/frame  ratio  agree")
    for scene_name in a.scenes:
        row = scene_row(scene_name, a.frames, a.seed)
        rows.append(row)
        ratio = row["mjx_ms_per_frame"] / row["cast_ms_per_frame"]
        print(
            f"{scene_name:8s} {row['geoms']:5d} {row['mjx_first_s']:12.1f} "
            f"{row['cast_first_s']:13.1f} {row['mjx_ms_per_frame']:13.1f} "
            f"{row['cast_ms_per_frame']:14.1f} {ratio:6.2f} {row['agree']:6.4f}",
            flush=True,
        )
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"backend": jax.default_backend(), "frames": a.frames, "rows": rows}, f,
                      indent=1)  # fmt: skip


if __name__ == "__main__":
    main()
