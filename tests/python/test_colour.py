"""Colour (docs/colour.md): one wavelength per channel for the blur, the tilt shared.

References, independent of the per-channel blur path:
- turb.mtf at each channel's wavelength (its long exposure, its diffraction), checked
  against closed forms in test_optics.py;
- the direct numpy blur of tests/reference/blur_reference.py with the consistent short
  exposure written out from those: SE_c = min(diffraction_c, LE_c / exp(-2 pi^2 sigma^2 nu^2)),
  sigma the shared tilt's;
- Monte Carlo: the frame average of a warped and blurred image is the image seen through
  the long-exposure OTF (E[img(x + d)] is the image convolved with the tilt's pdf), so each
  channel's frame-averaged MTF must be its own LE_c.
"""

import numpy as np
import pytest

import turb
from reference import blur_reference as bref

RGB = (610e-9, 550e-9, 465e-9)


@pytest.fixture(scope="module")
def fig10():
    return turb.preset("fig10")


def _se_shared(p_c, sigma):
    def otf(nx, ny):
        nu = np.stack([nx, ny], -1)
        n2 = nx ** 2 + ny ** 2
        le = turb.mtf(nu, p_c, "long")
        diff = turb.mtf(nu, p_c, "diffraction")
        return np.minimum(diff, le / np.exp(-2 * np.pi ** 2 * sigma ** 2 * n2))
    return otf


def test_one_wavelength_for_all_is_bit_for_bit(ctx, fig10):
    rng = np.random.default_rng(3)
    img = rng.random((40, 36, 3)).astype(np.float32)
    ref = turb.Simulator(fig10, (40, 36), context=ctx, blur="mean", seed=2, geometry="paper").render(img, 4)
    lam = fig10.wavelength
    same = turb.Simulator(fig10, (40, 36), context=ctx, blur="mean", seed=2, wavelengths=(lam, lam, lam), geometry="paper")
    np.testing.assert_array_equal(same.render(img, 4), ref)
    assert "colour" in same.plan_report()
    none = turb.Simulator(fig10, (40, 36), context=ctx, blur="mean", seed=2, geometry="paper")
    assert none.wavelengths is None and "colour" not in none.plan_report()


@pytest.mark.parametrize("lams", [RGB, (610e-9, 550e-9, 610e-9, 465e-9)])
def test_each_channel_is_blurred_at_its_wavelength(ctx, fig10, lams):
    """Against numpy on the tilt-only frame: channel c with SE at lambda_c and the shared sigma
    (also with a repeated wavelength, whose channels share a transform)."""
    shape = (48, 40)
    c = len(lams)
    sim = turb.Simulator(fig10, shape, context=ctx, blur="mean", seed=5, wavelengths=lams, geometry="paper")
    tilt = turb.Simulator(fig10, shape, context=ctx, blur="none", seed=5, geometry="paper")
    info = sim.blur_info
    img = np.repeat(np.random.default_rng(2).random(shape + (1,)).astype(np.float32), c, axis=2)
    warped = tilt.render(img, 7)
    got = sim.render(img, 7)
    sigma = sim.sigma_px
    for k, lam in enumerate(lams):
        p_c = fig10.replace(wavelength=lam)
        want = bref.blur(warped[..., k:k + 1], _se_shared(p_c, sigma), info["grid_height"], info["grid_width"])
        assert np.max(np.abs(got[..., k] - want[..., 0])) < 3e-6, k
    # one image in every channel: at fig10 (D/r0 = 17, seeing-limited) red is the sharper: its
    # PSF width lambda/r0 goes as lambda^(-1/5) (r0 ~ lambda^(6/5)); diffraction (~ lambda)
    # would reverse that only near the diffraction limit
    hi = lambda a: np.abs(np.fft.fft2(a)[5:15, 5:15]).sum()
    assert hi(got[..., 0]) > hi(got[..., c - 1])


