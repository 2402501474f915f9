"""Rendered-mode episodes: every look renders a frame and the recognizer's verdict decides.

The planner, the view tables and the belief update are the abstract mode's
(:mod:`jaxsearch.sim`); only the observer differs.  A look renders the robot camera's
RGB-D frame at the episode's position and view with the target cube placed at the drawn voxel
centre and yaw (:class:`jaxsearch.render.Renderer`), and the target is found when the
recognizer (:class:`jaxsearch.recognizer.Recognizer`) fires on it.  Targets are drawn only
where the cube fits (:func:`target_support`), and the belief lives on the same voxels: the
search's world (``RenderedSearch.world``) keeps only those as its admissible voxels, so that no
prior, miss or saliency gives mass to a place the target cannot be.

The robot's model should be the calibrated profile (:func:`jaxsearch.calibration.rendered_params`),
so that what it believes a look can see matches what the pixels do.  A recognizer can fire on
something that is not the target: each look also checks whether the best match's centre pixel
shows the target cube, and the search records a detection that did not as a false alarm
(:attr:`jaxsearch.sim.EpisodeResult.false_alarm`, :meth:`RenderedSearch.false_alarms`).

Attention (``params.attention.enabled``): after every look the frame also goes through the
attention pipeline (:class:`jaxsearch.attention.Attention`: AIM, backprojection of the target's
colours, fusion, pixels to voxels) and an unsuccessful look raises the belief of salient voxels
beyond the recognizer's range.  The target's template is a rendered close-up of the cube
(:func:`target_template`), so the colour model is learned from pixels like the ones searched.
With attention off the pipeline is skipped (``lax.cond``), so it costs nothing.

Unknown boundaries (``StaticConfig.boundaries``): each look also maps what the scene's depth
shows (:meth:`RenderedSearch.look_map`, :func:`jaxsearch.depth_map.frame_map`), from a second
ray cast without the target cube, and the search starts with the primary scan
(:mod:`jaxsearch.boundaries`).

The loop stays on device.  Each iteration renders the frames of the episodes that look in it,
at most ``frames_per_iteration`` of them (lowest index first; the others wait an iteration,
which changes no result), ``frames_per_batch`` at a time, so finished and moving episodes cost
no frames and an iteration with few lookers (a batch's end) renders a batch or two, not K.
"""

from __future__ import annotations

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import boundaries, depth_map, program_cache, sim
from jaxsearch.attention import Attention, AttentionConfig, look_saliency
from jaxsearch.config import ConfigError, ExecOptions, Params, StaticConfig, view_angles
from jaxsearch.errors import SceneError, is_concrete
from jaxsearch.params import CAMERA_HEIGHT_M, canonical_params
from jaxsearch.planner import score_position
from jaxsearch.policies import GREEDY, Policy
from jaxsearch.policies import decide as decide_one
from jaxsearch.recognizer import (
    TARGET_EDGE_M,
    Recognition,
    Recognizer,
    RecognizerConfig,
)
from jaxsearch.render import Frame, Renderer
from jaxsearch.scene_world import voxelize
from jaxsearch.scenes import Scene, scene_from_xml
from jaxsearch.sim import Draws, EpisodeResult, Look, Observation
from jaxsearch.sim.placement import study_sites
from jaxsearch.sim.trace import trace_entry
from jaxsearch.world import World, restrict, target_clearance, with_probes

TEMPLATE_PATH = Path(__file__).parent / "data" / "target_template.npy"

FRAMES_PER_BATCH = {"cpu": 2, "default": 128}
"""Default frames rendered together, by JAX backend (``ExecOptions.frames_per_batch`` None):
an iteration in which few episodes look renders one batch, not every slot's frame; 128 frames
fill a GPU, and on a CPU, where a frame costs about the same alone or in a batch, 2 waste the
fewest (the table1 job ran 3.2x faster than with 12 on the 2-core VM:
``experiments/frames_per_batch.py``)."""


