"""Table I experiment: outputs, kill-and-resume identity, and the analysis notebook."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jaxsearch import results

ROOT = Path(__file__).resolve().parents[1]
# the config of tests/test_cli.py's rendered run (office1, 6 episodes a chunk, 4 actions): the
# programs are the same, so the session's compilation cache (conftest.py) already holds them
ARGS = ["--scenes", "office1", "--episodes", "12", "--chunk", "6", "--max-actions", "4", "--quiet"]


@pytest.fixture(scope="module")
def cache_env():
    """The environment of the subprocesses: the session's compilation cache (conftest.py)."""
    return dict(os.environ)


def table1(out: Path, env, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "jaxsearch.cli", "table1", "--out", str(out), *ARGS]
    return subprocess.Popen([*cmd, *extra], env=env, cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)  # fmt: skip


@pytest.fixture(scope="module")
def interrupted_then_resumed(tmp_path_factory, cache_env):
    out = tmp_path_factory.mktemp("resumed")
    proc = table1(out, cache_env)
    first = out / "chunks" / "office1-000000000.parquet"
    deadline = time.time() + 600
    while not first.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    assert first.exists(), proc.communicate()[0][-2000:]
    proc.send_signal(signal.SIGKILL)  # killed mid-way: after the first of two chunks
    proc.wait()
    done_before = sorted(p.name for p in (out / "chunks").glob("*.parquet"))
    assert len(done_before) < 2 and not (out / "episodes.parquet").exists()
    resumed = table1(out, cache_env, "--resume")
    log = resumed.communicate(timeout=900)[0]
    assert resumed.returncode == 0, log[-3000:]
    return out, done_before


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, cache_env):
    out = tmp_path_factory.mktemp("straight")
    proc = table1(out, cache_env)
    log = proc.communicate(timeout=900)[0]
    assert proc.returncode == 0, log[-3000:]
    assert "Table I" in log and "paper" in log
    return out


def test_a_killed_run_resumes_to_the_uninterrupted_results(interrupted_then_resumed, uninterrupted):
    resumed, _ = interrupted_then_resumed
    a = results.read_table(resumed / "episodes.parquet")
    b = results.read_table(uninterrupted / "episodes.parquet")
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    sa = json.loads((resumed / "summary.json").read_text())["summary"]
    sb = json.loads((uninterrupted / "summary.json").read_text())["summary"]
    assert sa == sb


def test_outputs_hold_paired_rows_table_and_plots(uninterrupted):
    cols = results.read_table(uninterrupted / "episodes.parquet")
    for name in ("scene", "placement", "seed", "attention", "found", "actions", "time_s",
                 "distance_m", "moves", "moved", "false_alarm"):  # fmt: skip
        assert name in cols, name
    assert len(cols["scene"]) == 24 and cols["attention"].sum() == 12
    off, on = (cols["attention"] == v for v in (False, True))
    # paired: the same placements (start and target) in both conditions
    for name in ("placement", "start_position", "target_voxel_i", "target_yaw_rad"):
        np.testing.assert_array_equal(cols[name][off], cols[name][on])
    meta = json.loads((uninterrupted / "summary.json").read_text())
    assert meta["run"]["seed"] == 0 and meta["jax"] and meta["devices"]
    assert "fewer_actions_with_attention" in meta["summary"]["paired"]
    table = (uninterrupted / "table1.md").read_text()
    assert "Search with attention" in table and "paper 8.49" in table
    for png in ("distributions.png", "paired.png"):
        assert (uninterrupted / png).read_bytes()[:4] == b"\x89PNG"


def test_resume_refuses_a_different_run(interrupted_then_resumed, cache_env):
    from jaxsearch.table1 import run_table1

    out, _ = interrupted_then_resumed
    with pytest.raises(ValueError, match="cannot resume"):
        run_table1(out, 12, ("office1",), seed=1, chunk=6, max_actions=4, resume=True,
                   progress=False)  # fmt: skip
    with pytest.raises(FileExistsError, match="--resume"):
        run_table1(out, 12, ("office1",), chunk=6, max_actions=4, progress=False)


