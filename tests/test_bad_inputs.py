"""Bad input gets a one-line error naming what is wrong (exit 2 from the command), never a
silently wrong result (issue 23's catalogue; more cases join as they are fixed)."""

import jax
import numpy as np
import pytest

from jaxsearch import sim
from jaxsearch.cli import main
from jaxsearch.config import ConfigError
from jaxsearch.errors import SceneError


def run_cli(args, capsys) -> tuple[int, str]:
    code = main(args)
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize("seed", [-1, 1 << 32, (1 << 63) - 1, 1 << 64, 2.5, True])
def test_seeds_beyond_the_keys_32_bits_are_refused_not_aliased(seed):
    with pytest.raises(ConfigError, match=r"seed = .*; allowed an int in \[0, 4294967295\]"):
        sim.run_key(seed)


def test_the_largest_seed_has_its_own_key():
    top = np.asarray(jax.random.key_data(sim.run_key(sim.MAX_SEED)))
    zero = np.asarray(jax.random.key_data(sim.run_key(0)))
    assert not np.array_equal(top, zero)


@pytest.mark.parametrize("command", ["run --scene room --voxel-mm 100 --episodes 2", "table1"])
def test_the_commands_refuse_an_aliasing_seed(command, capsys, tmp_path):
    args = command.split() + ["--seed", str(1 << 32), "--out", str(tmp_path / "o.parquet")]
    if command == "table1":
        args[-1] = str(tmp_path / "t1")
    code, err = run_cli(args, capsys)
    assert code == 2 and "seed = 4294967296; allowed an int in [0, 4294967295]" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_table1_refuses_a_scene_named_twice(capsys, tmp_path):
    args = ["table1", "--scenes", "office1", "office1", "--out", str(tmp_path / "t1")]
    code, err = run_cli(args, capsys)
    assert code == 2 and "office1 given more than once" in err
    assert not (tmp_path / "t1").exists()  # refused before any work


def _run(world, config, n, folder, resume=False, seed=0):
    from jaxsearch.config import Params
    from jaxsearch.montecarlo import run_monte_carlo

    return run_monte_carlo(
        world, config, Params(), n, seed, chunk=4, checkpoint_dir=folder, resume=resume,
        progress=False,
    )  # fmt: skip


def test_resume_refuses_another_episode_count_and_names_it(coarse_room, coarse_config, tmp_path):
    _run(coarse_room, coarse_config, 6, tmp_path / "c")
    with pytest.raises(ValueError, match=r"cannot resume: .* other episodes; use a fresh"):
        _run(coarse_room, coarse_config, 8, tmp_path / "c", resume=True)


def test_a_damaged_chunk_is_computed_again_not_trusted(
    coarse_room, coarse_config, tmp_path, capsys
):
    from jaxsearch import results

    want = _run(coarse_room, coarse_config, 12, tmp_path / "c")
    chunk = tmp_path / "c" / "chunk-000000004.parquet"
    cols = results.read_table(chunk)
    results.write_parquet({k: v[:2] for k, v in cols.items()}, chunk)  # 2 of its 4 rows
    (tmp_path / "c" / "chunk-000000008.parquet").write_bytes(b"not parquet")
    capsys.readouterr()
    got = _run(coarse_room, coarse_config, 12, tmp_path / "c", resume=True)
    err = capsys.readouterr().err
    assert "chunk-000000004.parquet is damaged (its checksum" in err
    assert "chunk-000000008.parquet is damaged (it cannot be read" in err
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)


def test_chunks_without_their_run_record_are_not_reused(coarse_room, coarse_config, tmp_path):
    _run(coarse_room, coarse_config, 8, tmp_path / "c", seed=1)
    (tmp_path / "c" / "run.json").unlink()
    with pytest.raises(FileExistsError, match="chunk files but no run.json"):
        _run(coarse_room, coarse_config, 8, tmp_path / "c", seed=2)


def test_process_flags_without_a_coordinator_are_refused(capsys, tmp_path):
    args = ["run", "--scene", "room", "--num-processes", "2", "--process-id", "1"]
    code, err = run_cli(args + ["--out", str(tmp_path / "o.parquet")], capsys)
    assert code == 2 and "need --coordinator" in err


