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
import os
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
        raise ConfigError(f"devices = {devices!r}: this process has {len(local)}; allowed 1..")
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
    sim.check_abstract_run(world, config, params, num_episodes, first_episode, options, policy)
    mesh = local_mesh(devices)
    n = mesh.size
    per = -(-num_episodes // n)
    ids = first_episode + np.minimum(np.arange(per * n), num_episodes - 1).astype(np.int32)
    prm = canonical_params(params)
    tables = sim.view_tables(world, config, prm, options)
    ids = jax.device_put(jnp.asarray(ids), jax.sharding.NamedSharding(mesh, P(AXIS)))
    out = sharded_run(mesh, config, options, policy)(key, world, tables, prm, ids)
    return jax.tree.map(lambda x: x[:num_episodes], out)


@functools.lru_cache(maxsize=16)
def sharded_run(mesh, config, options, policy):
    """The jitted shard_map of one (mesh, config, options, policy), cached: a second call does
    not recompile."""

    def block(key, world, tables, prm, ids):
        return sim.run_with_tables(key, world, tables, prm, ids, config, options, policy)

    return jax.jit(
        jax.shard_map(
            block,
            mesh=mesh,
            in_specs=(P(), P(), P(), P(), P(AXIS)),
            out_specs=P(AXIS),
            check_vma=False,  # no collectives; the loop's conds mix replicated and varying
        )
    )


def initialize_distributed(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
) -> tuple[int, int]:
    """``jax.distributed.initialize`` from arguments or the ``JAXSEARCH_COORDINATOR`` /
    ``JAXSEARCH_NUM_PROCESSES`` / ``JAXSEARCH_PROCESS_ID`` variables; returns (process id,
    process count).  Without a coordinator it does nothing and returns (0, 1)."""
    coordinator = coordinator or os.environ.get("JAXSEARCH_COORDINATOR")
    if not coordinator:
        return 0, 1
    try:
        n = int(
            num_processes if num_processes is not None else os.environ["JAXSEARCH_NUM_PROCESSES"]
        )
        k = int(process_id if process_id is not None else os.environ["JAXSEARCH_PROCESS_ID"])
    except KeyError as exc:
        raise ConfigError(f"a coordinator is set but {exc.args[0]} is not") from exc
    if not 0 <= k < n:
        raise ConfigError(f"process id {k} not in [0, {n - 1}] for {n} processes")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=n, process_id=k)
    return jax.process_index(), jax.process_count()


def process_slice(num_episodes: int, process_id: int, num_processes: int) -> tuple[int, int]:
    """(first episode, count) of process ``process_id``: contiguous, as equal as possible."""
    base, extra = divmod(num_episodes, num_processes)
    first = process_id * base + min(process_id, extra)
    return first, base + (1 if process_id < extra else 0)


def part_path(out: str | Path, process_id: int, num_processes: int) -> Path:
    out = Path(out)
    return out.with_name(f"{out.stem}.part-{process_id:05d}-of-{num_processes:05d}{out.suffix}")


def merge_parts(parts: list[str | Path], out: str | Path) -> dict[str, np.ndarray]:
    """Join per-process result files into one, in episode order; checks that no episode is
    missing or repeated."""
    if not parts:
        raise ConfigError("merge: no part files given")
    cols = results.concat_columns([results.read_table(p) for p in sorted(map(Path, parts))])
    order = np.argsort(cols["episode"], kind="stable")
    cols = {k: v[order] for k, v in cols.items()}
    ep = cols["episode"]
    if len(ep) and (np.any(np.diff(ep) != 1)):
        raise ConfigError(
            f"merge: the parts do not hold one contiguous run of episodes ({len(ep)} rows, "
            f"episodes {ep.min()}..{ep.max()})"
        )
    out = Path(out)
    if out.suffix == ".csv":
        results.write_csv(cols, out)
    else:
        results.write_parquet(cols, out)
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

    def footprint(slots: int) -> int:
        opts = options.replace(slots=slots)
        ids = jnp.arange(slots, dtype=jnp.int32)
        key = jax.random.PRNGKey(0)
        mem = (
            sim.run_with_tables.lower(key, world, tables, prm, ids, config, opts)
            .compile()
            .memory_analysis()
        )
        return int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)

    lo, hi = probe
    f_lo, f_hi = footprint(lo), footprint(hi)
    per_slot = max((f_hi - f_lo) / (hi - lo), 1.0)
    fixed = f_lo - per_slot * lo
    return int(max(1, (fraction * limit - fixed) // per_slot))
