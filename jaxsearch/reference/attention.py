"""The attention pipeline in plain NumPy, float64, written directly: AIM (the ICA filters'
correlation, histogram self-information, blur), the chromaticity backprojection, the fusion with
the percentile mask, the projection of salient pixels to voxels, the saliency update."""

from __future__ import annotations

import numpy as np

__all__ = [
    "aim",
    "backproject",
    "blur",
    "chroma_bins",
    "correlate",
    "fuse",
    "saliency_update",
    "saliency_update_bounded",
    "pixel_voxels",
    "voxel_saliency",
]


def correlate(image: np.ndarray, filters: np.ndarray) -> np.ndarray:
    """Responses f64[H, W, K] of an image f[H, W, 3] to filters f[K, P, P, 3], the image
    reflect-padded by P // 2: a direct sum over the window at every pixel."""
    k, p = filters.shape[:2]
    pad = p // 2
    padded = np.pad(
        image.astype(np.float64), ((pad, p - 1 - pad), (pad, p - 1 - pad), (0, 0)), "reflect"
    )
    windows = np.lib.stride_tricks.sliding_window_view(padded, (p, p, 3))[:, :, 0]
    return np.einsum("hwijc,kijc->hwk", windows, filters.astype(np.float64))


def flat(lo: float, hi: float) -> bool:
    """Values spanning [lo, hi] count as constant: spread <= 1e-4 (|lo| + |hi|) + 1e-6."""
    return hi - lo <= 1e-4 * (abs(lo) + abs(hi)) + 1e-6


def aim(image: np.ndarray, filters: np.ndarray, bins: int, blur_sigma_px: float) -> np.ndarray:
    """AIM's self-information f64[H, W] (nats), blurred: np.histogram density per filter."""
    resp = correlate(image, filters)
    h, w, k = resp.shape
    info = np.zeros((h, w))
    for f in range(k):
        v = resp[..., f]
        if flat(v.min(), v.max()):  # one bin: no information
            continue
        counts, edges = np.histogram(v, bins=bins, range=(v.min(), v.max()))
        idx = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, bins - 1)
        info -= np.log(counts[idx] / v.size)
    return blur(info, blur_sigma_px)