def test_an_unreachable_coordinator_fails_with_its_address_not_a_hang(tmp_path):
    import socket
    import subprocess
    import sys

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = [sys.executable, "-m", "jaxsearch.cli", "run", "--scene", "room", "--voxel-mm", "100",
           "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", "1",
           "--coordinator-timeout", "5", "--out", str(tmp_path / "o.parquet")]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"waiting for all 2 processes at the coordinator 127.0.0.1:{port}" in proc.stderr
    assert f"the coordinator 127.0.0.1:{port} did not answer within 5 s" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    "p, p_out, b, match",
    [
        ([0.5, 0.4], 0.1, [1.2, 0.0], r"bayes_update: b spans \[0, 1.2\]; allowed finite values"),
        ([0.5, -0.1], 0.6, [0.2, 0.0], r"bayes_update: p spans \[-0.1, 0.5\]"),
        ([0.5, np.nan], 0.1, [0.2, 0.0], r"bayes_update: p spans .*allowed finite"),
        ([0.5, 0.4], 0.1, [[0.2], [0.1]], r"b has shape \(2, 1\), p \(2,\); they must match"),
        ([0.5, 0.5], 0.0, [1.0, 1.0], r"the look leaves no mass .* 0 / 0"),
        ([0.5, 0.4], [0.1], [0.2, 0.1], r"p_out must be a scalar"),
    ],
)
def test_an_eager_bayes_update_checks_its_arguments(p, p_out, b, match):
    from jaxsearch.belief import bayes_update

    with pytest.raises(ConfigError, match=match):
        bayes_update(np.asarray(p, np.float32), np.asarray(p_out, np.float32), np.asarray(b))


def test_a_jitted_update_checks_nothing_and_an_eager_valid_one_agrees():
    from jaxsearch.belief import bayes_update, saliency_update

    p, b = np.array([0.5, 0.4], np.float32), np.array([0.2, 0.0], np.float32)
    eager = bayes_update(p, np.float32(0.1), b)
    jitted = jax.jit(bayes_update)(p, np.float32(0.1), b)
    np.testing.assert_allclose(eager[0], jitted[0], rtol=1e-6)
    with pytest.raises(ConfigError, match="saliency_update: kappa spans"):
        saliency_update(p, np.float32(0.1), np.zeros(2, np.float32), np.float32(-1.0))


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--pose", "nan", "nan", "nan"], "--pose: nan is not a finite number"),
        (["--pan", "inf"], "--pan: inf is not a finite number"),
        (["--pose", "50", "1", "0"], "--pose 50.0 1.0: outside the scene's region"),
        (["--size", "4", "4"], "--size 4 4: width and height must be >= 8"),
    ],
)
def test_render_refuses_a_pose_it_cannot_render(extra, message, capsys, tmp_path):
    code, err = run_cli(
        ["render", "--scene", "room", "--out", str(tmp_path / "f.png"), *extra], capsys
    )
    assert code == 2 and message in err and not (tmp_path / "f.png").exists()


def test_render_refuses_an_output_it_cannot_write_before_rendering(capsys, tmp_path):
    code, err = run_cli(["render", "--scene", "room", "--out", str(tmp_path / "f.txt")], capsys)
    assert code == 2 and "use a .png file name" in err


