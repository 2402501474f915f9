"""Tuning by gradient through relaxed searches (jaxsearch.tuning, ``jaxsearch tune``): ranges
kept by reparameterization, every step recorded and resumable, each step's objective the hard
search's exact expected outcome, the held-out comparison paired, and the tuned parameters read
back by ``jaxsearch run --params``."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from jaxsearch import sim, tuning
from jaxsearch.cli.parser import TUNE_FIELDS
from jaxsearch.config import ConfigError, DetectionProfile, Params, StaticConfig
from jaxsearch.params import with_fields

WEAK_TRUTH = Params(truth=DetectionProfile(b_max=0.45))
FIELDS = ("theta_move", "model.b_max", "model.sigma_d_m")


def test_ranges_hold_every_value_and_round_trip(fresh_seed):
    """Random values inside each tunable range map to free coordinates and back (rtol 1e-5),
    and any free coordinate, however large, maps strictly inside the range."""
    rng = np.random.default_rng(fresh_seed)
    assert set(TUNE_FIELDS) == set(tuning.TUNABLE)
    for name, r in tuning.TUNABLE.items():
        hi = 10.0 if r.hi is None else r.hi
        for x in r.lo + (hi - r.lo) * rng.uniform(0.01, 0.99, 20):
            assert math.isclose(float(r.to_value(r.to_free(float(x)))), x, rel_tol=1e-5), name
        for u in (-80.0, -5.0, 0.0, 5.0, 80.0):
            v = float(r.to_value(np.float32(u)))
            assert v > r.lo and (r.hi is None or v < r.hi), (name, u, v)


def test_tuning_records_every_step_and_resumes_to_the_same_steps(
    coarse_room, coarse_config, tmp_path
):
    """4 steps at once and 2 + 2 (a second call on the record) give the same steps exactly;
    step 0's objective is the exact expected P(found) of the hard search at the start; the
    result is the best step's parameters."""
    kw = dict(episodes=8, seed=3, progress=False)
    whole = tuning.tune(coarse_room, coarse_config, WEAK_TRUTH, FIELDS, steps=4, **kw)
    record = tmp_path / "tune.json"
    tuning.tune(coarse_room, coarse_config, WEAK_TRUTH, FIELDS, steps=2, record=record, **kw)
    assert len(json.loads(record.read_text())["steps"]) == 2
    resumed = tuning.tune(
        coarse_room, coarse_config, WEAK_TRUTH, FIELDS, steps=4, record=record, **kw
    )
    assert [r["objective"] for r in resumed.steps] == [r["objective"] for r in whole.steps]
    assert [r["theta_move"] for r in resumed.steps] == [r["theta_move"] for r in whole.steps]
    exact = sim.expected_outcomes(jax.random.PRNGKey(3), coarse_room, coarse_config, WEAK_TRUTH, 8)
    assert math.isclose(whole.steps[0]["objective"], float(exact.p_found.mean()), rel_tol=1e-5)
    best = max(whole.steps, key=lambda r: r["objective"])
    assert whole.best_step == best["step"]
    assert math.isclose(float(whole.params.model.b_max), best["model.b_max"], rel_tol=1e-6)
    assert whole.steps[1]["theta_move"] != whole.steps[0]["theta_move"]  # it moved
    other = tuning.tune(
        coarse_room, coarse_config, WEAK_TRUTH, FIELDS, steps=2, optimizer="sgd",
        objective="time", **kw,
    )  # fmt: skip
    assert other.steps[0]["objective"] < 0  # minus hours
    with pytest.raises(ConfigError, match="a tuning record of other settings \\(seed differ"):
        tuning.tune(
            coarse_room, coarse_config, WEAK_TRUTH, FIELDS, steps=4, record=record,
            episodes=8, seed=4, progress=False,
        )  # fmt: skip


def test_bad_tuning_arguments_are_refused(coarse_room, coarse_config):
    def go(**kw):
        args = dict(episodes=2, steps=1, progress=False)
        fields = kw.pop("fields", ("theta_move",))
        prm = kw.pop("params", WEAK_TRUTH)
        tuning.tune(coarse_room, coarse_config, prm, fields, **{**args, **kw})

    with pytest.raises(ConfigError, match="'truth.b_max' is not tunable; allowed theta_move"):
        go(fields=("truth.b_max",))
    with pytest.raises(ConfigError, match="optimizer = 'adamm': not an optax optimizer"):
        go(optimizer="adamm")
    with pytest.raises(ConfigError, match="objective = 'fast'; allowed found, time"):
        go(objective="fast")
    with pytest.raises(ConfigError, match="steps = 0; allowed 1..100000"):
        go(steps=0)
    with pytest.raises(ConfigError, match=r"Params.theta_move = 0: tuning starts strictly"):
        go(params=WEAK_TRUTH.replace(theta_move=0.0))
    with pytest.raises(ConfigError, match="names a field twice"):
        go(fields=("theta_move", "theta_move"))
    with pytest.raises(ConfigError, match="boundaries = 'unknown'"):
        unknown = StaticConfig(voxel_size_m=0.1, max_actions=10, boundaries="unknown")
        tuning.tune(coarse_room, unknown, WEAK_TRUTH, FIELDS, episodes=2, steps=1)