SUPPORTS = ("target", "admissible")
"""Where a rendered search's belief lives (``RenderedSearch(support=...)``)."""


def target_support(world: World) -> np.ndarray:
    """bool[A]: the admissible voxels of ``world`` where the target cube fits
    (:func:`jaxsearch.world.target_clearance` at half its edge).  The one rule for both where
    targets are drawn and where the belief lives; raises SceneError when there is none."""
    fits = target_clearance(world, TARGET_EDGE_M / 2)
    if not fits.any():
        raise SceneError(
            f"scene {world.name!r}: no admissible voxel has room for the "
            f"{TARGET_EDGE_M} m target cube"
        )
    return fits


def belief_world(world: World, support: str = "target") -> World:
    """The world a rendered search's belief lives on (:data:`SUPPORTS`): ``world`` cut to the
    voxels of :func:`target_support` ("target"), or ``world`` itself ("admissible").  The
    simulator and a real robot's session (``jaxsearch robot run``) both build theirs here.  It
    carries the target cube's probe points (:func:`jaxsearch.world.with_probes`), so that b's
    hidden term sees how much of a target each look would see."""
    if support not in SUPPORTS:
        raise ConfigError(f"support = {support!r}; allowed {SUPPORTS}")
    fits = target_support(world)
    kept = restrict(world, fits) if support == "target" else world
    return with_probes(kept, TARGET_EDGE_M / 2)


def rendered_options(options: ExecOptions) -> ExecOptions:
    """``options`` with rendered mode's defaults resolved: ``frames_per_iteration`` None ->
    ``slots``, ``frames_per_batch`` None -> min(K, :func:`default_frames_per_batch`), and
    ``view_layout`` "auto" -> "sparse" (compact tables) on a CPU with XLA's scoring.

    A rendered search on a CPU has few episodes in flight per candidate position (a frame costs
    milliseconds), and there a decision reads only the voxels its position's views see instead
    of a whole dense block: the table1 job's scoring ran 1.6x faster in office3, about as fast in
    office1 (``experiments/rendered_layout.py``, BENCHMARKS.md).  The choice depends on the
    backend alone, not on ``slots``, so a run's rows stay the same for every ``slots``
    (``test_chunked_run_equals_one_call``)."""
    k = options.slots if options.frames_per_iteration is None else options.frames_per_iteration
    b = options.frames_per_batch
    b = min(k, default_frames_per_batch()) if b is None else b
    if b > k:
        raise ConfigError(
            f"ExecOptions.frames_per_batch = {b} must be <= {k}, the frames per iteration"
        )
    layout = options.view_layout
    if layout == "auto" and options.score_kernel == "xla" and jax.default_backend() == "cpu":
        layout = "sparse"
    return options.replace(frames_per_iteration=k, frames_per_batch=b, view_layout=layout)


def default_frames_per_batch() -> int:
    """:data:`FRAMES_PER_BATCH` for the default JAX backend."""
    return FRAMES_PER_BATCH.get(jax.default_backend(), FRAMES_PER_BATCH["default"])


