"""A built-in test chart, drawn by code (no external image, no licence question).

Fine bar groups (periods 2-16 px, both orientations), a Siemens star, a checkerboard,
concentric rings, sharp colour edges and bitmap text: the details whose wobble shows
a turbulence distortion field.
"""

import numpy as np

# 5x7 bitmap glyphs (rows top to bottom, 1 = ink)
_GLYPHS = {
    "L": ["10000", "10000", "10000", "10000", "10000", "10000", "11111"],
    "I": ["11111", "00100", "00100", "00100", "00100", "00100", "11111"],
    "B": ["11110", "10001", "10001", "11110", "10001", "10001", "11110"],
    "T": ["11111", "00100", "00100", "00100", "00100", "00100", "00100"],
    "U": ["10001", "10001", "10001", "10001", "10001", "10001", "01110"],
    "R": ["11110", "10001", "10001", "11110", "10100", "10010", "10001"],
    "C": ["01111", "10000", "10000", "10000", "10000", "10000", "01111"],
    "P": ["11110", "10001", "10001", "11110", "10000", "10000", "10000"],
    "2": ["01110", "10001", "00001", "00110", "01000", "10000", "11111"],
    "0": ["01110", "10011", "10101", "10101", "10101", "11001", "01110"],
    "1": ["00100", "01100", "00100", "00100", "00100", "00100", "01110"],
    "7": ["11111", "00001", "00010", "00100", "01000", "01000", "01000"],
    " ": ["00000"] * 7,
}


def _text(img, s, y, x, scale, color):
    for ch in s:
        g = _GLYPHS[ch]
        for r, row in enumerate(g):
            for c, v in enumerate(row):
                if v == "1":
                    img[y + r * scale:y + (r + 1) * scale, x + c * scale:x + (c + 1) * scale] = color
        x += 6 * scale


def test_chart(height=512, width=512):
    """The chart as float32 RGB in [0, 1], shape (height, width, 3); height, width >= 64."""
    if height < 64 or width < 64:
        raise ValueError(f"test_chart: height and width must be >= 64, got {height}x{width}")
    img = np.full((height, width, 3), 0.85, np.float32)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    h2, w2 = height // 2, width // 2

    # top-left quadrant: bar groups of decreasing period, vertical then horizontal bars
    periods = [16, 12, 8, 6, 4, 3, 2]
    bw = max(4, (w2 - 8) // len(periods))
    for i, p in enumerate(periods):
        x0 = 4 + i * bw
        top = slice(8, h2 // 2 - 4)
        bars = ((xx[top, x0:x0 + bw - 2] // (p / 2)) % 2).astype(np.float32)
        img[top, x0:x0 + bw - 2] = (0.05 + 0.9 * bars)[..., None]
        bot = slice(h2 // 2 + 4, h2 - 8)
        bars = ((yy[bot, x0:x0 + bw - 2] // (p / 2)) % 2).astype(np.float32)
        img[bot, x0:x0 + bw - 2] = (0.05 + 0.9 * bars)[..., None]

    # top-right: Siemens star with 36 spokes
    cy, cx, r = h2 / 2, w2 + w2 / 2, min(h2, w2) / 2 - 6
    dy, dx = yy - cy, xx - cx
    inside = dx * dx + dy * dy < r * r
    spokes = (np.floor((np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * 72) % 2).astype(np.float32)
    img[inside] = (0.05 + 0.9 * spokes[inside])[:, None]

    # bottom-left: checkerboard of 8 px squares and colour patches with sharp edges
    q = (slice(h2 + 8, height - 8), slice(8, w2 - 8))
    checker = ((xx[q] // 8 + yy[q] // 8) % 2).astype(np.float32)
    img[q] = (0.1 + 0.8 * checker)[..., None]
    colors = np.array([[0.9, 0.1, 0.1], [0.1, 0.7, 0.1], [0.1, 0.2, 0.9], [0.95, 0.85, 0.1]], np.float32)
    ph = (height - 16 - h2) // 3
    for i, c in enumerate(colors):
        x0 = 8 + (i % 2) * (w2 - 16) // 2 + 8
        y0 = h2 + 8 + ph + (i // 2) * ph // 2
        img[y0:y0 + ph // 3, x0:x0 + (w2 - 16) // 4] = c

    # bottom-right: concentric rings (chirp) and text
    cy, cx = h2 + h2 / 2, w2 + w2 / 2
    rr = np.sqrt((yy - cy) ** 2 + (xx - cx) ** 2)
    ring = rr < min(h2, w2) / 2 - 6
    img[ring] = (0.5 + 0.45 * np.cos(rr[ring] ** 2 / (min(h2, w2) / 1.5)))[:, None]
    scale = max(1, width // 256)
    _text(img, "LIBTURB", 10 + h2, w2 + 8, scale, np.array([0.0, 0.0, 0.0], np.float32))
    _text(img, "ICCP 2017", height - 8 - 7 * scale, w2 + 8, scale, np.array([0.6, 0.0, 0.0], np.float32))
    # one-pixel grid lines: the finest detail
    img[::32, :] = 0.0
    img[:, ::32] = 0.0
    return np.clip(img, 0.0, 1.0)
