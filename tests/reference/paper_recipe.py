"""The paper's 8-step recipe (Secs. 5-6) written directly in numpy.

The slow, obvious implementation that tests and benchmarks measure libturb
against. It uses only numpy and a correlation function ``b(eta) -> (b_par,
b_perp)`` passed in by the caller.
"""

import numpy as np


def lag_grid(M):
    """Signed lags of a periodic axis of length M (0, 1, ..., -1)."""
    j = np.arange(M)
    return np.where(j < (M + 1) // 2, j, j - M)


def blackman(v, M):
    """Blackman window spanning the lag domain: 1 at v = 0, 0 at |v| = M/2 (Sec. 6)."""
    return 0.42 + 0.5 * np.cos(2 * np.pi * v / M) + 0.08 * np.cos(4 * np.pi * v / M)


def target_cov(bpar, bperp, vx, vy):
    """Eqs. 32-33: C(v) = b_perp I - (b_perp - b_par) vhat vhat^T, as (xx, xy, yy)."""
    r2 = vx * vx + vy * vy
    with np.errstate(invalid="ignore", divide="ignore"):
        ux2 = np.where(r2 > 0, vx * vx / r2, 0.5)
        uxy = np.where(r2 > 0, vx * vy / r2, 0.0)
        uy2 = np.where(r2 > 0, vy * vy / r2, 0.5)
    B = bperp - bpar
    return bperp - B * ux2, -B * uxy, bperp - B * uy2


def paper_power(My, Mx, f_theta_d_px, b):
    """Steps 1-3 and 7: per-cell power K~^2 (unit variance) of the paper's recipe.

    Returns (Pxx, Pxy, Pyy, clipped_fraction) on the My x Mx grid.
    """
    vy = lag_grid(My)[:, None].astype(float)
    vx = lag_grid(Mx)[None, :].astype(float)
    eta = np.sqrt(vx**2 + vy**2) / f_theta_d_px
    bpar, bperp = b(eta)
    bpar[0, 0] = bperp[0, 0] = 1.0
    cxx, cxy, cyy = target_cov(bpar, bperp, vx + 0 * vy, vy + 0 * vx)
    w = blackman(vy, My) * blackman(vx, Mx)
    Cxx, Cxy, Cyy = (np.fft.fft2(c * w).real for c in (cxx, cxy, cyy))
    det = Cxx * Cyy - Cxy**2
    clipped = float(np.mean(det < 0))
    s = np.sqrt(np.maximum(det, 0))                       # Eq. 39
    t = np.sqrt(np.maximum(Cxx + Cyy + 2 * s, 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        Kxx = np.where(t > 0, (Cxx + s) / t, 0)
        Kxy = np.where(t > 0, Cxy / t, 0)
        Kyy = np.where(t > 0, (Cyy + s) / t, 0)
    Pxx, Pxy, Pyy = Kxx**2 + Kxy**2, Kxy * (Kxx + Kyy), Kxy**2 + Kyy**2
    norm = 2.0 / (Pxx.sum() + Pyy.sum())                  # step 7: unit variance
    return Pxx * norm, Pxy * norm, Pyy * norm, clipped


def realised_cov(Pxx, Pxy, Pyy):
    """Exact covariance realised by a periodic generator with per-cell power P: the
    inverse DFT sum_k P(k) exp(i k.v) (real for even P), indexed by lag (wrapped)."""
    My, Mx = Pxx.shape
    return tuple(np.fft.ifft2(P).real * (Mx * My) for P in (Pxx, Pxy, Pyy))


def draw_fields(Pxx, Pxy, Pyy, H, W, sigma, rng, n_pairs=1):
    """Steps 4-8: white noise, filter, inverse FFT, crop; 2 frames per transform.

    Returns an array (2*n_pairs, H, W, 2) of fields in pixels.
    """
    My, Mx = Pxx.shape
    det = np.maximum(Pxx * Pyy - Pxy**2, 0)
    s = np.sqrt(det)
    t = np.sqrt(np.maximum(Pxx + Pyy + 2 * s, 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        Fxx, Fxy, Fyy = (np.where(t > 0, x / t, 0) for x in (Pxx + s, Pxy, Pyy + s))
    out = np.empty((2 * n_pairs, H, W, 2), np.float32)
    for m in range(n_pairs):
        z1 = rng.standard_normal((My, Mx)) + 1j * rng.standard_normal((My, Mx))
        z2 = rng.standard_normal((My, Mx)) + 1j * rng.standard_normal((My, Mx))
        ex = np.fft.ifft2(sigma * (Fxx * z1 + Fxy * z2)) * (Mx * My)
        ey = np.fft.ifft2(sigma * (Fxy * z1 + Fyy * z2)) * (Mx * My)
        out[2 * m, ..., 0], out[2 * m, ..., 1] = ex.real[:H, :W], ey.real[:H, :W]
        out[2 * m + 1, ..., 0], out[2 * m + 1, ..., 1] = ex.imag[:H, :W], ey.imag[:H, :W]
    return out


def empirical_correlation(fields, lags, sigma):
    """Eq. 41 for horizontal lags (l, 0): parallel = x component, perpendicular = y,
    averaged over all pixel pairs inside the image and all fields.

    Returns (c_par, c_perp, se_par, se_perp) with standard errors from the spread of
    the per-field estimates (fields are independent)."""
    n = len(fields)
    cp = np.empty((n, len(lags)))
    cq = np.empty((n, len(lags)))
    for i, f in enumerate(fields.astype(np.float64)):
        W = f.shape[1]
        for j, l in enumerate(lags):
            cp[i, j] = np.mean(f[:, : W - l, 0] * f[:, l:, 0])
            cq[i, j] = np.mean(f[:, : W - l, 1] * f[:, l:, 1])
    s2 = sigma**2
    return (cp.mean(0) / s2, cq.mean(0) / s2, cp.std(0, ddof=1) / np.sqrt(n) / s2,
            cq.std(0, ddof=1) / np.sqrt(n) / s2)
