"""Entry points: many randomized episodes in one jitted call, and what they need (view tables,
checks of the arguments)."""

from __future__ import annotations

import collections
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import boundaries, planner
from jaxsearch.config import (
    DEFAULT_OPTIONS,
    ConfigError,
    ExecOptions,
    Params,
    StaticConfig,
    check_compatible,
    num_views,
)
from jaxsearch.errors import is_concrete
from jaxsearch.params import canonical_params
from jaxsearch.policies import GREEDY, Policy
from jaxsearch.sim.draws import draw_ids
from jaxsearch.sim.loop import run_batch
from jaxsearch.sim.placement import StudySites, study_sites
from jaxsearch.sim.stream import run_stream
from jaxsearch.types import Draws, EpisodeResult, EpisodeState, result_of
from jaxsearch.world import World, camera_height

__all__ = [
    "DEFAULT_OPTIONS",
    "abstract_inputs",
    "check_abstract_run",
    "check_episodes",
    "check_policy",
    "check_map",
    "check_run",
    "run_episode",
    "run_episodes",
    "run_traced",
    "map_in_chunks",
    "mapped_world",
    "run_with_tables",
    "table_layout",
    "target_sites",
    "view_tables",
]


def map_in_chunks(fn, episodes: jax.Array, chunk: int):
    """``fn(ids)`` (a pytree with leading axis len(ids)) over ``episodes`` (i32[N]) in
    ``lax.map`` chunks of at most ``chunk`` (static), concatenated: leading axis N (the last
    chunk is padded with episode 0 and the padding dropped)."""
    num = episodes.shape[0]
    chunk = min(chunk, num)
    num_chunks = -(-num // chunk)
    padded = jnp.concatenate([episodes, jnp.zeros((num_chunks * chunk - num,), jnp.int32)])
    out = jax.lax.map(fn, padded.reshape(num_chunks, chunk))
    return jax.tree.map(lambda x: x.reshape((num_chunks * chunk,) + x.shape[2:])[:num], out)


@functools.partial(jax.jit, static_argnames=("config", "options", "policy", "observe"))
def run_with_tables(
    key: jax.Array,
    world: World,
    tables: planner.Tables,
    params: Params,
    episodes: jax.Array,
    config: StaticConfig,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
    candidates: jax.Array | StudySites | None = None,
    observe=None,
) -> EpisodeResult:
    """Episodes numbered ``episodes`` (i32[N]) of the run with base key ``key``, streamed through
    ``options.slots`` slots (:func:`jaxsearch.sim.stream.run_stream`), given the view tables.
    ``candidates`` (i32[K] admissible indices) restricts where targets are drawn (for "study"
    placement: the scene's :class:`~jaxsearch.sim.placement.StudySites`); ``observe`` is the
    observer (None: the abstract truth)."""
    draws = map_in_chunks(  # in chunks: a placement's draw has temporaries of its own
        lambda ids: draw_ids(key, world, config, params, ids, candidates), episodes, options.slots
    )
    final = run_stream(draws, world, tables, config, params, options, policy, observe)
    return jax.vmap(result_of)(episodes, draws, final)


@functools.partial(jax.jit, static_argnames=("config", "options", "policy"))
def run_traced(
    key: jax.Array,
    world: World,
    params: Params,
    episodes: jax.Array,
    config: StaticConfig,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
) -> EpisodeResult:
    """Dense view tables and episodes in one traced function, so that the whole run can be
    vmapped (parameter sweeps) or differentiated over ``params``, the model profile included.
    Unknown boundaries need a world with map tables (:func:`mapped_world`)."""
    check_map(world, config, options, params)
    tables = planner.build_view_tables(world, config, params.model, params.view)
    return run_with_tables(key, world, tables, params, episodes, config, options, policy)


def run_episode(
    draws: Draws,
    world: World,
    tables: planner.Tables,
    config: StaticConfig,
    params: Params,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
    prior: tuple[jax.Array, jax.Array] | None = None,
) -> EpisodeState:
    """Run one episode (unbatched ``draws``) to the end: a batch of one of ``run_batch``."""
    batched = jax.tree.map(lambda x: x[None], draws)
    prior_b = None if prior is None else tuple(jnp.asarray(x)[None] for x in prior)
    final = run_batch(batched, world, tables, config, params, options, policy, prior_b)
    return jax.tree.map(lambda x: x[0], final)


_build_dense = jax.jit(planner.build_view_tables, static_argnames=("config",))
_TABLE_CACHE: collections.OrderedDict = collections.OrderedDict()


def table_layout(
    world: World, config: StaticConfig, options: ExecOptions, params: Params | None = None
) -> str:
    """The view-table layout ``options.view_layout`` resolves to for ``world``: "auto" is
    "dense" while the dense blocks (P x (2V + P + 1) x A f32) fit
    ``options.dense_tables_max_bytes``, and always "dense" for a Pallas scoring kernel.

    It depends on nothing else (not on the batch): the two layouts sum in different orders, so
    a layout that changed with the number of episodes in a call would make a chunked run, or a
    run over several devices, differ from one call in the last bits (compact tables were up to
    1.6x faster for small batches in large scenes on a CPU: BENCHMARKS.md).  ``params``
    (default Params) gives the number of tilts."""
    if options.score_kernel != "xla":  # the options refuse "sparse" with it
        return "dense"
    if options.view_layout != "auto":
        return options.view_layout
    num_p, num_v = world.num_positions, num_views(config, params or Params())
    dense_bytes = 4 * num_p * (2 * num_v + num_p + 1) * world.num_admissible
    return "dense" if dense_bytes <= options.dense_tables_max_bytes else "sparse"


def view_tables(
    world: World, config: StaticConfig, params: Params, options: ExecOptions = DEFAULT_OPTIONS
) -> planner.Tables:
    """The view tables of (world, config, params.model, params.view) in the layout of
    :func:`table_layout` (:func:`jaxsearch.viewtables.build_sparse_view_tables` or
    :func:`jaxsearch.viewtables.build_view_tables`), cached for the last few combinations.

    The key is the world object's identity (the cache keeps it alive), the config, the layout
    and the model profile's values, so repeated small calls do not rebuild the tables.
    """
    canon = canonical_params(params)
    model, view = canon.model, canon.view
    values = tuple(np.asarray(x).tobytes() for x in jax.tree.leaves((model, view)))
    layout = table_layout(world, config, options, params)
    key = (id(world), config, layout, values)
    hit = _TABLE_CACHE.get(key)
    if hit is not None and hit[0] is world:
        _TABLE_CACHE.move_to_end(key)
        return hit[1]
    if layout == "dense":
        tables = _build_dense(world, config=config, profile=model, view=view)
    else:
        tables = planner.build_sparse_view_tables(world, config, model, view)
    _TABLE_CACHE[key] = (world, tables)
    while len(_TABLE_CACHE) > 4:
        _TABLE_CACHE.popitem(last=False)
    return tables


def check_policy(policy, config: StaticConfig | None = None) -> None:
    """ConfigError unless ``policy`` is usable by the loop: a hashable object with ``decide``,
    and, for a policy that names the boundaries it needs (``needs_boundaries``), ``config``'s."""
    need = getattr(policy, "needs_boundaries", None)
    if config is not None and need is not None and config.boundaries != need:
        raise ConfigError(
            f"policy {getattr(policy, 'name', type(policy).__name__)!r} needs "
            f"StaticConfig.boundaries = {need!r} (jaxsearch run --boundaries {need}), got "
            f"{config.boundaries!r}"
        )
    if not callable(getattr(policy, "decide", None)):
        raise ConfigError(f"policy must have a decide method, got {type(policy).__name__}")
    try:
        hash(policy)
    except TypeError as exc:
        raise ConfigError(
            f"policy {type(policy).__name__} must be hashable (a frozen dataclass)"
        ) from exc


def check_probes(world: World, params: Params) -> None:
    """ConfigError when a profile's hidden term is on (hidden_rate > 0) but ``world`` has
    no probes to say how much of a target a look sees (the term would silently be 1)."""
    if world.probes_seen is not None:
        return
    for name in ("model", "truth"):
        rate = getattr(params, name).hidden_rate
        if is_concrete(rate) and float(np.max(np.asarray(rate))) > 0.0:
            raise ConfigError(
                f"Params.{name}.hidden_rate = {rate!r} needs a world with probes "
                "(jaxsearch.world.with_probes), and this one has none; allowed without them: 0"
            )


def check_map(
    world: World, config: StaticConfig, options: ExecOptions, params: Params | None = None
) -> None:
    """ConfigError unless an unknown-boundary run has what it needs: a world with map tables
    for this config and the tilts of ``params.view`` when concrete
    (:func:`jaxsearch.boundaries.with_map`) and XLA's scoring (the Pallas kernel's deferred
    updates assume the region does not change)."""
    if config.boundaries != "unknown":
        return
    if world.mapping is None:
        raise ConfigError(
            'StaticConfig.boundaries = "unknown" needs a world with map tables '
            "(jaxsearch.boundaries.with_map(world, config)), and this one has none"
        )
    k = world.mapping.scan_views.shape[-1]
    if k != config.primary_scan_looks:
        raise ConfigError(
            f"the world's map tables were built for StaticConfig.primary_scan_looks = {k}, the "
            f"run uses {config.primary_scan_looks}; build them with the run's config"
        )
    tilts = None if params is None else params.view.tilt_rad
    if tilts is not None and is_concrete(tilts):
        built = np.asarray(world.mapping.tilt_rad, np.float32)
        now = np.asarray(tilts, np.float32)
        if built.shape != now.shape or not np.allclose(built, now, rtol=0, atol=1e-6):
            raise ConfigError(
                f"Params.view.tilt_rad = {now.tolist()} but the world's map tables were built "
                f"for {built.tolist()}; build them with with_map(world, config, view=params.view)"
            )
    if options.score_kernel != "xla":
        raise ConfigError(
            f"ExecOptions.score_kernel = {options.score_kernel!r} with StaticConfig.boundaries "
            '= "unknown"; allowed "xla"'
        )


_MAP_CACHE: collections.OrderedDict = collections.OrderedDict()


def mapped_world(world: World, config: StaticConfig, params: Params | None = None) -> World:
    """``world`` as an abstract run with ``config`` and ``params`` (default Params) needs it:
    with map tables for unknown boundaries for the tilts of ``params.view``
    (:func:`jaxsearch.boundaries.with_map`, cached for the last few worlds), otherwise as it
    is."""
    if config.boundaries != "unknown" or world.mapping is not None:
        return world
    view = (params or Params()).view
    key = (id(world), config, tuple(np.asarray(view.tilt_rad, np.float32).tolist()))
    hit = _MAP_CACHE.get(key)
    if hit is not None and hit[0] is world:
        return hit[1]
    mapped = boundaries.with_map(world, config, view=view)
    _MAP_CACHE[key] = (world, mapped)
    while len(_MAP_CACHE) > 4:
        _MAP_CACHE.popitem(last=False)
    return mapped


def check_run(
    world: World,
    config: StaticConfig,
    params: Params,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
) -> None:
    """The checks of a run's arguments (ConfigError naming the field)."""
    for name, value, cls in (
        ("config", config, StaticConfig),
        ("params", params, Params),
        ("options", options, ExecOptions),
    ):
        if not isinstance(value, cls):
            raise ConfigError(f"{name} must be a {cls.__name__}, got {type(value).__name__}")
    for name, built in world.built_with:
        if name == "camera_height_m":
            check_camera_height(world, params)
            continue
        now = getattr(config, name)
        if built != now:
            raise ConfigError(
                f"the world was built with StaticConfig.{name} = {built!r} but the run uses "
                f"{now!r}; build the world with the same config"
            )
    check_compatible(config, params)
    check_probes(world, params)
    check_map(world, config, options, params)
    check_policy(policy, config)
    planner.check_score_kernel(options.score_kernel)  # first: a kernel off a GPU says so
    planner.check_score_precision(options.score_precision)


def check_camera_height(world: World, params: Params) -> None:
    """ConfigError unless a concrete ``Params.view.camera_height_m`` is the height the world's
    lines of sight were marched from (a traced one moves b's camera alone: ViewGeometry)."""
    height = params.view.camera_height_m
    if not is_concrete(height):
        return
    built = camera_height(world)
    if abs(float(np.asarray(height)) - built) > 1e-6:
        raise ConfigError(
            f"Params.view.camera_height_m = {float(np.asarray(height)):g} but the world's lines "
            f"of sight were built for {built:g} m; build it with camera_height_m="
            f"{float(np.asarray(height)):g} (load_world, voxelize)"
        )


def check_episodes(num_episodes, first_episode) -> None:
    """ConfigError unless ``num_episodes`` >= 1 and ``first_episode`` >= 0 are ints."""
    if not isinstance(num_episodes, (int, np.integer)) or num_episodes < 1:
        raise ConfigError(f"num_episodes = {num_episodes!r} must be an int >= 1")
    if not isinstance(first_episode, (int, np.integer)) or first_episode < 0:
        raise ConfigError(f"first_episode = {first_episode!r} must be an int >= 0")


def check_abstract_run(
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes,
    first_episode,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
) -> None:
    """The checks of an abstract-mode run's arguments (ConfigError naming the field)."""
    check_run(world, config, params, options, policy)
    check_episodes(num_episodes, first_episode)
    enabled = params.attention.enabled
    if not isinstance(enabled, jax.core.Tracer) and bool(np.any(enabled)):
        raise ConfigError(
            "Params.attention.enabled = True needs frames: abstract episodes have no images; "
            "run rendered episodes (jaxsearch.rendered.RenderedSearch, or jaxsearch run "
            "--mode rendered --attention)"
        )


def run_episodes(
    key: jax.Array,
    world: World,
    config: StaticConfig,
    params: Params,
    num_episodes: int,
    first_episode: int = 0,
    options: ExecOptions = DEFAULT_OPTIONS,
    policy: Policy = GREEDY,
) -> EpisodeResult:
    """Run ``num_episodes`` independent randomized episodes in one call (abstract mode).

    Episode i (counting from ``first_episode``) uses ``fold_in(key, i)``, so splitting a run into
    chunks with the matching ``first_episode`` gives exactly the same episodes, and so do all
    ``options``.  Compiles once per (world shapes, config, options, policy, num_episodes); new
    keys, params and first_episode reuse the compilation.

    Returns an :class:`EpisodeResult` whose fields have a leading axis of length ``num_episodes``.
    """
    inputs = abstract_inputs(world, config, params, num_episodes, first_episode, options, policy)
    world, params, episodes, tables, sites = inputs
    return run_with_tables(key, world, tables, params, episodes, config, options, policy, sites)


def abstract_inputs(world, config, params, num_episodes, first_episode, options, policy):
    """(world, params, episodes, tables, sites): an abstract run's arguments checked and made
    ready for a jitted entry point (the world with map tables when needed, canonical params,
    the episode numbers i32[N], the view tables, where targets are drawn)."""
    world = mapped_world(world, config, params)
    check_abstract_run(world, config, params, num_episodes, first_episode, options, policy)
    episodes = jnp.arange(num_episodes, dtype=jnp.int32) + jnp.int32(first_episode)
    params = canonical_params(params)
    tables = view_tables(world, config, params, options)
    return world, params, episodes, tables, target_sites(world, config)


def target_sites(world: World, config: StaticConfig) -> StudySites | None:
    """Where an abstract run's targets are drawn from: the world's
    :func:`~jaxsearch.sim.placement.study_sites` for ``config.placement == "study"`` (built
    on the host), else None (any admissible voxel)."""
    return study_sites(world, config) if config.placement == "study" else None
