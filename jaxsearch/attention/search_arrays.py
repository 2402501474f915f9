"""Synthetic visual search arrays (Treisman-style) for testing bottom-up saliency.

An array is a grey canvas with bars on a jittered grid in a random layout (random number of
items and cells); all bars but one share a colour and an orientation, the singleton differs in
one feature: its colour (``kind="colour"``: the hue turned by a third of the colour wheel, either
way, or by 0.25-0.75 of it with ``near_complementary``) or its orientation
(``kind="orientation"``: vertical among horizontal, or the reverse).  The canvas is a dark or a
light grey, the bars' hue random, 16 to 36 items.  :func:`dense_orientation_array` makes the
classic dense orientation arrays (a full grid of equal bars at tight spacing, one turned).

``python experiments/aim_popout.py`` measures how often AIM's maximum lands on the singleton of
each family; tests/test_attention.py holds the shipped basis to it (docs/attention.md).
"""

from __future__ import annotations

import colorsys

import numpy as np

KINDS = ("colour", "orientation")
# a dark or a light grey canvas: not mid-grey, where a hue and its complement are mirror images
# about the background and every linear filter answers them with mirrored values
BACKGROUNDS = (0.15, 0.85)


def search_array(
    rng: np.random.Generator,
    kind: str,
    height: int = 192,
    width: int = 192,
    cell_px: int = 30,
    min_items: int = 16,
    bar_px: tuple[int, int] = (14, 4),
    near_complementary: bool = False,
) -> tuple[np.ndarray, np.ndarray, int]:
    """(image f32[H, W, 3] in [0, 1], item centres i64[N, 2] (row, col), singleton index).
    ``near_complementary``: a colour singleton's hue is turned by a uniform 0.25-0.75 of the
    wheel (hues near the complement, which differ little in luminance) instead of 1/3 or 2/3."""
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r}; allowed {KINDS}")
    img = np.full((height, width, 3), BACKGROUNDS[int(rng.integers(2))], np.float32)
    margin = 5
    ny, nx = (height - 2 * margin) // cell_px, (width - 2 * margin) // cell_px
    cells = [(i, j) for i in range(ny) for j in range(nx)]
    n = int(rng.integers(min(min_items, len(cells)), len(cells) + 1))
    chosen = rng.choice(len(cells), n, replace=False)
    single = int(rng.integers(n))
    hue = rng.uniform(0.0, 1.0)
    base = colorsys.hsv_to_rgb(hue, 0.8, 0.85)
    turn = rng.uniform(0.25, 0.75) if near_complementary else rng.choice([1 / 3, 2 / 3])
    odd = colorsys.hsv_to_rgb((hue + turn) % 1.0, 0.8, 0.85)
    horizontal = bool(rng.integers(2))
    length, thick = bar_px
    jitter = 2  # more lets neighbours touch and make shapes rarer than the singleton
    centres = []
    for m, c in enumerate(chosen):
        i, j = cells[c]
        cy = margin + cell_px * i + cell_px // 2 + int(rng.integers(-jitter, jitter + 1))
        cx = margin + cell_px * j + cell_px // 2 + int(rng.integers(-jitter, jitter + 1))
        colour = odd if (kind == "colour" and m == single) else base
        flat = horizontal != (kind == "orientation" and m == single)
        hh, ww = (thick, length) if flat else (length, thick)
        img[cy - hh // 2 : cy - hh // 2 + hh, cx - ww // 2 : cx - ww // 2 + ww] = colour
        centres.append((cy, cx))
    return img, np.asarray(centres), single


def dense_orientation_array(
    rng: np.random.Generator, diagonal: bool = False
) -> tuple[np.ndarray, np.ndarray, int]:
    """A classic orientation-singleton array unlike :func:`search_array`'s: a full n x n grid
    (n 5-9) of equal grey bars at tight spacing (14-24 px), one bar turned by 90 degrees, on a
    grey frame.  Varies the grid, spacing, bar length (7-14 px, at least 3 px gap between bars
    whatever the jitter) and
    thickness (2-4 px), background (0.2-0.8), contrast (+-0.3-0.6) and jitter (0-2 px);
    cardinal (0 / 90 degrees) or ``diagonal`` (45 / 135).  Returns (image f32[H, W, 3] in
    [0, 1], item centres i64[N, 2] (row, col), singleton index)."""
    n = int(rng.integers(5, 10))
    spacing = int(rng.integers(14, 25))
    jitter = int(rng.integers(0, 3))
    longest = min(14, spacing - 3 - 2 * jitter)  # bars never touch
    length = int(rng.integers(min(8, longest), longest + 1))
    thick = int(rng.integers(2, 5))
    bg = float(rng.uniform(0.2, 0.8))
    fg = float(np.clip(bg + rng.uniform(0.3, 0.6) * rng.choice([-1, 1]), 0.0, 1.0))
    size = n * spacing + 20
    img = np.full((size, size, 3), bg, np.float32)
    yy, xx = np.mgrid[:size, :size]
    base = np.deg2rad(45.0 if diagonal else 0.0) + (np.pi / 2 if rng.random() < 0.5 else 0.0)
    single = int(rng.integers(n * n))
    centres = []
    for m in range(n * n):
        i, j = divmod(m, n)
        cy = 10 + spacing * i + spacing // 2 + int(rng.integers(-jitter, jitter + 1))
        cx = 10 + spacing * j + spacing // 2 + int(rng.integers(-jitter, jitter + 1))
        th = base + (np.pi / 2 if m == single else 0.0)
        u = (xx - cx) * np.cos(th) + (yy - cy) * np.sin(th)
        v = -(xx - cx) * np.sin(th) + (yy - cy) * np.cos(th)
        img[(np.abs(u) <= length / 2) & (np.abs(v) <= thick / 2)] = fg
        centres.append((cy, cx))
    return img, np.asarray(centres), single


def nearest_item(centres: np.ndarray, row: float, col: float) -> int:
    """Index of the item whose centre is nearest to (row, col)."""
    return int(np.argmin(np.hypot(centres[:, 0] - row, centres[:, 1] - col)))
