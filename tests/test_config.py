import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch.config import (
    ConfigError,
    DetectionProfile,
    ExecOptions,
    Params,
    StaticConfig,
    check_compatible,
    config_to_dict,
    num_views,
    params_to_dict,
    view_angles,
)


def test_defaults_follow_design():
    c = StaticConfig()
    assert c.voxel_size_m == 0.05
    assert np.allclose(np.degrees(c.pan_rad), np.arange(-158, 158.1, 35))
    view = Params().view
    assert np.allclose(np.degrees(view.tilt_rad), [-20, 0, 20])
    assert num_views(c, Params()) == 30
    assert math.isclose(math.degrees(c.fov_h_rad), 66) and math.isclose(
        math.degrees(c.fov_v_rad), 50
    )
    assert view.camera_height_m == 0.72 and c.robot_radius_m == 0.35 and c.max_range_m == 5.0
    p = Params()
    assert p.theta_move == 0.05
    assert math.isclose(math.degrees(p.facing_limit_rad), 45)
    assert math.isclose(p.pan_time_s_per_rad * math.pi / 180, 0.027)
    assert p.speed_m_per_s == 0.35
    assert (p.model.d_min_m, p.model.d_max_m) == (0.5, 3.0)
    # view v = i_pan * n_tilt + i_tilt
    va = np.asarray(view_angles(c, p))
    assert (
        va.shape == (30, 2)
        and np.isclose(va[4, 0], c.pan_rad[1])
        and np.isclose(va[4, 1], view.tilt_rad[1])
    )


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Params(theta_move=1.5), r"Params\.theta_move = 1\.5 .*\[0\.0, 1\.0\]"),
        (lambda: Params(p_out=1.0), r"Params\.p_out .*\[0\.0, 1\.0\)"),
        (lambda: Params(speed_m_per_s=0.0), r"Params\.speed_m_per_s .*\(0\.0"),
        (lambda: Params(look_time_s=float("nan")), r"Params\.look_time_s .*finite"),
        (lambda: DetectionProfile(b_max=1.2), r"DetectionProfile\.b_max .*\(0\.0, 1\.0\]"),
        (lambda: DetectionProfile(d_min_m=3.0, d_max_m=2.0), r"d_min_m .*below"),
        (lambda: StaticConfig(voxel_size_m=0.0), r"StaticConfig\.voxel_size_m .*\[0\.005, 1\.0\]"),
        (lambda: StaticConfig(max_actions=0), r"StaticConfig\.max_actions"),
        (lambda: StaticConfig(max_actions=2.5), r"StaticConfig\.max_actions must be an int"),
        (lambda: StaticConfig(placement="best"), r"StaticConfig\.placement"),
        (lambda: ExecOptions(view_layout="csr"), r"ExecOptions\.view_layout"),
        (lambda: ExecOptions(score_precision="fp8"), r"ExecOptions\.score_precision .*'bf16x3'"),
        (lambda: ExecOptions(slots=0), r"ExecOptions\.slots .*\[1, "),
        (lambda: ExecOptions(kernel_lanes=24), r"ExecOptions\.kernel_lanes = 24; allowed a power"),
        (lambda: ExecOptions(refill_rows=-1), r"ExecOptions\.refill_rows"),
        (
            lambda: ExecOptions(frames_per_batch=2.5),
            r"ExecOptions\.frames_per_batch must be an int",
        ),
        (lambda: StaticConfig(target_height_band_m=(1.0, 0.5)), r"target_height_band_m"),
    ],
)
def test_bad_values_name_field_and_range(make, field):
    with pytest.raises(ConfigError, match=field):
        make()


def test_d_max_beyond_ray_range_rejected():
    prof = DetectionProfile(d_max_m=6.0)
    with pytest.raises(
        ConfigError, match=r"Params\.model\.d_max_m = 6\.0 exceeds StaticConfig\.max_range_m"
    ):
        check_compatible(StaticConfig(), Params(model=prof))


def test_params_are_a_pytree_usable_under_jit_and_vmap():
    p = Params()
    leaves = jax.tree.leaves(p)
    # scalars, model and truth profiles, attention, view geometry (the tilts one f32[3] leaf)
    assert len(leaves) == 10 + 2 * 15 + 6 + 2
    f = jax.jit(lambda q: q.theta_move * 2 + q.model.b_max)
    assert np.isclose(f(p), 0.1 + 0.95)
    sweep = jax.tree.map(lambda x: jnp.stack([jnp.asarray(x, jnp.float32)] * 3), p)
    sweep = sweep.replace(theta_move=jnp.array([0.01, 0.05, 0.1]))
    out = jax.vmap(lambda q: q.theta_move + 0.0)(sweep)
    assert np.allclose(out, [0.01, 0.05, 0.1])


def test_records_are_plain_json():
    import json

    json.dumps(params_to_dict(Params()))
    json.dumps(config_to_dict(StaticConfig()))
    assert hash(StaticConfig()) == hash(StaticConfig())
