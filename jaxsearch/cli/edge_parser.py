"""The parsers of ``jaxsearch render``, ``robot`` and ``view``: the commands at the edge (a
camera, a robot, a 3D viewer), built without importing JAX like the rest of the parser."""

from __future__ import annotations

from jaxsearch.cli.arguments import add_model_args, add_params_file, command
from jaxsearch.cli.spec import (
    DEFAULT_POLICY,
    POLICY_NAMES,
)

__all__ = ["add_render", "add_robot", "add_view"]


def add_render(sub) -> None:
    ren = sub.add_parser(
        "render",
        help="render one RGB-D frame from the robot camera to PNG",
        description="Render the robot camera's view; writes OUT (colour) and OUT_depth (depth).",
    )
    ren.add_argument("--scene", default="office1", help="scene name or MJCF path (default office1)")
    ren.add_argument(
        "--pose", type=float, nargs=3, metavar=("X", "Y", "YAW"), help="base pose: m, m, deg"
    )
    ren.add_argument("--pan", type=float, default=0.0, help="pan (deg)")
    ren.add_argument("--tilt", type=float, default=0.0, help="tilt (deg)")
    ren.add_argument("--size", type=int, nargs=2, default=(160, 120), metavar=("W", "H"))
    ren.add_argument("--out", default="frame.png", help="colour PNG; depth goes to *_depth.png")
    ren.set_defaults(func=command("jaxsearch.cli.commands", "cmd_render"))


def add_robot(sub) -> None:
    rob = sub.add_parser(
        "robot",
        help="real-robot sessions: run, record in the simulator, replay",
        description="Sessions that drive a robot with the simulator's own functions.",
    )
    rsub = rob.add_subparsers(dest="robot_command", required=True)
    run = rsub.add_parser("run", help="a session with the console driver and a camera")
    run.add_argument("--config", required=True, help="session JSON (see jaxsearch.robot.cli)")
    run.set_defaults(func=command("jaxsearch.robot.cli", "cmd_run"))
    rec = rsub.add_parser("record-sim", help="record a session with the simulator driver")
    rec.add_argument("--scene", default="office1", help="built-in scene or MJCF path")
    rec.add_argument("--steps", type=int, default=None, help="stop after N decisions")
    rec.add_argument("--out", required=True, help="new session folder")
    rec.add_argument("--seed", type=int, default=0)
    rec.add_argument("--placement", type=int, default=0, help="episode number of the seed")
    rec.add_argument("--max-actions", type=int, default=60)
    rec.add_argument("--attention", action="store_true", help="saliency update after each look")
    rec.add_argument(
        "--mcap", default=None, help="also write the session as this MCAP file (jaxsearch[ros])"
    )
    rec.set_defaults(func=command("jaxsearch.robot.cli", "cmd_record_sim"))
    rep = rsub.add_parser("replay", help="re-run a session's decisions from its frames")
    rep.add_argument("folder", help="a session folder, or a bag exported from one")
    rep.add_argument(
        "--commanded-pose",
        action="store_true",
        help="pose a bag's frames by the commands, not by its tf",
    )
    rep.set_defaults(func=command("jaxsearch.robot.cli", "cmd_replay"))
    exp = rsub.add_parser(
        "export",
        help="write a session as an MCAP file or a ROS bag (needs jaxsearch[ros])",
        description="A session folder as ROS messages: frames, camera info, tf, the robot's "
        "pose, each decision and the belief as a PointCloud2 (docs/robot.md).",
    )
    exp.add_argument("folder", help="a session folder")
    exp.add_argument("--out", required=True, help="the bag: FILE.mcap, FILE.bag or a folder")
    exp.add_argument(
        "--format",
        choices=("mcap", "ros2", "ros2-sqlite3", "ros1"),
        default=None,
        help="default: from --out (.mcap, .bag, else a ROS 2 bag folder with MCAP storage)",
    )
    exp.add_argument("--no-belief", action="store_true", help="leave out the belief clouds")
    exp.set_defaults(func=command("jaxsearch.robot.cli", "cmd_export"))


def add_view(sub) -> None:
    view = sub.add_parser(
        "view",
        help="a 3D recording of a search for the Rerun viewer (.rrd; needs jaxsearch[viz])",
        description="Write one episode (or a robot session) as a Rerun recording: obstacles, "
        "the belief over time, the robot, its camera frustum, frames and saliency "
        "(docs/view3d.md). Open it with `rerun FILE.rrd`.",
    )
    view.add_argument("--out", default="search.rrd", help="the recording (.rrd)")
    view.add_argument("--session", default=None, help="a robot session folder instead of a run")
    view.add_argument("--scene", default="office1", help="scene name or MJCF path (office1)")
    view.add_argument("--seed", type=int, default=0, help="the run's base seed")
    view.add_argument("--episode", type=int, default=0, help="the episode of the run to show")
    view.add_argument(
        "--mode",
        choices=("abstract", "rendered"),
        default="rendered",
        help="rendered (default): frames and saliency; abstract: beliefs and poses only",
    )
    view.add_argument("--policy", choices=POLICY_NAMES, default=DEFAULT_POLICY)
    view.add_argument(
        "--share",
        type=float,
        default=0.01,
        help="belief voxels shown: p >= SHARE x the largest p (default 0.01)",
    )
    view.add_argument(
        "--max-points", type=int, default=20000, help="at most this many belief voxels a step"
    )
    add_params_file(view)
    add_model_args(view)
    view.set_defaults(func=command("jaxsearch.cli.commands", "cmd_view"))
