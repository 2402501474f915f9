"""Attention inside rendered episodes: the far-salient-target hall, frames from any source."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import planner, sim
from jaxsearch.attention.projection import reach_m
from jaxsearch.calibration import rendered_params
from jaxsearch.config import AttentionParams, ConfigError, ExecOptions, Params, StaticConfig
from jaxsearch.frame import Frame
from jaxsearch.params import canonical_params
from jaxsearch.recognizer import TARGET_EDGE_M
from jaxsearch.rendered import TEMPLATE_PATH, RenderedSearch, target_template
from jaxsearch.scenes import resolve
from jaxsearch.scenes.procedural import hall_far_placements


@pytest.fixture(scope="module")
def hall():
    config = StaticConfig(max_actions=30)
    return RenderedSearch(resolve("hall"), config, options=ExecOptions(slots=16))


def test_attention_needs_fewer_actions_in_more_paired_far_target_episodes(hall):
    """The hall's far targets beside a few distractors, 24 paired placements of seed 0:
    attention needs fewer actions in more pairs than it needs more.

    Not fewer on average, and not on every seed.  With the belief only where the cube fits,
    the surface rule and the bounded saliency rule (issue 24), seeds 1-8 of 12 placements gave
    fewer in 50 pairs and more in 18 (mean actions 4.77 off, 4.80 on; the unbounded rule: 28
    against 18, 4.55 on), and seeds 11-16 of 24 placements fewer in 83 and more in 37, the
    margin 3-18 pairs: about one fresh seed in 15 would show more.  So the claim is checked on
    one seed named in advance (seed 0: 14 fewer, 5 more), not on a fresh one; before the
    issue, attention was also lower on average and the test drew fresh seeds.
    (``python experiments/hall_pairs.py --seeds 1 2 3 4 5 6 7 8 --placements 12`` and
    ``--seeds 11 12 13 14 15 16 --placements 24 --rules max``.)"""
    seed = 0
    rng = np.random.default_rng(seed)
    params = rendered_params()
    start, target, yaw = hall_far_placements(hall.world, hall.candidates, rng, 24)
    draws = sim.placement_draws(
        jax.random.key(seed), hall.world, hall.config, params, start, target, yaw
    )
    off = hall.run_draws(draws, params)
    on = hall.run_draws(draws, params.replace(attention=AttentionParams(enabled=True)))
    a_off, a_on = np.asarray(off.actions), np.asarray(on.actions)
    print("actions off", a_off, "on", a_on)
    assert np.asarray(off.found).mean() >= 0.9 and np.asarray(on.found).mean() >= 0.9
    assert (a_on < a_off).sum() > (a_on > a_off).sum()
    assert np.all(np.isfinite(np.asarray(on.final_p_out)))
    assert hall._run_draws._cache_size() == 1  # the switch is traced: on and off share a compile


def test_a_far_target_in_a_rendered_frame_raises_the_voxels_at_the_target(hall, fresh_seed):
    w = hall.world
    rng = np.random.default_rng(fresh_seed)
    params = canonical_params(rendered_params().replace(attention=AttentionParams(enabled=True)))
    cams = np.column_stack([np.asarray(w.positions), np.full(w.num_positions, 0.72)])
    # a camera 3.9-4.4 m from the target: beyond the recognizer, within the stereo range, in
    # plain sight.  Closer (3.5-3.9 m) or farther (4.4-4.8 m), the ten most salient voxels
    # missed the target in 77 of 351 such frames; in this band, in none of 413 (300 placements).
    _, targets, yaws = hall_far_placements(w, hall.candidates, rng, 50)
    for i in range(len(targets)):
        target = int(targets[i])
        centre = np.asarray(w.admissible_centers)[target]
        dist = np.linalg.norm(cams - centre, axis=1)
        seen = np.asarray(w.visible)[:, target]
        options = np.nonzero((dist > 3.9) & (dist < 4.4) & seen)[0]
        if len(options):
            break
    pos = int(rng.choice(options))
    cam = cams[pos]
    pan = float(np.arctan2(centre[1] - cam[1], centre[0] - cam[0]))
    frame = jax.jit(hall.frame)(pos, pan, 0.0, target, float(yaws[i]))
    saliency = jax.jit(hall.saliency)
    sal = np.asarray(saliency(frame, params))
    centres = np.asarray(w.admissible_centers)
    top = np.argsort(sal)[-10:]
    # how far the surface rule can move a pixel on the cube from the cube's centre: the cube's
    # half diagonal, then up to reach_m back along the ray, then to a voxel centre (the point
    # rule's bound was 0.45 m; seed 560708042 put one of the ten 0.55 m in front of the cube)
    half = TARGET_EDGE_M / 2
    bound = half * np.sqrt(3) + reach_m(half) + w.voxel_size * np.sqrt(3) / 2  # 0.73 m
    assert np.linalg.norm(centres[top] - centre, axis=1).max() < bound
    assert np.linalg.norm(centres[sal > 0] - cam, axis=1).min() > params.model.d_max_m
    # the same frame as a camera would deliver it: uint8 colour, 16-bit millimetre depth
    depth_mm = np.nan_to_num(np.asarray(frame.depth) * 1000, nan=0).round().astype(np.uint16)
    rgb8 = (np.asarray(frame.rgb) * 255).round().astype(np.uint8)
    camera = Frame.from_arrays(
        rgb8, depth_mm, frame.intrinsics, frame.cam_pos, frame.cam_axes, depth_scale_m=1e-3
    )
    sal_cam = np.asarray(saliency(camera, params))
    top_cam = np.argsort(sal_cam)[-10:]
    assert np.linalg.norm(centres[top_cam] - centre, axis=1).max() < bound
    off = np.asarray(saliency(frame, canonical_params(rendered_params())))
    assert not off.any()  # attention off: no saliency at all


def test_streamed_slots_reset_the_saliency_evidence(hall, fresh_seed):
    """The bounded saliency rule keeps each episode's evidence in its state: a run streamed
    through 2 slots (each refilled slot starts from no evidence) equals the same episodes run
    4 at once, with attention on; and the rule's evidence is refused where the state has none."""
    params = rendered_params().replace(attention=AttentionParams(enabled=True))
    key = jax.random.key(fresh_seed)
    two = RenderedSearch(hall.scene, hall.config, world=hall.world, options=ExecOptions(slots=2))
    four = RenderedSearch(hall.scene, hall.config, world=hall.world, options=ExecOptions(slots=4))
    a, b = two.run(key, params, 4), four.run(key, params, 4)
    for name in ("actions", "found", "view_log", "position_log"):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)))
    # the frames' batched image operations round differently with the batch shape: p_out has
    # taken at most 30 updates of about one float32 ulp (6e-8) of rounding each from that
    np.testing.assert_allclose(np.asarray(a.final_p_out), np.asarray(b.final_p_out), rtol=1e-5)
    prm = canonical_params(params)
    drawn = sim.draw_ids(key, hall.world, hall.config, prm, jnp.arange(1))
    draws = jax.tree.map(lambda x: x[0], drawn)
    bare = sim.reset_from_draws(draws, hall.world, hall.config, params)  # no evidence: f32[0]
    assert bare.seen.shape == (0,)
    tables = sim.view_tables(hall.world, hall.config, params)
    look = sim.Action(move=jnp.bool_(False), position=bare.position, view=jnp.int32(0))
    obs = sim.Observation(jnp.bool_(False), jnp.zeros(hall.world.num_admissible))
    with pytest.raises(ValueError, match="saliency_memory"):
        sim.apply(bare, look, obs, hall.world, tables, hall.config, prm)


