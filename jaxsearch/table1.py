"""The paper's Table I at scale: paired rendered searches without and with attention.

In each scene (default the three built-in MJCF offices) N random placements (robot start,
target voxel and yaw) are drawn; every placement is searched in rendered mode twice, attention
off and on, with the same draws (episode i of a scene uses ``fold_in(scene key, i)`` in both
conditions; the conditions differ only in ``Params.attention.enabled``).  The work goes in
chunks of placements; each finished chunk (both conditions) is written atomically to
``DIR/chunks/`` and a resumed run (``resume=True``) computes only the missing chunks, so its
results are identical to an uninterrupted run's.

Outputs in DIR: ``episodes.parquet`` (one row per episode and condition), ``summary.json``
(:func:`jaxsearch.paired.summarize_paired` plus the run's config, seeds, versions and device),
``table1.md`` (the paper's layout beside the paper's numbers), ``distributions.png`` and
``paired.png``.
"""

from __future__ import annotations

import dataclasses
import zlib
from pathlib import Path
from typing import Any

import jax
import numpy as np
from tqdm.auto import tqdm

from jaxsearch import paired, results
from jaxsearch.attention import AttentionConfig
from jaxsearch.calibration import PROFILE_TERMS, rendered_params
from jaxsearch.config import (
    AttentionParams,
    ConfigError,
    DetectionProfile,
    ExecOptions,
    Params,
    StaticConfig,
    config_to_dict,
    options_to_dict,
    params_to_dict,
)
from jaxsearch.errors import SceneError
from jaxsearch.rendered import SUPPORTS, RenderedSearch
from jaxsearch.scenes import builtin_mjcf_path, load
from jaxsearch.sim import check_seed, run_key

DEFAULT_SCENES = ("office1", "office2", "office3")

SCENE_SETS = {
    "offices": DEFAULT_SCENES,
    "paperlike": tuple(f"office{i}" for i in range(4, 10)),
}
"""Names of sets of built-in scenes that ``scenes`` may give: the three offices of growing size,
and the six paper-like ones (4 x 4 to 5 x 5 m, :mod:`jaxsearch.scenes.make_builtin`)."""


FRAME_EDGES = ("fitted", "ignored")
"""How the model's b treats the frame's edges, the elevation, the near range and partly hidden
targets (``run_table1(frame_edges=)``): "fitted" the calibrated terms (the default), "ignored"
those terms at their neutral values, b of distance and off-axis angle alone, trusted up to the
frame's edges, at any elevation and however much of the target is hidden (the model before
issue 24 item 4; for ablations).  Only the model changes: the truth, which places the targets, keeps
the calibrated profile."""


def model_frame_edges(params: Params, frame_edges: str) -> Params:
    """``params`` whose model b has its frame-edge, elevation, near-range and hidden terms as
    :data:`FRAME_EDGES` says."""
    if frame_edges not in FRAME_EDGES:
        raise ConfigError(f"frame_edges = {frame_edges!r}; allowed {FRAME_EDGES}")
    if frame_edges == "fitted":
        return params
    neutral = DetectionProfile()
    edges = {f: getattr(neutral, f) for f in PROFILE_TERMS}
    return params.replace(model=dataclasses.replace(params.model, **edges))


BEFORE_SWITCHES = {
    "support": "admissible",
    "projection": "point",
    "saliency_rule": "product",
    "frame_edges": "ignored",
    "basis": "21px",
}
"""The five model switches at their values before issue 24's fixes: what a run record that
lacks a switch's key used (the committed runs of 2026-12-13 have none of them)."""


def run_variant(run: dict[str, Any]) -> dict[str, str]:
    """The model switches of a run record (``summary.json``'s "run"): ``support``,
    ``projection``, ``saliency_rule``, ``frame_edges`` and (AIM) ``basis``, each the value it
    records or, where it records none, :data:`BEFORE_SWITCHES`'."""
    att = run.get("attention_config", {})
    recorded = {
        "support": run.get("support"),
        "projection": att.get("projection"),
        "saliency_rule": run.get("config", {}).get("saliency_rule"),
        "frame_edges": run.get("frame_edges"),
        "basis": att.get("basis"),
    }
    return {k: v if v is not None else BEFORE_SWITCHES[k] for k, v in recorded.items()}


