"""Episode results as tables: rows, atomic Parquet/JSON writes, summaries with 95% intervals."""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from jaxsearch.types import EpisodeResult
from jaxsearch.world import World


def episode_rows(
    result: EpisodeResult, world: World, seed: int, boundaries: str = "known"
) -> dict[str, np.ndarray]:
    """Columns (one entry per episode) of a batch result of a run whose
    ``StaticConfig.boundaries`` is ``boundaries``."""
    r = {k: np.asarray(v) for k, v in vars(result).items()}
    n = len(r["episode"])
    ijk = np.stack(
        np.unravel_index(np.asarray(world.admissible_index)[r["target_index"]], world.shape), -1
    )
    centers = np.asarray(world.admissible_centers)[r["target_index"]]
    cols = {
        "episode": r["episode"].astype(np.int64),
        "seed": np.full(n, seed, np.int64),
        "scene": np.array([world.name] * n),
        "found": r["found"].astype(bool),
        "actions": r["actions"].astype(np.int64),
        "time_s": r["time_s"].astype(np.float64),
        "distance_m": r["distance_m"].astype(np.float64),
        "moves": r["moves"].astype(np.int64),
        "moved": r["moved"].astype(bool),
        "findable": r["findable"].astype(bool),
        "start_position": r["start_position"].astype(np.int64),
        "target_x_m": centers[:, 0].astype(np.float64),
        "target_y_m": centers[:, 1].astype(np.float64),
        "target_z_m": centers[:, 2].astype(np.float64),
        "target_voxel_i": ijk[:, 0].astype(np.int64),
        "target_voxel_j": ijk[:, 1].astype(np.int64),
        "target_voxel_k": ijk[:, 2].astype(np.int64),
        "target_yaw_rad": r["target_yaw"].astype(np.float64),
        "final_p_out": r["final_p_out"].astype(np.float64),
        "boundaries": np.array([boundaries] * n),
        "primary_scan_looks": r["primary_scan_looks"].astype(np.int64),
        "region_voxels_final": r["region_voxels_final"].astype(np.int64),
        "map_known_fraction_final": r["map_known_fraction_final"].astype(np.float64),
    }
    for name in ("time_s", "distance_m", "final_p_out"):
        if not np.all(np.isfinite(cols[name])):
            raise FloatingPointError(f"non-finite values in result column {name!r}")
    return cols


def concat_columns(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path: Path, flag: str = "--out") -> None:
    """ConfigError naming ``flag`` unless a file can be created at ``path`` (checked before
    any work: not under a file, not a directory, a writable folder)."""
    from jaxsearch.errors import ConfigError

    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a directory; give a file name")
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"{flag} {path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path}: the folder {parent} is not writable")


def atomic_write(path: Path, write) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp made it 0600; a result is the user's file
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_parquet(columns: dict[str, np.ndarray], path: Path) -> None:
    """Write columns to Parquet atomically (temporary file, then rename)."""
    table = pa.table(columns)
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def write_csv(columns: dict[str, np.ndarray], path: Path) -> None:
    """Write columns to CSV atomically."""
    import pyarrow.csv as pacsv

    table = pa.table(columns)
    atomic_write(path, lambda tmp: pacsv.write_csv(table, tmp))


def write_json(obj: Any, path: Path) -> None:
    """Write JSON atomically."""

    def w(tmp):
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=2, sort_keys=True, default=str)
            f.write("\n")

    atomic_write(path, w)


CHECKSUM_KEY = b"jaxsearch.sha256"


def columns_digest(columns: dict[str, np.ndarray]) -> str:
    """sha256 of the columns (names, dtypes and values, in name order)."""
    h = hashlib.sha256()
    for name in sorted(columns):
        arr = np.ascontiguousarray(np.asarray(columns[name]))
        h.update(name.encode() + b"\0" + str(arr.dtype).encode() + b"\0")
        h.update(arr.tobytes() if arr.dtype != object else repr(arr.tolist()).encode())
    return h.hexdigest()


def _table_columns(table: pa.Table) -> dict[str, np.ndarray]:
    return {name: table.column(name).to_numpy() for name in table.column_names}


