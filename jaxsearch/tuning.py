"""Planner parameters tuned by gradient through relaxed searches, and judged in the hard simulator.

:func:`tune` maximizes an objective of the relaxed expected outcome
(:mod:`jaxsearch.sim.relaxed`) of a fixed set of training placements over chosen planner
fields, with an optax optimizer.  Each field is optimized through a reparameterization that
keeps it in its range (:class:`FieldRange`: a logistic map onto a bounded range, an exponential
onto a half-line).  :func:`evaluate` then compares two parameter sets in the *hard* simulator
(:func:`jaxsearch.sim.run_episodes`) on the same held-out placements: paired differences with
95% intervals.  The relaxed objective is a surrogate; only the held-out comparison says whether
tuning helped.

Only the planner's fields are tunable (:data:`TUNABLE`): the move threshold, the prior mass
outside the region and the robot's model of its detector.  The truth (``Params.truth``) and the
physical costs (look time, speeds) are the world's: tuning them would change the task.

A sensor design study tunes the camera instead (:data:`VIEW_TUNABLE`: the view grid's tilts,
``view.tilt_rad[i]``, and the camera height): the robot changes, so the truth moves with it.
Its gradient needs the detection function's frame and range edges relaxed
(``RelaxedGreedy.edge_sharpness`` > 0: a tilt's effect is mostly which voxels a frame covers),
and a tuned height keeps the world's lines of sight, marched from the height the world was
built for (occlusion is piecewise constant in the height, so this is its derivative almost
everywhere); judge a tuned height in a world built for it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import results, sim
from jaxsearch.config import DEFAULT_OPTIONS, ConfigError, ExecOptions, Params, StaticConfig
from jaxsearch.held_out import evaluate, format_evaluation
from jaxsearch.params import (
    canonical_params,
    field_value,
    params_from_dict,
    params_to_dict,
    with_fields,
)
from jaxsearch.policies import RelaxedGreedy
from jaxsearch.viewtables import build_view_tables
from jaxsearch.world import World

__all__ = [
    "OBJECTIVES",
    "TUNABLE",
    "TUNE_POLICY",
    "VIEW_TUNABLE",
    "field_range",
    "FieldRange",
    "TuneResult",
    "evaluate",
    "format_evaluation",
    "make_optimizer",
    "objective_value",
    "per_episode_objective",
    "score_function_surrogate",
    "read_params",
    "tune",
    "write_params",
]


@dataclasses.dataclass(frozen=True)
class FieldRange:
    """Where a tunable field lives: (lo, hi) open, through lo + (hi - lo) sigmoid(u); or, with
    ``hi`` None, (lo, inf) through lo + exp(u)."""

    lo: float
    hi: float | None

    def to_value(self, u: jax.Array) -> jax.Array:
        """The value of free coordinate u, kept 1e-6 (relative) inside the range, where
        float32 would round a saturated map onto a bound (p_out = 1 is no prior)."""
        if self.hi is None:
            return self.lo + jnp.maximum(jnp.exp(u), 1e-6)
        share = jnp.clip(jax.nn.sigmoid(u), 1e-6, 1.0 - 1e-6)
        return self.lo + (self.hi - self.lo) * share

    def to_free(self, x: float) -> float:
        """The unconstrained u of a value strictly inside the range (ConfigError otherwise)."""
        if self.hi is None:
            return math.log(x - self.lo)
        s = (x - self.lo) / (self.hi - self.lo)
        return math.log(s / (1.0 - s))

    def contains(self, x: float) -> bool:
        return x > self.lo and (self.hi is None or x < self.hi)

    def describe(self) -> str:
        return f"({self.lo:g}, {'inf' if self.hi is None else f'{self.hi:g}'})"


TUNABLE: dict[str, FieldRange] = {
    "theta_move": FieldRange(0.0, 1.0),
    "p_out": FieldRange(0.0, 1.0),
    "model.b_max": FieldRange(0.0, 1.0),
    "model.d_plateau_m": FieldRange(0.0, None),
    "model.sigma_d_m": FieldRange(0.0, None),
    "model.alpha_plateau_rad": FieldRange(0.0, math.pi / 2),
    "model.sigma_alpha_rad": FieldRange(0.0, None),
}
"""The planner's fields that :func:`tune` can change, and their ranges."""