def describe_variant(run: dict[str, Any]) -> str:
    """:func:`run_variant` in words, e.g. "support target, projection surface, ..."."""
    return ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in run_variant(run).items())


def expand_scenes(scenes) -> tuple[str, ...]:
    """``scenes`` with each set name of :data:`SCENE_SETS` replaced by its scenes."""
    return tuple(s for name in scenes for s in SCENE_SETS.get(name, (name,)))


def scene_key(seed: int, scene: str) -> jax.Array:
    """The base key of a scene's placements: independent of the scene list's order."""
    return jax.random.fold_in(run_key(seed), zlib.crc32(scene.encode()) & 0x7FFFFFFF)


def check_study(out_dir, episodes: int, scenes, seed: int, chunk: int) -> tuple[str, ...]:
    """The checks of a paired study's arguments, before any work (ValueError or SceneError
    naming the field); returns the scenes with set names expanded (:func:`expand_scenes`)."""
    scenes = expand_scenes(scenes)
    if episodes < 1:
        raise ValueError(f"episodes = {episodes} must be >= 1 (placements per scene)")
    if chunk < 1:
        raise ValueError(f"chunk = {chunk} must be >= 1")
    repeated = sorted({s for s in scenes if list(scenes).count(s) > 1})
    if repeated:  # the same placements again: every pair would count twice
        raise ValueError(f"scenes: {', '.join(repeated)} given more than once; name each once")
    check_seed(seed)  # the seed's range
    for scene in scenes:  # each scene exists
        if builtin_mjcf_path(scene) is None and not Path(scene).is_file():
            raise SceneError(f"scenes: no scene file or built-in MJCF scene named {scene!r}")
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise ValueError(f"--out {out_dir}: is a file; give a folder")
    results.check_writable(Path(out_dir) / "episodes.parquet")
    return scenes


def condition_params(base: Params, attention: bool, kappa: float) -> Params:
    return base.replace(attention=AttentionParams(enabled=attention, kappa=kappa))


