"""What the flags of ``jaxsearch run`` build: the StaticConfig / Params / ExecOptions of a
parsed command line (the flags themselves, each setting one dataclass field with the field's
default in the user's unit, are :mod:`jaxsearch.cli.spec`; the parser is
:mod:`jaxsearch.cli.parser`), and the check that each flag's default is its field's."""

from __future__ import annotations

import argparse
import math
import sys

from jaxsearch.cli.parser import flag_dest
from jaxsearch.cli.spec import MODEL_FLAGS, ModelFlag, model_flag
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
    "config_and_params",
    "field_default",
    "fit_scoring",
    "flag_default",
    "model_flag",
    "scoring_choice",
]


# (to SI, from SI) of each user-facing unit
_UNITS = {
    "": (lambda v: v, lambda v: v),
    "mm": (lambda v: v / 1000.0, lambda v: v * 1000.0),
    "deg": (math.radians, math.degrees),
}

_DEFAULTS = {
    "config": StaticConfig(),
    "params": Params(),
    "profile": DetectionProfile(),
    "attention": AttentionParams(),
}


def flag_default(f: ModelFlag):
    """The default of a model flag as the parser shows it (:mod:`jaxsearch.cli.spec`)."""
    return f.default


def field_default(f: ModelFlag):
    """The default of a model flag's field, in the flag's unit: what :func:`flag_default` must
    equal (tested)."""
    value = getattr(_DEFAULTS[f.owner], f.field)
    if isinstance(value, int):
        return value
    return round(_UNITS[f.unit][1](value), 9)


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


def _params_file(a: argparse.Namespace, params: Params) -> Params:
    """The Params of ``--params FILE`` (a file of :func:`jaxsearch.tuning.write_params`, e.g.
    ``jaxsearch tune``'s), or ``params`` without it.  A flag that sets a Params field away
    from its default beside ``--params`` is refused: the file sets them all."""
    path = getattr(a, "params_file", None)
    if path is None:
        return params
    changed = [
        f.flag for f in MODEL_FLAGS if f.owner != "config" and getattr(a, flag_dest(f)) != f.default
    ]
    changed += [
        flag for flag in ("--move-by-cost", "--attention") if getattr(a, flag[2:].replace("-", "_"))
    ]
    if changed:
        raise ConfigError(
            f"{', '.join(changed)} with --params {path}: the file sets every model parameter; "
            "give one or the other"
        )
    from jaxsearch.tuning import read_params

    loaded = read_params(path)
    if bool(loaded.attention.enabled) and getattr(a, "mode", "rendered") != "rendered":
        raise ConfigError(f"--params {path}: attention.enabled needs frames: use --mode rendered")
    return loaded


def config_and_params(a: argparse.Namespace) -> tuple[StaticConfig, Params, ExecOptions]:
    import jax

    values: dict[str, dict] = {owner: {} for owner in _DEFAULTS}
    for f in MODEL_FLAGS:
        values[f.owner][f.field] = _UNITS[f.unit][0](getattr(a, flag_dest(f)))
    try:
        boundaries = getattr(a, "boundaries", "known")
        config = StaticConfig(placement=a.placement, boundaries=boundaries, **values["config"])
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
                    f"{f.flag} = {getattr(a, flag_dest(f))}: {exc}{unit.get(f.unit, '')}"
                ) from exc
        raise
    params = _params_file(a, params)
    if a.attention and getattr(a, "mode", "rendered") != "rendered":
        raise ConfigError("--attention needs frames: use it with --mode rendered")
    backend = jax.default_backend()
    if config.boundaries == "unknown" and a.score_kernel == "auto":
        backend = "cpu"  # XLA's scoring: the region changes the belief between the passes
    kernel, precision = scoring_choice(a.score_kernel, a.score_precision, backend)
    options = ExecOptions(slots=max(a.chunk, 1), score_kernel=kernel, score_precision=precision)
    return config, params, options
