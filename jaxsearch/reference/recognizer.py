"""The recognizer in plain NumPy, float64, written directly: one template and one window sum
at a time (the rules of :mod:`jaxsearch.recognizer`)."""

from __future__ import annotations

import numpy as np

__all__ = ["recognize"]


def recognize(gray: np.ndarray, depth: np.ndarray, bank, config, fx: float, ray_norm: np.ndarray):
    """(best counting NCC or -1, centre row, centre col, template width, height) of a gray image
    f[H, W] and z-depth f[H, W] (NaN for none) against ``bank`` (recognizer Templates), with
    ``config`` a RecognizerConfig: the recognizer's rules, module docstring of
    :mod:`jaxsearch.recognizer`, with window sums of float64 cumulative sums.  Ties go to the
    first template of the bank, then the first window in row-major order."""
    img = np.asarray(gray, np.float64)
    img_h, img_w = img.shape
    z = np.where(np.isfinite(depth), depth, -1.0).astype(np.float64)
    dist = z * ray_norm + 0.5 * config.edge_m
    expected = fx * config.edge_m / np.maximum(z, 1e-6)
    in_range = (z > 0) & (dist >= config.d_min_m) & (dist <= config.d_max_m)
    z_far = np.where(z > 0, np.minimum(z, config.d_max_m + 1.0), config.d_max_m + 1.0)

    def sums(a):
        return np.pad(a.cumsum(0).cumsum(1), ((1, 0), (1, 0)))

    def window_sums(s, r0, r1, c0, c1, ny, nx):
        return (
            s[r1 : r1 + ny, c1 : c1 + nx]
            - s[r0 : r0 + ny, c1 : c1 + nx]
            - (s[r1 : r1 + ny, c0 : c0 + nx] - s[r0 : r0 + ny, c0 : c0 + nx])
        )

    s, s2, sz, sz2 = sums(img), sums(img * img), sums(z_far), sums(z_far * z_far)
    best = (-1.0, 0, 0, 0, 0)
    for t in bank:
        h, w = t.height, t.width
        ny, nx = img_h - h + 1, img_w - w + 1
        tz = t.image().astype(np.float64)
        tz = tz - tz.mean()
        cross = np.zeros((ny, nx))
        for a in range(4):  # sum over the template's cells of its value times the window's sum
            for b in range(4):
                r0, r1 = t.row_edges[a], t.row_edges[a + 1]
                c0, c1 = t.col_edges[b], t.col_edges[b + 1]
                cross += tz[r0, c0] * window_sums(s, r0, r1, c0, c1, ny, nx)
        n = h * w
        total = window_sums(s, 0, h, 0, w, ny, nx)
        energy = window_sums(s2, 0, h, 0, w, ny, nx) - total**2 / n
        floor = max(config.min_contrast**2 * n, 1e-12 * n)
        ok = (energy > floor) & (energy >= n * (config.min_relative_contrast * total / n) ** 2)
        score = np.where(
            ok, np.clip(cross / np.sqrt(np.maximum(energy, floor) * (tz**2).sum()), -1, 1), 0.0
        )
        rm, cm = (t.row_edges[1], t.row_edges[3]), (t.col_edges[1], t.col_edges[3])
        m_n = (rm[1] - rm[0]) * (cm[1] - cm[0])
        m_mean = window_sums(sz, rm[0], rm[1], cm[0], cm[1], ny, nx) / m_n
        m_var = window_sums(sz2, rm[0], rm[1], cm[0], cm[1], ny, nx) / m_n - m_mean**2
        e = expected[h // 2 : h // 2 + ny, w // 2 : w // 2 + nx]
        counts = (
            in_range[h // 2 : h // 2 + ny, w // 2 : w // 2 + nx]
            & (m_var <= config.max_depth_spread_m**2)
            & (w >= config.min_width_ratio * e)
            & (h >= config.min_height_ratio * e)
            & (w <= config.max_size_ratio * e)
            & (h <= config.max_size_ratio * e)
        )
        masked = np.where(counts, score, -1.0)
        y, x = np.unravel_index(np.argmax(masked), masked.shape)
        if masked[y, x] > best[0]:
            best = (float(masked[y, x]), int(y + h // 2), int(x + w // 2), w, h)
    return best