def run_table1(
    out_dir: str | Path,
    episodes: int,
    scenes: tuple[str, ...] = DEFAULT_SCENES,
    seed: int = 0,
    chunk: int = 64,
    max_actions: int = 60,
    kappa: float = 20.0,
    theta_move: float = 0.05,
    position_spacing_m: float = 1.0,
    placement: str = "study",
    support: str = "target",
    projection: str = "surface",
    saliency_rule: str = "max",
    aim_basis: str = "9px",
    frame_edges: str = "fitted",
    resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) the experiment and write its outputs; returns the summary.

    ``scenes`` are MJCF files, built-in scenes or set names (:data:`SCENE_SETS`).
    ``theta_move`` (Params.theta_move, the coverage below which the robot moves) and
    ``position_spacing_m`` (the candidate-position lattice) default to the paper's 0.05 and our
    1 m; they are exposed for the controlled runs of ``experiments/table1_sweep.py``.
    ``placement`` is ``StaticConfig.placement``: "study" (default, the paper-like
    protocol: targets on furniture tops and the floor near walls, turned to the room),
    "findable" or "uniform"; recorded with the config in the fingerprint and the summary.
    ``support`` (``RenderedSearch``), ``projection`` and ``aim_basis`` (``AttentionConfig``
    ``projection`` and ``basis``) and ``saliency_rule`` (``StaticConfig``) switch the model's
    fixes off one at a time for ablations, as does ``frame_edges`` (:data:`FRAME_EDGES`); all
    five are recorded too.
    """
    scenes = check_study(out_dir, episodes, scenes, seed, chunk)
    out = Path(out_dir)
    chunk = min(chunk, episodes)
    config = StaticConfig(
        max_actions=max_actions,
        position_spacing_m=position_spacing_m,
        placement=placement,
        saliency_rule=saliency_rule,
    )
    variant = {
        "support": support,
        "attention_config": {"projection": projection, "basis": aim_basis},
        "frame_edges": frame_edges,
    }
    if support not in SUPPORTS:
        raise ConfigError(f"support = {support!r}; allowed {SUPPORTS}")
    attention = AttentionConfig(projection=projection, basis=aim_basis)  # checks name fields
    options = ExecOptions(slots=chunk)
    base = model_frame_edges(rendered_params().replace(theta_move=theta_move), frame_edges)
    fingerprint = {
        "experiment": "table1",
        "version": results.package_version(),
        "scenes": list(scenes),
        "episodes": episodes,
        "seed": seed,
        "chunk": chunk,
        "kappa": kappa,
        "config": config_to_dict(config),
        **variant,
        "options": options_to_dict(options),
        "params": params_to_dict(condition_params(base, True, kappa)),
    }
    chunks = results.open_checkpoints(out / "chunks", fingerprint, resume)
    total = 2 * episodes * len(scenes)

    def conditions_in(scene: str) -> list[Condition]:
        search = RenderedSearch(
            load(scene), config, options=options, attention_config=attention, support=support
        )
        return [
            Condition(search, condition_params(base, on, kappa), {"attention": on})
            for on in (False, True)
        ]

    with tqdm(total=total, unit="ep", disable=not progress, desc="table1") as bar:
        parts = [
            part
            for scene in scenes
            for part in paired_chunks(scene, conditions_in, 2, chunks, episodes, chunk, seed, bar)
        ]
    cols = results.concat_columns(parts)
    return write_outputs(cols, out, fingerprint)


@dataclasses.dataclass(frozen=True)
class Condition:
    """One condition of a paired study: its search, its params and the columns (name ->
    value, the same for every row) that mark its rows."""

    search: RenderedSearch
    params: Params
    marks: dict[str, Any]


def paired_chunks(scene, conditions_in, count, chunks, episodes, chunk, seed, bar):
    """The chunks of one scene's placements (each with the rows of every one of the ``count``
    conditions, in order), read where a valid one is on disk, else searched and written.
    ``conditions_in(scene)`` gives the :class:`Condition` list (``count`` long), built at the
    first missing chunk; placement i of every
    condition is episode i of ``scene_key(seed, scene)``, so the conditions share its draws
    (checked: the same start, target voxel and yaw)."""
    conditions = None
    key = scene_key(seed, scene)
    for start in range(0, episodes, chunk):
        path = chunks / f"{scene}-{start:09d}.parquet"
        n = min(chunk, episodes - start)
        ids = np.tile(np.arange(start, start + n, dtype=np.int64), count)
        done = results.read_chunk(path, ids) if path.exists() else None
        if done is not None:
            bar.update(count * n)
            yield done
            continue
        if conditions is None:
            conditions = conditions_in(scene)
            if len(conditions) != count:
                raise ValueError(f"{len(conditions)} conditions; expected {count}")
        rows = []
        for cond in conditions:
            res = cond.search.run(key, cond.params, chunk, first_episode=start)
            boundaries = cond.search.config.boundaries
            cols = results.episode_rows(res, cond.search.world, seed, boundaries)
            cols["false_alarm"] = cond.search.false_alarms(res)
            cols["placement"] = cols["episode"]
            for name, value in cond.marks.items():
                cols[name] = np.full(len(cols["episode"]), value)
            rows.append({k: v[:n] for k, v in cols.items()})
            bar.update(n)
        for other in rows[1:]:
            for name in ("start_position", "target_x_m", "target_y_m", "target_z_m",
                         "target_yaw_rad"):  # fmt: skip
                if name in other and not np.array_equal(other[name], rows[0][name]):
                    raise RuntimeError(f"{scene}: the conditions drew different {name}")
        part = results.concat_columns(rows)
        results.write_chunk(part, path)
        yield part


def write_outputs(cols: dict[str, np.ndarray], out: Path, fingerprint: dict) -> dict[str, Any]:
    """episodes.parquet, summary.json, table1.md and the plots of finished results."""
    order = np.lexsort((cols["attention"], cols["placement"], cols["scene"]))
    cols = {k: v[order] for k, v in cols.items()}
    results.write_parquet(cols, out / "episodes.parquet")
    summary = paired.summarize_paired(cols)
    meta = results.run_metadata(command="table1", run=fingerprint, summary=summary)
    results.write_json(meta, out / "summary.json")
    title = (
        f"Table I: {fingerprint['episodes']} placements x {len(fingerprint['scenes'])} scenes, "
        f"seed {fingerprint['seed']}, rendered mode, "
        f"{fingerprint['config'].get('placement', 'findable')} placement"
    )
    table = paired.format_table1(summary, title)
    tmp = out / "table1.md.tmp"
    tmp.write_text(table + "\n")
    tmp.replace(out / "table1.md")
    paired.plot_distributions(cols, out / "distributions.png")
    paired.plot_paired(cols, out / "paired.png")
    return summary
