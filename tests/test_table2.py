"""Table II experiment: paired known / unknown-boundary rendered searches, outputs, resume."""

import json

import numpy as np
import pytest

from jaxsearch import results
from jaxsearch.cli import main
from jaxsearch.table2 import PAPER_TABLE2, format_table2, summarize_table2

ARGS = ["--scenes", "office1", "--episodes", "2", "--chunk", "1", "--max-actions", "6",
        "--primary-scan", "3", "--quiet"]  # fmt: skip


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("table2")
    assert main(["table2", "--out", str(out), *ARGS]) == 0
    return out


def test_table2_writes_paired_rows_table_and_plots(run):
    """Each placement is searched with known and unknown boundaries from the same draws; the
    rows say which, the unknown ones carry their scan and map, and the outputs hold the
    paper's values beside ours."""
    cols = results.read_table(run / "episodes.parquet")
    assert len(cols["episode"]) == 4
    known = cols["boundaries"] == "known"
    assert known.sum() == 2 and (cols["boundaries"][~known] == "unknown").all()
    for name in ("start_position", "target_x_m", "target_y_m", "target_z_m", "target_yaw_rad"):
        np.testing.assert_array_equal(cols[name][known], cols[name][~known])
    assert (cols["primary_scan_looks"][known] == 0).all()
    assert (cols["map_known_fraction_final"][known] == 1.0).all()
    scan = cols["primary_scan_looks"][~known]
    assert ((scan >= 1) & (scan <= 3)).all() and (scan <= cols["actions"][~known]).all()
    frac = cols["map_known_fraction_final"][~known]
    assert ((frac > 0) & (frac < 1)).all()
    assert (cols["region_voxels_final"][~known] < cols["region_voxels_final"][known]).all()
    meta = json.loads((run / "summary.json").read_text())
    assert meta["run"]["experiment"] == "table2" and meta["command"] == "table2"
    assert meta["run"]["unknown_config"]["boundaries"] == "unknown"
    assert meta["run"]["unknown_config"]["primary_scan_looks"] == 3
    assert meta["summary"]["paired"]["placements"] == 2
    table = (run / "table2.md").read_text()
    assert "(paper 8.5)" in table and "(paper 19)" in table and "(paper 3.77)" in table
    for png in ("distributions.png", "paired.png"):
        assert (run / png).stat().st_size > 1000


def test_a_resumed_table2_reads_its_chunks_and_a_new_one_refuses_them(run, capsys):
    """--resume computes nothing again (its rows are the chunks'); without it the folder is
    refused with a one-line error."""
    before = results.read_table(run / "episodes.parquet")
    (run / "episodes.parquet").unlink()
    assert main(["table2", "--out", str(run), *ARGS, "--resume"]) == 0
    after = results.read_table(run / "episodes.parquet")
    for k, v in before.items():
        np.testing.assert_array_equal(after[k], v, err_msg=k)
    capsys.readouterr()
    assert main(["table2", "--out", str(run), *ARGS]) == 2
    assert "resume" in capsys.readouterr().err


def test_the_summary_pairs_placements_by_boundaries(fresh_seed):
    """On hand-made rows: the paired counts, differences and ratio are those of the rows."""
    rng = np.random.default_rng(fresh_seed)
    n = 40
    found = rng.random((2, n)) < 0.8
    actions = rng.integers(1, 30, (2, n))
    cols = {
        "scene": np.array(["a"] * (2 * n)),
        "placement": np.tile(np.arange(n), 2),
        "boundaries": np.array(["known"] * n + ["unknown"] * n),
        "found": found.reshape(-1),
        "actions": actions.reshape(-1),
        "time_s": actions.reshape(-1) * 30.0,
        "distance_m": rng.random(2 * n) * 5,
        "moved": rng.random(2 * n) < 0.5,
        "primary_scan_looks": np.r_[np.zeros(n, int), np.full(n, 12)],
        "map_known_fraction_final": np.r_[np.ones(n), rng.random(n)],
        "false_alarm": np.zeros(2 * n, bool),
    }
    s = summarize_table2(cols)
    both = found[0] & found[1]
    pr = s["paired"]
    assert pr["found_in_both"] == both.sum()
    assert pr["found_known_only"] == (found[0] & ~found[1]).sum()
    assert pr["more_actions_unknown"][0] == pytest.approx((actions[1] > actions[0])[both].mean())
    diff = (actions[1] - actions[0])[both]
    assert pr["actions_unknown_minus_known"][0] == pytest.approx(diff.mean())
    ratio = actions[1][both].mean() / actions[0][both].mean()
    assert pr["actions_ratio_of_means"] == pytest.approx(ratio)
    c = s["conditions"]
    assert c["unknown"]["actions"][0] == pytest.approx(actions[1][found[1]].mean())
    assert c["known"]["found"] == found[0].sum()
    assert s["paper"]["table2"] == PAPER_TABLE2
    assert f"{c['known']['found']} / {n}" in format_table2(s)


