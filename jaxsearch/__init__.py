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

from jaxsearch.config import (
    AttentionParams,
    DetectionProfile,
    ExecOptions,
    Params,
    StaticConfig,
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

__all__ = [
    "GREEDY",
    "Action",
    "AttentionParams",
    "ConfigError",
    "DetectionProfile",
    "Draws",
    "EpisodeResult",
    "EpisodeState",
    "ExecOptions",
    "Look",
    "Observation",
    "Params",
    "Policy",
    "SceneError",
    "StaticConfig",
    "World",
    "apply",
    "draw_episodes",
    "load_world",
    "placement_draws",
    "run_episodes",
    "run_traced",
    "voxelize",
]
