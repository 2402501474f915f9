"""Attention pipeline: AIM, the learned basis, backprojection, fusion, projection, update."""

import math
from pathlib import Path

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxsearch import belief, reference
from jaxsearch.attention import (
    Attention,
    AttentionConfig,
    aim_saliency,
    backproject,
    fuse,
    fusion,
    search_arrays,
    voxel_saliency,
)
from jaxsearch.attention import aim as aim_mod
from jaxsearch.attention import backprojection as bp
from jaxsearch.attention.basis import (
    BasisSpec,
    basis_path,
    learn_basis,
    load_basis,
    sample_patches,
)
from jaxsearch.config import AttentionParams, ConfigError, StaticConfig
from jaxsearch.frame import Frame, frame_points
from jaxsearch.geometry import camera_axes
from jaxsearch.world import build_world_from_grid


@pytest.fixture
def rng(fresh_seed):
    return np.random.default_rng(fresh_seed)


# ---------------------------------------------------------------- AIM


def test_responses_equal_a_direct_correlation(rng):
    img = rng.uniform(0, 1, (2, 23, 31, 3)).astype(np.float32)
    filters = rng.normal(size=(4, 7, 7, 3)).astype(np.float32)
    got = np.asarray(aim_mod.responses(jnp.asarray(img), jnp.asarray(filters)))
    for b in range(2):
        want = reference.correlate(img[b], filters)
        np.testing.assert_allclose(got[b], want, atol=2e-4)


def test_a_frozen_filter_spectrum_gives_the_same_responses_and_no_fft_per_frame(rng):
    """The filters' FFT computed once (``frozen_spectrum``, also while the caller is traced)
    gives the responses bit for bit, and the traced pipeline then runs only the frame's two
    FFTs (forward and inverse), not a third of the constant filters."""
    img = jnp.asarray(rng.uniform(0, 1, (2, 23, 31, 3)).astype(np.float32))
    filters = jnp.asarray(rng.normal(size=(4, 7, 7, 3)).astype(np.float32))
    spectrum = aim_mod.frozen_spectrum(filters, 23, 31)
    assert spectrum.shape == (4, 23 + 6, (31 + 6) // 2 + 1, 3)
    plain = np.asarray(aim_mod.responses(img, filters))
    frozen = np.asarray(aim_mod.responses(img, filters, spectrum))
    assert plain.tobytes() == frozen.tobytes()
    att = Attention(rng.uniform(0, 1, (12, 12, 3)).astype(np.float32), filters=filters)
    hlo = jax.jit(lambda x: att.maps(x, AttentionParams()).salient).lower(img).as_text()
    assert hlo.count("stablehlo.fft") == 2, hlo.count("stablehlo.fft")
    unfrozen = jax.jit(lambda x: aim_mod.responses(x, filters)).lower(img).as_text()
    assert unfrozen.count("stablehlo.fft") == 3


def test_aim_matches_the_numpy_reference_on_a_real_photo_crop(rng):
    import skimage.data

    photo = skimage.data.chelsea().astype(np.float32) / 255
    r, c = rng.integers(0, 300 - 60), rng.integers(0, 451 - 80)
    img = photo[r : r + 60, c : c + 80]
    filters = load_basis()[0]
    got = np.asarray(aim_saliency(img))
    want = reference.aim(img, filters, aim_mod.DEFAULT_BINS, aim_mod.DEFAULT_BLUR_SIGMA_PX)
    assert got.shape == img.shape[:2] and np.isfinite(got).all()
    # a response on a bin edge may fall either side in float32 vs float64: compare robustly
    close = np.abs(got - want) <= 1e-3 * np.abs(want).max()
    assert close.mean() > 0.98 and np.median(np.abs(got - want)) < 1e-4 * np.abs(want).max()


def _pop_out_rate(arrays) -> float:
    """The share of arrays (image, item centres, singleton) whose AIM maximum is nearest the
    singleton."""
    hits = []
    for img, centres, single in arrays:
        m = np.asarray(aim_saliency(img))
        hits.append(
            search_arrays.nearest_item(centres, *np.unravel_index(m.argmax(), m.shape)) == single
        )
    return float(np.mean(hits))


_POP_OUT_FAMILIES = {
    # family: (make one array from rng, the least share of hits); issue 24 item 7: orientation
    # at least 95% in every family, colour 100% (1000 of 1000 in a one-off run, seed 99)
    "colour": (lambda rng: search_arrays.search_array(rng, "colour"), 1.0),
    "orientation": (lambda rng: search_arrays.search_array(rng, "orientation"), 0.95),
    "colour near the complement": (
        lambda rng: search_arrays.search_array(rng, "colour", near_complementary=True),
        0.95,
    ),
    "dense cardinal": (lambda rng: search_arrays.dense_orientation_array(rng, False), 0.95),
    "dense diagonal": (lambda rng: search_arrays.dense_orientation_array(rng, True), 0.95),
}


@pytest.mark.parametrize("family", list(_POP_OUT_FAMILIES))
def test_singletons_pop_out_with_the_shipped_basis(family, rng):
    """AIM's maximum lands on the singleton of fresh search arrays: every colour singleton, and
    at least 95% of the orientation singletons, dense grids of bars included (60 arrays)."""
    make, least = _POP_OUT_FAMILIES[family]
    assert _pop_out_rate([make(rng) for _ in range(60)]) >= least


def test_aim_runs_on_real_photographs_batched_and_single():
    import skimage.data

    photos = [skimage.data.astronaut(), skimage.data.coffee(), skimage.data.rocket()]
    crops = np.stack([p[:240, :320, :3] for p in photos]).astype(np.float32) / 255
    batch = np.asarray(aim_saliency(crops))
    assert batch.shape == (3, 240, 320) and np.isfinite(batch).all()
    assert all(m.std() > 0 for m in batch)
    single = np.asarray(aim_saliency(crops[1]))  # FFT sizes differ: float32 round-off only
    assert (np.abs(single - batch[1]) <= 1e-3 * batch[1].max()).mean() > 0.999


def test_aim_saliency_under_jit_equals_the_eager_call(rng):
    """Traced images or traced filters take the same path (the spectrum then is part of the
    program); a concrete image inside a caller's trace is still range-checked on the host."""
    img = jnp.asarray(rng.uniform(0, 1, (30, 40, 3)).astype(np.float32))
    filters = jnp.asarray(load_basis()[0])
    eager = np.asarray(aim_saliency(img))
    assert np.array_equal(np.asarray(jax.jit(aim_saliency)(img)), eager)
    assert np.array_equal(np.asarray(jax.jit(lambda f: aim_saliency(img, f))(filters)), eager)
    bright = img + 2.0  # concrete, out of range
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        jax.jit(lambda f: aim_saliency(bright, f))(filters)


def test_aim_compiles_once_for_new_images(rng):
    aim_mod.aim_batch.clear_cache()
    for _ in range(3):
        aim_saliency(rng.uniform(0, 1, (2, 40, 48, 3)).astype(np.float32))
    assert aim_mod.aim_batch._cache_size() == 1


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((30, 40)), "shape"),
        (np.zeros((30, 40, 4)), "shape"),
        (np.full((30, 40, 3), 2.0), r"\[0, 1\]"),
        (np.full((30, 40, 3), np.nan), "finite"),
        (np.zeros((3, 40, 3)), "at least"),  # the 9 x 9 filters need 5 rows
    ],
)
def test_aim_rejects_bad_images(bad, match):
    with pytest.raises(ValueError, match=match):
        aim_saliency(bad)
    with pytest.raises(ValueError, match="bins"):
        aim_saliency(np.zeros((30, 40, 3)), bins=1)


