"""The dataset output ``psf_width``: per pixel, the rms radius [px] of the PSF that blurred it.

The rms radius of a PSF K (taps K(o) at integer offsets o = (oy, ox), summing to 1) is
sqrt(sum_o |o - c|^2 K(o)) about its centroid c = sum_o o K(o) (docs/dataset.md):

Shape (H, W, 1), or (H, W, C) for the mean blur with wavelengths.

- blur "mean": one spatially invariant PSF, the one blur.c applies: the inverse DFT of the
  short-exposure OTF T (turb.mtf kind "short", diffraction included) tabulated on the plan's
  blur grid (blur_info grid_height x grid_width) exactly as blur.c's otf_upload stores it
  (float32 T / N, zero below 1e-10), offsets o taken in [-M/2, M/2) (the nearest image of the
  periodic kernel). With wavelengths, one PSF per channel (at the channel's wavelength with
  the shared tilt's sigma, blur.c's make_bands), so the map is H x W x C.
- blur "random": per pixel, the bilinear blend of the 4 nearest patch PSFs of the frame
  (Simulator.blur_psfs, tests/reference/blur_random_reference.py); under the breathing field
  (blur_info["model"] "field", the planner's choice at fig10/11/12) Kbar + c psi (field_map). The blend's moments about a
  common origin are the blend of the patches' moments, so the map is exact:
  r^2 = sum_i w_i S_i - |sum_i w_i m_i|^2 with m_i, S_i the first and the second moment of
  patch i about its tap (M//2, M//2).
- blur "none" (or "auto" resolved to none): no blur, the PSF is the unit tap, radius 0.

The continuous short-exposure PSF has no finite second moment (diffraction's r^-3 halo and the
turbulent OTF's nu^(5/3) cusp at 0), so the radius is that of the kernel as applied: it grows
slowly with the blur grid (mean) or is bounded by the patch support M (random).
"""

from __future__ import annotations

import numpy as np

_ZERO = 1e-10  # blur.c otf_upload: OTF values below this are stored as 0


def _offsets(m):
    """Tap offsets of a periodic kernel of side m in DFT order: [0, m/2) then [-m/2, 0)."""
    return np.fft.fftfreq(m) * m


def _rms_radius_periodic(psf):
    """rms radius about the centroid of a kernel in DFT order (offsets from _offsets)."""
    oy, ox = _offsets(psf.shape[0]), _offsets(psf.shape[1])
    my, mx = psf.sum(axis=1), psf.sum(axis=0)  # marginals
    s = psf.sum()
    cy, cx = (my @ oy) / s, (mx @ ox) / s
    var = (my @ (oy - cy) ** 2 + mx @ (ox - cx) ** 2) / s
    return float(np.sqrt(max(var, 0.0)))


def mean_otf(sim, wavelength=None):
    """The mean blur's OTF on the plan's blur grid (float64 of the float32 values blur.c uses,
    times N), in DFT order. ``wavelength``: a channel's band (its sigma is the plan's)."""
    from ..optics import mtf
    bi = sim.blur_info
    My, Mx = int(bi["grid_height"]), int(bi["grid_width"])
    fy, fx = np.fft.fftfreq(My), np.fft.fftfreq(Mx)
    nu = np.empty((My, Mx, 2))
    nu[..., 0], nu[..., 1] = fx[None, :], fy[:, None]
    p = sim.params
    if wavelength is None:
        T = mtf(nu, p, "short")
    else:
        # SHORT = exp(min(0, -D(r)/2 + 2 pi^2 s^2 nu^2)) x diffraction (optics.c) with the band's
        # D and cut-off and the plan's s; LONG / diffraction = exp(-D(r)/2) where diffraction > 0
        q = p.replace(wavelength=float(wavelength))
        d, lo = mtf(nu, q, "diffraction"), mtf(nu, q, "long")
        n2 = nu[..., 0] ** 2 + nu[..., 1] ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            l = np.log(lo / d) + 2 * np.pi ** 2 * p.sigma_px ** 2 * n2
        T = np.where((d > 0) & (lo > 0), np.exp(np.minimum(l, 0.0)) * d, 0.0)
        T[0, 0] = 1.0
    N = float(My) * Mx
    t = np.where(T < _ZERO, 0.0, (T / N).astype(np.float32).astype(np.float64))
    return t * N


def mean_radii(sim):
    """rms radius [px] of the mean blur's PSF, per channel band: a list (one value without
    wavelengths, one per channel with them)."""
    ws = [None] if sim.wavelengths is None else list(sim.wavelengths)
    out, seen = [], {}
    for w in ws:
        if w not in seen:
            psf = np.real(np.fft.ifft2(mean_otf(sim, w)))
            seen[w] = _rms_radius_periodic(psf)
        out.append(seen[w])
    return out