@pytest.mark.parametrize("where", ["under_a_file", "a_directory"])
def test_an_output_that_cannot_be_written_is_refused_before_any_work(where, capsys, tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir.parquet").mkdir()
    out = tmp_path / "file" / "o.parquet" if where == "under_a_file" else tmp_path / "dir.parquet"
    args = ["run", "--scene", "room", "--voxel-mm", "100", "--episodes", "2", "--out", str(out)]
    code, err = run_cli(args, capsys)
    assert code == 2 and ("is a file, not a folder" in err or "is a directory" in err)
    assert "scene room" not in err  # refused before the world was built


def test_results_are_written_with_the_users_umask(tmp_path):
    import os

    from jaxsearch import results

    old = os.umask(0o022)
    try:
        results.write_json({"a": 1}, tmp_path / "r.json")
    finally:
        os.umask(old)
    assert (tmp_path / "r.json").stat().st_mode & 0o777 == 0o644


def test_a_region_that_starts_below_the_floor_places_targets_on_the_floor():
    """The floor is at world z = 0 whatever the region's bottom: targets rest on it (or on an
    obstacle), never in the air below it; the robot's floor map ignores what lies below."""
    from jaxsearch.config import StaticConfig
    from jaxsearch.world import build_world_from_grid

    cfg = StaticConfig(voxel_size_m=0.1)
    occ = np.zeros((30, 30, 25), bool)  # z from -0.5 to 2.0 m
    occ[10:14, 10:14, 5:9] = True  # a 0.4 m box standing on the floor (z 0 .. 0.4)
    occ[:, :, 0] = True  # solid ground under the floor, 0.4 m down: blocks nothing
    world = build_world_from_grid(occ, np.array([0.0, 0.0, -0.5]), 0.1, cfg, "pit")
    z = np.asarray(world.admissible_centers)[:, 2]
    assert z.min() >= cfg.target_height_band_m[0] - 1e-6 and z.min() > 0
    on_box = z > 0.4  # the others rest on the floor
    assert np.all(z[~on_box] <= cfg.support_band_m + 1e-6)
    assert np.all(z[on_box] <= 0.4 + cfg.support_band_m + 1e-6)
    assert world.num_positions > 4  # the ground below the floor did not block the robot
    same = build_world_from_grid(occ[:, :, 5:], np.zeros(3), 0.1, cfg, "flat")
    np.testing.assert_allclose(np.sort(z), np.sort(np.asarray(same.admissible_centers)[:, 2]))


@pytest.mark.parametrize(
    "cfg, message",
    [
        ({"scene": "room", "attention": "false", "camera": {"kind": "rgbd"}},
         "attention: expected bool, got 'false'"),
        ({"scene": "room", "start_positon": 1, "camera": {"kind": "rgbd"}},
         "start_positon: unknown key"),
        ({"scene": "room", "start_position": 1.7, "camera": {"kind": "rgbd"}},
         "start_position: expected int, got 1.7"),
        ({"scene": "room", "start_position": -1, "camera": {"kind": "rgbd"}},
         "start_position = -1; allowed an int >= 0"),
        ({"scene": "room", "camera": {"kind": "stereo", "left": "0"}},
         "camera.left: expected int or NoneType, got '0'"),
        ({"scene": "room", "camera": {"kind": "rgbd", "intrinsics": [500, 500, 80]}},
         "camera.intrinsics = [500, 500, 80]; expected [fx, fy, cx, cy]"),
        ({"scene": "room", "camera": {"kind": "usb"}}, "camera.kind = 'usb'; allowed"),
        ({"camera": {"kind": "rgbd"}}, "needs one of 'scene'"),
        ([1, 2], "expected an object"),
    ],
)  # fmt: skip
def test_robot_json_is_checked_against_its_schema(cfg, message, capsys, tmp_path):
    import json

    path = tmp_path / "robot.json"
    path.write_text(json.dumps(cfg))
    code, err = run_cli(["robot", "run", "--config", str(path)], capsys)
    assert code == 2 and message in err, err


def test_replay_of_an_empty_session_is_not_a_success(capsys, tmp_path):
    import json

    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "session.json").write_text(json.dumps({"scene": "office1"}))
    (folder / "decisions.jsonl").write_text("")
    code, err = run_cli(["robot", "replay", str(folder)], capsys)
    assert code == 2 and "holds no decision: nothing to replay" in err


def test_a_session_folder_left_by_a_failed_start_can_be_used_again(tmp_path):
    from jaxsearch.robot.session import SessionError, SessionLog

    SessionLog(tmp_path / "s", {"scene": "room"})  # failed before its first decision
    log = SessionLog(tmp_path / "s", {"scene": "room"})  # the retry takes the folder
    (log.folder / "decisions.jsonl").write_text('{"step": 0}\n')
    with pytest.raises(SessionError, match="already holds a session"):
        SessionLog(tmp_path / "s", {"scene": "room"})


def test_a_region_too_large_for_the_machine_is_refused_with_its_numbers():
    from jaxsearch.errors import SceneError
    from jaxsearch.scenes import resolve
    from jaxsearch.scenes.mjcf import check_grid_size

    scene = resolve("room")  # 4 x 3 x 2 m: 192 000 voxels at 50 mm
    assert check_grid_size(scene, 0.05) == 192_000
    with pytest.raises(SceneError, match=r"4 x 3 x 2 m region at 50 mm voxels is 1.92e\+05 voxels"):
        check_grid_size(scene, 0.05, memory_bytes=1 << 20)


