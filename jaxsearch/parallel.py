"""Episodes over several devices and several processes, with JAX's own runtime.

* :func:`run_episodes_sharded`: the episode axis split over a 1-D mesh of local devices
  (``jax.shard_map``); each device streams its block of episodes through its slots
  (``sim.run_stream``).  Episode i uses ``fold_in(key, i)`` on every device count, so the
  results are those of :func:`jaxsearch.sim.run_episodes`, bit for bit.
* :func:`initialize_distributed` + :func:`process_slice`: several processes (hosts), each with
  ``jax.distributed.initialize``; process k runs its contiguous slice of the episodes on its own
  devices and writes its own result file; :func:`merge_parts` joins the files in episode order.
* :func:`slots_for_memory`: how many concurrent episodes fit in a device's memory, from the
  compiled program's own memory analysis.

Launching several processes, e.g. under SLURM (one task per host)::

    srun --ntasks=4 bash -c 'jaxsearch run --scene office --episodes 1000000 \\
        --out results/big.parquet --coordinator $MASTER:8476 \\
        --num-processes $SLURM_NTASKS --process-id $SLURM_PROCID'
    jaxsearch merge results/big.part-*-of-00004.parquet --out results/big.parquet

(or set ``JAXSEARCH_COORDINATOR``, ``JAXSEARCH_NUM_PROCESSES``, ``JAXSEARCH_PROCESS_ID``).
"""

from __future__ import annotations

import functools
import json
import os
import socket
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P

from jaxsearch import results, sim
from jaxsearch.config import ConfigError, ExecOptions, Params, StaticConfig
from jaxsearch.params import canonical_params
from jaxsearch.policies import GREEDY, Policy
from jaxsearch.world import World

AXIS = "episodes"


def local_mesh(devices: int | None = None) -> jax.sharding.Mesh:
    """A 1-D mesh over the first ``devices`` local devices (default all)."""
    local = jax.local_devices()
    n = len(local) if devices is None else devices
    if not isinstance(n, (int, np.integer)) or not 1 <= n <= len(local):
        raise ConfigError(
            f"devices = {devices!r}: this process has {len(local)}; allowed 1..{len(local)}"
        )
    return jax.sharding.Mesh(np.asarray(local[:n]), (AXIS,))