VIEW_TUNABLE: dict[str, FieldRange] = {
    "view.tilt_rad[i]": FieldRange(-math.pi / 2, math.pi / 2),
    "view.camera_height_m": FieldRange(0.1, 2.0),
}
"""The camera's fields that :func:`tune` can change (a sensor design study), and their ranges;
``view.tilt_rad[i]`` stands for each tilt, ``view.tilt_rad[0]``, ``view.tilt_rad[1]``, ..."""

_TILT = re.compile(r"^view\.tilt_rad\[(\d+)\]$")


def field_range(name: str) -> FieldRange | None:
    """The range of a tunable field (:data:`TUNABLE`, :data:`VIEW_TUNABLE`), None for others."""
    if name in TUNABLE:
        return TUNABLE[name]
    if _TILT.match(name):
        return VIEW_TUNABLE["view.tilt_rad[i]"]
    return VIEW_TUNABLE.get(name) if "[" not in name else None


TUNE_POLICY = RelaxedGreedy(temperature=0.5, mode="straight_through")
""":func:`tune`'s relaxation: straight-through, so that every step's objective is the exact
expected outcome of the hard greedy search (the gradient is the mixture's at temperature 0.5:
docs/tuning.md)."""

OBJECTIVES = ("found", "time")
"""``found``: mean P(found within the budget); ``time``: minus the mean expected search time
over every outcome (a search that misses counted at its last look), in hours."""


def objective_value(outcome: sim.ExpectedOutcome, objective: str) -> jax.Array:
    """The scalar to maximize of a batch of (relaxed) expected outcomes."""
    if objective == "found":
        return jnp.mean(outcome.p_found)
    return -jnp.mean(outcome.all_time_s) / 3600.0


def make_optimizer(name: str, learning_rate: float):
    """The optax optimizer ``optax.<name>(learning_rate)`` (ConfigError for an unknown name)."""
    import optax

    make = getattr(optax, name, None)
    if not callable(make) or name.startswith("_"):
        raise ConfigError(f"optimizer = {name!r}: not an optax optimizer (e.g. adam, sgd, lion)")
    try:
        return make(learning_rate)
    except TypeError as exc:
        msg = f"optimizer = {name!r}: optax.{name}(learning_rate) failed: {exc}"
        raise ConfigError(msg) from None


def _check_fields(fields: tuple[str, ...], params: Params, policy: RelaxedGreedy) -> None:
    allowed = ", ".join([*TUNABLE, *VIEW_TUNABLE])
    if not fields:
        raise ConfigError(f"fields: give at least one of {allowed}")
    for name in fields:
        rng = field_range(name)
        if rng is None:
            raise ConfigError(f"fields: {name!r} is not tunable; allowed {allowed}")
        tilt = _TILT.match(name)
        if tilt and int(tilt[1]) >= params.view.num_tilts:
            raise ConfigError(
                f"fields: {name!r}: Params.view.tilt_rad has {params.view.num_tilts} tilts; "
                f"allowed view.tilt_rad[0..{params.view.num_tilts - 1}]"
            )
        if name.startswith("view.") and policy.edge_sharpness == 0:
            raise ConfigError(
                f"fields: {name!r} needs the detection edges relaxed "
                "(RelaxedGreedy.edge_sharpness > 0): with hard edges a view's coverage has no "
                "derivative in the view geometry"
            )
        x = field_value(params, name)
        if not rng.contains(x):
            raise ConfigError(
                f"Params.{name} = {x:g}: tuning starts strictly inside {rng.describe()}"
            )
    if len(set(fields)) != len(fields):
        raise ConfigError(f"fields: {list(fields)} names a field twice")


@dataclasses.dataclass
class TuneResult:
    """What :func:`tune` gives: ``params``, the parameters of the step with the highest
    objective (step 0 is the start, so never worse on the training placements), ``best_step``
    its number, ``last`` the parameters after the last update, and ``steps``, one record per
    step (step, objective, the fields' values, the gradient's norm in the free coordinates)."""

    params: Params
    best_step: int
    last: Params
    steps: list[dict[str, Any]]


def per_episode_objective(outcome: sim.ExpectedOutcome, objective: str) -> jax.Array:
    """f32[E]: each episode's share of :func:`objective_value` (its mean)."""
    if objective == "found":
        return outcome.p_found
    return -outcome.all_time_s / 3600.0