def test_more_episodes_than_their_rows_fit_are_refused_before_any_work(capsys, tmp_path):
    code, err = run_cli(
        ["run", "--episodes", str(10**12), "--out", str(tmp_path / "o.parquet")], capsys
    )
    assert code == 2 and "--episodes = 1000000000000: their rows take about" in err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--facing-deg", "200"], "--facing-deg = 200.0: Params.facing_limit_rad"),
        (["--voxel-mm", "2"], "--voxel-mm = 2.0: StaticConfig.voxel_size_m"),
        (["--d-max", "9"], "--d-max = 9.0: "),
        (["--scene", "random:1:nanxnan"], "width and depth nan x nan m; allowed finite"),
        (["--scene", "nowhere"], "built-in scenes: floor, hall, office, office1, office2"),
        (["--expected", "--mode", "rendered"], "--expected with --mode rendered: abstract mode"),
    ],
)
def test_run_errors_name_the_flag_and_its_unit(args, message, capsys, tmp_path):
    code, err = run_cli(["run", *args, "--out", str(tmp_path / "o.parquet")], capsys)
    assert code == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1


def test_a_full_disk_is_one_line_and_the_finished_chunks_stay(monkeypatch, capsys, tmp_path):
    import errno

    from jaxsearch import results

    def full(cols, path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(results, "write_parquet", full)
    out = tmp_path / "o.parquet"
    args = ["run", "--scene", "room", "--voxel-mm", "100", "--episodes", "4", "--chunk", "2",
            "--quiet", "--out", str(out)]  # fmt: skip
    code, err = run_cli(args, capsys)
    assert code == 2 and "No space left on device" in err and "Traceback" not in err
    assert len(list((tmp_path / "o.parquet.chunks").glob("chunk-*.parquet"))) == 2


def test_a_user_mjcf_whose_target_sits_inside_an_obstacle_is_refused():
    from jaxsearch.errors import SceneError
    from jaxsearch.scenes import scene_from_xml

    xml = """<mujoco><asset><material name="m" rgba="1 1 1 1"/></asset><worldbody>
      <geom name="floor" type="plane" size="5 5 0.1" material="m"/>
      <geom name="desk" type="box" pos="2 2 0.4" size="0.5 0.5 0.4" material="m"/>
      <body name="target" pos="2 2 0.5"><geom type="box" size="0.15 0.15 0.15" material="m"
        contype="0" conaffinity="0"/></body>
    </worldbody></mujoco>"""
    with pytest.raises(SceneError, match=r"the target cube at \(2.0, 2.0, 0.5\) reaches into desk"):
        scene_from_xml(xml, "bad")
    ok = xml.replace('pos="2 2 0.5"', 'pos="2 2 0.95"')
    assert scene_from_xml(ok, "good").target_pos == pytest.approx((2.0, 2.0, 0.95))


# ------------------------------------------------- more of the catalogue: commands and files


def _files(tmp_path):
    (tmp_path / "bad.xml").write_text("not xml")
    (tmp_path / "empty.xml").write_text("")
    (tmp_path / "badjson.json").write_text('{"scene": "office1", "out": ')


@pytest.mark.parametrize(
    "command, message",
    [
        ("run --episodes 0", "--episodes = 0"),
        ("run --chunk -1 --episodes 4", "--chunk = -1"),
        ("run --out {tmp}/r.txt --episodes 2", "r.txt: use a .parquet or .csv"),
        ("run --scene {tmp}/nosuch.xml", "nosuch.xml"),
        ("run --scene {tmp}/bad.xml", "bad.xml"),
        ("run --scene {tmp}/empty.xml", "empty.xml"),
        ("run --scene random:1:0x5", "random:1:0x5"),
        ("run --max-actions 0", "--max-actions = 0"),
        ("run --theta-move 1.5", "--theta-move = 1.5"),
        ("run --voxel-mm 0", "--voxel-mm = 0.0"),
        ("run --devices 0 --episodes 2 --voxel-mm 100 --scene room", "--devices = 0"),
        ("table1 --episodes 0", "--episodes = 0"),
        ("table1 --chunk 0", "--chunk = 0"),
        ("table1 --scenes nosuch", "nosuch"),
        ("robot replay {tmp}/nothere", "nothere"),
        ("robot run --config {tmp}/missing.json", "missing.json"),
        ("robot run --config {tmp}/badjson.json", "badjson.json"),
        ("robot record-sim --steps 0 --out {tmp}/s1", "--steps = 0"),
        ("merge {tmp}/nothere.parquet --out {tmp}/m.parquet", "nothere.parquet"),
        ("render --size 4 4 --out {tmp}/f.png", "--size 4 4"),
        ("render --scene {tmp}/bad.xml --out {tmp}/f.png", "bad.xml"),
    ],
)
def test_a_command_with_bad_input_says_what_in_one_line(command, message, capsys, tmp_path):
    _files(tmp_path)
    args = command.format(tmp=tmp_path).split()
    if args[0] in ("run", "table1") and "--out" not in args:
        args += ["--out", str(tmp_path / ("t1" if args[0] == "table1" else "o.parquet"))]
    code, err = run_cli(args, capsys)
    assert code == 2, err
    assert message in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_a_corrupt_run_record_is_named_when_resuming(coarse_room, coarse_config, tmp_path):
    _run(coarse_room, coarse_config, 4, tmp_path / "c")
    (tmp_path / "c" / "run.json").write_text('{"episodes": ')
    with pytest.raises(ValueError, match=r"run\.json cannot be read .*use a fresh output"):
        _run(coarse_room, coarse_config, 4, tmp_path / "c", resume=True)


def test_a_stale_temporary_and_an_empty_chunk_do_not_change_the_resumed_rows(
    coarse_room, coarse_config, tmp_path, capsys
):
    """What a killed write leaves (a temporary file, a zero-byte chunk) is ignored or computed
    again; the resumed rows equal the uninterrupted run's."""
    want = _run(coarse_room, coarse_config, 8, tmp_path / "c")
    (tmp_path / "c" / "chunk-000000004.parquet").write_bytes(b"")
    (tmp_path / "c" / "chunk-000000004.parquet.tmp").write_bytes(b"half a chunk")
    got = _run(coarse_room, coarse_config, 8, tmp_path / "c", resume=True)
    assert "chunk-000000004.parquet is damaged" in capsys.readouterr().err
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)