def run_episodes_sharded(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes: int,
    first_episode: int = 0,
    devices: int | None = None,
    options: ExecOptions = sim.DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
) -> sim.EpisodeResult:
    """:func:`jaxsearch.sim.run_episodes` with the episodes split over ``devices`` local
    devices (contiguous blocks; the last block padded with repeats, which are dropped)."""
    world = sim.mapped_world(world, config, params)
    sim.check_abstract_run(world, config, params, num_episodes, first_episode, options, policy)
    mesh = local_mesh(devices)
    n = mesh.size
    per = -(-num_episodes // n)
    ids = first_episode + np.minimum(np.arange(per * n), num_episodes - 1).astype(np.int32)
    prm = canonical_params(params)
    tables = sim.view_tables(world, config, prm, options)
    ids = jax.device_put(jnp.asarray(ids), jax.sharding.NamedSharding(mesh, P(AXIS)))
    sites = sim.target_sites(world, config)
    out = sharded_run(mesh, config, options, policy)(key, world, tables, prm, ids, sites)
    return jax.tree.map(lambda x: x[:num_episodes], out)


@functools.lru_cache(maxsize=16)
def sharded_run(mesh, config, options, policy):
    """The jitted shard_map of one (mesh, config, options, policy), cached: a second call does
    not recompile."""

    def block(key, world, tables, prm, ids, sites):
        return sim.run_with_tables(key, world, tables, prm, ids, config, options, policy, sites)

    return jax.jit(
        jax.shard_map(
            block,
            mesh=mesh,
            in_specs=(P(), P(), P(), P(), P(AXIS), P()),
            out_specs=P(AXIS),
            check_vma=False,  # no collectives; the loop's conds mix replicated and varying
        )
    )


def initialize_distributed(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    timeout_s: int = 120,
) -> tuple[int, int]:
    """``jax.distributed.initialize`` from arguments or the ``JAXSEARCH_COORDINATOR`` /
    ``JAXSEARCH_NUM_PROCESSES`` / ``JAXSEARCH_PROCESS_ID`` variables; returns (process id,
    process count).  Without a coordinator it does nothing and returns (0, 1), and a process
    count or id given without one is refused.  It says on stderr what it waits for, and gives
    up after ``timeout_s`` seconds with an error naming the coordinator."""
    coordinator = coordinator or os.environ.get("JAXSEARCH_COORDINATOR")
    if not coordinator:
        if num_processes is not None or process_id is not None:
            raise ConfigError(
                "--num-processes / --process-id need --coordinator host:port (process 0's "
                "address); without one the run is a single process"
            )
        return 0, 1
    try:
        n = int(
            num_processes if num_processes is not None else os.environ["JAXSEARCH_NUM_PROCESSES"]
        )
        k = int(process_id if process_id is not None else os.environ["JAXSEARCH_PROCESS_ID"])
    except KeyError as exc:
        raise ConfigError(f"a coordinator is set but {exc.args[0]} is not") from exc
    if n < 1 or not 0 <= k < n:
        raise ConfigError(f"process id {k} not in [0, {n - 1}] for {n} processes")
    print(
        f"process {k} of {n}: waiting for all {n} processes at the coordinator {coordinator} "
        f"(up to {timeout_s} s)",
        file=sys.stderr,
        flush=True,
    )
    if k > 0:  # JAX aborts the process when it cannot reach the coordinator: look first
        _wait_for_coordinator(coordinator, timeout_s)
    jax.distributed.initialize(
        coordinator_address=coordinator,
        num_processes=n,
        process_id=k,
        initialization_timeout=timeout_s,
    )
    return jax.process_index(), jax.process_count()


def _wait_for_coordinator(address: str, timeout_s: float) -> None:
    """Return once a TCP connection to ``address`` (host:port) opens; ConfigError naming it
    after ``timeout_s`` seconds of refusals."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"--coordinator {address!r}: give host:port")
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection((host, int(port)), timeout=1.0).close()
            return
        except OSError as exc:
            if time.monotonic() >= deadline:
                raise ConfigError(
                    f"the coordinator {address} did not answer within {timeout_s} s ({exc}); "
                    "start process 0 there first, or check the address"
                ) from exc
            time.sleep(0.5)


def process_slice(num_episodes: int, process_id: int, num_processes: int) -> tuple[int, int]:
    """(first episode, count) of process ``process_id``: contiguous, as equal as possible."""
    base, extra = divmod(num_episodes, num_processes)
    first = process_id * base + min(process_id, extra)
    return first, base + (1 if process_id < extra else 0)


def part_path(out: str | Path, process_id: int, num_processes: int) -> Path:
    out = Path(out)
    return out.with_name(f"{out.stem}.part-{process_id:05d}-of-{num_processes:05d}{out.suffix}")


# what must be equal in every part's record for the parts to be one run
RUN_IDENTITY = ("command", "mode", "scene", "episodes", "seed", "config", "params", "policy")


def _part_record(part: Path) -> dict:
    """The JSON record ``jaxsearch run`` wrote beside a part (ConfigError naming what lacks)."""
    if not part.is_file():
        raise ConfigError(f"merge: {part} not found")
    record = part.with_suffix(".json")
    try:
        meta = json.loads(record.read_text())
        meta["process"]["id"], meta["process"]["count"]  # noqa: B018 (present)
        return meta
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(
            f"merge: {part} has no readable run record {record.name} beside it ({exc}); merge "
            "takes the part files of one jaxsearch run with --num-processes"
        ) from exc


def merge_parts(parts: list[str | Path], out: str | Path) -> dict[str, np.ndarray]:
    """Join the per-process result files of one multi-process run into one, in episode order.

    Refused (ConfigError) unless every part of the run is given once, the parts' records agree
    on what determines the rows (:data:`RUN_IDENTITY`), and each part holds exactly its own
    episodes."""
    out = Path(out)
    if out.suffix not in (".parquet", ".csv"):
        raise ConfigError(f"merge: --out {out}: use a .parquet or .csv file name")
    results.check_writable(out)
    if not parts:
        raise ConfigError("merge: no part files given")
    paths = [Path(p) for p in parts]
    metas = [_part_record(p) for p in paths]
    count = metas[0]["process"]["count"]
    for path, meta in zip(paths, metas, strict=True):
        differ = [k for k in RUN_IDENTITY if meta.get(k) != metas[0].get(k)]
        if differ or meta["process"]["count"] != count:
            what = ", ".join(differ) or "process count"
            raise ConfigError(f"merge: {path} is of another run than {paths[0]} (its {what})")
    ids = sorted(m["process"]["id"] for m in metas)
    if ids != list(range(count)):
        missing = sorted(set(range(count)) - set(ids))
        twice = sorted({i for i in ids if ids.count(i) > 1})
        raise ConfigError(
            f"merge: the run has {count} parts; missing {missing or 'none'}, "
            f"given more than once {twice or 'none'}"
        )
    tables = []
    for path, meta in zip(paths, metas, strict=True):
        cols = results.read_table(path)
        first, n = meta["process"]["first_episode"], meta["process"]["episodes"]
        if not np.array_equal(cols.get("episode"), np.arange(first, first + n)):
            raise ConfigError(f"merge: {path} does not hold its episodes {first}..{first + n - 1}")
        if set(cols) != set(tables[0] if tables else cols):
            raise ConfigError(f"merge: {path} has other columns than {paths[0]}")
        tables.append(cols)
    cols = results.concat_columns(tables)
    order = np.argsort(cols["episode"], kind="stable")
    cols = {k: v[order] for k, v in cols.items()}
    (results.write_csv if out.suffix == ".csv" else results.write_parquet)(cols, out)
    return cols


def slots_for_memory(
    world: World,
    config: StaticConfig,
    params: Params,
    options: ExecOptions = sim.DEFAULT_OPTIONS,
    device: jax.Device | None = None,
    fraction: float = 0.5,
    probe: tuple[int, int] = (64, 128),
) -> int:
    """The largest number of concurrent episodes (``ExecOptions.slots``) whose
    program fits in ``fraction`` of the device's memory.  The per-slot footprint is the slope
    of XLA's memory analysis (arguments + outputs + temporaries) between two probe sizes.
    Devices that do not report their memory (the CPU) use the host's physical memory."""
    device = device or jax.local_devices()[0]
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        limit = stats["bytes_limit"]
    else:
        limit = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    prm = canonical_params(params)
    tables = sim.view_tables(world, config, prm, options)
    sites = sim.target_sites(world, config)

    def footprint(slots: int) -> int:
        opts = options.replace(slots=slots)
        ids = jnp.arange(slots, dtype=jnp.int32)
        key = jax.random.PRNGKey(0)
        mem = (
            sim.run_with_tables.lower(key, world, tables, prm, ids, config, opts, GREEDY, sites)
            .compile()
            .memory_analysis()
        )
        return int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)

    lo, hi = probe
    f_lo, f_hi = footprint(lo), footprint(hi)
    per_slot = max((f_hi - f_lo) / (hi - lo), 1.0)
    fixed = f_lo - per_slot * lo
    return int(max(1, (fraction * limit - fixed) // per_slot))