def write_chunk(columns: dict[str, np.ndarray], path: Path) -> None:
    """A checkpoint chunk: Parquet (atomic) with the columns' sha256 in its metadata."""
    table = pa.table(columns)
    digest = columns_digest(_table_columns(table))  # as they read back
    table = table.replace_schema_metadata({CHECKSUM_KEY: digest.encode()})
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def read_chunk(path: Path, episodes: np.ndarray) -> dict[str, np.ndarray] | None:
    """The columns of a checkpoint chunk that holds exactly ``episodes`` (i64[n], the episode
    column in row order) with an intact checksum; None (after saying why on stderr) for a chunk
    that is unreadable, truncated, rewritten or of other episodes, so that it is recomputed."""
    try:
        table = pq.read_table(path)
        cols = _table_columns(table)
        stored = (table.schema.metadata or {}).get(CHECKSUM_KEY, b"").decode()
        if stored != columns_digest(cols):
            why = "its checksum does not match its rows"
        elif not np.array_equal(np.asarray(cols.get("episode")), np.asarray(episodes)):
            why = f"it does not hold episodes {int(episodes[0])}..{int(episodes[-1])}"
        else:
            return cols
    except (OSError, pa.ArrowException) as exc:
        why = f"it cannot be read ({exc})"
    print(f"jaxsearch: checkpoint {path} is damaged ({why}): computing it again", file=sys.stderr)
    return None


def package_version() -> str:
    """The installed jaxsearch version ("unknown" when run from a source tree)."""
    try:
        from importlib.metadata import version

        return version("jaxsearch")
    except Exception:  # pragma: no cover - not installed as a package
        return "unknown"


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Columns of a results Parquet or CSV file."""
    path = Path(path)
    if path.suffix == ".csv":
        import pyarrow.csv as pacsv

        table = pacsv.read_csv(path)
    else:
        table = pq.read_table(path)
    return _table_columns(table)


def run_metadata(**extra: Any) -> dict[str, Any]:
    """Versions, device and time of a run, plus what the caller adds (config, params, seed...)."""
    import jax

    meta = {
        "date_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "jax": jax.__version__,
        "numpy": np.__version__,
        "devices": [str(d) for d in jax.devices()],
    }
    meta["jaxsearch"] = package_version()
    meta.update(extra)
    return meta


def open_checkpoints(folder: Path, fingerprint: dict[str, Any], resume: bool) -> Path:
    """Prepare a checkpoint folder for a run described by ``fingerprint`` (JSON-able).

    A new folder gets ``run.json``.  A folder that already holds one is refused unless
    ``resume`` is set, and refused when its fingerprint differs (other scene, seed, config...).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fp_path = folder / "run.json"
    if not fp_path.exists() and any(folder.glob("*.parquet")):
        raise FileExistsError(
            f"{folder} holds chunk files but no run.json: they may be of another run; "
            "choose another output or remove the folder"
        )
    if fp_path.exists():
        if not resume:
            raise FileExistsError(
                f"{folder} holds chunks of an earlier run; pass --resume to continue "
                "or choose another output"
            )
        try:
            old = json.loads(fp_path.read_text())
        except (ValueError, UnicodeDecodeError) as exc:
            raise ValueError(
                f"cannot resume: {fp_path} cannot be read ({exc}); its chunks cannot be "
                "checked, use a fresh output"
            ) from exc
        new = json.loads(json.dumps(fingerprint, default=str))
        if old != new:
            differ = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            raise ValueError(
                f"cannot resume: {fp_path} was written by a run with other "
                f"{', '.join(differ)}; use a fresh output"
            )
    else:
        write_json(fingerprint, fp_path)
    return folder


