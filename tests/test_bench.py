"""The benchmark scripts run end to end on small sizes and write the records issue 6 asks for."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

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
    out = tmp_path / "bench.json"
    args = "--scenes room --batches 1 16 --reference-episodes 2 --layout sparse --json"
    table = run("bench.py", *args.split(), str(out))
    doc = json.loads(out.read_text())
    assert doc["machine"].startswith("cpu")
    recs = doc["records"]
    assert [r["impl"] for r in recs] == ["reference", "jaxsearch", "jaxsearch"]
    for r in recs:
        assert SCHEMA <= set(r), SCHEMA - set(r)
        assert r["episode_steps_per_s"] > 0 and r["episodes_per_s"] > 0 and r["peak_bytes"] > 0
        assert r["voxels"] == 80 * 60 * 40 and r["mode"] == "abstract" and not r["attention"]
    assert [r["batch"] for r in recs[1:]] == [1, 16]
    assert all(r["layout"] == "sparse" for r in recs[1:])
    assert "| room |" in table and "vs reference" in table
    png = tmp_path / "scaling.png"
    run("scaling_plot.py", str(out), "--out", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_floor_measures_both_layouts_against_the_bandwidth_floor(tmp_path):
    out = tmp_path / "floor.json"
    args = "--scene room --slots 16 --tiles 8 --rounds 2 --bandwidth-mib 16 --layouts sparse dense"
    table = run("floor.py", *args.split(), "--json", str(out))
    recs = json.loads(out.read_text())["records"]
    assert [r["layout"] for r in recs] == ["sparse", "dense"]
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


def test_floor_runs_the_kernel_with_the_update_fused_and_its_settings(tmp_path):
    out = tmp_path / "floor.json"
    args = "--scene room --slots 16 --tiles 8 --rounds 2 --bandwidth-mib 16 --layouts dense"
    run("floor.py", *args.split(), "--kernels", "pallas_interpret", "--voxel-splits", "2",
        "--lanes", "16", "--num-stages", "2", "--json", str(out))  # fmt: skip
    (rec,) = json.loads(out.read_text())["records"]
    assert rec["score_kernel"] == "pallas_interpret" and rec["voxel_splits"] == 2
    assert rec["lanes"] == 16 and rec["num_stages"] == 2 and rec["num_warps"] is None
    assert rec["update_in_kernel"] and 0 < rec["fraction_of_floor"] < 1
    for option, message in [
        ("--voxel-splits=0", "--voxel-splits = 0; allowed >= 1"),
        ("--lanes=24", "--lanes = 24; allowed >= 16, a power of two"),
    ]:
        proc = subprocess.run(
            [sys.executable, str(ROOT / "experiments" / "floor.py"), option],
            cwd=ROOT, capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert proc.returncode != 0 and message in proc.stderr


def test_look_profile_times_every_stage_and_its_checks_hold(tmp_path):
    out = tmp_path / "profile.json"
    run("profile_look.py", "--frames", "2", "--reps", "1", "--json", str(out))
    doc = json.loads(out.read_text())
    stages = {r["stage"]: r for r in doc["records"]}
    for name in ("render", "recognizer", "whole pipeline", "aim self-information (compare)"):
        assert stages[name]["us_per_frame"] > 0, name
    assert not any("error" in r for r in doc["records"])
    checks = doc["checks"]  # the candidates equal what they replace, to rounding
    assert checks["quantile - jnp.quantile, max abs"] <= 1e-4  # AIM nats of order 100
    assert max(checks["self-information ways, max abs diff from scatter"].values()) < 1e-3


def test_footprints_bound_an_incremental_scoring(tmp_path):
    out = tmp_path / "fp.json"
    run("footprints.py", "--scenes", "room", "--episodes", "16", "--json", str(out))
    (rec,) = json.loads(out.read_text())["records"]
    assert 0 < rec["footprint_mean"] <= rec["footprint_max"] <= rec["admissible"]
    assert 0 < rec["rows_mean"] <= rec["rows_max"]
    assert 0 < rec["delta_over_full_mean"] <= rec["delta_over_full_static"] <= 1
    assert rec["looks"] >= 16 and rec["moves"] >= 0


def test_frame_use_counts_the_frames_a_loop_renders(tmp_path):
    out = tmp_path / "fu.json"
    run("frame_use.py", "--slots", "12", "--frames", "4", "--chunks", "4", "2", "1",
        "--json", str(out))  # fmt: skip
    rec = json.loads(out.read_text())
    served = np.asarray(rec["served"])
    assert served.sum() == rec["looks"] > 0 and np.all(served <= 4)
    assert np.all(served <= np.asarray(rec["looking"]))
    use = {r["chunk"]: r for r in rec["rows"]}
    assert use[None]["frames_rendered"] == 4 * rec["iterations"]  # a fixed 4 per iteration
    assert use[1]["frames_rendered"] == rec["looks"] and use[1]["utilization"] == 1.0
    assert use[None]["utilization"] <= use[4]["utilization"] <= use[2]["utilization"] <= 1.0


def test_compile_time_splits_trace_and_compile(tmp_path):
    out = tmp_path / "ct.json"
    run("compile_time.py", "--slots", "4", "--json", str(out))
    (rec,) = json.loads(out.read_text())["records"]
    assert rec["trace_s"] > 0 and rec["compile_s"] > 0
    assert rec["frames_per_iteration"] == 4 and 1 <= rec["frames_per_batch"] <= 4


def test_loop_profile_reads_kernel_times_back(tmp_path):
    out = tmp_path / "pl.json"
    run("profile_loop.py", "--scene", "room", "--slots", "8", "--rounds", "2", "--json", str(out))
    (rec,) = json.loads(out.read_text())["records"]
    assert rec["looks"] > 0 and rec["looks_per_s"] > 0
    kernels = rec["kernels"]
    assert kernels and all(k["thread_s"] >= 0 and k["calls"] >= 1 for k in kernels.values())
    assert not any(name.startswith(("ThunkExecutor", "while")) for name in kernels)


def test_tile_kernel_bench_times_xla_and_the_kernel(tmp_path):
    out = tmp_path / "kernel.json"
    args = "--scene room --slots 16 --tile 8 --bandwidth-mib 16 --interpret --precisions highest"
    args += " --xla-precisions --settings 8,64,4,3 8,64,4,3,2 --pad-to 0 64 --misses 0.5"
    run("tile_kernel_bench.py", *args.split(), "--json", str(out))
    recs = {r["name"]: r for r in json.loads(out.read_text())["records"]}
    xla = {f"xla score_episodes, tiles at once {k}" for k in (0, 1)}
    assert xla <= set(recs)
    records = json.loads(out.read_text())["records"]
    assert recs["xla update of the missed beliefs"]["ms"] > 0
    missed = [r for r in records if r["name"].endswith("50% misses applied")]
    assert [r["setting"] for r in missed] == ["8,64,4,3", "8,64,4,3,2"] * 2  # unpadded, padded
    assert all(r["ms"] > 0 for r in missed)
    kernel = [r for r in records if r["name"].startswith("kernel highest") and r not in missed]
    assert len(kernel) == 4 and all("padded to" in r["name"] for r in kernel[2:])
    for r in kernel:  # the same scores as XLA's float32, padded or not
        assert r["ms"] > 0 and r["max_abs_diff"] < 1e-5


def test_refill_bench_times_the_select_and_the_scatters(tmp_path):
    out = tmp_path / "refill.json"
    table = run("refill_bench.py", "--slots", "16", "--voxels", "40", "--rows", "0", "4",
                "--iterations", "3", "--json", str(out))  # fmt: skip
    doc = json.loads(out.read_text())
    assert [r["rows_at_once"] for r in doc["records"]] == [None, 0, 4]
    assert all(r["ms"] > 0 for r in doc["records"])
    assert "| select over every row |" in table and "| scatters of 4 rows |" in table


def test_compare_runs_finds_exactly_the_episodes_that_differ(tmp_path):
    """Two result tables of fresh random episodes, the second shuffled and changed in known
    rows (one decision column each, and one final_p_out beyond the tolerance)."""
    from jaxsearch import results

    decisions = ("found", "actions", "moves", "moved", "time_s", "distance_m",
                 "start_position", "target_voxel_i", "target_voxel_j", "target_voxel_k",
                 "target_yaw_rad")  # fmt: skip

    rng = np.random.default_rng()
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


def test_cpu_dot_bench_times_float32_and_bfloat16_products(tmp_path):
    out = tmp_path / "dot.json"
    table = run("cpu_dot_bench.py", "--shapes", "8x300x5", "--repeats", "2", "--json", str(out))
    (rec,) = json.loads(out.read_text())["records"]
    assert rec["shape"] == [8, 300, 5] and rec["float32_s"] > 0 and rec["bfloat16_s"] > 0
    assert rec["bfloat16_speedup"] == rec["float32_s"] / rec["bfloat16_s"]
    assert "| 8x300x5 |" in table
    proc = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "cpu_dot_bench.py"), "--shapes", "8x0x5"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode != 0 and "every size must be >= 1" in proc.stderr