def test_the_analysis_notebook_runs_on_a_fresh_results_folder(uninterrupted, cache_env):
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(ROOT / "notebooks" / "analysis.ipynb", as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")  # cleared in git
    os.environ["JAXSEARCH_RESULTS"] = str(uninterrupted)
    os.environ["JAXSEARCH_COMPARE"] = str(uninterrupted)
    os.environ["JAXSEARCH_TABLE2"] = str(uninterrupted / "no-table2")  # tests/test_table2.py
    try:
        where = {"metadata": {"path": str(ROOT / "notebooks")}}
        NotebookClient(nb, timeout=900, kernel_name="python3", resources=where).execute()
    finally:
        os.environ.pop("JAXSEARCH_RESULTS", None)
        os.environ.pop("JAXSEARCH_COMPARE", None)
        os.environ.pop("JAXSEARCH_TABLE2", None)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)
    shown = [o.get("data", {}).get("text/markdown", "") for o in outputs]
    assert any(t.startswith("| run |") and uninterrupted.name in t for t in shown)


def test_study_placement_in_a_paperlike_office(tmp_path):
    """A table1 run with study placement in office4: every target stands on a study site of
    the office with its yaw within the spread of the site's facing, and the run records its
    placement in summary.json and the table's title."""
    from jaxsearch.config import StaticConfig
    from jaxsearch.rendered import belief_world
    from jaxsearch.scene_world import voxelize
    from jaxsearch.scenes import load
    from jaxsearch.sim.placement import study_sites
    from jaxsearch.table1 import SCENE_SETS, expand_scenes, run_table1

    assert expand_scenes(("paperlike", "office1")) == (*SCENE_SETS["paperlike"], "office1")
    out = tmp_path / "study"
    run_table1(out, 3, ("office4",), chunk=3, max_actions=4, placement="study", progress=False)
    meta = json.loads((out / "summary.json").read_text())
    assert meta["run"]["config"]["placement"] == "study"
    assert "study placement" in (out / "table1.md").read_text().splitlines()[0]
    rows = results.read_table(out / "episodes.parquet")
    config = StaticConfig(max_actions=4, placement="study")
    world = belief_world(voxelize(load("office4"), config))
    sites = study_sites(world, config)
    occ_shape = np.asarray(world.occupancy).shape
    flat = np.ravel_multi_index(
        (rows["target_voxel_i"], rows["target_voxel_j"], rows["target_voxel_k"]), occ_shape
    )
    site_flat = np.asarray(world.admissible_index)[np.asarray(sites.index)]
    assert np.isin(flat, site_flat).all()
    facing = dict(zip(site_flat.tolist(), np.asarray(sites.facing).tolist(), strict=True))
    gap = [
        abs((y - facing[f] + np.pi) % (2 * np.pi) - np.pi)
        for f, y in zip(flat.tolist(), rows["target_yaw_rad"], strict=True)
    ]
    assert max(gap) <= config.study_yaw_spread_rad + 1e-5