def mean_ci95(x: np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high): 95% interval of the mean by the normal approximation (nan if n < 2)."""
    x = np.asarray(x, np.float64)
    n = len(x)
    if n == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if n < 2:
        return (m, math.nan, math.nan)
    half = 1.96 * float(x.std(ddof=1)) / math.sqrt(n)
    return (m, m - half, m + half)


def wilson_ci95(successes: int, n: int) -> tuple[float, float, float]:
    """(rate, low, high) Wilson score interval for a proportion."""
    if n == 0:
        return (math.nan, math.nan, math.nan)
    z = 1.96
    p = successes / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (p, mid - half, mid + half)


def summarize(columns: dict[str, np.ndarray]) -> dict[str, Any]:
    """Success rate and, over found episodes, actions / time / distance / moves by NM, M, overall.

    NM (No Move): found before the first move; M: moved at least once (the paper's Table I split).
    """
    found = columns["found"].astype(bool)
    moved = columns["moved"].astype(bool)
    out: dict[str, Any] = {
        "episodes": int(len(found)),
        "success": wilson_ci95(int(found.sum()), len(found)),
        "groups": {},
    }
    for group, mask in (("NM", found & ~moved), ("M", found & moved), ("overall", found)):
        g = {"n": int(mask.sum())}
        for metric in ("actions", "time_s", "distance_m", "moves"):
            g[metric] = mean_ci95(columns[metric][mask])
        out["groups"][group] = g
    return out


EXPECTED_COLUMNS = ("p_found", "expected_actions", "expected_time_s", "expected_distance_m")
"""The columns of :func:`expected_rows` (``jaxsearch run --expected``)."""


def expected_rows(outcome) -> dict[str, np.ndarray]:
    """Columns of a batch of :class:`jaxsearch.sim.expected.ExpectedOutcome`: ``p_found`` (the
    chance the search finds the target within the budget) and the expected actions, time (s)
    and distance (m) of the searches that find it (NaN where p_found is 0)."""
    return {
        "p_found": np.asarray(outcome.p_found, np.float64),
        "expected_actions": np.asarray(outcome.actions, np.float64),
        "expected_time_s": np.asarray(outcome.time_s, np.float64),
        "expected_distance_m": np.asarray(outcome.distance_m, np.float64),
    }


def ratio_ci95(num: np.ndarray, den: np.ndarray) -> tuple[float, float, float]:
    """(R, low, high): sum(num) / sum(den) with a 95% interval by the delta method, the
    episodes independent (nan if n < 2 or sum(den) = 0)."""
    num, den = np.asarray(num, np.float64), np.asarray(den, np.float64)
    n = len(num)
    if n == 0 or den.sum() <= 0:
        return (math.nan, math.nan, math.nan)
    r = float(num.sum() / den.sum())
    if n < 2:
        return (r, math.nan, math.nan)
    resid = num - r * den
    half = 1.96 * float(resid.std(ddof=1)) / (math.sqrt(n) * float(den.mean()))
    return (r, r - half, r + half)


def summarize_expected(columns: dict[str, np.ndarray]) -> dict[str, Any]:
    """The variance-reduced estimates of a run with :data:`EXPECTED_COLUMNS`: success as the
    mean of ``p_found``, and the mean actions, time (s) and distance (m) of found searches as
    ratio estimators sum(p_found * expected) / sum(p_found), each with its 95% interval.  They
    estimate what :func:`summarize`'s success and overall means estimate, from the same
    placements, without the spread of the detection draws."""
    p = np.asarray(columns["p_found"], np.float64)
    out: dict[str, Any] = {"episodes": int(len(p)), "success": mean_ci95(p)}
    for metric in ("actions", "time_s", "distance_m"):
        value = np.nan_to_num(np.asarray(columns[f"expected_{metric}"], np.float64))
        out[metric] = ratio_ci95(p * value, p)
    return out


def format_expected(summary: dict[str, Any]) -> str:
    """One line of :func:`summarize_expected`."""
    s = summary
    return (
        "exact expectation over each episode's detection draws (--expected): found "
        f"{format_ci(s['success'], 100.0)} %; over found searches: actions "
        f"{format_ci(s['actions'])}, time (min) {format_ci(s['time_s'], 1.0 / 60.0)}, "
        f"distance (m) {format_ci(s['distance_m'])}"
    )


def format_ci(ci: tuple[float, float, float], scale: float = 1.0) -> str:
    """``mean [lo, hi]`` of a (mean, lo, hi) interval times ``scale``, 2 decimals ("-" for NaN)."""
    m, lo, hi = (v * scale for v in ci)
    if math.isnan(m):
        return "-"
    if math.isnan(lo):
        return f"{m:.2f}"
    return f"{m:.2f} [{lo:.2f}, {hi:.2f}]"


def format_summary(summary: dict[str, Any], title: str = "") -> str:
    """A readable Markdown table of :func:`summarize` (means with 95% intervals)."""
    rate = summary["success"]
    lines = []
    if title:
        lines.append(f"### {title}")
    lines.append(
        f"episodes: {summary['episodes']}, found within budget: {format_ci(rate, 100.0)} % "
        "(95% Wilson interval); metrics over found episodes, mean [95% CI]"
    )
    lines.append("")
    groups = summary["groups"]
    lines.append("| metric | NM | M | overall |")
    lines.append("| --- | --- | --- | --- |")
    lines.append(
        "| episodes | " + " | ".join(str(groups[g]["n"]) for g in ("NM", "M", "overall")) + " |"
    )
    for metric, label, scale in (
        ("actions", "actions", 1.0),
        ("time_s", "time (min)", 1.0 / 60.0),
        ("distance_m", "distance (m)", 1.0),
        ("moves", "moves", 1.0),
    ):
        cells = [format_ci(groups[g][metric], scale) for g in ("NM", "M", "overall")]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
