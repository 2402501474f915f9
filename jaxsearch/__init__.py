"""jaxsearch: a JAX batch simulator for active visual search (Rasouli & Tsotsos; Ye & Tsotsos).

The public API most studies need, in one namespace::

    import jax, jaxsearch as js

    config, params = js.StaticConfig(), js.Params()
    world = js.load_world("office", config)
    res = js.run_episodes(jax.random.PRNGKey(0), world, config, params, 1024)

The subpackages hold the rest: :mod:`jaxsearch.sim` (draws, decide/observe/apply, loops),
:mod:`jaxsearch.policies`, :mod:`jaxsearch.rendered` (rendered mode), :mod:`jaxsearch.robot`,
:mod:`jaxsearch.scenes`.  ``docs/architecture.md`` maps the layers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

# name -> the module that defines it.  The names load on first use (PEP 562), so that
# ``import jaxsearch.cli`` (``jaxsearch --help``) does not import JAX.
_HOMES = {
    "AttentionParams": "jaxsearch.config",
    "DetectionProfile": "jaxsearch.config",
    "ExecOptions": "jaxsearch.config",
    "Params": "jaxsearch.config",
    "StaticConfig": "jaxsearch.config",
    "ViewGeometry": "jaxsearch.config",
    "view_angles": "jaxsearch.config",
    "ConfigError": "jaxsearch.errors",
    "SceneError": "jaxsearch.errors",
    "GREEDY": "jaxsearch.policies",
    "Policy": "jaxsearch.policies",
    "load_world": "jaxsearch.scene_world",
    "voxelize": "jaxsearch.scene_world",
    "Action": "jaxsearch.sim",
    "Draws": "jaxsearch.sim",
    "EpisodeResult": "jaxsearch.sim",
    "EpisodeState": "jaxsearch.sim",
    "Look": "jaxsearch.sim",
    "Observation": "jaxsearch.sim",
    "apply": "jaxsearch.sim",
    "draw_episodes": "jaxsearch.sim",
    "placement_draws": "jaxsearch.sim",
    "run_episodes": "jaxsearch.sim",
    "run_traced": "jaxsearch.sim",
    "World": "jaxsearch.world",
}

__all__ = [
    "Action",
    "AttentionParams",
    "ConfigError",
    "DetectionProfile",
    "Draws",
    "EpisodeResult",
    "EpisodeState",
    "ExecOptions",
    "GREEDY",
    "Look",
    "Observation",
    "Params",
    "Policy",
    "SceneError",
    "StaticConfig",
    "ViewGeometry",
    "World",
    "apply",
    "draw_episodes",
    "load_world",
    "placement_draws",
    "run_episodes",
    "run_traced",
    "view_angles",
    "voxelize",
]


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'jaxsearch' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOMES))


if TYPE_CHECKING:
    from jaxsearch.config import (
        AttentionParams,
        DetectionProfile,
        ExecOptions,
        Params,
        StaticConfig,
        ViewGeometry,
        view_angles,
    )
    from jaxsearch.errors import ConfigError, SceneError
    from jaxsearch.policies import GREEDY, Policy
    from jaxsearch.scene_world import load_world, voxelize
    from jaxsearch.sim import (
        Action,
        Draws,
        EpisodeResult,
        EpisodeState,
        Look,
        Observation,
        apply,
        draw_episodes,
        placement_draws,
        run_episodes,
        run_traced,
    )
    from jaxsearch.world import World