def test_model_variants_are_switched_and_recorded(tmp_path):
    """The ablation switches reach the search (the belief on every admissible voxel: more
    voxels than the target-fitting ones) and are recorded in summary.json; a bad one is a
    one-line error naming it."""
    from jaxsearch.calibration import PROFILE_TERMS, rendered_params
    from jaxsearch.config import ConfigError, DetectionProfile
    from jaxsearch.table1 import run_table1

    out = tmp_path / "variants"
    run_table1(out, 2, ("office4",), chunk=2, max_actions=3, support="admissible",
               projection="point", saliency_rule="product", aim_basis="21px",
               frame_edges="ignored", progress=False)  # fmt: skip
    run = json.loads((out / "summary.json").read_text())["run"]
    assert run["support"] == "admissible"
    assert run["attention_config"] == {"projection": "point", "basis": "21px"}
    assert run["config"]["saliency_rule"] == "product"
    assert run["frame_edges"] == "ignored"
    neutral, fitted = DetectionProfile(), rendered_params()
    for f in PROFILE_TERMS:  # the model's b ignores the edges; the truth keeps its fit
        assert run["params"]["model"][f] == pytest.approx(getattr(neutral, f))
        assert run["params"]["truth"][f] == pytest.approx(getattr(fitted.truth, f))
    assert fitted.model.edge_plateau_m != neutral.edge_plateau_m
    with pytest.raises(ConfigError, match="support"):
        run_table1(tmp_path / "bad", 2, ("office4",), support="everywhere", progress=False)
    with pytest.raises(ConfigError, match="AttentionConfig.projection"):
        run_table1(tmp_path / "bad", 2, ("office4",), projection="ray", progress=False)
    with pytest.raises(ConfigError, match="AttentionConfig.basis"):
        run_table1(tmp_path / "bad", 2, ("office4",), aim_basis="7px", progress=False)
    with pytest.raises(ConfigError, match="frame_edges"):
        run_table1(tmp_path / "bad", 2, ("office4",), frame_edges="soft", progress=False)


def test_a_run_record_names_its_model_variant():
    """run_variant reads the five switches a table1 record holds; a record from before a switch
    (the committed runs of 2026-12-13 have none) gets the model before that fix."""
    from jaxsearch.table1 import BEFORE_SWITCHES, describe_variant, run_variant

    assert run_variant({"config": {}}) == BEFORE_SWITCHES
    new = {
        "support": "target",
        "attention_config": {"projection": "surface", "basis": "9px"},
        "config": {"saliency_rule": "max"},
        "frame_edges": "fitted",
    }
    assert run_variant(new) == {"support": "target", "projection": "surface",
                                "saliency_rule": "max", "frame_edges": "fitted",
                                "basis": "9px"}  # fmt: skip
    half = {"attention_config": {"projection": "surface"}, "config": {}}
    assert run_variant(half)["projection"] == "surface" and run_variant(half)["basis"] == "21px"
    assert describe_variant(new) == (
        "support target, projection surface, saliency rule max, frame edges fitted, basis 9px"
    )


def test_table1_offices_counts_move_pairs_per_office_and_site():
    """experiments/table1_offices.py on hand-made rows: only placements found in both
    conditions and not No-Move in both are Move pairs; per office and per kind of site the
    mean of with minus without and the shares fewer / more."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "experiments" / "table1_offices.py"
    spec = importlib.util.spec_from_file_location("table1_offices", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    # placements 0-3 of office4: a Move pair (-2), a No-Move pair, one lost with attention,
    # a Move pair (+1, a top); then the same with attention, rows in another order
    cols = {
        "scene": np.array(["office4"] * 8),
        "episode": np.array([0, 1, 2, 3, 3, 2, 1, 0]),
        "attention": np.array([False] * 4 + [True] * 4),
        "found": np.array([True, True, True, True, True, False, True, True]),
        "moves": np.array([1, 0, 1, 2, 1, 3, 0, 1]),
        "actions": np.array([9, 3, 8, 6, 7, 60, 3, 7]),
        "target_z_m": np.array([0.2, 0.2, 0.2, 0.8, 0.8, 0.2, 0.2, 0.2]),
    }
    po, pn, move = script.move_pairs(cols)
    assert move.tolist() == [True, False, False, True]  # pn in the order of the "on" rows
    diff = cols["actions"][pn] - cols["actions"][po]
    assert sorted(diff[move].tolist()) == [-2, 1]
    assert script.row("office4", diff[move].astype(float)).startswith("| office4 | 2 | -0.50 [")
    assert script.row("x", np.array([1.0])) == "| x | 1 | - | - | - |"
