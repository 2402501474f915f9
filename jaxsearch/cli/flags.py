"""The model and scoring flags of ``jaxsearch run``: a table of flags, each setting one
dataclass field with the field's default (in the user's unit: millimetres, degrees), and the
StaticConfig / Params / ExecOptions they build."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

from jaxsearch.config import (
    AttentionParams,
    ConfigError,
    DetectionProfile,
    ExecOptions,
    Params,
    StaticConfig,
    check_compatible,
)

__all__ = [
    "MODEL_FLAGS",
    "ModelFlag",
    "add_model_args",
    "config_and_params",
    "fit_scoring",
    "flag_default",
    "model_flag",
    "scoring_choice",
]


@dataclasses.dataclass(frozen=True)
class ModelFlag:
    """A ``jaxsearch run`` flag that sets one model field: ``owner`` ("config", "params",
    "profile": both model and truth detection profiles, "attention") and ``field`` name it, and
    ``unit`` is the user's unit ("": the field's own SI unit, "mm" or "deg"); the flag's default
    is the field's default in that unit."""

    flag: str
    owner: str
    field: str
    help: str
    unit: str = ""
    group: str = "model"


# (to SI, from SI) of each user-facing unit
_UNITS = {
    "": (lambda v: v, lambda v: v),
    "mm": (lambda v: v / 1000.0, lambda v: v * 1000.0),
    "deg": (math.radians, math.degrees),
}


MODEL_FLAGS = (
    ModelFlag("--voxel-mm", "config", "voxel_size_m", "voxel edge in mm", "mm"),
    ModelFlag("--max-actions", "config", "max_actions", "action budget per episode"),
    ModelFlag("--theta-move", "params", "theta_move", "move threshold"),
    ModelFlag("--p-out", "params", "p_out", "prior mass outside the region"),
    ModelFlag("--d-min", "profile", "d_min_m", "recognizer range start (m)"),
    ModelFlag("--d-max", "profile", "d_max_m", "recognizer range end (m)"),
    ModelFlag(
        "--facing-deg", "params", "facing_limit_rad", "recognizer facing limit (deg)", "deg"
    ),  # fmt: skip
    ModelFlag("--look-time", "params", "look_time_s", "capture+recognition per look (s)"),
    ModelFlag("--speed", "params", "speed_m_per_s", "robot speed (m/s)"),
    ModelFlag(
        "--position-spacing", "config", "position_spacing_m", "candidate position lattice (m)"
    ),  # fmt: skip
    ModelFlag(
        "--kappa", "attention", "kappa", "saliency update p(c)(1 + kappa s(c))", group="attention"
    ),  # fmt: skip
    ModelFlag(
        "--saliency-time",
        "params",
        "saliency_time_s",
        "extra time per look with attention (s)",
        group="attention",
    ),  # fmt: skip
)

_DEFAULTS = {
    "config": StaticConfig(),
    "params": Params(),
    "profile": DetectionProfile(),
    "attention": AttentionParams(),
}


def flag_default(f: ModelFlag):
    """The default of a model flag: its field's default in the user's unit."""
    value = getattr(_DEFAULTS[f.owner], f.field)
    if isinstance(value, int):
        return value
    return round(_UNITS[f.unit][1](value), 9)


def _dest(f: ModelFlag) -> str:
    return f.flag.lstrip("-").replace("-", "_")


def add_model_args(p: argparse.ArgumentParser) -> None:
    groups = {
        "model": p.add_argument_group("model"),
        "attention": p.add_argument_group("attention (rendered mode)"),
    }
    for f in MODEL_FLAGS:
        default = flag_default(f)
        groups[f.group].add_argument(
            f.flag, type=type(default), default=default, help=f"{f.help} (default {default})"
        )
    groups["model"].add_argument(
        "--move-by-cost",
        action="store_true",
        help="where-to-move divides probability by travel time (default: probability only)",
    )
    groups["model"].add_argument(
        "--placement",
        choices=("findable", "uniform"),
        default=StaticConfig().placement,
        help="target placement: detectable from some view (default) or any admissible voxel",
    )
    groups["attention"].add_argument(
        "--attention",
        action="store_true",
        help="AIM saliency + backprojection raise far salient voxels after each failed look",
    )


def scoring_choice(kernel: str, precision: str, backend: str) -> tuple[str, str]:
    """``--score-kernel`` and ``--score-precision`` with "auto" resolved for the JAX ``backend``
    ("cpu", "gpu", ...): on a GPU the Pallas kernel in bf16x3 (the fastest; every checked
    episode identical to the NumPy reference: BENCHMARKS.md), elsewhere XLA in float32.  An
    "auto" precision with a chosen kernel is bf16x3 for "pallas" and float32 otherwise."""
    if kernel == "auto":
        kernel = "pallas" if backend == "gpu" else "xla"
    if precision == "auto":
        precision = "bf16x3" if kernel == "pallas" else "highest"
    return kernel, precision


def fit_scoring(
    a: argparse.Namespace, world, config: StaticConfig, options: ExecOptions
) -> ExecOptions:
    """``options`` with XLA's scoring instead of an "auto"-chosen Pallas kernel when ``world``'s
    dense view tables exceed ``options.dense_tables_max_bytes``: the kernel needs the dense
    tables, and the "auto" layout would keep such a scene compact (``sim.table_layout``)."""
    import jax

    from jaxsearch import sim

    if a.score_kernel != "auto" or options.score_kernel == "xla":
        return options
    kernel, precision = scoring_choice("xla", a.score_precision, jax.default_backend())
    xla = options.replace(score_kernel=kernel, score_precision=precision)
    if sim.table_layout(world, config, xla) == "dense":
        return options
    print(
        "--score-kernel auto: this scene's dense view tables exceed "
        f"{options.dense_tables_max_bytes / 2**30:.1f} GiB, so the scoring is XLA's on compact "
        "tables (--score-kernel pallas forces the kernel and dense tables)",
        file=sys.stderr,
    )
    return xla


def config_and_params(a: argparse.Namespace) -> tuple[StaticConfig, Params, ExecOptions]:
    import jax

    values: dict[str, dict] = {owner: {} for owner in _DEFAULTS}
    for f in MODEL_FLAGS:
        values[f.owner][f.field] = _UNITS[f.unit][0](getattr(a, _dest(f)))
    try:
        config = StaticConfig(placement=a.placement, **values["config"])
        profile = DetectionProfile(**values["profile"])
        params = Params(
            model=profile,
            truth=profile,
            move_by_cost=a.move_by_cost,
            attention=AttentionParams(enabled=a.attention, **values["attention"]),
            **values["params"],
        )
        check_compatible(config, params)
    except ConfigError as exc:  # name the flag the user typed, in the user's unit
        for f in MODEL_FLAGS:
            if f".{f.field} " in str(exc):
                unit = {"mm": " (the flag is in mm)", "deg": " (the flag is in degrees)"}
                raise ConfigError(
                    f"{f.flag} = {getattr(a, _dest(f))}: {exc}{unit.get(f.unit, '')}"
                ) from exc
        raise
    if a.attention and getattr(a, "mode", "rendered") != "rendered":
        raise ConfigError("--attention needs frames: use it with --mode rendered")
    kernel, precision = scoring_choice(a.score_kernel, a.score_precision, jax.default_backend())
    options = ExecOptions(slots=max(a.chunk, 1), score_kernel=kernel, score_precision=precision)
    return config, params, options


def model_flag(flag: str) -> ModelFlag:
    """The entry of MODEL_FLAGS for ``flag`` (e.g. "--kappa")."""
    return next(f for f in MODEL_FLAGS if f.flag == flag)
