"""Rendered-mode episodes: every look renders a frame and the recognizer's verdict decides.

The planner, the view tables and the belief update are the abstract mode's
(:mod:`jaxsearch.episode`); only the observation differs.  A look renders the robot camera's
RGB-D frame at the episode's position and view with the target cube placed at the drawn voxel
centre and yaw (:class:`jaxsearch.render.Renderer`), and the target is found when the
recognizer (:class:`jaxsearch.recognizer.Recognizer`) fires on it.  Targets are drawn only
where the cube fits (:func:`jaxsearch.world.target_clearance`).

The robot's model should be the calibrated profile (:func:`jaxsearch.calibration.rendered_params`),
so that what it believes a look can see matches what the pixels do.  A recognizer can fire on
something that is not the target: :meth:`RenderedSearch.false_alarms` re-renders each
episode's last look and reports the episodes whose match was not on the target.

Attention (``params.attention.enabled``): after every look the frame also goes through the
attention pipeline (:class:`jaxsearch.attention.Attention`: AIM, backprojection of the target's
colours, fusion, pixels to voxels) and an unsuccessful look raises the belief of salient voxels
beyond the recognizer's range.  The target's template is a rendered close-up of the cube
(:func:`target_template`), so the colour model is learned from pixels like the ones searched.
With attention off the pipeline is skipped (``lax.cond``), so it costs nothing.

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

from jaxsearch.attention import Attention, AttentionConfig
from jaxsearch.config import ConfigError, Params, StaticConfig
from jaxsearch.episode import (
    Draws,
    EpisodeResult,
    _check_inputs,
    _result,
    _run_with_tables,
    canonical_params,
    plan,
    reset_from_draws,
    run_batch,
    step,
    view_tables,
)
from jaxsearch.planner import score_position
from jaxsearch.recognizer import (
    TARGET_EDGE_M,
    Recognition,
    Recognizer,
    RecognizerConfig,
    map_frames,
)
from jaxsearch.render import Frame, Renderer
from jaxsearch.scenes import Scene, SceneError, scene_from_xml, voxelize
from jaxsearch.world import World, target_clearance

TEMPLATE_PATH = Path(__file__).parent / "data" / "target_template.npy"

FRAMES_PER_BATCH = {"cpu": 16, "default": 128}
"""Default frames rendered together, by JAX backend.  An iteration in which few episodes look
renders one batch, not every slot's frame: in office1 at 4096 slots a fixed 1024 frames per
iteration were looks for 45% of the frames, batches of 128 for 91%
(``experiments/frame_use.py``, BENCHMARKS.md).  128 frames are 2.5 M rays, enough to fill a
GPU (256 were no faster with attention on the H100).  On a CPU the attention pipeline ran as
fast per frame in batches of 16 as of 64, and a smaller batch wastes fewer frames."""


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
        frames_per_iteration: the most frames rendered per loop iteration (K of
            :func:`jaxsearch.episode.run_batch`'s ``observe_slots``); default
            ``config.episode_chunk`` (every episode that looks is served).
        frames_per_batch: frames rendered together (c, ``observe_chunk``), in a loop of
            ceil(lookers / c) batches per iteration; default min(K,
            :func:`default_frames_per_batch`).
            Results depend on neither, only the speed does (on a GPU up to float rounding,
            which can differ with the batch shape).
        attention_config: static settings of the attention pipeline.
        template: the target's template image f32[h, w, 3] for backprojection (default the
            shipped :func:`target_template` render, ``jaxsearch/data/target_template.npy``).
    """

    def __init__(
        self,
        scene: Scene,
        config: StaticConfig | None = None,
        recognizer_config: RecognizerConfig | None = None,
        world: World | None = None,
        frames_per_iteration: int | None = None,
        frames_per_batch: int | None = None,
        attention_config: AttentionConfig | None = None,
        template=None,
    ):
        self.scene = scene
        self.config = config or StaticConfig()
        self.world = world if world is not None else voxelize(scene, self.config)
        c = self.config
        self.renderer = Renderer(scene, c.image_width, c.image_height, c.fov_h_rad)
        self.recognizer = Recognizer(
            recognizer_config or RecognizerConfig(),
            self.renderer.intrinsics,
            c.image_width,
            c.image_height,
        )
        fits = target_clearance(self.world, TARGET_EDGE_M / 2)
        if not fits.any():
            raise SceneError(
                f"scene {scene.name!r}: no admissible voxel has room for the "
                f"{TARGET_EDGE_M} m target cube"
            )
        self.candidates = jnp.asarray(np.nonzero(fits)[0], jnp.int32)
        k = c.episode_chunk if frames_per_iteration is None else frames_per_iteration
        if not isinstance(k, (int, np.integer)) or k < 1:
            raise ConfigError(f"frames_per_iteration = {k!r} must be an int >= 1")
        b = (
            min(int(k), default_frames_per_batch())
            if frames_per_batch is None
            else frames_per_batch
        )
        if not isinstance(b, (int, np.integer)) or not 1 <= b <= k:
            raise ConfigError(f"frames_per_batch = {b!r} must be an int in [1, {k}]")
        self.frames_per_iteration = int(k)
        self.frames_per_batch = int(b)
        if template is None:
            template = np.load(TEMPLATE_PATH, allow_pickle=False)
        self.attention = Attention(template, attention_config)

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

    def observe(
        self, draws: Draws, position, pan, tilt, look, params: Params
    ) -> tuple[jax.Array, jax.Array]:
        """``episode.step``'s hook: (bool[] the recognizer fires on the look's rendered frame,
        f32[A] the frame's voxel saliency, zeros when attention is off)."""
        del look
        frame = self.frame(position, pan, tilt, draws.target_index, draws.target_yaw)
        return self.recognize(frame).detected, self.saliency(frame, params)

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
        """Run ``num_episodes`` rendered episodes (as :func:`jaxsearch.episode.run_episodes`:
        episode i uses ``fold_in(key, i)``)."""
        _check_inputs(self.world, self.config, params)
        if not isinstance(num_episodes, (int, np.integer)) or num_episodes < 1:
            raise ConfigError(f"num_episodes = {num_episodes!r} must be an int >= 1")
        if not isinstance(first_episode, (int, np.integer)) or first_episode < 0:
            raise ConfigError(f"first_episode = {first_episode!r} must be an int >= 0")
        params = canonical_params(params)
        tables = view_tables(self.world, self.config, params)
        episodes = jnp.arange(num_episodes, dtype=jnp.int32) + jnp.int32(first_episode)
        return _run_with_tables(
            key,
            self.world,
            tables,
            params,
            episodes,
            self.config,
            self.candidates,
            observe=self.observe,
            observe_slots=self.frames_per_iteration,
            observe_chunk=self.frames_per_batch,
        )

    def run_draws(self, draws: Draws, params: Params) -> EpisodeResult:
        """Run rendered episodes from given draws (every field with a leading axis E, e.g.
        :func:`jaxsearch.episode.placement_draws` for chosen placements; a paired study runs
        the same draws with attention on and off).  Results are numbered 0 .. E - 1."""
        _check_inputs(self.world, self.config, params)
        params = canonical_params(params)
        tables = view_tables(self.world, self.config, params)
        return self._run_draws(draws, tables, params)

    @functools.partial(jax.jit, static_argnums=0)
    def _run_draws(self, draws, tables, params):
        num = draws.start_position.shape[0]
        final = run_batch(
            draws,
            self.world,
            tables,
            self.config,
            params,
            observe=self.observe,
            observe_slots=min(self.frames_per_iteration, num),
            observe_chunk=min(self.frames_per_batch, num),
        )
        return jax.vmap(_result)(jnp.arange(num, dtype=jnp.int32), draws, final)

    def trace(self, draws: Draws, params: Params) -> list[dict]:
        """One episode (unbatched ``draws``) decision by decision, for figures: a list with the
        state after each decision, as dicts of NumPy values: ``p`` f32[A], ``p_out``,
        ``position``, ``pan``, ``tilt``, ``actions``, ``moved_now`` (the decision was a move),
        ``found`` and ``saliency`` f32[A] (the voxel saliency the look's frame gave; zeros for
        moves and with attention off).  The decisions are those of :meth:`run_draws`."""
        _check_inputs(self.world, self.config, params)
        params = canonical_params(params)
        tables = view_tables(self.world, self.config, params)
        state = reset_from_draws(draws, self.world, self.config, params)
        out = []
        while not bool(state.done):
            state, sal, moved = self._trace_step(state, draws, tables, params)
            out.append(
                {
                    **{k: np.asarray(getattr(state, k)) for k in ("p", "p_out", "position",
                                                                   "pan", "tilt", "actions",
                                                                   "found")},
                    "moved_now": bool(moved),
                    "saliency": np.asarray(sal),
                }
            )  # fmt: skip
        return out

    @functools.partial(jax.jit, static_argnums=0)
    def _trace_step(self, state, draws, tables, params):
        scores = score_position(tables, state.position, state.p)
        move, view, _ = plan(state, scores, self.config, params)
        angles = jnp.asarray(self.config.view_angles())
        found, sal = self.observe(
            draws, state.position, angles[view, 0], angles[view, 1], state.actions, params
        )
        sal = jnp.where(move, 0.0, sal)
        new = step(
            state, draws, scores, self.world, tables, self.config, params,
            found=found, saliency=sal,
        )  # fmt: skip
        return new, sal, move

    def false_alarms(self, result: EpisodeResult) -> np.ndarray:
        """bool[E]: found episodes whose final detection matched something other than the
        target (the best match's centre pixel does not show the target cube)."""
        return ~np.asarray(self._on_target(result)) & np.asarray(result.found)

    @functools.partial(jax.jit, static_argnums=0)
    def _on_target(self, result: EpisodeResult) -> jax.Array:
        """bool[E]: the best match of each episode's re-rendered last look is on the target.
        Only that is computed: XLA compiles it in about a fifth of :meth:`last_look`'s time."""
        target = self.renderer.target_geom

        def one(r):
            frame, geoms = self._frame(*self._last_view(r), r.target_index, r.target_yaw)
            rec = self.recognize(frame)
            return geoms[rec.row, rec.col] == target

        return map_frames(one, result)

    def _last_view(self, r):
        """(position, pan, tilt) of an episode result's last look."""
        angles = jnp.asarray(self.config.view_angles())
        look = jnp.maximum(r.actions - 1, 0)
        view = jnp.maximum(r.view_log[look], 0)
        return jnp.maximum(r.position_log[look], 0), angles[view, 0], angles[view, 1]

    @functools.partial(jax.jit, static_argnums=0)
    def last_look(self, result: EpisodeResult) -> tuple[Recognition, jax.Array]:
        """Re-render each episode's last look: its :class:`Recognition` and whether the best
        match's centre pixel shows the target cube (bool[E])."""
        target = self.renderer.target_geom

        def one(r):
            frame, geoms = self._frame(*self._last_view(r), r.target_index, r.target_yaw)
            rec = self.recognize(frame)
            return rec, geoms[rec.row, rec.col] == target

        return jax.vmap(one)(result)


