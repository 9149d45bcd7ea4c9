"""Direct numpy reference of blur="random"'s spatially varying convolution (float64).

out(y, x) = sum_{v,u} K_{y,x}(v, u) img(mirror(y - (v - M/2)), mirror(x - (u - M/2))),
K_{y,x} the bilinear blend of the 4 nearest patch centres' PSFs, the centres at
(iy * spacing_y, ix * spacing_x); mirror is the periodic half-sample mirror of period 2n
(the edges of blur="mean")."""

import numpy as np


def mirror(i, n):
    i = np.mod(i, 2 * n)
    return np.where(i < n, i, 2 * n - 1 - i)


def _weights(n, npatch, spacing):
    x = np.arange(n, dtype=np.float64)
    if npatch == 1:
        return np.zeros(n, int), np.zeros(n, int), np.zeros(n)
    t = x / spacing
    i0 = np.minimum(np.floor(t).astype(int), npatch - 2)
    f = np.clip(t - i0, 0, 1)
    return i0, i0 + 1, f


def blur(img, psfs, spacing):
    """img (H, W, C); psfs (py, px, M, M); spacing (sy, sx)."""
    img = np.asarray(img, np.float64)
    H, W, C = img.shape
    py, px, M, _ = psfs.shape
    iy0, iy1, fy = _weights(H, py, spacing[0])
    ix0, ix1, fx = _weights(W, px, spacing[1])
    FY, FX = np.meshgrid(fy, fx, indexing="ij")
    IY0, IX0 = np.meshgrid(iy0, ix0, indexing="ij")
    IY1, IX1 = np.meshgrid(iy1, ix1, indexing="ij")
    w = [((1 - FY) * (1 - FX), IY0, IX0), ((1 - FY) * FX, IY0, IX1), (FY * (1 - FX), IY1, IX0), (FY * FX, IY1, IX1)]
    P = np.asarray(psfs, np.float64)
    out = np.zeros((H, W, C))
    ys, xs = np.arange(H), np.arange(W)
    h = M // 2
    for v in range(M):
        sy = mirror(ys - (v - h), H)
        for u in range(M):
            sx = mirror(xs - (u - h), W)
            k = sum(wt * P[a, b, v, u] for wt, a, b in w)
            out += k[..., None] * img[sy][:, sx]
    return out
