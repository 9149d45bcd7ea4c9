"""The dataset output ``psf_width`` (turb/dataset/psf.py): per pixel, the rms radius of the PSF
that blurred it, and the manifest's ``psf_rms_px``.

References: for blur "mean", the second moment (direct sum over the taps) of the PSF made
here from a closed-form short-exposure OTF written independently of libturb (Kolmogorov
D(r) = C_688 (r/r0)^(5/3) with r0 from an mpmath path integral and C_688 from
tests/reference/optics_reference.py, the clear circular aperture's OTF, the library's tilt
sigma as the model's input) on the plan's blur grid; for blur "random", the second moment of
each pixel's blended PSF, blended in numpy from Simulator.blur_psfs' patches with
tests/reference/blur_random_reference.py's weights; the manifest mean against the map (an
identity). Bad configs are refused before anything is written."""

import math

import numpy as np
import pytest

import turb.dataset as td
from reference import blur_random_reference as rref
from reference import optics_reference as oref

pytest.importorskip("pyarrow")

BASE = {"images": ["chart"], "size": [24, 20], "samples": 2, "frames_per_scene": 1, "seed": 5,
        "scene": {"preset": "fig10", "cn2": {"loguniform": [2e-15, 8e-15]}}, "samples_per_shard": 2,
        "format": "npy", "outputs": ["clean", "distorted", "psf_width"], "simulator_options": {"blur": "mean"}}


def _reference_short_otf(p, wavelength, My, Mx):
    """exp(min(0, -D(r)/2 + 2 pi^2 sigma^2 nu^2)) x diffraction on the (My, Mx) DFT grid."""
    k = 2 * math.pi / wavelength
    L = p.distance
    # spherical-wave r0 = [0.423 k^2 int Cn^2 (1 - z/L)^(5/3) dz]^(-3/5), z from the camera,
    # 0.423 = K_phi / C_688 (= 8 pi^2 A I / C_688, unrounded, as the library uses it)
    _, _, k_phi, c688 = oref.kolmogorov_constants()
    path = oref.path_integral(L, cn2=p.cn2, weight=lambda z: (1 - z / L) ** (5.0 / 3.0))
    r0 = (k_phi / c688 * k * k * path) ** (-3.0 / 5.0)
    fy, fx = np.fft.fftfreq(My), np.fft.fftfreq(Mx)
    nu = np.hypot(fx[None, :], fy[:, None])
    r = wavelength * p.focal_length * nu / p.pixel_pitch
    D = p.focal_length / p.f_number
    x = nu / (D * p.pixel_pitch / (wavelength * p.focal_length))
    xc = np.minimum(x, 1.0)
    diff = np.where(x < 1, 2 / np.pi * (np.arccos(xc) - xc * np.sqrt(1 - xc * xc)), 0.0)
    l = -0.5 * c688 * (r / r0) ** (5.0 / 3.0) + 2 * np.pi ** 2 * p.sigma_px ** 2 * nu ** 2
    return np.exp(np.minimum(l, 0.0)) * diff


def _rms_radius_direct(K, oy, ox):
    """sqrt(sum |o - c|^2 K / sum K) over the 2-D taps K[..., y, x] at offsets (oy[y], ox[x])."""
    Y, X = np.meshgrid(oy, ox, indexing="ij")
    m = K.sum(axis=(-2, -1))
    cy, cx = (K * Y).sum(axis=(-2, -1)) / m, (K * X).sum(axis=(-2, -1)) / m
    var = (K * ((Y - cy[..., None, None]) ** 2 + (X - cx[..., None, None]) ** 2)).sum(axis=(-2, -1)) / m
    return np.sqrt(var)