# ------------------------------------------------- more of the catalogue: the Python API


def test_the_python_api_refuses_bad_arguments_naming_them(coarse_room, coarse_config):
    from jaxsearch.config import Params

    key = jax.random.key(0)
    with pytest.raises(ConfigError, match=r"num_episodes = 0 must be an int >= 1"):
        sim.run_episodes(key, coarse_room, coarse_config, Params(), 0)
    with pytest.raises(ConfigError, match=r"first_episode = -1 must be an int >= 0"):
        sim.run_episodes(key, coarse_room, coarse_config, Params(), 2, first_episode=-1)
    with pytest.raises(ConfigError, match=r"Params\.theta_move = nan must be finite"):
        Params(theta_move=float("nan"))
    with pytest.raises(ConfigError, match="one value per episode"):
        sim.placement_draws(key, coarse_room, coarse_config, Params(), [0, 1], [0], [0.0, 0.0])
    with pytest.raises(ConfigError, match=r"start_position must lie in \[0, "):
        sim.placement_draws(key, coarse_room, coarse_config, Params(), [10**6], [0], [0.0])
    with pytest.raises(ConfigError, match="params must be a Params"):
        sim.run_episodes(key, coarse_room, coarse_config, {"theta_move": 0.1}, 2)


def test_the_model_switches_of_issue_24_name_their_allowed_values(coarse_room):
    """The saliency rule, the projection rule and a World cut to a support set refuse what
    they do not know, naming the field and what is allowed."""
    from jaxsearch.attention import AttentionConfig
    from jaxsearch.config import StaticConfig
    from jaxsearch.world import restrict

    with pytest.raises(ConfigError, match=r"StaticConfig\.saliency_rule = 'sum'; allowed"):
        StaticConfig(saliency_rule="sum")
    with pytest.raises(ValueError, match=r"AttentionConfig\.projection = 'ray'; allowed"):
        AttentionConfig(projection="ray")
    with pytest.raises(ValueError, match=r"AttentionConfig\.target_half_m = 0\.0; allowed"):
        AttentionConfig(target_half_m=0.0)
    with pytest.raises(ValueError, match=r"keep has shape \(3,\)"):
        restrict(coarse_room, np.ones(3, bool))
    with pytest.raises(SceneError, match="no admissible voxel is kept"):
        restrict(coarse_room, np.zeros(coarse_room.num_admissible, bool))
