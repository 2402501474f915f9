"""Episodes over devices and processes (jaxsearch.parallel): identical to one device."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

from jaxsearch import parallel, results, sim
from jaxsearch.config import AttentionParams, ConfigError, ExecOptions, Params, StaticConfig
from jaxsearch.policies import GREEDY
from jaxsearch.scene_world import load_world

FOUR_DEVICES = textwrap.dedent(
    """
    import os, sys
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
    import jax, numpy as np
    from jaxsearch import sim, parallel
    from jaxsearch.config import ExecOptions, Params, StaticConfig
    from jaxsearch.scene_world import load_world
    assert len(jax.devices()) == 4
    cfg, opt = StaticConfig(voxel_size_m=0.1), ExecOptions(slots=8)
    world = load_world("room", cfg)
    key = jax.random.PRNGKey(3)
    runs = {d: parallel.run_episodes_sharded(key, world, cfg, Params(), 30, 5, d, opt)
            for d in (1, 2, 4)}
    runs[0] = sim.run_episodes(key, world, cfg, Params(), 30, 5, opt)
    np.savez(sys.argv[1], **{f"{d}_{i}": np.asarray(x)
             for d, r in runs.items() for i, x in enumerate(jax.tree.leaves(r))})
    """
)


def test_four_cpu_devices_give_one_devices_results_bit_for_bit(tmp_path):
    out = tmp_path / "runs.npz"
    proc = subprocess.run(
        [sys.executable, "-c", FOUR_DEVICES, str(out)], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = np.load(out)
    cfg = StaticConfig(voxel_size_m=0.1)
    here = sim.run_episodes(
        jax.random.PRNGKey(3), load_world("room", cfg), cfg, Params(), 30, 5, ExecOptions(slots=8)
    )
    leaves = jax.tree.leaves(here)
    for d in (0, 1, 2, 4):
        for i, leaf in enumerate(leaves):
            np.testing.assert_array_equal(got[f"{d}_{i}"], np.asarray(leaf), err_msg=f"{d} {i}")
    assert np.asarray(here.found).any() and np.asarray(here.actions).min() >= 1


def test_sharded_run_does_not_recompile():
    cfg, opt = StaticConfig(voxel_size_m=0.1), ExecOptions(slots=4)
    world = load_world("room", cfg)
    a = parallel.run_episodes_sharded(jax.random.PRNGKey(0), world, cfg, Params(), 8, options=opt)
    fn = parallel.sharded_run(parallel.local_mesh(), cfg, opt, GREEDY)
    b = parallel.run_episodes_sharded(
        jax.random.PRNGKey(1), world, cfg, Params(theta_move=0.1), 8, options=opt
    )
    assert fn._cache_size() == 1 and parallel.sharded_run.cache_info().currsize >= 1
    assert not np.array_equal(np.asarray(a.view_log), np.asarray(b.view_log))
    with pytest.raises(ConfigError, match="devices"):
        parallel.local_mesh(len(jax.local_devices()) + 1)
    with pytest.raises(ConfigError, match="first_episode"):
        parallel.run_episodes_sharded(jax.random.PRNGKey(0), world, cfg, Params(), 8, -1)
    with pytest.raises(ConfigError, match="attention"):
        on = Params().replace(attention=AttentionParams(enabled=True))
        parallel.run_episodes_sharded(jax.random.PRNGKey(0), world, cfg, on, 8)


def test_process_slices_cover_every_episode_once():
    for n in (1, 7, 10, 1001):
        for procs in (1, 2, 3, 8):
            spans = [parallel.process_slice(n, k, procs) for k in range(procs)]
            ids = np.concatenate([np.arange(f, f + c) for f, c in spans])
            np.testing.assert_array_equal(ids, np.arange(n))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_process_distributed_run_merges_to_the_one_process_result(tmp_path):
    """Two CPU processes with jax.distributed on localhost, each writing its part; merged, the
    rows equal a one-process run's."""
    base = ["--scene", "room", "--voxel-mm", "100", "--episodes", "21", "--chunk", "8", "--quiet"]
    cli = [sys.executable, "-m", "jaxsearch.cli", "run", *base]
    single = tmp_path / "one.parquet"
    subprocess.run([*cli, "--out", str(single)], check=True, capture_output=True, timeout=600)
    port = _free_port()
    out = tmp_path / "two.parquet"
    env = {
        **os.environ,
        "JAXSEARCH_COORDINATOR": f"127.0.0.1:{port}",
        "JAXSEARCH_NUM_PROCESSES": "2",
    }
    procs = [
        subprocess.Popen(
            [*cli, "--out", str(out)],
            env={**env, "JAXSEARCH_PROCESS_ID": str(k)},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for k in range(2)
    ]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-3000:]
    parts = sorted(tmp_path.glob("two.part-*-of-00002.parquet"))
    assert len(parts) == 2
    merged_path = tmp_path / "merged.parquet"
    m = subprocess.run(
        [
            sys.executable,
            "-m",
            "jaxsearch.cli",
            "merge",
            *map(str, parts),
            "--out",
            str(merged_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert m.returncode == 0, m.stderr
    one, merged = results.read_table(single), results.read_table(merged_path)
    assert set(one) == set(merged)
    for k in one:
        np.testing.assert_array_equal(one[k], merged[k], err_msg=k)
    with pytest.raises(ConfigError, match=r"missing \[1\], given more than once \[0\]"):
        parallel.merge_parts([parts[0], parts[0]], tmp_path / "bad.parquet")
    with pytest.raises(ConfigError, match=r"missing \[1\]"):
        parallel.merge_parts([parts[0]], tmp_path / "bad.parquet")
    with pytest.raises(ConfigError, match="use a .parquet or .csv"):
        parallel.merge_parts(parts, tmp_path / "merged.txt")
    with pytest.raises(ConfigError, match="not found"):
        parallel.merge_parts([tmp_path / "nothing.parquet"], tmp_path / "bad.parquet")
    with pytest.raises(ConfigError, match=r"is of another run .*\(its process count\)"):
        parallel.merge_parts([parts[0], single], tmp_path / "bad.parquet")


def test_slots_for_memory_grows_with_the_budget():
    cfg = StaticConfig(voxel_size_m=0.1)
    world = load_world("room", cfg)
    small = parallel.slots_for_memory(world, cfg, Params(), fraction=0.01)
    large = parallel.slots_for_memory(world, cfg, Params(), fraction=0.5)
    assert 1 <= small < large


def test_cli_chunk_sized_from_memory(tmp_path):
    out = tmp_path / "auto.parquet"
    cmd = [sys.executable, "-m", "jaxsearch.cli", "run", "--scene", "room", "--voxel-mm", "100"]
    proc = subprocess.run(
        [*cmd, "--episodes", "12", "--chunk", "0", "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "fit in half the device memory" in proc.stderr
    assert len(results.read_table(out)["episode"]) == 12
    bad = subprocess.run([*cmd, "--chunk", "-3", "--out", str(out)], capture_output=True, text=True)
    assert bad.returncode == 2 and "--chunk = -3" in bad.stderr