def test_the_held_out_comparison_is_paired(coarse_room, coarse_config):
    """Both sets see the same placements; the differences are those of the per-episode
    values, by hand."""
    other = with_fields(WEAK_TRUTH, {"theta_move": 0.2, "model.b_max": 0.6})
    ev = tuning.evaluate(
        coarse_room, coarse_config, {"a": WEAK_TRUTH, "b": other}, episodes=64, seed=5
    )
    key = jax.random.PRNGKey(5)
    ra = sim.run_episodes(key, coarse_room, coarse_config, WEAK_TRUTH, 64)
    rb = sim.run_episodes(key, coarse_room, coarse_config, other, 64)
    diff = np.asarray(rb.time_s, np.float64) - np.asarray(ra.time_s, np.float64)
    assert math.isclose(ev["sets"]["b"]["time_s_diff"][0], diff.mean(), rel_tol=1e-9)
    half = 1.96 * diff.std(ddof=1) / 8.0
    assert math.isclose(ev["sets"]["b"]["time_s_diff"][2] - diff.mean(), half, rel_tol=1e-9)
    assert "success_diff" not in ev["sets"]["a"]
    table = tuning.format_evaluation(ev)
    assert table.count("\n| ") == 4 and "paired against a" in table  # header, rule, a, b


def _cli(*args, cwd):
    proc = subprocess.run(
        [sys.executable, "-m", "jaxsearch.cli", *args], cwd=cwd, env=dict(os.environ),
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    return proc


def test_jaxsearch_tune_writes_its_record_and_run_reads_its_params(tmp_path):
    """End to end: tune writes the record, both params files, the curve, the held-out table
    and run.json; ``jaxsearch run --params`` runs with the tuned values (recorded); a second
    tune into the same folder needs --resume; --params beside a model flag is refused; the
    tuning notebook runs on the folder."""
    out = tmp_path / "tune"
    common = ["--scene", "room", "--voxel-mm", "100", "--max-actions", "20"]
    proc = _cli(
        "tune", *common, "--episodes", "8", "--steps", "3", "--evaluate", "16", "--quiet",
        "--out", str(out), cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    names = {"tune.json", "params.json", "params-last.json", "curve.png", "run.json",
             "evaluation.md", "evaluation.json"}  # fmt: skip
    assert names <= {p.name for p in out.iterdir()}
    assert (out / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    steps = json.loads((out / "tune.json").read_text())["steps"]
    assert len(steps) == 3 and "| tuned |" in proc.stdout
    meta = json.loads((out / "run.json").read_text())
    assert (
        meta["command"] == "tune"
        and meta["jax"]
        and meta["fields"] == list(("theta_move", "model.b_max", "model.sigma_d_m"))
    )
    tuned = tuning.read_params(out / "params.json")
    rows = tmp_path / "rows.parquet"
    run = _cli(
        "run", *common, "--episodes", "8", "--params", str(out / "params.json"), "--quiet",
        "--out", str(rows), cwd=tmp_path,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    recorded = json.loads(rows.with_suffix(".json").read_text())["params"]
    assert math.isclose(recorded["theta_move"], float(tuned.theta_move), rel_tol=1e-6)
    assert math.isclose(recorded["model"]["b_max"], float(tuned.model.b_max), rel_tol=1e-6)
    again = _cli("tune", *common, "--steps", "3", "--out", str(out), cwd=tmp_path)
    assert again.returncode == 2 and "--resume continues it" in again.stderr
    both = _cli(
        "run", *common, "--params", str(out / "params.json"), "--theta-move", "0.1",
        "--out", str(rows), cwd=tmp_path,
    )  # fmt: skip
    assert both.returncode == 2 and "--theta-move with --params" in both.stderr
    assert "Traceback" not in again.stderr + both.stderr
    _run_notebook(out)


def _run_notebook(folder):
    """notebooks/tuning.ipynb on a fresh tune folder: no error, the curves drawn, the held-out
    table shown."""
    import nbformat
    from nbclient import NotebookClient

    root = Path(__file__).resolve().parents[1]
    nb = nbformat.read(root / "notebooks" / "tuning.ipynb", as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")  # cleared in git
    os.environ["JAXSEARCH_TUNING"] = str(folder)
    try:
        where = {"metadata": {"path": str(root / "notebooks")}}
        NotebookClient(nb, timeout=900, kernel_name="python3", resources=where).execute()
    finally:
        os.environ.pop("JAXSEARCH_TUNING", None)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) == 2
    shown = [o.get("data", {}).get("text/markdown", "") for o in outputs]
    assert any("| tuned |" in t for t in shown)
