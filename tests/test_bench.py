"""The benchmark scripts run end to end on small sizes and write the records issue 6 asks for."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = {"impl", "batch", "voxels", "mode", "attention", "device", "episode_steps_per_s",
          "episodes_per_s", "compile_s", "peak_bytes"}  # fmt: skip


def run(script: str, *args: str) -> str:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script), *args],
        cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_bench_records_reference_and_batches_and_the_plot_reads_them(tmp_path):
    """The NumPy reference, then each batch with known and with unknown boundaries one after
    the other (``--boundaries both``) and their ratio; the scaling plot reads the records."""
    out = tmp_path / "bench.json"
    args = "--scenes room --voxel-mm 100 --batches 4 --reference-episodes 2 --layout sparse"
    table = run("bench.py", *args.split(), "--boundaries", "both", "--json", str(out))
    doc = json.loads(out.read_text())
    assert doc["machine"].startswith("cpu")
    recs = doc["records"]
    assert [r["impl"] for r in recs] == ["reference"] + ["jaxsearch"] * 2
    for r in recs:
        assert SCHEMA <= set(r), SCHEMA - set(r)
        assert r["episode_steps_per_s"] > 0 and r["episodes_per_s"] > 0 and r["peak_bytes"] > 0
        assert r["voxels"] == 40 * 30 * 20 and r["mode"] == "abstract" and not r["attention"]
    assert [(r["batch"], r["boundaries"]) for r in recs[1:]] == [(4, "known"), (4, "unknown")]
    assert all(r["layout"] == "sparse" for r in recs[1:])
    assert "| room |" in table and "vs reference" in table
    assert "unknown boundaries" in table and "x the known-boundary rate" in table
    png = tmp_path / "scaling.png"
    run("scaling_plot.py", str(out), "--out", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_floor_measures_both_layouts_against_the_bandwidth_floor(tmp_path):
    out = tmp_path / "floor.json"
    args = "--scene room --voxel-mm 100 --slots 16 --tiles 8 --rounds 2 --bandwidth-mib 16 "
    args += "--layouts sparse dense"
    table = run("floor.py", *args.split(), "--json", str(out))
    recs = json.loads(out.read_text())["records"]
    assert [r["layout"] for r in recs] == ["sparse", "dense"]
    assert {r["voxel_size_m"] for r in recs} == {0.1}
    for r in recs:
        assert r["bandwidth_Bps"] > 1e8
        assert 0 < r["fraction_of_floor"] < 1
        assert r["floor_looks_per_s"] > r["streamed_looks_per_s"] > 0
        # scoring and the whole iteration are timed separately (noisy at this size): only sane
        assert 0 < r["score_s"] and 0 < r["iteration_s"] and 0 < r["score_bytes"]
        assert r["decisions_per_look"] >= 1
    # the same episodes in both layouts: the same decisions per look
    assert recs[0]["decisions_per_look"] == recs[1]["decisions_per_look"]
    assert "| sparse |" in table and "| dense |" in table


def test_floor_refuses_bad_kernel_settings_by_name():
    for option, message in [
        ("--voxel-splits=0", "ExecOptions.kernel_voxel_splits = 0 is out of range"),
        ("--lanes=24", "ExecOptions.kernel_lanes = 24; allowed a power of two >= 16"),
    ]:
        proc = subprocess.run(
            [sys.executable, str(ROOT / "experiments" / "floor.py"), option],
            cwd=ROOT, capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert proc.returncode != 0 and message in proc.stderr


@pytest.mark.slow  # the kernel's interpreter is slow; test_tile_kernel.py runs it in CI
def test_floor_runs_the_kernel_with_the_update_fused_and_its_settings(tmp_path):
    out = tmp_path / "floor.json"
    args = "--scene room --voxel-mm 100 --slots 16 --tiles 8 --rounds 2 --bandwidth-mib 16 "
    args += "--layouts dense"
    run("floor.py", *args.split(), "--kernels", "pallas_interpret", "--voxel-splits", "2",
        "--lanes", "16", "--num-stages", "2", "--json", str(out))  # fmt: skip
    (rec,) = json.loads(out.read_text())["records"]
    assert rec["score_kernel"] == "pallas_interpret" and rec["voxel_splits"] == 2
    assert rec["lanes"] == 16 and rec["num_stages"] == 2 and rec["num_warps"] is None
    assert rec["update_in_kernel"] and 0 < rec["fraction_of_floor"] < 1


def test_compare_runs_finds_exactly_the_episodes_that_differ(tmp_path, fresh_seed):
    """Two result tables of fresh random episodes, the second shuffled and changed in known
    rows (one decision column each, and one final_p_out beyond the tolerance)."""
    from jaxsearch import results

    decisions = ("found", "actions", "moves", "moved", "time_s", "distance_m",
                 "start_position", "target_voxel_i", "target_voxel_j", "target_voxel_k",
                 "target_yaw_rad")  # fmt: skip

    rng = np.random.default_rng(fresh_seed)
    n = 40
    a = {"episode": np.arange(n, dtype=np.int64), "final_p_out": rng.uniform(0.05, 1, n)}
    for name in decisions:
        a[name] = rng.integers(0, 5, n)
    for name in ("found", "moved"):
        a[name] = rng.random(n) < 0.5
    for name in ("time_s", "distance_m", "target_yaw_rad"):
        a[name] = rng.uniform(0, 100, n)
    b = {k: v.copy() for k, v in a.items()}
    changed = rng.choice(n, 4, replace=False)
    b["actions"][changed[0]] += 1
    b["time_s"][changed[1]] += 0.5
    b["final_p_out"][changed[2]] *= 1.01  # beyond the default rtol 1e-4
    b["final_p_out"][changed[3]] *= 1 + 1e-6  # within it: the same episode
    order = rng.permutation(n)  # row order does not matter
    b = {k: v[order] for k, v in b.items()}
    results.write_parquet(a, tmp_path / "a.parquet")
    results.write_parquet(b, tmp_path / "b.parquet")
    out = tmp_path / "cmp.json"
    printed = run("compare_runs.py", str(tmp_path / "a.parquet"), str(tmp_path / "b.parquet"),
                  "--json", str(out))  # fmt: skip
    rec = json.loads(out.read_text())
    assert rec["identical"] == n - 3 and f"{n - 3} of {n} episodes identical" in printed
    assert sorted(rec["differing_episodes"]) == sorted(int(e) for e in changed[:3])
    assert rec["differing_by_column"]["actions"] == 1 and rec["differing_by_column"]["time_s"] == 1
    short = {k: v[:-1] for k, v in a.items()}
    results.write_parquet(short, tmp_path / "short.parquet")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "compare_runs.py"),
         str(tmp_path / "a.parquet"), str(tmp_path / "short.parquet")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2 and "different episodes" in proc.stderr


def test_gradient_bench_times_the_gradient_against_forward_runs(tmp_path):
    """experiments/bench_gradient.py: every call timed, finite gradients, ratios to the hard
    forward run, records written."""
    out = tmp_path / "grad.json"
    table = run("bench_gradient.py", "--batch", "4", "--looks", "8", "--json", str(out))
    records = json.loads(out.read_text())["records"]
    assert [r["call"] for r in records] == [
        "forward", "all-miss", "relaxed", "gradient", "gradient+tables"
    ]  # fmt: skip
    assert all(r["run_s"] > 0 and r["x_forward"] > 0 for r in records)
    assert records[0]["x_forward"] == 1.0 and records[3]["peak_bytes"] > 0
    assert "| gradient+tables |" in table


def test_policy_bench_times_every_policy(tmp_path):
    """experiments/bench_policies.py: every registered policy and a lookahead setting, also
    decided per episode (the same decisions), each with looks per second and its ratio to the
    first row's (greedy's)."""
    out = tmp_path / "policies.json"
    table = run(
        "bench_policies.py", "--scene", "room", "--batch", "4", "--looks", "6",
        "--lookahead", "2x2", "--per-episode", "--json", str(out),
    )  # fmt: skip
    records = json.loads(out.read_text())["records"]
    names = [r["policy"] for r in records]
    assert names == ["greedy", "greedy-cost", "random", "sweep", "lookahead", "lookahead-moves",
                     "lookahead-h2-w2", "lookahead-h2-w2-per-episode"]  # fmt: skip
    assert records[0]["x_first"] == 1.0 and all(r["looks_per_s"] > 0 for r in records)
    same = [(r["mean_looks"], r["success"]) for r in records[-2:]]
    assert same[0] == same[1], records
    assert "| lookahead-h2-w2-per-episode |" in table


def test_unknown_step_cost_times_every_part():
    """experiments/unknown_step_cost.py: both loop iterations and each part of the map update
    timed, the shares relative to the unknown iteration."""
    table = run("unknown_step_cost.py", "--scene", "room", "--voxel-mm", "100", "--batch", "2",
                "--steps", "1")  # fmt: skip
    rows = [line.split("|")[1:-1] for line in table.splitlines() if line.startswith("| ")][2:]
    names = [r[0].strip() for r in rows]
    assert names[:2] == ["loop iteration, known boundaries", "loop iteration, unknown boundaries"]
    assert len(rows) == 10 and all(float(r[1]) >= 0 for r in rows), table  # ms, rounded
    assert float(rows[1][1]) > 0 and table.startswith("machine: cpu")
    work = [float(r[3]) for r in rows]  # XLA's flop estimates: the unknown step does more
    assert work[1] > work[0] > 0 and all(w >= 0 for w in work), table


def test_profile_step_names_each_kernel_by_its_source(tmp_path):
    """experiments/profile_step.py: the iteration's kernels from a jax.profiler trace, ranked by
    time, each named by the jaxsearch source lines fused into it; the trace and HLO are kept."""
    table = run("profile_step.py", "--scene", "room", "--voxel-mm", "100", "--batch", "2",
                "--steps", "1", "--reps", "2", "--top", "8", "--policy", "lookahead",
                "--boundaries", "known", "--out", str(tmp_path))  # fmt: skip
    rows = [line.split("|")[1:-1] for line in table.splitlines() if line.startswith("| ")][2:]
    assert len(rows) == 8 and "known boundaries, lookahead, batch 2," in table, table
    ms = [float(r[1]) for r in rows]
    assert ms == sorted(ms, reverse=True) and ms[0] > 0, table
    assert sum(float(r[2]) for r in rows) <= 1.0 + 1e-3 and all(float(r[3]) > 0 for r in rows)
    assert any(".py:" in r[4] for r in rows), table  # the source lines resolved
    assert (tmp_path / "iteration.hlo.txt").stat().st_size > 0
    assert list(tmp_path.glob("**/perfetto_trace.json.gz")), list(tmp_path.iterdir())


def test_paired_cells_pairs_two_cells_by_placement(tmp_path):
    """experiments/paired_cells.py: rows pair by scene, episode and policy across two cells; the
    found-in-one counts and the paired time difference are those computed by hand."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = {"scene": [], "episode": [], "policy": [], "mode": [], "found": [], "time_s": []}
    for mode, times, found in (("a", [10.0, 20.0, 30.0], [True, True, False]),
                               ("b", [13.0, 19.0, 5.0], [True, True, True])):  # fmt: skip
        for ep, (t, f) in enumerate(zip(times, found, strict=True)):
            for key, value in zip(rows, ("s", ep, "greedy", mode, f, t), strict=True):
                rows[key].append(value)
    path = tmp_path / "episodes.parquet"
    pq.write_table(pa.table(rows), path)
    table = run("paired_cells.py", f"{path}:mode=a", f"{path}:mode=b")
    line = next(x for x in table.splitlines() if x.startswith("| greedy |"))
    cells = [c.strip() for c in line.split("|")[1:-1]]
    assert cells[1:5] == ["3", "2", "0", "1"], table  # pairs, both, only A, only B
    assert cells[5].startswith("+1.0 [") and cells[6] == "50.0%" and cells[7] == "+1.0", table