def test_attention_adds_its_processing_time_to_every_look(hall):
    params = rendered_params()
    on = params.replace(attention=AttentionParams(enabled=True))
    draws = sim.placement_draws(jax.random.key(0), hall.world, hall.config, params, [0], [0], [0.0])
    state = sim.reset_from_draws(
        jax.tree.map(lambda x: x[0], draws), hall.world, hall.config, params
    )
    tables = sim.view_tables(hall.world, hall.config, params)
    scores = planner.score_position(tables, state.position, state.p)
    del scores
    cost_off = planner.look_costs(state.pan, state.tilt, hall.config, canonical_params(params))
    cost_on = planner.look_costs(state.pan, state.tilt, hall.config, canonical_params(on))
    np.testing.assert_allclose(
        np.asarray(cost_on) - np.asarray(cost_off), params.saliency_time_s, rtol=1e-5
    )


def test_abstract_episodes_refuse_attention(coarse_room, coarse_config):
    params = Params(attention=AttentionParams(enabled=True))
    with pytest.raises(ConfigError, match="attention"):
        sim.run_episodes(jax.random.key(0), coarse_room, coarse_config, params, 2)


@pytest.mark.slow
def test_the_shipped_template_is_the_current_render():
    np.testing.assert_allclose(np.load(TEMPLATE_PATH), target_template(), atol=1e-5)


def test_the_shipped_template_splits_into_the_red_cube_and_the_hall():
    from jaxsearch.attention.backprojection import em_foreground

    t = np.load(TEMPLATE_PATH)
    fg = np.asarray(em_foreground(jnp.asarray(t))) > 0.5
    red = (t[..., 0] > 2 * t[..., 1]) & (t[..., 0] > 2 * t[..., 2])
    assert (fg == red).mean() > 0.95 and 0.2 < fg.mean() < 0.6


def test_rendered_attention_episodes_with_the_kernel_equal_xla_episodes(hall, fresh_seed):
    """The Pallas scoring kernel (interpreted) in a rendered loop with attention on: the loop's
    padded beliefs take each frame's saliency over the A voxels, and the episodes are the same
    as with XLA's scoring."""
    seed = fresh_seed
    print("seed", seed)
    params = rendered_params().replace(attention=AttentionParams(enabled=True))
    start, target, yaw = hall_far_placements(
        hall.world, hall.candidates, np.random.default_rng(seed), 3
    )
    draws = sim.placement_draws(
        jax.random.key(seed), hall.world, hall.config, params, start, target, yaw
    )
    options = ExecOptions(slots=16, score_kernel="pallas_interpret", score_tile=8)
    kernel = RenderedSearch(hall.scene, hall.config, world=hall.world, options=options)
    want, got = hall.run_draws(draws, params), kernel.run_draws(draws, params)
    for field in ("found", "actions", "view_log", "position_log"):
        np.testing.assert_array_equal(
            np.asarray(getattr(got, field)), np.asarray(getattr(want, field))
        )
    np.testing.assert_allclose(np.asarray(got.final_p_out), np.asarray(want.final_p_out), rtol=1e-4)