def blur(m: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur (reflect padding, radius ceil(3 sigma)) of a 2D map."""
    r = max(1, int(np.ceil(3 * sigma)))
    g = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    g /= g.sum()
    padded = np.pad(m, r, "reflect")
    rows = np.apply_along_axis(lambda x: np.convolve(x, g, "valid"), 1, padded)
    return np.apply_along_axis(lambda x: np.convolve(x, g, "valid"), 0, rows)


def chroma_bins(image: np.ndarray, bins: int, dark: float) -> tuple[np.ndarray, np.ndarray]:
    """(i64[H, W, 3] per-channel bins of the normalized rgb, bool[H, W] valid (not dark))."""
    s = image.sum(axis=-1)
    valid = s >= dark
    chroma = image / np.where(valid, s, 1.0)[..., None]
    return np.clip(np.floor(chroma * bins).astype(np.int64), 0, bins - 1), valid


def backproject(image: np.ndarray, hist: np.ndarray, dark: float) -> np.ndarray:
    """Eq. (5) by indexing: hist[r, g, b] of each pixel's chromaticity bins, 0 on dark pixels."""
    idx, valid = chroma_bins(image, hist.shape[0], dark)
    return np.where(valid, hist[idx[..., 0], idx[..., 1], idx[..., 2]], 0.0)


def fuse(aim_map: np.ndarray, hb: np.ndarray, quantile: float, w_aim: float, w_hb: float):
    """(conspicuity, hard mask, salient) of one frame, written out."""
    lo, hi = aim_map.min(), aim_map.max()
    a = np.zeros_like(aim_map) if flat(lo, hi) else (aim_map - lo) / max(hi - lo, 1e-12)
    mask = (a > np.quantile(a, quantile)).astype(float)
    consp = w_aim * a + w_hb * hb * mask
    return consp, mask, consp * mask


BOUNDARY_VOXELS = 1e-4
"""A candidate point within this fraction of a voxel of a voxel face is "on a boundary": float32
(the JAX projection) and float64 (here) may put it in different voxels."""


def _admissible_at(frac, lookup, shape):
    ijk = np.floor(frac).astype(int)
    if np.any(ijk < 0) or np.any(ijk >= shape):
        return None
    return lookup.get(int(np.ravel_multi_index(tuple(ijk), shape)))


def _ambiguous(frac, lookup, shape) -> bool:
    """Whether moving ``frac`` (voxel units) by BOUNDARY_VOXELS across a nearby face changes
    the admissible voxel it falls in."""
    near = np.flatnonzero(np.abs(frac - np.round(frac)) < BOUNDARY_VOXELS)
    if near.size == 0:
        return False
    seen = set()
    for signs in np.ndindex(*(2,) * near.size):
        moved = frac.copy()
        moved[near] = np.round(frac[near]) + (np.array(signs) - 0.5) * BOUNDARY_VOXELS
        seen.add(_admissible_at(moved, lookup, shape))
    return len(seen) > 1


def pixel_voxels(
    depth: np.ndarray,
    intrinsics: np.ndarray,
    cam_pos: np.ndarray,
    cam_axes: np.ndarray,
    occupancy_shape: tuple[int, int, int],
    origin: np.ndarray,
    voxel_size: float,
    admissible_index: np.ndarray,
    max_range_m: float,
    target_half_m: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(i64[H, W] admissible index each pixel gives its saliency to, -1 for none; bool[H, W]
    whether a candidate tried up to the chosen one lay on a voxel face where that changes its
    voxel's admissibility: float32 may decide otherwise there), one pixel and one
    candidate at a time (the projection's definition, looped; ``target_half_m``: the surface
    rule's target half edge, None for the point's own voxel)."""
    fx, fy, cx, cy = intrinsics
    lookup = {int(f): i for i, f in enumerate(admissible_index)}
    if target_half_m is None:
        offsets = [(0.0, 0.0)]
    else:  # (along the ray away from the camera, up): the target's centre behind the face and
        # below it down to the half edge, a target standing on the surface, the point, then
        # half-voxel steps back
        step = voxel_size / 2
        steps = int(np.floor(2 * target_half_m * np.sqrt(2) / step))
        drops = int(np.floor(target_half_m / step + 1e-6))
        offsets = [(target_half_m, -k * step) for k in range(drops + 1)]
        offsets += [(0.0, target_half_m + step)]
        offsets += [(-k * step, 0.0) for k in range(steps + 1)]
    h, w = depth.shape
    out = np.full((h, w), -1, np.int64)
    edge = np.zeros((h, w), bool)
    for v in range(h):
        for u in range(w):
            z = depth[v, u]
            if not np.isfinite(z):
                continue
            ray = np.array([(u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy, 1.0])
            point = cam_pos + z * ray @ cam_axes
            dist = np.linalg.norm(point - cam_pos)
            if dist > max_range_m:
                continue
            unit = (point - cam_pos) / max(dist, 1e-6)
            for along, up in offsets:
                frac = (point + along * unit + np.array([0.0, 0.0, up]) - origin) / voxel_size
                edge[v, u] |= _ambiguous(frac, lookup, occupancy_shape)
                a = _admissible_at(frac, lookup, occupancy_shape)
                if a is not None:
                    out[v, u] = a
                    break
    return out, edge


def voxel_saliency(
    rgb_shape: tuple[int, int],
    depth: np.ndarray,
    intrinsics: np.ndarray,
    cam_pos: np.ndarray,
    cam_axes: np.ndarray,
    salient: np.ndarray,
    occupancy_shape: tuple[int, int, int],
    origin: np.ndarray,
    voxel_size: float,
    admissible_index: np.ndarray,
    d_max_m: float,
    max_range_m: float,
    target_half_m: float | None = None,
) -> np.ndarray:
    """Voxel saliency f64[A]: each pixel's :func:`pixel_voxels` voxel takes the largest salient
    value beyond ``d_max_m`` of the camera."""
    vox, _ = pixel_voxels(
        depth[: rgb_shape[0], : rgb_shape[1]], intrinsics, cam_pos, cam_axes, occupancy_shape,
        origin, voxel_size, admissible_index, max_range_m, target_half_m,
    )  # fmt: skip
    out = np.zeros(len(admissible_index))
    for (v, u), a in np.ndenumerate(vox):
        if a < 0:
            continue
        ijk = np.array(np.unravel_index(int(admissible_index[a]), occupancy_shape))
        centre = origin + (ijk + 0.5) * voxel_size
        if np.linalg.norm(centre - cam_pos) > d_max_m:
            out[a] = max(out[a], salient[v, u])
    return out


def saliency_update_bounded(
    p: np.ndarray, p_out: float, s: np.ndarray, seen: np.ndarray, kappa: float
):
    """p(c)(1 + kappa max(seen, s)) / (1 + kappa seen) renormalized with p_out, and the new
    evidence max(seen, s), voxel by voxel."""
    new_seen = np.array([max(a, b) for a, b in zip(seen, s, strict=True)])
    raised = np.array([pi * (1 + kappa * n) / (1 + kappa * o)
                       for pi, n, o in zip(p, new_seen, seen, strict=True)])  # fmt: skip
    z = p_out + raised.sum()
    return raised / z, p_out / z, new_seen


def saliency_update(p: np.ndarray, p_out: float, s: np.ndarray, kappa: float):
    """p(c)(1 + kappa s(c)) renormalized with p_out."""
    raised = p * (1 + kappa * s)
    z = p_out + raised.sum()
    return raised / z, p_out / z
