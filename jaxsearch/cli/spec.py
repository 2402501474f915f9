"""What the ``jaxsearch`` parser shows, in plain Python: the model flags with their defaults,
and the choices of the scoring and policy flags.

The parser is built from this module alone, so that ``jaxsearch --help`` and argument errors
answer without importing JAX (which takes seconds).  The values mirror the dataclasses they
set; ``tests/test_cli.py`` checks that every default here is the field's default and every
choice list the library's.
"""

from __future__ import annotations

import dataclasses

__all__ = [
    "DEFAULT_PLACEMENT",
    "DEFAULT_POLICY",
    "DEFAULT_SLOTS",
    "MODEL_FLAGS",
    "PLACEMENTS",
    "POLICY_NAMES",
    "SCORE_KERNELS",
    "SCORE_PRECISIONS",
    "ModelFlag",
    "model_flag",
]


@dataclasses.dataclass(frozen=True)
class ModelFlag:
    """A ``jaxsearch run`` flag that sets one model field: ``owner`` ("config", "params",
    "profile": both model and truth detection profiles, "attention") and ``field`` name it, and
    ``unit`` is the user's unit ("": the field's own SI unit, "mm" or "deg"); ``default`` is
    the field's default in that unit."""

    flag: str
    owner: str
    field: str
    default: float | int
    help: str
    unit: str = ""
    group: str = "model"


MODEL_FLAGS = (
    ModelFlag("--voxel-mm", "config", "voxel_size_m", 50.0, "voxel edge in mm", "mm"),
    ModelFlag("--max-actions", "config", "max_actions", 60, "action budget per episode"),
    ModelFlag("--theta-move", "params", "theta_move", 0.05, "move threshold"),
    ModelFlag("--p-out", "params", "p_out", 0.05, "prior mass outside the region"),
    ModelFlag("--d-min", "profile", "d_min_m", 0.5, "recognizer range start (m)"),
    ModelFlag("--d-max", "profile", "d_max_m", 3.0, "recognizer range end (m)"),
    ModelFlag(
        "--facing-deg",
        "params",
        "facing_limit_rad",
        45.0,
        "recognizer facing limit (deg)",
        "deg",
    ),  # fmt: skip
    ModelFlag("--look-time", "params", "look_time_s", 64.0, "capture+recognition per look (s)"),
    ModelFlag("--speed", "params", "speed_m_per_s", 0.35, "robot speed (m/s)"),
    ModelFlag(
        "--position-spacing",
        "config",
        "position_spacing_m",
        1.0,
        "candidate position lattice (m)",
    ),  # fmt: skip
    ModelFlag(
        "--primary-scan",
        "config",
        "primary_scan_looks",
        12,
        "most looks of the primary scan at the start",
        group="boundaries",
    ),  # fmt: skip
    ModelFlag(
        "--viewing-radius",
        "params",
        "viewing_radius_m",
        5.0,
        "radius of the viewing sphere the region grows in (m)",
        group="boundaries",
    ),  # fmt: skip
    ModelFlag(
        "--kappa",
        "attention",
        "kappa",
        20.0,
        "saliency update: a fully salient voxel x (1 + kappa), once per search",
        group="attention",
    ),  # fmt: skip
    ModelFlag(
        "--saliency-time",
        "params",
        "saliency_time_s",
        1.2,
        "extra time per look with attention (s)",
        group="attention",
    ),  # fmt: skip
)

SCORE_PRECISIONS = ("highest", "bf16x3")
"""``ExecOptions.score_precision`` (:data:`jaxsearch.config.SCORE_PRECISIONS`)."""
SCORE_KERNELS = ("xla", "pallas", "pallas_interpret")
"""``ExecOptions.score_kernel`` (:data:`jaxsearch.config.SCORE_KERNELS`)."""
DEFAULT_SLOTS = 256
"""``ExecOptions().slots``."""
PLACEMENTS = ("findable", "uniform", "study")
"""``StaticConfig.placement``; the first is the default."""
BOUNDARIES = ("known", "unknown")
"""``StaticConfig.boundaries`` (:data:`jaxsearch.config.BOUNDARIES`); the first is the default."""
DEFAULT_PLACEMENT = PLACEMENTS[0]
SUPPORTS = ("target", "admissible")
"""``RenderedSearch(support=...)`` (:data:`jaxsearch.rendered.SUPPORTS`); the first is the
default."""
PROJECTIONS = ("surface", "point")
"""``AttentionConfig.projection`` (:data:`jaxsearch.attention.PROJECTIONS`); the first is the
default."""
FRAME_EDGES = ("fitted", "ignored")
"""``run_table1(frame_edges=)`` (:data:`jaxsearch.table1.FRAME_EDGES`); the first is the
default."""
AIM_BASES = ("9px", "21px")
"""``AttentionConfig.basis`` (:data:`jaxsearch.attention.BASES`); the first is the default."""
SALIENCY_RULES = ("max", "product")
"""``StaticConfig.saliency_rule`` (:data:`jaxsearch.config.SALIENCY_RULES`); the first is the
default."""
POLICY_NAMES = (
    "greedy", "greedy-cost", "random", "sweep", "lookahead", "lookahead-moves", "frontier",
)  # fmt: skip
"""The names of :data:`jaxsearch.policies.POLICIES`."""
DEFAULT_POLICY = "greedy"


def model_flag(flag: str) -> ModelFlag:
    """The entry of MODEL_FLAGS for ``flag`` (e.g. "--kappa")."""
    return next(f for f in MODEL_FLAGS if f.flag == flag)