def _patch_moments(psfs):
    """Per patch (py, px): the mass, first moments (y, x) and second moment |o|^2 about the
    tap (M//2, M//2), float64."""
    P = np.asarray(psfs, np.float64)
    M = P.shape[-1]
    o = np.arange(M) - M // 2
    my, mx = P.sum(axis=3), P.sum(axis=2)  # (py, px, M): marginals over x, over y
    return (P.sum(axis=(2, 3)), my @ o, mx @ o, my @ (o * o) + mx @ (o * o))


def _blend_weights(n, npatch, spacing):
    # the render's bilinear blend (blur_random.c; tests/reference/blur_random_reference.py)
    if npatch == 1:
        z = np.zeros(n, int)
        return z, z, np.zeros(n)
    t = np.arange(n, dtype=np.float64) / spacing
    i0 = np.minimum(np.floor(t).astype(int), npatch - 2)
    return i0, i0 + 1, np.clip(t - i0, 0, 1)


def random_map(sim, index, shape):
    """rms radius [px] per pixel (H, W) of frame ``index``'s blended random PSFs, float64."""
    H, W = shape
    psfs = sim.blur_psfs(index)["psfs"]
    py, px = psfs.shape[:2]
    sy, sx = sim.blur_info["random"]["spacing"]
    m0, m1y, m1x, m2 = _patch_moments(psfs)
    iy0, iy1, fy = _blend_weights(H, py, sy)
    ix0, ix1, fx = _blend_weights(W, px, sx)

    def blend(a):
        # bilinear along x, then y: sum_i w_i a_i over the 4 nearest patches
        r0 = a[:, ix0] * (1 - fx) + a[:, ix1] * fx  # (py, W)
        return r0[iy0] * (1 - fy)[:, None] + r0[iy1] * fy[:, None]

    s, cy, cx, q = blend(m0), blend(m1y), blend(m1x), blend(m2)
    var = q / s - (cy / s) ** 2 - (cx / s) ** 2
    return np.sqrt(np.maximum(var, 0.0))


def field_map(sim, index, shape, M=64):
    """rms radius [px] per pixel (H, W) of frame ``index``'s PSFs Kbar + c psi under the breathing
    field (blur_model "field", docs/blur.md): Kbar and psi as the M x M band-limited PSFs of the
    OTFs T = turb.mtf "short" and T ln(T / diffraction); psi sums to 0 and both are centred, so the
    second moment is m2(Kbar) + c m2(psi) per pixel, float64."""
    from ..optics import mtf
    k = np.fft.fftfreq(M)
    nu = np.hypot(*np.meshgrid(k, k)).ravel()
    T = mtf(nu, sim.params, "short")
    d = mtf(nu, sim.params, "diffraction")
    with np.errstate(divide="ignore", invalid="ignore"):
        ps = np.where((T > 0) & (d > 0), T * np.log(np.where(T > 0, T, 1) / np.where(d > 0, d, 1)), 0.0)
    K = [np.real(np.fft.fftshift(np.fft.ifft2(v.reshape(M, M)))) for v in (T, ps)]
    m2 = [_patch_moments(a[None, None])[3][0, 0] for a in K]
    c = np.asarray(sim.blur_field(index), np.float64)[: shape[0], : shape[1]]
    return np.sqrt(np.maximum(m2[0] + c * m2[1], 0.0))


def psf_width(sim, index, shape):
    """The ``psf_width`` output of frame ``index``: float32 (H, W, 1), or (H, W, C) for the
    mean blur with wavelengths (one channel per channel). Three axes as every image output,
    so that npy and EXR members read back alike."""
    H, W = shape
    if sim.blur == "random":
        f = field_map if sim.blur_info.get("model") == "field" else random_map
        return f(sim, index, shape).astype(np.float32)[..., None]
    n = 1 if sim.wavelengths is None else len(sim.wavelengths)
    if sim.blur == "mean":
        return np.broadcast_to(np.asarray(_cached_mean_radii(sim), np.float32), (H, W, n)).copy()
    return np.zeros((H, W, n), np.float32)


def _cached_mean_radii(sim):
    # one inverse DFT of the blur grid per plan: the worker reuses its plans across samples
    r = getattr(sim, "_psf_mean_radii", None)
    if r is None:
        r = mean_radii(sim)
        try:
            sim._psf_mean_radii = r
        except AttributeError:
            pass
    return r
