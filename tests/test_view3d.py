"""3D recordings (Rerun .rrd): what is shown, read back with Rerun's own reader; the abstract
trace they draw from takes run_episodes' decisions."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from jaxsearch import sim
from jaxsearch.cli import main
from jaxsearch.config import Params, StaticConfig, view_angles
from jaxsearch.robot.ros_msgs import optical_rotation
from jaxsearch.robot.session import camera_pose
from jaxsearch.sim.trace import abstract_trace
from jaxsearch.view3d import record_trace, shown_voxels, surface_voxels

CONFIG = StaticConfig(voxel_size_m=0.1, max_actions=12)


def read_rrd(path) -> dict[str, list]:
    """{entity path: [record batch, ...]} of a recording, with Rerun's reader."""
    import rerun.chunk as rc

    out: dict[str, list] = {}
    for chunk in rc.RrdReader(path).stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def column(batches, name: str, timeline: str = "action") -> list:
    """A component's values in timeline order across a recording's batches of one entity."""
    rows = []
    for b in batches:
        if name in b.schema.names:
            times = b.column(timeline).to_pylist() if timeline in b.schema.names else [None]
            rows += list(zip(times, b.column(name).to_pylist(), strict=True))
    return [v for _, v in sorted(rows, key=lambda r: -1 if r[0] is None else r[0])]


def test_surface_voxels_equal_a_loop_over_neighbours(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    occ = rng.random((6, 5, 4)) < 0.6
    want = []
    for i, j, k in itertools.product(*map(range, occ.shape)):
        if not occ[i, j, k]:
            continue
        for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)):
            n = (i + d[0], j + d[1], k + d[2])
            inside = all(0 <= n[a] < occ.shape[a] for a in range(3))
            if not inside or not occ[n]:
                want.append((i, j, k))
                break
    assert surface_voxels(occ).tolist() == [list(w) for w in want]


def test_shown_voxels_keep_the_share_and_the_cap():
    p = np.array([0.5, 0.004, 0.006, 0.2, 0.0, 0.3])
    assert shown_voxels(p, share=0.01).tolist() == [0, 2, 3, 5]  # >= 0.005
    assert shown_voxels(p, share=0.01, max_points=2).tolist() == [0, 5]
    assert shown_voxels(np.zeros(4)).tolist() == []


@pytest.fixture(scope="module")
def office(module_seed):
    from jaxsearch.scene_world import load_world

    return load_world("office1", CONFIG)


def test_the_abstract_trace_takes_run_episodes_decisions(office, module_seed):
    seed = module_seed % 1000
    result = sim.run_episodes(sim.run_key(seed), office, CONFIG, Params(), 4)
    angles = np.asarray(view_angles(CONFIG, Params()))
    for i in range(4):
        trace = abstract_trace(office, CONFIG, Params(), seed, i)
        looks = [s for s in trace if not s["moved_now"]]
        n = int(result.actions[i])
        assert len(looks) == n == int(trace[-1]["actions"])
        views = np.asarray(result.view_log[i][:n])
        assert [int(s["position"]) for s in looks] == np.asarray(
            result.position_log[i][:n]
        ).tolist()
        assert np.array_equal([[s["pan"], s["tilt"]] for s in looks], angles[views])
        assert bool(trace[-1]["found"]) == bool(result.found[i])
        assert trace[-1]["time_s"] == pytest.approx(float(result.time_s[i]), rel=1e-6)
        for s in trace:
            assert s["p"].sum() + s["p_out"] == pytest.approx(1.0, abs=1e-5)


def test_a_recorded_episode_reads_back_with_its_beliefs_and_poses(office, module_seed, tmp_path):
    seed = module_seed % 1000
    trace = abstract_trace(office, CONFIG, Params(), seed, 1)
    out = record_trace(tmp_path / "e.rrd", office, CONFIG, trace, share=0.05, max_points=300)
    assert out.exists() and not (tmp_path / "e.rrd.partial").exists()
    ents = read_rrd(out)
    for name in ("/world/obstacles", "/world/positions", "/world/belief", "/world/robot",
                 "/world/camera", "/search/p_out", "/search/decisions"):  # fmt: skip
        assert name in ents, name
    centres = np.asarray(office.admissible_centers)
    belief = column(ents["/world/belief"], "Points3D:positions")
    assert len(belief) == len(trace)
    for k in (0, len(trace) // 2, len(trace) - 1):
        idx = shown_voxels(trace[k]["p"], 0.05, 300)
        assert np.allclose(np.asarray(belief[k]), centres[idx], atol=1e-6)
    p_out = column(ents["/search/p_out"], "Scalars:scalars")
    assert np.allclose(np.ravel(p_out), [float(s["p_out"]) for s in trace])
    cams = column(ents["/world/camera"], "Transform3D:translation")
    mats = column(ents["/world/camera"], "Transform3D:mat3x3")
    k = next(i for i, s in enumerate(trace) if not s["moved_now"])
    pos, axes = camera_pose(office, CONFIG, int(trace[k]["position"]), trace[k]["pan"],
                            trace[k]["tilt"])  # fmt: skip
    assert np.allclose(np.ravel(cams[k]), pos, atol=1e-6)
    # Rerun stores 3 x 3 matrices column-major
    got = np.asarray(mats[k], np.float64).reshape(3, 3).T
    assert np.allclose(got, optical_rotation(axes), atol=1e-6)
    boxes = column(ents["/world/obstacles"], "Boxes3D:centers", timeline="")
    assert len(boxes[0]) == len(surface_voxels(np.asarray(office.occupancy)))


def test_jaxsearch_view_writes_a_recording_and_refuses_bad_input(tmp_path, capsys):
    pytest.importorskip("rerun")
    out = tmp_path / "v.rrd"
    args = ["view", "--mode", "abstract", "--voxel-mm", "100", "--max-actions", "6"]
    assert main([*args, "--scene", "room", "--out", str(out)]) == 0
    assert "rerun" in capsys.readouterr().out and "/world/belief" in read_rrd(out)
    unknown = tmp_path / "u.rrd"
    assert main([*args, "--scene", "room", "--boundaries", "unknown", "--out", str(unknown)]) == 0
    known_map = column(read_rrd(unknown)["/world/known_obstacles"], "Points3D:positions")
    assert len(known_map) >= 6 and len(known_map[-1]) >= len(known_map[0]) > 0  # the map grows
    assert main([*args, "--out", str(tmp_path / "v.txt")]) == 2
    assert "expected FILE.rrd in an existing folder" in capsys.readouterr().err
    assert main([*args, "--share", "0", "--out", str(out)]) == 2
    assert "--share = 0.0; allowed (0, 1]" in capsys.readouterr().err


def test_a_session_that_cannot_be_shown_is_refused_in_one_line(tmp_path, capsys):
    from jaxsearch.robot.session import Decision, SessionLog

    log = SessionLog(tmp_path / "s", {"scene": "office1"})  # no config: not from a session
    out = str(tmp_path / "s.rrd")
    assert main(["view", "--session", str(tmp_path / "s"), "--out", out]) == 2
    assert "holds no decision" in capsys.readouterr().err
    log.append(Decision(0, "look", 0, 0, 0.0, 0.0, False, 1, 1.0))
    assert main(["view", "--session", str(tmp_path / "s"), "--out", out]) == 2
    assert "session.json: KeyError('config')" in capsys.readouterr().err


def test_a_failed_recording_leaves_no_partial_file(office, tmp_path):
    with pytest.raises(KeyError):
        record_trace(tmp_path / "bad.rrd", office, CONFIG, [{"no": "position"}])
    assert list(tmp_path.iterdir()) == []