def test_a_small_basis_learned_afresh_unmixes_its_patches():
    """learn_basis on a small spec (9 x 9 patches, two photos): K components explain the variance
    asked for, the responses to the patches are unit-variance and uncorrelated (FastICA's
    whitening), each filter's largest weight is positive, and the metadata says what was done."""
    spec = BasisSpec(patch_px=9, photos=("astronaut", "coffee"), patches_per_photo=600, seed=3)
    filters, meta = learn_basis(spec)
    k = meta["num_filters"]
    assert filters.shape == (k, 9, 9, 3) and meta["shape"] == [k, 9, 9, 3]
    assert meta["num_patches"] == 1200 and meta["photos"] == ["astronaut", "coffee"]
    x = sample_patches(spec)
    centered = x - x.mean(axis=0)
    eig = np.linalg.eigvalsh(centered.T @ centered / len(x))[::-1]
    share = np.cumsum(eig) / eig.sum()
    assert share[k - 1] >= 0.95 > share[k - 2] and meta["variance_explained"] == share[k - 1]
    flat = filters.reshape(k, -1).astype(np.float64)
    responses = centered @ flat.T
    np.testing.assert_allclose(np.cov(responses.T, bias=True), np.eye(k), atol=0.02)
    peak = np.take_along_axis(flat, np.abs(flat).argmax(axis=1)[:, None], axis=1)
    assert np.all(peak > 0)


