"""The ``jaxsearch`` command.

    jaxsearch run --scene office --episodes 512 --seed 0 --out results/office.parquet

User-facing units: degrees for angles, millimetres for the voxel size; everything else SI.
Modules: :mod:`~jaxsearch.cli.spec` (the flags' defaults and choices, plain Python),
:mod:`~jaxsearch.cli.parser` (the parser, built without JAX), :mod:`~jaxsearch.cli.flags` (the
StaticConfig / Params / ExecOptions the flags build),
:mod:`~jaxsearch.cli.run` (``jaxsearch run``), :mod:`~jaxsearch.cli.commands` (table1, merge,
render), :mod:`~jaxsearch.cli.main` (the entry point); ``jaxsearch robot`` is
:mod:`jaxsearch.robot.cli`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from jaxsearch.cli.main import build_parser, main
from jaxsearch.cli.spec import MODEL_FLAGS, ModelFlag

# loaded on first use: jaxsearch.cli.flags imports JAX, and ``jaxsearch --help`` must not
_FLAGS = ("config_and_params", "field_default", "fit_scoring", "flag_default", "scoring_choice")

__all__ = [
    "MODEL_FLAGS",
    "ModelFlag",
    "build_parser",
    "config_and_params",
    "field_default",
    "fit_scoring",
    "flag_default",
    "main",
    "scoring_choice",
]


def __getattr__(name: str):
    if name not in _FLAGS:
        raise AttributeError(f"module 'jaxsearch.cli' has no attribute {name!r}")
    return getattr(importlib.import_module("jaxsearch.cli.flags"), name)


if TYPE_CHECKING:
    from jaxsearch.cli.flags import (
        config_and_params,
        field_default,
        fit_scoring,
        flag_default,
        scoring_choice,
    )