def look_saliency(
    attention: Attention, frame: Frame, world: World, params: Params, config: StaticConfig
) -> jax.Array:
    """Voxel saliency f32[A] of a look's frame for the saliency update: the attention pipeline
    beyond the model's recognition range, within the stereo range (``config.max_range_m``);
    zeros, without computing it, when ``params.attention.enabled`` is False.  Rendered
    episodes and real-robot sessions (``jaxsearch.robot.session``) both call this."""

    def on(fr):
        return attention.frame_saliency(
            fr, world, params.attention, params.model.d_max_m, config.max_range_m
        )

    return jax.lax.cond(
        params.attention.enabled,
        on,
        lambda fr: jnp.zeros((world.num_admissible,), jnp.float32),
        frame,
    )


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
    cam_z = StaticConfig().camera_height_m
    target = np.array([x + distance_m, y, cam_z], np.float32)
    frame = renderer.render(x, y, 0.0, 0.0, 0.0, jnp.asarray(target), np.radians(180.0 - 30.0))
    fx, _, cx, cy = renderer.intrinsics
    half = int(np.ceil(fx * TARGET_EDGE_M / distance_m))  # twice the cube's half size, in px
    r0, c0 = int(cy) - half, int(cx) - half
    rgb = np.asarray(frame.rgb)[max(r0, 0) : r0 + 2 * half, max(c0, 0) : c0 + 2 * half]
    return np.clip(rgb, 0.0, 1.0).astype(np.float32)