def _mean_reference_radius(p, wavelength, My, Mx):
    psf = np.real(np.fft.ifft2(_reference_short_otf(p, wavelength, My, Mx)))
    # minimal-image offsets of the periodic kernel, [-M/2, M/2)
    oy = np.array([i if i < My - My // 2 else i - My for i in range(My)], float)
    ox = np.array([i if i < Mx - Mx // 2 else i - Mx for i in range(Mx)], float)
    return float(_rms_radius_direct(psf, oy, ox))


def _random_reference_map(sim, index, H, W):
    """Each pixel's PSF blended from the 4 nearest patches (blur_random_reference's weights),
    then its second moment about its own centroid."""
    P = np.asarray(sim.blur_psfs(index)["psfs"], np.float64)
    py, px, M, _ = P.shape
    sy, sx = sim.blur_info["random"]["spacing"]
    iy0, iy1, fy = rref._weights(H, py, sy)
    ix0, ix1, fx = rref._weights(W, px, sx)
    FY, FX = fy[:, None, None, None], fx[None, :, None, None]
    K = ((1 - FY) * (1 - FX) * P[iy0][:, ix0] + (1 - FY) * FX * P[iy0][:, ix1]
         + FY * (1 - FX) * P[iy1][:, ix0] + FY * FX * P[iy1][:, ix1])
    o = np.arange(M) - M // 2.0
    return _rms_radius_direct(K, o, o)


def test_mean_blur_width_against_an_independent_short_exposure_psf(tmp_path):
    d = str(tmp_path / "m")
    td.generate(dict(BASE, format="exr"), d, workers=0, progress=False)  # EXR: one channel "Y"
    ds = td.open(d)
    for s in ds:
        m = s["meta"]
        w = s["psf_width"]
        assert m["blur"] == "mean" and m["file_psf_width"].endswith(".psf_width.exr")
        assert w.shape == (24, 20, 1) and w.dtype == np.float32
        sim = td.simulator_of(m)
        bi = sim.blur_info
        want = _mean_reference_radius(sim.params, sim.params.wavelength, bi["grid_height"], bi["grid_width"])
        assert 1.0 < want < 30.0  # a blur of a few pixels (fig10-like: lambda/r0 ~ 5-10 px)
        assert np.ptp(w) == 0  # spatially invariant
        assert abs(float(w[0, 0, 0]) - want) < 2e-5 * want
        assert m["psf_rms_px"] == pytest.approx(float(np.mean(w, dtype=np.float64)), rel=1e-12)
    # without psf_width the column is null and no member is written
    d2 = str(tmp_path / "n")
    td.generate(dict(BASE, outputs=["clean", "distorted"]), d2, workers=0, progress=False)
    r = td.open(d2).manifest[0]
    assert r["psf_rms_px"] is None and r["file_psf_width"] is None


def test_mean_blur_width_per_channel_with_wavelengths(tmp_path):
    waves = [610e-9, 550e-9, 465e-9]
    cfg = dict(BASE, samples=1, samples_per_shard=1,
               simulator_options={"blur": "mean", "wavelengths": waves})
    d = str(tmp_path / "c")
    td.generate(cfg, d, workers=0, progress=False)
    s = next(iter(td.open(d)))
    w = s["psf_width"]
    assert w.shape == (24, 20, 3)
    sim = td.simulator_of(s["meta"])
    bi = sim.blur_info
    for c, lam in enumerate(waves):
        want = _mean_reference_radius(sim.params, lam, bi["grid_height"], bi["grid_width"])
        assert abs(float(w[0, 0, c]) - want) < 2e-5 * want, c
    assert len({float(x) for x in w[0, 0]}) == 3  # three wavelengths, three PSFs


def test_random_blur_width_against_a_direct_blend_of_the_patch_psfs(tmp_path):
    cfg = dict(BASE, size=[40, 36], samples=2, simulator_options={"blur": "random"})
    d = str(tmp_path / "r")
    td.generate(cfg, d, workers=0, progress=False)
    maps = []
    for s in td.open(d):
        m = s["meta"]
        w = s["psf_width"]
        assert m["blur"] == "random" and w.shape == (40, 36, 1)
        sim = td.simulator_of(m)
        want = _random_reference_map(sim, m["index"], 40, 36)
        assert np.max(np.abs(w[..., 0] - want)) < 1e-4
        assert np.ptp(w) > 0.05  # spatially varying
        assert m["psf_rms_px"] == pytest.approx(float(np.mean(w, dtype=np.float64)), rel=1e-12)
        maps.append(w)
    assert not np.array_equal(maps[0], maps[1])  # per frame


def test_random_blur_width_of_clips_per_frame(tmp_path):
    n = 2
    cfg = dict(BASE, size=[24, 28], samples=1, samples_per_shard=1, outputs=["clean", "blur", "psf_width"],
               simulator_options={"blur": "random"}, clip={"frames": n, "fps": 30, "wind": [1.0, 0.0]})
    d = str(tmp_path / "v")
    td.generate(cfg, d, workers=0, progress=False)
    s = next(iter(td.open(d)))
    m = s["meta"]
    w = s["psf_width"]
    assert w.shape == (n, 24, 28, 1) and len(m["files_psf_width"]) == n and m["file_psf_width"] is None
    sim = td.simulator_of(m)
    for f in range(n):
        want = _random_reference_map(sim, m["clip_t0"] + f, 24, 28)
        assert np.max(np.abs(w[f, ..., 0] - want)) < 1e-4, f
    assert m["psf_rms_px"] == pytest.approx(float(np.mean([np.mean(x, dtype=np.float64) for x in w])), rel=1e-12)


@pytest.mark.parametrize("opts, extra", [
    ({"blur": "none"}, {}),
    ({"blur": "none"}, {"clip": {"frames": 2, "fps": 30, "wind": [1.0, 0.0]}}),
    ({"depth": {"model": "ground_plane", "camera_height": 1.6, "tilt": 9e-4}}, {}),
])
def test_psf_width_without_a_blur_is_refused_before_any_work(tmp_path, opts, extra):
    cfg = dict(BASE, simulator_options=opts, **extra)
    d = tmp_path / "bad"
    with pytest.raises(td.DatasetConfigError, match=r"outputs.*psf_width.*cannot give"):
        td.generate(cfg, str(d), workers=0, progress=False)
    assert not d.exists()
    with pytest.raises(td.DatasetConfigError, match="psf_width"):
        td.validate_config(cfg)