def score_function_surrogate(f: jax.Array, log_prob: jax.Array) -> jax.Array:
    """The score-function surrogate of mean(f) over sampled decisions: its gradient is an
    unbiased estimate of that of E[mean f] (f: f32[E] each episode's objective along its
    drawn decisions, differentiable in what the decisions do not change; log_prob: f32[E]
    their log-probability), with each episode's baseline the mean of the others'
    (leave-one-out, which keeps it unbiased)."""
    n = f.shape[0]
    baseline = (jnp.sum(f) - f) / max(n - 1, 1)
    return jnp.mean(f + jax.lax.stop_gradient(f - baseline) * log_prob)


def _value_fn(key, world, config, params, episodes, fields, objective, policy, options, sites):
    """(u, sample_key) -> (value to differentiate, objective to record): u f32[F] the fields'
    free coordinates.  Straight-through and soft: both the relaxed search's objective.
    Score function: the surrogate of the sampled searches, and the exact objective of the
    hard search (a straight-through forward pass, not differentiated)."""
    ranges = [field_range(f) for f in fields]
    traced = any(f.startswith(("model.", "view.")) for f in fields)
    tables = None if traced else sim.view_tables(world, config, params, options)
    exact = RelaxedGreedy(policy.temperature, "straight_through", policy.edge_sharpness)

    def outcome(u, pol, sample_key):
        values = {f: r.to_value(u[i]) for i, (f, r) in enumerate(zip(fields, ranges, strict=True))}
        prm = with_fields(params, values)
        if traced:
            tabs = build_view_tables(world, config, prm.model, prm.view, pol.edges)
        else:
            tabs = tables
        return sim.relaxed_with_tables(
            key, world, tabs, prm, episodes, config, options, pol, sites, sample_key
        )

    def value(u, sample_key):
        if policy.mode != "score_function":
            v = objective_value(outcome(u, policy, sample_key), objective)
            return v, v
        out = outcome(u, policy, sample_key)
        f = per_episode_objective(out, objective)
        hard = objective_value(outcome(jax.lax.stop_gradient(u), exact, None), objective)
        return score_function_surrogate(f, out.log_prob), hard

    return value


