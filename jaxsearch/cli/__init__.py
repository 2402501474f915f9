"""The ``jaxsearch`` command.

    jaxsearch run --scene office --episodes 512 --seed 0 --out results/office.parquet

User-facing units: degrees for angles, millimetres for the voxel size; everything else SI.
Modules: :mod:`~jaxsearch.cli.flags` (the model and scoring flags, from the dataclass fields),
:mod:`~jaxsearch.cli.run` (``jaxsearch run``), :mod:`~jaxsearch.cli.commands` (table1, merge,
render), :mod:`~jaxsearch.cli.main` (the parser); ``jaxsearch robot`` is
:mod:`jaxsearch.robot.cli`.
"""

from jaxsearch.cli.flags import (
    MODEL_FLAGS,
    ModelFlag,
    config_and_params,
    fit_scoring,
    flag_default,
    scoring_choice,
)
from jaxsearch.cli.main import build_parser, main

__all__ = [
    "MODEL_FLAGS",
    "ModelFlag",
    "build_parser",
    "config_and_params",
    "fit_scoring",
    "flag_default",
    "main",
    "scoring_choice",
]