def test_the_notebooks_table2_section_and_figure3_run_on_a_fresh_folder(run):
    """The analysis notebook's Table II section (from its heading on; it stands alone): the
    table beside the paper's, the plots and Figure 3, the traced search making the run's
    decisions."""
    import os
    from pathlib import Path

    import nbformat
    from nbclient import NotebookClient

    root = Path(__file__).resolve().parents[1]
    nb = nbformat.read(root / "notebooks" / "analysis.ipynb", as_version=4)
    first = next(i for i, c in enumerate(nb.cells) if c.source.startswith("## Table II"))
    nb.cells = nb.cells[first:]
    os.environ["JAXSEARCH_TABLE2"] = str(run)
    try:
        where = {"metadata": {"path": str(root / "notebooks")}}
        NotebookClient(nb, timeout=900, kernel_name="python3", resources=where).execute()
    finally:
        os.environ.pop("JAXSEARCH_TABLE2", None)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    shown = [o.get("data", {}).get("text/markdown", "") for o in outputs]
    assert any("(paper 19)" in t for t in shown)
    pngs = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(pngs) == 3  # the two plots and Figure 3


def _knobs_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "experiments" / "table2_knobs.py"
    spec = importlib.util.spec_from_file_location("table2_knobs", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


def test_a_knob_searches_the_baselines_placements_and_pairs_with_them(run, tmp_path, capsys):
    """experiments/table2_knobs.py against a table2 run: the knob's searches are its unknown
    condition's placements (same start and target), the report pairs each with the baseline's
    unknown row, its paired difference is the rows' own, and placements that differ are
    refused."""
    script = _knobs_script()
    out = tmp_path / "knobs"
    args = ["--baseline", str(run), "--out", str(out), "--episodes", "2", "--chunk", "1",
            "--scenes", "office1", "--max-actions", "6", "--primary-scan", "3",
            "--knobs", "radius3", "--quiet"]  # fmt: skip
    assert script.main(args) == 0
    assert "viewing radius 3 m" in capsys.readouterr().out
    record = json.loads((out / "knobs.json").read_text())["knobs"]["radius3"]
    assert record["placements"] == 2 and (out / "knobs.md").exists()
    base = results.read_table(run / "episodes.parquet")
    parts = [results.read_table(f) for f in sorted((out / "radius3").glob("*.parquet"))]
    knob = results.concat_columns(parts)
    unknown = base["boundaries"] == "unknown"
    order = np.argsort(base["placement"][unknown])
    for name in ("start_position", "target_x_m", "target_yaw_rad"):
        np.testing.assert_array_equal(knob[name], base[name][unknown][order])
    both = knob["found"].astype(bool) & base["found"][unknown][order].astype(bool)
    diff = knob["actions"][both] - base["actions"][unknown][order][both]
    assert record["found_in_both"] == int(both.sum())
    if both.any():
        assert np.isclose(record["actions_minus_baseline"][0], diff.mean())
    moved = {**knob, "target_x_m": knob["target_x_m"] + 1.0}
    with pytest.raises(SystemExit, match="target_x_m"):
        script.compare(moved, base)
