"""Numpy reference of blur="random"'s pooled layout (libturb/src/imaging/blur_subpixel.c,
kernels/blur_subpixel.cl; docs/blur.md "Spatial scales"), written from the documented formulas:

- the frame's keys: z = splitmix64(seed ^ splitmix64(t ^ (0x426C7572 << 32))), k0 = low 32 bits,
  k1 = high 32 bits; z2 = splitmix64(z), the lattice offset (oy, ox) = (z2 & 0xFFFFFF,
  (z2 >> 24) & 0xFFFFFF) / 2^24;
- node (i, j) takes pool entry mix(mix(mix(k0 ^ i) ^ j) ^ k1) % P, mix = lowbias32;
- pixel (y, x) at (x / cell + ox, y / cell + oy): K = (1 - a) mean + a sum_n w_n psf[node_n],
  a = min(1, shrink / sqrt(sum w_n^2)), w_n bilinear;
- the mean PSF: the M x M inverse DFT of turb.mtf(short) on nu = k / M.
float64 throughout, independent of the library's code."""

import numpy as np

M64 = (1 << 64) - 1


def splitmix64(z):
    z = (z + 0x9E3779B97F4A7C15) & M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return z ^ (z >> 31)


def frame_keys(seed, t):
    z = splitmix64(seed ^ splitmix64(t ^ (0x426C7572 << 32)))
    z2 = splitmix64(z)
    return z & 0xFFFFFFFF, z >> 32, (z2 & 0xFFFFFF) / 16777216.0, ((z2 >> 24) & 0xFFFFFF) / 16777216.0


def lowbias32(x):
    x = np.asarray(x, np.uint64) & 0xFFFFFFFF
    x ^= x >> np.uint64(16)
    x = (x * np.uint64(0x7FEB352D)) & np.uint64(0xFFFFFFFF)
    x ^= x >> np.uint64(15)
    x = (x * np.uint64(0x846CA68B)) & np.uint64(0xFFFFFFFF)
    x ^= x >> np.uint64(16)
    return x


def node(k0, k1, i, j, P):
    u32 = lambda a: np.asarray(a, np.int64).astype(np.uint64) & np.uint64(0xFFFFFFFF)  # noqa: E731
    h = lowbias32(lowbias32(lowbias32(np.uint64(k0) ^ u32(i)) ^ u32(j)) ^ np.uint64(k1))
    return (h % np.uint64(P)).astype(np.int64)


def mean_psf(params, M):
    import turb
    k = np.fft.fftfreq(M)
    NX, NY = np.meshgrid(k, k)
    T = turb.mtf(np.hypot(NX, NY), params, "short")
    return np.fft.fftshift(np.real(np.fft.ifft2(T)))  # tap (v, u) = offset (v - M/2, u - M/2)


def pixel_psfs(psfs, mean, info, seed, t, ys, xs):
    """The PSF the pooled layout applies at pixels (ys[i], xs[i]): (n, M, M)."""
    P = psfs.shape[0] * psfs.shape[1]
    pool = np.asarray(psfs, np.float64).reshape(P, *psfs.shape[-2:])
    k0, k1, oy, ox = frame_keys(seed, t)
    cell, shrink = info["cell_spacing"], info["pixel_shrink"]
    gx, gy = np.asarray(xs) / cell + ox, np.asarray(ys) / cell + oy
    ix, iy = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
    fx, fy = gx - ix, gy - iy
    w = [((1 - fx) * (1 - fy), ix, iy), (fx * (1 - fy), ix + 1, iy), ((1 - fx) * fy, ix, iy + 1), (fx * fy, ix + 1, iy + 1)]
    a = np.minimum(1.0, shrink / np.sqrt(sum(wt ** 2 for wt, _, _ in w)))
    K = (1 - a)[:, None, None] * mean[None]
    for wt, i, j in w:
        K = K + (a * wt)[:, None, None] * pool[node(k0, k1, i, j, P)]
    return K


def blur(img, psfs, mean, info, seed, t):
    """Direct sum with the half-sample mirror (blur_random_reference.blur's edges): img (H, W, C)."""
    from .blur_random_reference import mirror
    img = np.asarray(img, np.float64)
    H, W, C = img.shape
    Y, X = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    K = pixel_psfs(psfs, mean, info, seed, t, Y.ravel(), X.ravel()).reshape(H, W, *mean.shape)
    M = mean.shape[0]
    out = np.zeros((H, W, C))
    h = M // 2
    for v in range(M):
        sy = mirror(np.arange(H) - (v - h), H)
        for u in range(M):
            sx = mirror(np.arange(W) - (u - h), W)
            out += K[:, :, v, u][..., None] * img[sy][:, sx]
    return out