def test_learn_basis_writes_a_bank_that_loads_and_refuses_a_bad_spec(tmp_path):
    """experiments/learn_basis.py on a tiny spec writes NAME.npy and NAME.json that load_basis
    reads; a spec out of range is a one-line error naming the field, without a traceback."""
    import subprocess
    import sys

    script = Path(__file__).resolve().parent.parent / "experiments" / "learn_basis.py"
    args = ["--out", str(tmp_path), "--patch", "5", "--patches-per-photo", "200", "--name", "t"]
    done = subprocess.run([sys.executable, script, *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    filters, meta = load_basis(tmp_path / "t.npy")
    assert filters.shape == (meta["num_filters"], 5, 5, 3) and meta["num_patches"] == 800
    bad = subprocess.run([sys.executable, script, "--out", str(tmp_path), "--patch", "99"],
                         capture_output=True, text=True)  # fmt: skip
    assert bad.returncode == 2 and "patch_px" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow  # FastICA on 20 000 patches: about 10 s at 9 x 9 x 3, 50 s at 21 x 21 x 3
@pytest.mark.parametrize("name", ["9px", "21px"])
def test_shipped_basis_is_what_its_metadata_says_and_relearning_reproduces_it(name):
    filters, meta = load_basis(basis_path(name))
    assert list(filters.shape) == meta["shape"] and meta["variance_explained"] >= 0.95
    spec = BasisSpec(
        patch_px=meta["patch_px"],
        variance_kept=meta["variance_kept"],
        photos=tuple(meta["photos"]),
        downsample=meta["downsample"],
        patches_per_photo=meta["patches_per_photo"],
        seed=meta["seed"],
        max_iter=meta["max_iter"],
        tol=meta["tol"],
    )
    again, meta2 = learn_basis(spec)
    assert again.shape == filters.shape and meta2["num_filters"] == meta["num_filters"]
    a = filters.reshape(len(filters), -1)
    b = again.reshape(len(again), -1)
    corr = np.abs(
        (a / np.linalg.norm(a, axis=1, keepdims=True))
        @ (b / np.linalg.norm(b, axis=1, keepdims=True)).T
    )
    assert np.all(corr.max(axis=1) > 0.99)  # every shipped filter is found again


def test_the_attention_config_picks_a_shipped_basis():
    """AttentionConfig.basis selects the bank the pipeline correlates with: the default 9 x 9 px
    bank, or the 21 x 21 px one before it (ablations); an unknown name is a one-line error."""
    template = np.full((8, 8, 3), 0.5, np.float32)
    assert Attention(template).filters.shape == load_basis()[0].shape
    old = Attention(template, AttentionConfig(basis="21px")).filters
    assert old.shape == (32, 21, 21, 3)
    assert np.array_equal(np.asarray(old), load_basis(basis_path("21px"))[0])
    with pytest.raises(ConfigError, match="AttentionConfig.basis"):
        AttentionConfig(basis="7px")
    with pytest.raises(ValueError, match="basis"):
        basis_path("7px")


# ---------------------------------------------------------------- backprojection


def test_backprojection_agrees_with_opencv_on_the_same_histogram(rng):
    img = rng.uniform(0.02, 1, (50, 70, 3)).astype(np.float32)
    template = rng.uniform(0.02, 1, (20, 24, 3)).astype(np.float32)
    hist = np.asarray(bp.target_histogram(jnp.asarray(template), 16), np.float32)
    chroma = np.asarray(bp.chromaticity(jnp.asarray(img))[0], np.float32)
    ours = np.asarray(bp.backproject_histogram(jnp.asarray(img), jnp.asarray(hist)))
    cv = cv2.calcBackProject(
        [np.ascontiguousarray(chroma)],
        [0, 1, 2],
        cv2.Mat(hist, wrap_channels=False),
        [0, 1, 0, 1, 0, 1],
        1,
    )
    np.testing.assert_allclose(ours, cv, atol=1e-6)
    # the float64 reference, except on pixels whose chromaticity lies within 1e-4 of a bin's
    # edge, where float32 may bin it in the neighbour (seed 165866972: 1 pixel of 3500)
    x = img.astype(np.float64)
    scaled = x / x.sum(axis=-1, keepdims=True) * hist.shape[0]
    edge = (np.abs(scaled - np.round(scaled)) < 1e-4).any(axis=-1)
    assert edge.mean() < 0.01
    want = reference.backproject(x, hist.astype(np.float64), bp.DARK)
    np.testing.assert_allclose(ours[~edge], want[~edge], atol=1e-6)


def test_em_separates_a_template_foreground_from_its_background(rng):
    h, w = 40, 52
    fg_col, bg_col = rng.uniform(0.1, 0.9, 3), rng.uniform(0.1, 0.9, 3)
    while np.linalg.norm(fg_col - bg_col) < 0.3:
        bg_col = rng.uniform(0.1, 0.9, 3)
    yy, xx = np.mgrid[:h, :w]
    truth = ((yy - h / 2) / (h * 0.3)) ** 2 + ((xx - w / 2) / (w * 0.3)) ** 2 < 1
    tmpl = np.where(truth[..., None], fg_col, bg_col) + rng.normal(0, 0.03, (h, w, 3))
    resp = np.asarray(bp.em_foreground(jnp.asarray(np.clip(tmpl, 0, 1), jnp.float32)))
    assert resp.min() >= 0 and resp.max() <= 1
    assert ((resp > 0.5) == truth).mean() > 0.97


def test_a_template_from_a_real_photo_backprojects_higher_on_the_object():
    import skimage.data

    img = skimage.data.astronaut().astype(np.float32) / 255
    template = img[380:512, 0:150]  # the orange suit's arm with the black helmet beside it
    hb = np.asarray(backproject(img, template))
    assert hb.shape == img.shape[:2] and hb.min() >= 0 and hb.max() <= 1
    suit = np.concatenate([hb[300:380, 40:120].ravel(), hb[260:360, 200:260].ravel()])
    background = np.concatenate(
        [hb[0:200, 100:400].ravel(), hb[60:220, 180:300].ravel(), hb[0:300, 0:60].ravel()]
    )
    assert suit.mean() > 5 * background.mean()
    ratio = np.asarray(backproject(img, template, ratio=True))
    assert ratio.min() >= 0 and ratio.max() <= 1 and np.isfinite(ratio).all()


def test_backprojection_is_blind_to_illumination_intensity(rng):
    img = rng.uniform(0.1, 1, (30, 40, 3)).astype(np.float32)
    template = rng.uniform(0.1, 1, (16, 16, 3)).astype(np.float32)
    scale = rng.uniform(0.4, 0.9)
    a = np.asarray(backproject(img, template))
    b = np.asarray(backproject(img * scale, template))
    assert (np.abs(a - b) < 1e-6).mean() > 0.99  # bin edges may move a pixel in float32


def test_backproject_rejects_bad_input():
    with pytest.raises(ValueError, match="template"):
        backproject(np.zeros((10, 10, 3)), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="image"):
        backproject(np.full((10, 10, 3), -1.0), np.zeros((5, 5, 3)))
    with pytest.raises(ValueError, match="bins"):
        backproject(np.zeros((10, 10, 3)), np.zeros((5, 5, 3)), bins=100)


# ---------------------------------------------------------------- fusion


def test_fusion_matches_the_reference_and_masks_the_top_fifth(rng):
    aim = rng.gamma(2.0, 3.0, (2, 30, 40)).astype(np.float32)
    hb = rng.uniform(0, 1, (2, 30, 40)).astype(np.float32)
    params = AttentionParams()
    consp, mask, salient = (np.asarray(x) for x in fuse(jnp.asarray(aim), jnp.asarray(hb), params))
    for i in range(2):
        c, m, s = reference.fuse(aim[i], hb[i], 0.8, 0.4, 0.6)
        np.testing.assert_allclose(consp[i], c, atol=1e-5)
        np.testing.assert_array_equal(mask[i], m)
        np.testing.assert_allclose(salient[i], s, atol=1e-5)
        assert mask[i].mean() == pytest.approx(0.2, abs=0.01)
    assert consp.min() >= 0 and consp.max() <= 1 + 1e-6


def test_fusion_is_differentiable_in_weights_and_quantile(rng):
    aim = jnp.asarray(rng.gamma(2.0, 3.0, (30, 40)), jnp.float32)
    hb = jnp.asarray(rng.uniform(0, 1, (30, 40)), jnp.float32)

    def total(q, wa, wh):
        prm = AttentionParams(mask_quantile=q, aim_weight=wa, hb_weight=wh, mask_sharpness=20.0)
        return jnp.sum(fuse(aim, hb, prm)[2])

    grads = jax.grad(total, argnums=(0, 1, 2))(0.8, 0.4, 0.6)
    assert all(np.isfinite(g) and g != 0 for g in grads)
    assert grads[0] < 0  # a higher quantile masks more away


def test_attention_params_are_validated():
    with pytest.raises(ConfigError, match="mask_quantile"):
        AttentionParams(mask_quantile=1.0)
    with pytest.raises(ConfigError, match="kappa"):
        AttentionParams(kappa=-1.0)


# ---------------------------------------------------------------- the saliency update


@given(
    st.lists(st.floats(0.0, 1.0), min_size=4, max_size=40),
    st.floats(0.0, 0.9),
    st.floats(0.0, 100.0),
    st.integers(0, 2**31 - 1),
)
def test_saliency_update_keeps_a_distribution_and_raises_salient_voxels(raw, p_out, kappa, seed):
    rng = np.random.default_rng(seed)
    p = np.asarray(raw, np.float64) + 1e-3
    p = p / p.sum() * (1 - p_out)
    s = rng.uniform(0, 1, len(p)) * (rng.uniform(size=len(p)) < 0.5)
    new, new_out = belief.saliency_update(
        jnp.asarray(p, jnp.float32), jnp.float32(p_out), jnp.asarray(s, jnp.float32), kappa
    )
    new = np.asarray(new, np.float64)
    assert new.min() >= 0 and float(new_out) >= 0
    assert new.sum() + float(new_out) == pytest.approx(1.0, abs=1e-5)
    ref, ref_out = reference.saliency_update(p, p_out, s, kappa)
    np.testing.assert_allclose(new, ref, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(float(new_out), ref_out, rtol=1e-4, atol=1e-7)
    ratio = new / p  # voxels of equal saliency scale alike; more salient ones more
    order = np.argsort(s)
    assert np.all(np.diff(ratio[order]) >= -1e-4 * ratio.max())


@given(
    st.lists(st.floats(0.0, 1.0), min_size=4, max_size=40),
    st.floats(0.0, 0.9),
    st.floats(0.0, 100.0),
    st.integers(0, 2**31 - 1),
)
def test_bounded_saliency_update_equals_the_reference_and_applies_only_new_evidence(
    raw, p_out, kappa, seed
):
    """``saliency_update_bounded`` against the NumPy reference on fresh evidence, and its
    invariants: a distribution with p_out, what a frame applies is only what it adds (the same
    saliency again changes nothing, two frames give what one frame of their maximum gives), and
    from no evidence it is the one-frame update ``saliency_update``."""
    rng = np.random.default_rng(seed)
    p = np.asarray(raw, np.float64) + 1e-3
    p = p / p.sum() * (1 - p_out)
    s1, s2 = (rng.uniform(0, 1, len(p)) * (rng.uniform(size=len(p)) < 0.5) for _ in range(2))
    seen = rng.uniform(0, 1, len(p)) * (rng.uniform(size=len(p)) < 0.5)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    new, new_out, new_seen = belief.saliency_update_bounded(
        f32(p), f32(p_out), f32(s1), f32(seen), kappa
    )
    assert np.asarray(new).min() >= 0 and float(new_out) >= 0
    assert float(np.asarray(new, np.float64).sum()) + float(new_out) == pytest.approx(1, abs=1e-5)
    ref, ref_out, ref_seen = reference.saliency_update_bounded(p, p_out, s1, seen, kappa)
    np.testing.assert_allclose(np.asarray(new), ref, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(float(new_out), ref_out, rtol=1e-4, atol=1e-7)
    np.testing.assert_array_equal(np.asarray(new_seen), f32(ref_seen))
    again = belief.saliency_update_bounded(new, new_out, f32(s1), new_seen, kappa)
    np.testing.assert_allclose(np.asarray(again[0]), np.asarray(new), rtol=1e-5, atol=1e-9)
    zero = f32(np.zeros(len(p)))
    a = belief.saliency_update_bounded(f32(p), f32(p_out), f32(s1), zero, kappa)
    b = belief.saliency_update_bounded(a[0], a[1], f32(s2), a[2], kappa)
    both = belief.saliency_update_bounded(f32(p), f32(p_out), f32(np.maximum(s1, s2)), zero, kappa)
    np.testing.assert_allclose(np.asarray(b[0]), np.asarray(both[0]), rtol=1e-4, atol=1e-8)
    once = belief.saliency_update(f32(p), f32(p_out), f32(s1), kappa)
    np.testing.assert_allclose(np.asarray(a[0]), np.asarray(once[0]), rtol=1e-5, atol=1e-9)


def test_looking_again_at_a_distractor_leaves_its_mass_bounded():
    """Thirty frames that see the same salient spot: the unbounded rule multiplies its mass by
    1 + kappa on every frame (until it holds nearly all of it), the bounded one raises it once."""
    num, kappa = 1000, 20.0
    p, p_out = belief.uniform_prior(num, 0.05)
    s = jnp.zeros(num).at[:5].set(1.0)  # five voxels of one distractor
    prod, prod_out = p, p_out
    bounded, bounded_out, seen = p, p_out, jnp.zeros(num)
    for _ in range(30):
        prod, prod_out = belief.saliency_update(prod, prod_out, s, kappa)
        bounded, bounded_out, seen = belief.saliency_update_bounded(
            bounded, bounded_out, s, seen, kappa
        )
    each = 0.95 / num
    once = 5 * (1 + kappa) * each / (0.05 + each * (995 + 5 * (1 + kappa)))
    assert float(bounded[:5].sum()) == pytest.approx(once, rel=1e-5)  # 0.091: raised once
    assert float(prod[:5].sum()) > 0.99 * (1 - float(prod_out))  # compounded: nearly all


# ---------------------------------------------------------------- projection


@pytest.fixture(scope="module")
def open_floor():
    """An empty 6 x 3 x 1 m box at 100 mm voxels: admissible voxels up to 0.3 m over the floor."""
    config = StaticConfig(voxel_size_m=0.1)
    occ = np.zeros((60, 30, 10), bool)
    return build_world_from_grid(occ, np.zeros(3), 0.1, config, "open_floor"), config


def _frame(depth: np.ndarray, cam, yaw, pan, tilt) -> Frame:
    h, w = depth.shape
    f = (w / 2) / math.tan(math.radians(33))
    axes = np.asarray(camera_axes(jnp.float32(yaw), jnp.float32(pan), jnp.float32(tilt)))
    rgb = np.full((h, w, 3), 0.5, np.float32)
    return Frame.from_arrays(rgb, depth, [f, f, w / 2, h / 2], cam, axes)


def test_a_far_salient_blob_raises_exactly_its_voxels_and_near_ones_are_ignored(open_floor, rng):
    world, config = open_floor
    h, w = 60, 80
    cam = np.array([0.5, 1.5, 0.72])
    tilt = -math.atan2(0.72 - 0.15, 4.0)  # the optical axis meets z = 0.15 m 4 m ahead
    depth = np.full((h, w), np.nan, np.float32)
    far = (slice(26, 34), slice(36, 44))  # around the image centre: ~4.04 m away
    near = (slice(h - 6, h), slice(0, 10))  # bottom left corner at 1.5 m (inside 3 m)
    z_far = 4.0 / math.cos(tilt) * rng.uniform(0.98, 1.02)
    depth[far] = z_far
    depth[near] = 1.5
    frame = _frame(depth, cam, 0.0, 0.0, tilt)
    salient = np.zeros((h, w), np.float32)
    salient[far] = rng.uniform(0.5, 1.0, (8, 8))
    salient[near] = 1.0
    got = np.asarray(voxel_saliency(frame, jnp.asarray(salient), world, 3.0, 5.0))
    want = reference.voxel_saliency(
        (h, w),
        depth,
        np.asarray(frame.intrinsics),
        cam,
        np.asarray(frame.cam_axes),
        salient,
        world.shape,
        np.zeros(3),
        0.1,
        np.asarray(world.admissible_index),
        3.0,
        5.0,
    )
    np.testing.assert_allclose(got, want, atol=1e-6)
    raised = np.nonzero(got)[0]
    assert raised.size >= 4
    # exactly the voxels holding the blob's 3D points
    pts = np.asarray(frame_points(frame))[far].reshape(-1, 3)
    centres = np.asarray(world.admissible_centers)[raised]
    assert np.all(np.abs(centres[:, None, :] - pts[None]).max(-1).min(1) <= 0.05 + 1e-5)
    dist = np.linalg.norm(centres - cam, axis=1)
    assert dist.min() > 3.0  # nothing inside the recognizer's range
    # the update: far blob voxels up, everything else only renormalized
    p, p_out = belief.uniform_prior(world.num_admissible, 0.05)
    new, _ = belief.saliency_update(p, p_out, jnp.asarray(got), 20.0)
    ratio = np.asarray(new) / np.asarray(p)
    others = np.setdiff1d(np.arange(world.num_admissible), raised)
    assert np.ptp(ratio[others]) < 1e-5 and ratio[raised].min() > ratio[others].max()


def test_frame_from_camera_arrays_equals_the_float_frame(rng):
    rgb8 = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    depth_mm = rng.integers(0, 6000, (12, 16)).astype(np.uint16)
    axes = np.asarray(camera_axes(jnp.float32(0.3), jnp.float32(0.0), jnp.float32(0.0)))
    fr = Frame.from_arrays(rgb8, depth_mm, [20, 20, 8, 6], [1, 2, 0.7], axes, depth_scale_m=1e-3)
    np.testing.assert_allclose(np.asarray(fr.rgb), rgb8 / 255, atol=1e-6)
    d = np.asarray(fr.depth)
    assert np.all(np.isnan(d[depth_mm == 0]))
    np.testing.assert_allclose(d[depth_mm > 0], depth_mm[depth_mm > 0] / 1000, rtol=1e-6)
    for kwargs, match in [
        ({"rgb": rgb8[..., :2]}, "rgb"),
        ({"depth": depth_mm[:5]}, "depth"),
        ({"intrinsics": [0, 1, 2, 3]}, "intrinsics"),
        ({"cam_axes": np.ones((3, 3))}, "cam_axes"),
        ({"cam_pos": [0, 0]}, "cam_pos"),
    ]:
        args = {
            "rgb": rgb8,
            "depth": depth_mm,
            "intrinsics": [20, 20, 8, 6],
            "cam_pos": [1, 2, 0.7],
            "cam_axes": axes,
            **kwargs,
        }
        with pytest.raises(ValueError, match=match):
            Frame.from_arrays(**args)


def test_the_pipeline_runs_jitted_and_vmapped_on_frames(open_floor, rng):
    world, _ = open_floor
    template = np.full((20, 20, 3), 0.7, np.float32)
    template[5:15, 5:15] = (0.9, 0.1, 0.1)
    att = Attention(template)
    depth = np.full((48, 64), 4.2, np.float32)
    frames = [_frame(depth, np.array([0.5, 1.5, 0.72]), 0.0, 0.0, -0.15) for _ in range(3)]
    rgbs = rng.uniform(0, 1, (3, 48, 64, 3)).astype(np.float32)
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *frames)
    stacked = Frame(
        jnp.asarray(rgbs), stacked.depth, stacked.intrinsics, stacked.cam_pos, stacked.cam_axes
    )
    fn = jax.jit(jax.vmap(lambda f: att.frame_saliency(f, world, AttentionParams(), 3.0, 5.0)))
    out = np.asarray(fn(stacked))
    assert out.shape == (3, world.num_admissible) and np.isfinite(out).all()
    assert out.min() >= 0 and out.max() <= 1
    single = np.asarray(
        att.frame_saliency(
            jax.tree.map(lambda x: x[1], stacked), world, AttentionParams(), 3.0, 5.0
        )
    )
    np.testing.assert_allclose(out[1], single, atol=1e-3)


# jitted once here: called eagerly, the bisection's loop compiled anew on every call.  Each
# length compiles anew too, so the lengths come from a fixed set (singleton, tiny, odd, a power
# of two, long) and the values vary (15 free lengths, eagerly, took 59 s on the 2-core VM)
ORDER_STATISTIC_WAYS = (  # the public one, and both of its platforms' ways
    jax.jit(fusion.order_statistic),
    jax.jit(lambda v, k: fusion._order_statistics_by_bisection(v, k[..., None])[..., 0]),
    jax.jit(lambda v, k: fusion._order_statistics_by_sort(v, k[..., None])[..., 0]),
)
QUANTILE = jax.jit(fusion.quantile)


@settings(max_examples=25)
@given(
    st.sampled_from([1, 2, 5, 64, 300]),
    st.floats(0.0, 0.999),
    st.integers(0, 2**31 - 1),
    st.sampled_from(["normal", "ties", "signs"]),
)
def test_order_statistics_and_quantile_match_numpy(n, q, seed, kind):
    rng = np.random.default_rng(seed)
    if kind == "normal":
        x = rng.normal(size=(3, n))
    elif kind == "ties":
        x = rng.integers(0, 4, (3, n)) / 4.0
    else:
        x = rng.choice([-0.0, 0.0, -2.5, 1e-30, -1e30, 3.0], (3, n))
    x = x.astype(np.float32)
    k = rng.integers(0, n, 3)
    want_k = np.sort(x, axis=-1)[np.arange(3), k]
    for method in ORDER_STATISTIC_WAYS:
        got = np.asarray(method(jnp.asarray(x), jnp.asarray(k, jnp.int32)))
        np.testing.assert_array_equal(got, want_k)
    thr, low = (np.asarray(v) for v in QUANTILE(jnp.asarray(x), jnp.float32(q)))
    pos = np.float32(q) * np.float32(n - 1)  # where jnp.quantile interpolates, in float32
    s = np.sort(x, axis=-1).astype(np.float64)
    w = float(pos - np.floor(pos))
    want = s[:, int(np.floor(pos))] * (1 - w) + s[:, int(np.ceil(pos))] * w
    scale = np.maximum(np.abs(x).max(axis=-1), 1e-30)
    assert np.all(np.abs(thr - want) <= 1e-6 * scale)
    for i in range(3):  # above the quantile = above the lower order statistic
        np.testing.assert_array_equal(x[i] > low[i], x[i].astype(np.float64) > want[i])
    qs = jnp.asarray(rng.uniform(0, 1, 3), jnp.float32)  # one q per row = each row alone
    rows = QUANTILE(jnp.asarray(x), qs)
    for i in range(3):
        alone = QUANTILE(jnp.asarray(x[i]), qs[i])
        for got, one in zip(rows, alone, strict=True):
            np.testing.assert_array_equal(np.asarray(got)[i], np.asarray(one))


# each (pixels, channels, bins) shape compiles anew (15 free shapes took 45 s on the 2-core VM),
# so the shapes come from a fixed set and the indices vary
@settings(max_examples=20)
@given(
    st.sampled_from([(1, 1, 2), (7, 3, 9), (255, 2, 33), (600, 6, 70), (600, 1, 2)]),
    st.integers(0, 2**31 - 1),
    st.booleans(),
)
def test_every_histogram_way_gives_numpys_bin_counts(shape, seed, crowded):
    """Fresh indices, or (crowded) most of them in one or two bins, so that the packed way's
    8-bit counters reach a full run (600 pixels in two bins: over 255 in one)."""
    n, k, bins = shape
    rng = np.random.default_rng(seed)
    hi = 2 if crowded else bins
    idx = rng.integers(0, min(hi, bins), (n, k)).astype(np.int32)
    want = np.stack([np.bincount(idx[:, j], minlength=bins) for j in range(k)])
    for way in aim_mod.HISTOGRAMS:
        got = np.asarray(aim_mod.bin_counts(jnp.asarray(idx), bins, way))
        np.testing.assert_array_equal(got, want, err_msg=way)


def test_histogram_ways_count_a_whole_frame_in_one_bin(rng):
    """160 x 120 responses all in one bin (80 full packed runs) and a frame split in two."""
    n, bins = 19200, 64
    for idx in (
        np.full((n, 3), rng.integers(0, bins), np.int32),
        np.where(rng.uniform(size=(n, 3)) < 0.5, 0, bins - 1).astype(np.int32),
    ):
        want = np.stack([np.bincount(idx[:, j], minlength=bins) for j in range(3)])
        for way in aim_mod.HISTOGRAMS:
            got = np.asarray(aim_mod.bin_counts(jnp.asarray(idx), bins, way))
            np.testing.assert_array_equal(got, want, err_msg=way)


def test_aim_is_the_same_with_every_histogram_way(rng):
    img = rng.uniform(0, 1, (2, 30, 40, 3)).astype(np.float32)
    filters = jnp.asarray(load_basis()[0])
    maps = [
        np.asarray(aim_mod.aim_batch(jnp.asarray(img), filters, 64, 3.0, way))
        for way in aim_mod.HISTOGRAMS
    ]
    for m in maps[1:]:
        np.testing.assert_allclose(m, maps[0], rtol=1e-6)
    with pytest.raises(ValueError, match="aim_histogram"):
        AttentionConfig(aim_histogram="sort")
    with pytest.raises(ValueError, match="histogram"):
        aim_mod.bin_counts(jnp.zeros((4, 2), jnp.int32), 8, "sort")


def test_order_statistic_gradient_goes_to_the_element_selected(rng):
    x = jnp.asarray(rng.permutation(50).astype(np.float32))
    k = jnp.int32(37)
    for method in (fusion._order_statistics_by_bisection, fusion._order_statistics_by_sort):
        g = np.asarray(jax.grad(lambda v, m=method: m(v, k[None])[0])(x))
        want = np.zeros(50)
        want[int(np.argsort(np.asarray(x))[37])] = 1.0
        np.testing.assert_array_equal(g, want)


@pytest.mark.parametrize("gray", [0.0, 0.37, 1.0])
def test_a_featureless_frame_has_no_salient_pixels(gray):
    """A constant frame's responses differ only by rounding: AIM is flat (JAX and the NumPy
    reference), and no pixel is salient; one bright square in it is."""
    filters = load_basis()[0]
    frame = np.full((40, 48, 3), gray, np.float32)
    aim = np.asarray(aim_saliency(frame, filters))
    assert np.ptp(aim) == 0.0
    assert np.ptp(reference.aim(frame.astype(np.float64), filters, 64, 3.0)) == 0.0
    att = Attention(np.full((8, 8, 3), [0.8, 0.1, 0.1], np.float32))
    maps = att.maps(jnp.asarray(frame)[None], AttentionParams())
    assert not np.asarray(maps.salient).any() and not np.asarray(maps.mask).any()
    square = frame.copy()
    square[16:24, 20:28] = 1.0 - gray if gray != 0.37 else 0.9
    salient = np.asarray(att.maps(jnp.asarray(square)[None], AttentionParams()).salient[0])
    ys, xs = np.nonzero(salient > 0)
    assert len(ys) and 8 <= ys.mean() <= 32 and 12 <= xs.mean() <= 36  # around the square


def _bar_angle(img: np.ndarray, cy: int, cx: int) -> float:
    """Orientation (deg in [0, 180)) of the bar through (cy, cx): the second moments of its
    pixels (the 8-connected pixels off the background reached from the centre)."""
    off = np.abs(img[..., 0] - img[0, 0, 0]) > 1e-3
    seen, todo = {(cy, cx)}, [(cy, cx)]
    while todo:
        y, x = todo.pop()
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                q = (y + dy, x + dx)
                if q not in seen and off[q]:
                    seen.add(q)
                    todo.append(q)
    ys, xs = np.asarray(sorted(seen)).T
    _, v = np.linalg.eigh(np.cov(np.stack([xs, ys]).astype(float)))
    return float(np.degrees(np.arctan2(v[1, 1], v[0, 1])) % 180)


@pytest.mark.parametrize("diagonal", [False, True])
def test_dense_orientation_arrays_have_one_bar_turned_by_90_degrees(diagonal, rng):
    """Each bar's orientation (second moments of its pixels) is the others' for every bar but
    the singleton, which is turned by 90 degrees; bars are 0/90 or 45/135 degrees
    (search_arrays.dense_orientation_array)."""

    def gap(a, b):
        return np.abs((np.asarray(a) - b + 90) % 180 - 90)

    for _ in range(5):
        img, centres, single = search_arrays.dense_orientation_array(rng, diagonal)
        assert img.min() >= 0 and img.max() <= 1
        angles = np.asarray([_bar_angle(img, int(cy), int(cx)) for cy, cx in centres])
        base = np.delete(angles, single)
        # a rasterized bar of 7 x 4 px turned 45 degrees measures up to about 17 degrees off
        # (seen: 16.8); the bars' orientations differ by 90, so 30 cannot confuse them
        tol = 30.0
        axes = (45.0, 135.0) if diagonal else (0.0, 90.0)
        same = int(np.median(gap(base, axes[1])) < 45)  # the axis of the many
        assert gap(base, axes[same]).max() < tol
        assert gap(angles[single], axes[1 - same]) < tol
