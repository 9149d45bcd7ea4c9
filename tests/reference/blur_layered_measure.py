"""Sharpness statistics of short-exposure PSFs: the layered reference (layered_pupil.py)
and libturb's blur="random", blur_model="physical", measured the same way (used by
tests/python/test_blur_layered_reference.py and bench/bench_blur_layered.py).

Sharpness of a pixel's PSF: its energy near its centroid, sum PSF(u) exp(-|u - c|^2 / (2 R^2)),
R = lambda / (2 r0) in pixels (layered_pupil.sharpness). Sources lie on one image row, 1 px
apart; frames are independent realisations without wind, consecutive frames with it."""

from __future__ import annotations

import numpy as np

from . import blur_random_reference as rref
from . import blur_pooled_reference as pref
from . import layered_pupil as lp

_MEANS = {}


def pooled_mean(sim, M):
    key = (id(sim), M)
    if key not in _MEANS:
        _MEANS[key] = pref.mean_psf(sim.params, M)
    return _MEANS[key]


def turb_params(scene: lp.Scene):
    """The libturb Params of a reference scene (Kolmogorov: the random blur has no L0)."""
    import turb
    return turb.Params(cn2=scene.cn2, distance=scene.distance, focal_length=scene.focal_length,
                       f_number=scene.focal_length / scene.aperture, wavelength=scene.wavelength,
                       pixel_pitch=scene.pixel_pitch, height=4)


def library_psfs(sim, frame, row, cols):
    """The PSF blur="random", blur_model="physical" applies at output pixels (row, cols) of a frame: the bilinear
    blend of the 4 nearest patch PSFs (docs/blur.md), or, in the pooled layout, the blend of
    the lattice's pool PSFs about the mean PSF (blur_pooled_reference.py), (n, M, M), float64."""
    d = sim.blur_psfs(frame)["psfs"].astype(np.float64)
    info = sim.blur_info["random"]
    if info.get("layout") == "pooled":
        mean = pooled_mean(sim, info["support"])
        cols = np.asarray(cols)
        return pref.pixel_psfs(d, mean, info, sim._seed, frame, np.full(len(cols), row), cols)
    py, px = info["patches"]
    sy, sx = info["spacing"]
    H, W = sim.shape
    iy0, iy1, fy = rref._weights(H, py, sy)
    ix0, ix1, fx = rref._weights(W, px, sx)
    a, b, g = iy0[row], iy1[row], fy[row]
    c0, c1, h = ix0[cols], ix1[cols], fx[cols]
    return (((1 - g) * (1 - h))[:, None, None] * d[a, c0] + ((1 - g) * h)[:, None, None] * d[a, c1]
            + (g * (1 - h))[:, None, None] * d[b, c0] + (g * h)[:, None, None] * d[b, c1])


def library_sharpness(scene: lp.Scene, shape, n_pix, frames, seed=1, wind=None, frame_rate=30.0,
                      context=None, with_psfs=False, geometry=None):
    """Sharpness (len(frames), n_pix) along the middle row of a blur="random", blur_model="physical" simulator
    (geometry: the simulator's, None for its default; with wind it sets the flow's layer cut)."""
    import turb
    kw = {} if wind is None else {"wind": wind, "frame_rate": frame_rate}
    if geometry is not None:
        kw["geometry"] = geometry
    sim = turb.Simulator(turb_params(scene), shape, blur="random", blur_model="physical", seed=seed, context=context, **kw)
    row, cols = shape[0] // 2, np.arange(n_pix) + (shape[1] - n_pix) // 2
    P = np.array([library_psfs(sim, f, row, cols) for f in frames])
    S = lp.sharpness(P, lp.sharpness_radius(scene))
    return (S, P, sim) if with_psfs else S


def reference_sharpness(scene: lp.Scene, n_pix, realisations, seed=1, shifts_m=None, n_sub=2,
                        with_psfs=False, step=1):
    """Sharpness (realisations, F, n_pix) of the reference along a row of pixel-wide sources
    `step` px apart; shifts_m (F, 2) or (F, n_layers, 2): frozen-flow displacement per frame,
    of every layer or per layer (layered_pupil.profile_shifts; None: one frame)."""
    rng = np.random.default_rng(seed)
    pix = np.stack([(np.arange(n_pix) - n_pix // 2) * step, np.zeros(n_pix)], 1).astype(float)
    R = lp.sharpness_radius(scene)
    S, Ps = [], []
    for _ in range(realisations):
        P = lp.pixel_psfs(scene, pix, rng, shifts_m, n_sub=n_sub)
        S.append(lp.sharpness(P, R))
        if with_psfs:
            Ps.append(P)
    S = np.array(S)
    return (S, np.array(Ps)) if with_psfs else S


def library_lag_correlation(scene: lp.Scene, wind, frames=48, width=256, block=64, seed=7, frame_rate=30.0,
                            context=None, lags=(0, 1, 2)):
    """blur="random", blur_model="physical"'s sharpness correlation against frame lag with wind, along a row of `width`
    px; the row is cut into blocks of `block` px (different patches, independent draws), and the
    jackknife runs over the blocks. Returns (corr, err) per lag."""
    S = library_sharpness(scene, (64, width + 16), width, range(frames), seed=seed, wind=wind,
                          frame_rate=frame_rate, context=context)  # (F, width)
    nb = width // block
    B = S[:, : nb * block].reshape(len(S), nb, block).transpose(1, 0, 2)  # (blocks, F, block)
    return lp.jackknife(lambda s: lp.corr_vs_lag(s, list(lags)), B)


def library_lag_correlation_seeds(scene: lp.Scene, wind, shape, n_pix, frames, seeds, frame_rate=30.0,
                                  context=None, lags=(0, 1), geometry=None):
    """blur="random", blur_model="physical"'s sharpness correlation against frame lag with wind along the middle row
    (n_pix px) of one simulator per seed; the seeds are the independent realisations the
    jackknife runs over. Returns (corr, err) per lag."""
    S = np.array([library_sharpness(scene, shape, n_pix, range(frames), seed=s, wind=wind, frame_rate=frame_rate,
                                    context=context, geometry=geometry) for s in seeds])  # (seeds, F, n_pix)
    return lp.jackknife(lambda s: lp.corr_vs_lag(s, list(lags)), S)


def half_length(c, x):
    """Where c (decreasing from c[0] = 1) first falls below 1/2, linearly interpolated; inf if never."""
    c = np.asarray(c)
    i = np.nonzero(c < 0.5)[0]
    if not len(i):
        return np.inf
    i = i[0]
    return x[i - 1] + (c[i - 1] - 0.5) / (c[i - 1] - c[i]) * (x[i] - x[i - 1])