def test_frame_averaged_mtf_per_channel_is_its_long_exposure(ctx, fig10):
    """Points seen through tilt + per-channel blur, averaged over 300 frames: per channel the
    frame-averaged transfer function against turb.mtf(kind="long") at that channel's
    wavelength (times the scatter splat's tent sinc^2, as in test_blur.py), within Monte
    Carlo error. The channels' LEs differ by less than that error per frequency, but the tilt
    is shared, so the per-frame difference of two channels has a far smaller error: its mean
    must be LE_c - LE_o, and it is far from 0 (one blur for all)."""
    H = W = 128
    rng = np.random.default_rng(7)
    img1 = np.zeros((H, W), np.float32)
    ys, xs = rng.integers(40, 88, 24), rng.integers(40, 88, 24)
    img1[ys, xs] = 1.0
    img = np.repeat(img1[..., None], 3, axis=2)
    # D/r0 scaled down so that diffraction (the strongly chromatic part) is visible in the band
    p = fig10.replace(cn2=fig10.cn2 * 0.15)
    sim = turb.Simulator(p, (H, W), context=ctx, blur="mean", seed=11, wavelengths=RGB, geometry="paper")
    F0 = np.fft.fft2(img1)
    fy, fx = np.fft.fftfreq(H), np.fft.fftfreq(W)
    NX, NY = np.meshgrid(fx, fy)
    nu = np.hypot(NX, NY)
    band = (nu > 0.02) & (nu < 0.16)
    band &= np.abs(F0) > 0.3 * np.abs(F0[band]).max()
    n = 300
    R = np.empty((n, 3, band.sum()))
    for i, (_, f) in enumerate(sim.frames(img, n)):
        for c in range(3):
            R[i, c] = (np.fft.fft2(f[..., c])[band] / F0[band]).real
    tent = (np.sinc(NX) * np.sinc(NY))[band] ** 2
    le = [turb.mtf(nu[band], p.replace(wavelength=lam), "long") * tent for lam in RGB]
    est, err = R.mean(0), R.std(0, ddof=1) / np.sqrt(n)
    for c in range(3):
        z = (est[c] - le[c]) / err[c]
        print(f"channel {c} ({RGB[c] * 1e9:.0f} nm) over {band.sum()} frequencies: chi2/dof "
              f"{np.mean(z ** 2):.2f}, |z| < 3 for {np.mean(np.abs(z) < 3):.3f}")
        assert np.mean(np.abs(z) < 3) > 0.97
        assert np.mean(z ** 2) < 2.0
    for c, o in [(0, 1), (0, 2), (1, 2)]:
        d = R[:, c] - R[:, o]
        dm, de = d.mean(0), d.std(0, ddof=1) / np.sqrt(n)
        z = (dm - (le[c] - le[o])) / de
        z0 = dm / de
        print(f"channels {c} - {o}: chi2/dof {np.mean(z ** 2):.2f} against LE_c - LE_o, {np.mean(z0 ** 2):.0f} "
              f"against one blur for all; median |LE_c - LE_o| {np.median(np.abs(le[c] - le[o])):.4f}, "
              f"median error {np.median(de):.5f}")
        # measured 0.8-2.6 over seeds 11, 12 and both warps (the paired error is 20x smaller
        # than the single channel's, so the tilt's small departures from a Gaussian of the
        # target sigma begin to show); one blur for all gives > 1000
        assert np.mean(z ** 2) < 3.5
        assert np.mean(z0 ** 2) > 100


def test_bad_wavelengths(ctx, fig10):
    with pytest.raises(ValueError, match=r"wavelengths: 0 given, must be 1\.\.16"):
        turb.Simulator(fig10, (16, 16), context=ctx, wavelengths=(), geometry="paper")
    with pytest.raises(ValueError, match=r"wavelengths: 17 given"):
        turb.Simulator(fig10, (16, 16), context=ctx, wavelengths=[5e-7] * 17, geometry="paper")
    with pytest.raises(ValueError, match=r"wavelengths\[1\] = -5e-07 m: must be in \(0, 1e-3\]"):
        turb.Simulator(fig10, (16, 16), context=ctx, wavelengths=(5e-7, -5e-7), geometry="paper")
    with pytest.raises(ValueError, match=r"wavelengths\[0\] = 550.0 m"):
        turb.Simulator(fig10, (16, 16), context=ctx, wavelengths=(550.0,), geometry="paper")  # nm by mistake
    with pytest.raises(ValueError, match=r"wavelengths\[0\] = nan"):
        turb.Simulator(fig10, (16, 16), context=ctx, wavelengths=(float("nan"),), geometry="paper")
    with pytest.raises(TypeError, match=r"wavelengths must be a sequence"):
        turb.Simulator(fig10, (16, 16), context=ctx, wavelengths="rgb", geometry="paper")
    with pytest.raises(TypeError, match=r"wavelengths\[0\] must be a real number"):
        turb.Simulator(fig10, (16, 16), context=ctx, wavelengths=("red",), geometry="paper")
    with pytest.raises(ValueError, match=r'wavelengths with blur="random"'):
        turb.Simulator(fig10, (16, 16), context=ctx, blur="random", blur_model="physical", wavelengths=RGB, geometry="paper")
    sim = turb.Simulator(fig10, (16, 16), context=ctx, wavelengths=RGB, geometry="paper")
    with pytest.raises(ValueError, match=r"image has 1 channel\(s\): the simulator's wavelengths give 3"):
        sim.render(np.zeros((16, 16), np.float32), 0)
    with pytest.raises(ValueError, match=r"image has 4 channel"):
        next(sim.frames(np.zeros((16, 16, 4), np.float32), 2))
    # the C check behind it (a binding that skips Python's)
    plan = sim._plan
    with pytest.raises(turb.InvalidArgumentError, match=r"channels = 2: the plan's opts.wavelengths give 3"):
        plan.render(0, 0, np.zeros((16, 16, 2), np.float32), 0)
