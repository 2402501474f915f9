"""Argument pieces the ``jaxsearch`` parsers share, without importing JAX: a subcommand imported
when it runs (:func:`command`), the ``--params`` file, and the model flags of
:mod:`jaxsearch.cli.spec` (their defaults are the dataclass fields they set)."""

from __future__ import annotations

import argparse
import importlib

from jaxsearch.cli.spec import (
    BOUNDARIES,
    MODEL_FLAGS,
    PLACEMENTS,
    ModelFlag,
)

__all__ = ["add_model_args", "add_params_file", "command", "flag_dest"]


def command(module: str, name: str):
    """The subcommand ``module.name(args) -> int``, imported when it is called."""

    def run(args: argparse.Namespace) -> int:
        return getattr(importlib.import_module(module), name)(args)

    run.__qualname__ = run.__name__ = name
    return run


def add_params_file(p) -> None:
    p.add_argument(
        "--params",
        dest="params_file",
        default=None,
        metavar="FILE",
        help="every model parameter from a JSON file (jaxsearch tune's params.json); the "
        "model flags that set parameters then stay at their defaults",
    )


def flag_dest(f: ModelFlag) -> str:
    """The argparse attribute of a model flag."""
    return f.flag.lstrip("-").replace("-", "_")


def add_model_args(p: argparse.ArgumentParser) -> None:
    """The model and attention flags of :data:`MODEL_FLAGS` and the switches beside them."""
    groups = {
        "model": p.add_argument_group("model"),
        "attention": p.add_argument_group("attention (rendered mode)"),
        "boundaries": p.add_argument_group("unknown boundaries (--boundaries unknown)"),
    }
    for f in MODEL_FLAGS:
        default = f.default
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
        choices=PLACEMENTS,
        default=PLACEMENTS[0],
        help="target placement: detectable from some view (default), any admissible voxel, "
        "or as a study would (furniture tops and the floor near walls, facing the room)",
    )
    groups["boundaries"].add_argument(
        "--boundaries",
        choices=BOUNDARIES,
        default=BOUNDARIES[0],
        help="known (default): the robot knows the search region; unknown (the paper's section "
        "V): it maps obstacles as it looks, searches the union of its viewing spheres that known "
        "free space reaches, starts with a primary scan and moves only over the known floor "
        "(abstract mode: by lines of sight; rendered mode and robot sessions: from the frames' "
        "depth)",
    )
    groups["attention"].add_argument(
        "--attention",
        action="store_true",
        help="AIM saliency + backprojection raise far salient voxels after each failed look",
    )