def tune(
    world: World,
    config: StaticConfig,
    params: Params,
    fields: tuple[str, ...],
    *,
    episodes: int = 64,
    seed: int = 0,
    steps: int = 50,
    objective: str = "found",
    optimizer: str = "adam",
    learning_rate: float = 0.05,
    policy: RelaxedGreedy = TUNE_POLICY,
    options: ExecOptions = DEFAULT_OPTIONS,
    record: Path | None = None,
    progress: bool = True,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> TuneResult:
    """Tune ``fields`` (names of :data:`TUNABLE`) of ``params`` for ``objective`` over the
    relaxed searches of the training placements 0..episodes-1 of ``seed`` (the placements of
    ``jaxsearch run --seed SEED``), ``steps`` steps of ``optax.<optimizer>(learning_rate)`` in
    the fields' free coordinates (full batch: the same placements every step).  With the
    default straight-through ``policy`` each step's objective is the exact expected outcome of
    the hard search at that step's parameters, and the best step's are returned.

    ``record``: a JSON file rewritten atomically after every step (the steps so far, and the
    optimizer's state), from which a later call with the same arguments resumes.
    """
    if objective not in OBJECTIVES:
        raise ConfigError(f"objective = {objective!r}; allowed {', '.join(OBJECTIVES)}")
    if not (isinstance(steps, int) and 1 <= steps <= 100_000):
        raise ConfigError(f"steps = {steps!r}; allowed 1..100000")
    if not (isinstance(episodes, int) and 1 <= episodes <= 1_000_000):
        raise ConfigError(f"episodes = {episodes!r}; allowed 1..1000000")
    if not (learning_rate > 0 and math.isfinite(learning_rate)):
        raise ConfigError(f"learning_rate = {learning_rate!r}; allowed > 0")
    sim.check_seed(seed)
    sim.check_relaxed(config, options, policy)
    params = canonical_params(params)
    fields = tuple(fields)
    _check_fields(fields, params, policy)
    opt = make_optimizer(optimizer, learning_rate)
    key = jax.random.PRNGKey(seed)
    world = sim.mapped_world(world, config, params)
    sim.check_abstract_run(world, config, params, episodes, 0, options, policy)
    ids = jnp.arange(episodes, dtype=jnp.int32)
    sites = sim.target_sites(world, config)
    value = _value_fn(key, world, config, params, ids, fields, objective, policy, options, sites)

    sample_base = jax.random.fold_in(key, 2**31 - 2)  # the score function's draws

    @jax.jit
    def step(u, state, i):
        (_, v), g = jax.value_and_grad(value, has_aux=True)(u, jax.random.fold_in(sample_base, i))
        updates, state = opt.update(-g, state, u)  # ascent: optax minimizes
        return u + updates, state, v, g

    u = jnp.asarray([field_range(f).to_free(field_value(params, f)) for f in fields], jnp.float32)
    state = opt.init(u)
    spec = {
        "fields": list(fields), "episodes": episodes, "seed": seed, "objective": objective,
        "optimizer": optimizer, "learning_rate": learning_rate,
        "temperature": policy.temperature, "mode": policy.mode,
        "params": params_to_dict(params), "world": world.name,
    }  # fmt: skip
    if policy.edge_sharpness:  # (records of hard edges keep the spec they were written with)
        spec["edge_sharpness"] = policy.edge_sharpness
    done: list[dict[str, Any]] = []
    if record is not None and record.exists():
        u, state, done = _resume(record, spec, state)
    from tqdm.auto import tqdm

    bar = tqdm(total=steps, initial=len(done), unit="step", desc="tune", disable=not progress)
    for i in range(len(done), steps):
        new_u, state, v, g = step(u, state, i)
        values = [float(field_range(f).to_value(u[j])) for j, f in enumerate(fields)]
        row = {
            "step": i, "objective": float(v), "grad_norm": float(jnp.linalg.norm(g)),
            **dict(zip(fields, values, strict=True)),
        }  # fmt: skip
        if not all(math.isfinite(x) for x in (row["objective"], row["grad_norm"])):
            raise FloatingPointError(f"tune: step {i} gave objective {v} and gradient {g}")
        done.append(row)
        u = new_u
        if record is not None:
            leaves = [np.asarray(x).tolist() for x in jax.tree.leaves(state)]
            results.write_json(
                {**spec, "steps": done, "u": np.asarray(u).tolist(), "state": leaves}, record
            )
        bar.update(1)
        bar.set_postfix(objective=f"{row['objective']:.4g}")
        if on_step is not None:
            on_step(row)
    bar.close()
    last = {f: float(field_range(f).to_value(u[j])) for j, f in enumerate(fields)}
    best = max(done, key=lambda r: r["objective"])
    tuned = with_fields(params, {f: best[f] for f in fields})
    return TuneResult(tuned, best["step"], with_fields(params, last), done)


def _resume(record: Path, spec: dict, state):
    """(u, optimizer state, steps) of a record written by :func:`tune` with the same spec."""
    saved = json.loads(record.read_text())
    differs = [k for k in spec if saved.get(k) != json.loads(json.dumps(spec[k]))]
    if differs:
        raise ConfigError(
            f"{record}: a tuning record of other settings ({', '.join(differs)} differ); "
            "remove it or give another --out"
        )
    leaves = jax.tree.leaves(state)
    treedef = jax.tree.structure(state)
    restored = [
        jnp.asarray(x, dtype=leaf.dtype) for x, leaf in zip(saved["state"], leaves, strict=True)
    ]
    return (
        jnp.asarray(saved["u"], jnp.float32),
        jax.tree.unflatten(treedef, restored),
        saved["steps"],
    )


def write_params(params: Params, path: Path) -> None:
    """``params`` as JSON (:func:`jaxsearch.params.params_to_dict`), atomically: the file
    ``jaxsearch run --params FILE`` reads."""
    results.write_json(params_to_dict(params), path)


def read_params(path: Path) -> Params:
    """The Params of a file written by :func:`write_params` (ConfigError naming the file and
    the problem otherwise)."""
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"--params {path}: cannot read a JSON params file ({exc})") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"--params {path}: expected a JSON object of Params fields")
    try:
        return params_from_dict(raw)
    except (TypeError, ConfigError) as exc:
        raise ConfigError(f"--params {path}: {exc}") from None
