"""The image warp of Sec. 7 (Eq. 40) written directly in numpy, from its definition.

The slow, obvious implementation that tests and benchmarks measure libturb's
``warp`` against (float64 throughout). Conventions as in libturb: ``image`` is
(H, W) or (H, W, C); ``field`` is (H, W, 2) with ``field[..., 0]`` the
displacement along x (columns, right positive) and ``field[..., 1]`` along y
(rows, down positive), in pixels.

- :func:`splat`: every source pixel p carries g(p) to q = p + e(p) and adds it
  with a tent weight of the given radius (radius 1 = bilinear) to the output
  pixels around q (``np.add.at``). Weights landing outside the frame are lost.
- :func:`scatter`: Eq. 40 as libturb renders it: the radius-1 splat normalised
  by its weight sum; output pixels whose weight sum is below
  ``HOLE_THRESHOLD`` (holes) take the normalised radius-2 splat, and where
  that is below the threshold too, the :func:`gather` value (edge policy:
  clamped coordinates).
- :func:`gather`: backward bilinear sampling of the image at p - e(p - e(p))
  (``refine=True``, libturb's gather) or at p - e(p) (``refine=False``), with
  coordinates clamped to the frame.
- :func:`griddata_reference`: a high-accuracy rendering of Eq. 40: piecewise
  linear interpolation (Delaunay, scipy) of the scattered samples
  (p + e(p), g(p)) at the pixel grid; NaN outside their convex hull.
"""

import numpy as np

HOLE_THRESHOLD = 1e-3
FILL_RADIUS = 2


def _as_hwc(image):
    image = np.asarray(image, dtype=np.float64)
    return (image[..., None], True) if image.ndim == 2 else (image, False)


def splat(image, field, radius=1):
    """Tent splat of radius ``radius`` (an integer >= 1).

    Returns ``(acc, wsum)``: acc (H, W, C) = sum of w(q - o) g(p) over sources p,
    wsum (H, W) = sum of w(q - o), with w(d) = max(0, 1 - |dx|/r) max(0, 1 - |dy|/r).
    """
    img, _ = _as_hwc(image)
    H, W, C = img.shape
    field = np.asarray(field, dtype=np.float64)
    py, px = np.mgrid[0:H, 0:W]
    qx = (px + field[..., 0]).ravel()
    qy = (py + field[..., 1]).ravel()
    vals = img.reshape(-1, C)
    # sources that can reach the frame at all (also keeps the int conversion finite)
    near = (qx > -radius) & (qx < W - 1 + radius) & (qy > -radius) & (qy < H - 1 + radius)
    qx, qy, vals = qx[near], qy[near], vals[near]
    x0 = np.floor(qx).astype(np.int64)
    y0 = np.floor(qy).astype(np.int64)
    acc = np.zeros((H, W, C))
    wsum = np.zeros((H, W))
    for dy in range(1 - radius, radius + 1):
        for dx in range(1 - radius, radius + 1):
            ox, oy = x0 + dx, y0 + dy
            w = np.maximum(0.0, 1 - np.abs(qx - ox) / radius) * np.maximum(0.0, 1 - np.abs(qy - oy) / radius)
            ok = (w > 0) & (ox >= 0) & (ox < W) & (oy >= 0) & (oy < H)
            np.add.at(wsum, (oy[ok], ox[ok]), w[ok])
            np.add.at(acc, (oy[ok], ox[ok]), w[ok, None] * vals[ok])
    return acc, wsum


def bilinear(image, x, y):
    """Bilinear samples of image (H, W) or (H, W, C) at (x, y), coordinates clamped to the frame."""
    img, flat = _as_hwc(image)
    H, W, _ = img.shape
    x = np.clip(np.asarray(x, dtype=np.float64), 0, W - 1)
    y = np.clip(np.asarray(y, dtype=np.float64), 0, H - 1)
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    x1 = np.minimum(x0 + 1, W - 1)
    y1 = np.minimum(y0 + 1, H - 1)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    out = ((1 - fx) * (1 - fy) * img[y0, x0] + fx * (1 - fy) * img[y0, x1]
           + (1 - fx) * fy * img[y1, x0] + fx * fy * img[y1, x1])
    return out[..., 0] if flat else out


def gather(image, field, refine=True):
    """Backward warp: g(p - e(p - e(p))) (refine) or g(p - e(p)), clamped bilinear sampling."""
    field = np.asarray(field, dtype=np.float64)
    H, W = field.shape[:2]
    py, px = np.mgrid[0:H, 0:W].astype(np.float64)
    ex, ey = field[..., 0], field[..., 1]
    if refine:
        e1 = bilinear(field, px - ex, py - ey)
        ex, ey = e1[..., 0], e1[..., 1]
    return bilinear(image, px - ex, py - ey)


def scatter(image, field, hole_threshold=HOLE_THRESHOLD, return_weights=False):
    """Eq. 40 with libturb's hole filling and edge policy (see the module docstring).

    With ``return_weights``, also returns the radius-1 weight sums (H, W) (pixels
    whose sum is within rounding of the threshold may legitimately be classified
    differently by a float32 implementation).
    """
    img, flat = _as_hwc(image)
    acc, w = splat(img, field, 1)
    out = np.empty_like(acc)
    ok = w >= hole_threshold
    out[ok] = acc[ok] / w[ok, None]
    hole = ~ok
    if hole.any():
        acc2, w2 = splat(img, field, FILL_RADIUS)
        fill = hole & (w2 >= hole_threshold)
        out[fill] = acc2[fill] / w2[fill, None]
        rest = hole & ~fill
        if rest.any():
            out[rest] = gather(img, field)[rest]
    out = out[..., 0] if flat else out
    return (out, w) if return_weights else out


def griddata_reference(image, field):
    """Eq. 40 rendered by piecewise-linear interpolation of the scattered samples.

    The samples g(p) at p + e(p) are triangulated (Delaunay) and interpolated
    linearly at every pixel; pixels outside the samples' convex hull are NaN.
    Only meaningful where the map p -> p + e(p) does not fold.
    """
    from scipy.interpolate import LinearNDInterpolator

    img, flat = _as_hwc(image)
    H, W, C = img.shape
    field = np.asarray(field, dtype=np.float64)
    py, px = np.mgrid[0:H, 0:W].astype(np.float64)
    pts = np.stack([(px + field[..., 0]).ravel(), (py + field[..., 1]).ravel()], axis=1)
    interp = LinearNDInterpolator(pts, img.reshape(-1, C))
    out = interp(np.stack([px.ravel(), py.ravel()], axis=1)).reshape(H, W, C)
    return out[..., 0] if flat else out