class RenderedSearch:
    """Rendered-mode search in one scene.

    Args:
        scene: the scene (its own target, if any, is replaced by each episode's).
        config: static config (image size and field of view come from it).
        recognizer_config: the recognizer's settings.
        world: the scene's World at ``config`` (built by voxelizing the scene when None).
        options: how runs execute; its ``frames_per_iteration`` (default ``slots``: every
            episode that looks is served), ``frames_per_batch`` (default min(K,
            :func:`default_frames_per_batch`)) and "auto" ``view_layout`` (compact tables on
            a CPU) are resolved here (:func:`rendered_options`, ``self.options``).  Results
            depend on none of the frame counts, only the speed does (on a GPU up to float
            rounding, which can differ with the batch shape).
        attention_config: static settings of the attention pipeline.
        template: the target's template image f32[h, w, 3] for backprojection (default the
            shipped :func:`target_template` render, ``jaxsearch/data/target_template.npy``).
        policy: where to look or move (default the paper's greedy policy).
        support: where the belief lives (:data:`SUPPORTS`): "target" (default) the admissible
            voxels where the target cube fits (:func:`target_support`, the rule that places
            the truth's targets), so that the prior, eq. (2) and the saliency update never give
            mass to a voxel that cannot hold the target; "admissible" every admissible voxel
            (the model before, for ablations; targets are still drawn where the cube fits).
            ``self.world`` is the world the belief lives on.
    """

    def __init__(
        self,
        scene: Scene,
        config: StaticConfig | None = None,
        recognizer_config: RecognizerConfig | None = None,
        world: World | None = None,
        options: ExecOptions | None = None,
        attention_config: AttentionConfig | None = None,
        template=None,
        policy: Policy = GREEDY,
        support: str = "target",
    ):
        self.scene = scene
        self.config = config or StaticConfig()
        self.support = support
        full = world if world is not None else voxelize(scene, self.config)
        self.world = belief_world(full, support)
        if self.config.boundaries == "unknown":  # each look maps from its frame's depth
            self.world = boundaries.with_map(self.world, self.config, lines_of_sight=False)
        c = self.config
        self.renderer = Renderer(scene, c.image_width, c.image_height, c.fov_h_rad)
        self.recognizer = Recognizer(
            recognizer_config or RecognizerConfig(),
            self.renderer.intrinsics,
            c.image_width,
            c.image_height,
        )
        fits = target_support(self.world)
        if self.config.placement == "study":
            self.candidates = study_sites(self.world, self.config, fits)
        else:
            self.candidates = jnp.asarray(np.nonzero(fits)[0], jnp.int32)
        self.options = rendered_options(options or ExecOptions())
        sim.check_policy(policy, self.config)
        self.policy = policy
        if template is None:
            template = np.load(TEMPLATE_PATH, allow_pickle=False)
        self.attention = Attention(template, attention_config)
        # what the search programs close over, for their disk cache (jaxsearch.program_cache)
        described = (scene, self.config, recognizer_config or RecognizerConfig(),
                     attention_config, self.options, policy, support)  # fmt: skip
        arrays = (template, *jax.tree.leaves(self.world))  # the world: also a closure constant
        self._statics = tuple(map(repr, described)) + tuple(map(np.asarray, arrays))

    def frame(self, position, pan, tilt, target_index, target_yaw) -> Frame:
        """The frame of a look from candidate position ``position`` (i32[]) with the target at
        admissible voxel ``target_index`` turned to ``target_yaw`` (rad); traceable."""
        return self._frame(position, pan, tilt, target_index, target_yaw)[0]

    def _frame(self, position, pan, tilt, target_index, target_yaw):
        w = self.world
        xy = w.positions[position]
        return self.renderer.render_with_geoms(
            xy[0],
            xy[1],
            w.position_yaw[position],
            pan,
            tilt,
            w.admissible_centers[target_index],
            target_yaw,
        )

    def recognize(self, frame: Frame) -> Recognition:
        """The recognizer's verdict on one frame."""
        return self.recognizer(frame.rgb, frame.depth)

    def observe(self, draws: Draws, look: Look, params: Params) -> Observation:
        """The search loop's observer: the recognizer's verdict on the look's rendered frame,
        whether its best match is on the target (the match's centre pixel shows the cube), and
        the frame's voxel saliency f32[A] (zeros when attention is off)."""
        frame, geoms = self._frame(
            look.position, look.pan, look.tilt, draws.target_index, draws.target_yaw
        )
        rec = self.recognize(frame)
        on_target = geoms[rec.row, rec.col] == self.renderer.target_geom
        mapped = self.look_map(look) if self.config.boundaries == "unknown" else None
        return Observation(rec.detected, self.saliency(frame, params), on_target, mapped)

    def look_map(self, look: Look) -> jax.Array:
        """u8[N]: what a look shows of the occupancy (:func:`jaxsearch.depth_map.frame_map`),
        from the scene's depth without the target cube (the map is of the environment; with
        the cube in it the voxels under it would stay hidden, and the belief could never reach
        them)."""
        w, c = self.world, self.config
        xy = w.positions[look.position]
        yaw = w.position_yaw[look.position]
        depth = self.renderer.environment_depth(xy[0], xy[1], yaw, look.pan, look.tilt)
        cam, axes = self.renderer.camera_pose(xy[0], xy[1], yaw, look.pan, look.tilt)
        frame = Frame(jnp.zeros(depth.shape + (3,)), depth,
                      jnp.asarray(self.renderer.intrinsics), cam, axes)  # fmt: skip
        return depth_map.frame_map(frame, w.shape, w.origin, w.voxel_size, c.max_range_m)

    def saliency(self, frame: Frame, params: Params) -> jax.Array:
        """Voxel saliency f32[A] of a frame (:func:`look_saliency`)."""
        return look_saliency(self.attention, frame, self.world, params, self.config)

    def run(
        self,
        key: jax.Array,
        params: Params,
        num_episodes: int,
        first_episode: int = 0,
    ) -> EpisodeResult:
        """Run ``num_episodes`` rendered episodes (as :func:`jaxsearch.sim.run_episodes`:
        episode i uses ``fold_in(key, i)``)."""
        params, tables = self._prepare(params)
        sim.check_episodes(num_episodes, first_episode)
        episodes = jnp.arange(num_episodes, dtype=jnp.int32) + jnp.int32(first_episode)
        args = (key, self.world, tables, params, episodes, self.candidates)
        return EpisodeResult(*program_cache.call("rendered-run", self._statics, self._run, args))

    def _run(self, key, world, tables, params, episodes, candidates):
        return sim.run_with_tables(  # jitted, with this search's observer as a static argument
            key, world, tables, params, episodes, self.config, self.options, self.policy,
            candidates, observe=self.observe,
        )  # fmt: skip

    def _prepare(self, params: Params):
        """(canonical params, view tables) after the checks of a run's arguments."""
        sim.check_run(self.world, self.config, params, self.options, self.policy)
        height = params.view.camera_height_m
        if is_concrete(height) and abs(float(height) - self.renderer.eye_height_m) > 1e-3:
            raise ConfigError(
                f"Params.view.camera_height_m = {float(height):g}: rendered mode's camera is the "
                f"scene robot's eye, {self.renderer.eye_height_m:.3f} m up; allowed that height"
            )
        params = canonical_params(params)
        return params, sim.view_tables(self.world, self.config, params, self.options)

    def run_draws(self, draws: Draws, params: Params) -> EpisodeResult:
        """Run rendered episodes from given draws (every field with a leading axis E, e.g.
        :func:`jaxsearch.sim.placement_draws` for chosen placements; a paired study runs
        the same draws with attention on and off).  Results are numbered 0 .. E - 1."""
        params, tables = self._prepare(params)
        args = (draws, self.world, tables, params)
        return EpisodeResult(
            *program_cache.call("rendered-draws", self._statics, self._run_draws, args)
        )

    @functools.partial(jax.jit, static_argnums=0)
    def _run_draws(self, draws, world, tables, params):
        num = draws.start_position.shape[0]
        final = sim.run_batch(
            draws, world, tables, self.config, params, self.options, self.policy,
            observe=self.observe,
        )  # fmt: skip
        return jax.vmap(sim.result_of)(jnp.arange(num, dtype=jnp.int32), draws, final)

    def trace(self, draws: Draws, params: Params) -> list[dict]:
        """One episode (unbatched ``draws``) decision by decision, for figures: a list with the
        state after each decision, as dicts of NumPy values: ``p`` f32[A], ``p_out``,
        ``position``, ``pan``, ``tilt``, ``actions``, ``time_s``, ``moved_now`` (the decision
        was a move), ``found`` and ``saliency`` f32[A] (the voxel saliency the look's frame
        gave; zeros for moves and with attention off); with unknown boundaries also
        ``known_map`` u8[N] and ``region`` bool[N] (:func:`jaxsearch.sim.trace.trace_entry`).
        The decisions are those of :meth:`run_draws`."""
        params, tables = self._prepare(params)
        state = sim.reset_from_draws(draws, self.world, self.config, params, None, True)
        out = []
        while not bool(state.done):
            state, sal, moved = self._trace_step(state, draws, tables, params)
            out.append(trace_entry(state, moved, sal))
        return out

    @functools.partial(jax.jit, static_argnums=0)
    def _trace_step(self, state, draws, tables, params):
        scores = score_position(tables, state.position, state.p)
        action = boundaries.with_scan(
            state,
            decide_one(self.policy, state, scores, self.world, self.config, params, tables, draws),
            self.world, self.config,
        )  # fmt: skip
        obs = self.observe(draws, sim.look_of(state, action, self.config, params), params)
        sal = jnp.where(action.move, 0.0, obs.saliency)
        new = sim.apply(
            state,
            action,
            Observation(obs.found, sal, obs.on_target, obs.mapped),
            self.world,
            tables,
            self.config,
            params,
        )
        return new, sal, action.move

    def false_alarms(self, result: EpisodeResult) -> np.ndarray:
        """bool[E]: found episodes whose final detection matched something other than the
        target (the best match's centre pixel did not show the target cube), as the search
        recorded them (:attr:`EpisodeResult.false_alarm`, set only with a detection)."""
        return np.asarray(result.false_alarm)

    def _last_view(self, r, params: Params):
        """(position, pan, tilt) of an episode result's last look."""
        angles = view_angles(self.config, params)
        look = jnp.maximum(r.actions - 1, 0)
        view = jnp.maximum(r.view_log[look], 0)
        return jnp.maximum(r.position_log[look], 0), angles[view, 0], angles[view, 1]

    @functools.partial(jax.jit, static_argnums=0)
    def last_look(self, result: EpisodeResult, params: Params) -> tuple[Recognition, jax.Array]:
        """Re-render each episode's last look (its view from the grid of ``params.view``): its
        :class:`Recognition` and whether the best match's centre pixel shows the target cube
        (bool[E])."""
        target = self.renderer.target_geom

        def one(r):
            frame, geoms = self._frame(*self._last_view(r, params), r.target_index, r.target_yaw)
            rec = self.recognize(frame)
            return rec, geoms[rec.row, rec.col] == target

        return jax.vmap(one)(result)


