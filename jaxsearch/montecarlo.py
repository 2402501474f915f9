"""Monte Carlo runs in chunks: progress bar, per-chunk checkpoints, resume.

A run of N episodes is cut into chunks of ``chunk`` episodes (the last one padded to full size so
that it reuses the compilation, then trimmed).  With a checkpoint folder, each finished chunk is
written atomically as ``chunk-XXXXXX.parquet``; a resumed run reads the finished chunks and computes
only the missing ones.  Episode i always uses ``fold_in(PRNGKey(seed), i)``, so a resumed or
re-chunked run gives exactly the rows of an uninterrupted one.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import jax
import numpy as np
from tqdm.auto import tqdm

from jaxsearch import results
from jaxsearch.config import ExecOptions, Params, StaticConfig, config_to_dict, params_to_dict
from jaxsearch.parallel import run_episodes_sharded
from jaxsearch.policies import GREEDY, Policy
from jaxsearch.sim import DEFAULT_OPTIONS, expected_outcomes, mapped_world, run_episodes, run_key
from jaxsearch.world import World


def world_digest(world: World) -> str:
    """sha256 of a world's grids and metadata: a checkpoint is reused only for the same scene
    content, not merely the same name."""
    h = hashlib.sha256(repr((world.name, world.voxel_size, world.built_with)).encode())
    for leaf in jax.tree.leaves(world):
        h.update(np.ascontiguousarray(np.asarray(leaf)).tobytes())
    return h.hexdigest()


def run_fingerprint(
    world: World,
    config: StaticConfig,
    params: Params,
    seed: int,
    chunk: int,
    mode: str = "abstract",
    policy: Policy = GREEDY,
) -> dict[str, Any]:
    """What must match for a checkpoint to be reused (the execution options do not change a
    result, so they need not)."""
    return {
        "scene": world.name,
        "scene_digest": world_digest(world),
        "version": results.package_version(),
        "mode": mode,
        "policy": policy.name,
        "grid": list(world.shape),
        "seed": int(seed),
        "chunk": int(chunk),
        "config": config_to_dict(config),
        "params": params_to_dict(params),
    }


def run_monte_carlo(
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes: int,
    seed: int,
    chunk: int = 256,
    checkpoint_dir: Path | None = None,
    resume: bool = False,
    progress: bool = True,
    search=None,
    first_episode: int = 0,
    devices: int | None = 1,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
    expected: bool = False,
) -> dict[str, np.ndarray]:
    """Run episodes ``first_episode .. first_episode + num_episodes - 1`` and return their
    result columns (episode order).

    ``search`` (a :class:`jaxsearch.rendered.RenderedSearch` of the same world and config) runs
    rendered-mode episodes instead of abstract ones and adds a ``false_alarm`` column.
    ``devices`` (abstract mode): local devices to split each chunk over
    (:func:`jaxsearch.parallel.run_episodes_sharded`; None = all); results do not depend on it,
    nor on ``options``.  ``policy`` decides the looks and moves (the search's own, if given).
    ``expected`` (abstract mode) adds each episode's exact outcome distribution over its
    detection draws (:func:`jaxsearch.sim.expected_outcomes`, on one device): the columns
    :data:`jaxsearch.results.EXPECTED_COLUMNS`."""
    if num_episodes < 1:
        raise ValueError(f"num_episodes = {num_episodes} must be >= 1")
    chunk = max(1, min(int(chunk), int(num_episodes)))
    key = run_key(seed)
    mode = "abstract" if search is None else "rendered"
    fingerprint = run_fingerprint(world, config, params, seed, chunk, mode, policy)
    fingerprint["first_episode"] = int(first_episode)
    fingerprint["episodes"] = int(num_episodes)
    if search is not None and devices not in (1, None):
        raise ValueError(f"devices = {devices}: rendered mode runs on one device")
    if search is not None and expected:
        raise ValueError("expected = True: abstract mode only (a rendered look's verdict is "
                         "the recognizer's, not a draw)")  # fmt: skip
    if expected:
        fingerprint["expected"] = True
    if search is None:
        world = mapped_world(world, config, params)  # unknown boundaries: once, not per chunk
    if checkpoint_dir is not None:
        checkpoint_dir = results.open_checkpoints(Path(checkpoint_dir), fingerprint, resume)
    if devices is None:
        devices = len(jax.local_devices())
    parts = []
    starts = list(range(0, num_episodes, chunk))
    bar = tqdm(total=num_episodes, unit="ep", disable=not progress, desc=world.name)
    for offset in starts:
        n = min(chunk, num_episodes - offset)
        start = first_episode + offset
        path = None if checkpoint_dir is None else checkpoint_dir / f"chunk-{start:09d}.parquet"
        ids = np.arange(start, start + n, dtype=np.int64)
        cols = results.read_chunk(path, ids) if path is not None and path.exists() else None
        if cols is None:
            if search is not None:
                res = search.run(key, params, chunk, first_episode=start)
            elif devices == 1:
                res = run_episodes(key, world, config, params, chunk, start, options, policy)
            else:
                res = run_episodes_sharded(
                    key, world, config, params, chunk, start, devices, options, policy
                )
            cols = results.episode_rows(res, world, seed, config.boundaries)
            if expected:
                ex = expected_outcomes(key, world, config, params, chunk, start, options, policy)
                cols.update(results.expected_rows(ex))
            if search is not None:
                cols["false_alarm"] = search.false_alarms(res)
            cols["attention"] = np.full(len(cols["episode"]), bool(params.attention.enabled))
            cols = {k: v[:n] for k, v in cols.items()}
            if path is not None:
                results.write_chunk(cols, path)
        parts.append(cols)
        bar.update(n)
    bar.close()
    return results.concat_columns(parts)