def target_template(
    width: int = 160, height: int = 120, fov_h: float = np.radians(66.0), distance_m: float = 1.2
) -> np.ndarray:
    """A rendered close-up of the target cube, f32[h, w, 3]: the cube ``distance_m`` ahead of
    the camera in the empty calibration hall, turned 30 degrees so that its front and a side
    show, cropped to twice its projected size (so the hall's wall and floor surround it, for
    the EM split of the template into target and background).  The default render ships as
    ``jaxsearch/data/target_template.npy`` (``python experiments/calibrate.py --template``)."""
    from jaxsearch.calibration import HALL_MJCF, HALL_SIZE_M

    renderer = Renderer(scene_from_xml(HALL_MJCF, "calibration_hall"), width, height, fov_h)
    x = y = HALL_SIZE_M / 2
    cam_z = CAMERA_HEIGHT_M
    target = np.array([x + distance_m, y, cam_z], np.float32)
    frame = renderer.render(x, y, 0.0, 0.0, 0.0, jnp.asarray(target), np.radians(180.0 - 30.0))
    fx, _, cx, cy = renderer.intrinsics
    half = int(np.ceil(fx * TARGET_EDGE_M / distance_m))  # twice the cube's half size, in px
    r0, c0 = int(cy) - half, int(cx) - half
    rgb = np.asarray(frame.rgb)[max(r0, 0) : r0 + 2 * half, max(c0, 0) : c0 + 2 * half]
    return np.clip(rgb, 0.0, 1.0).astype(np.float32)
