"""blur="mean" on the DCT path leaves out the frequency columns whose OTF is below 1e-7
(blur.c BLUR_BAND_CUT, fft_fftw_dct.c's band limit). Checked here against references that do
not go through the library's blur:

- the exact full-mirror blur in numpy float64 (tests/reference/blur_reference.py, no cut) at
  square, non-square, prime, tiny and PSF-wider-than-the-image sizes;
- the DCT-II eigenvectors: the half-sample mirror of x_j = cos(pi k (j + 1/2) / W) is a pure
  tone at k / 2W cycles/px, so the exact blur of that image is T(k / 2W, 0) x (turb.mtf, tested
  against quadrature in test_optics.py). A tone inside the band keeps its factor, one beyond
  it comes out 0 (its exact factor is below the cut);
- the band itself from turb.mtf on the full mirror's frequencies, by the rule of the cut."""

import numpy as np
import pytest

import turb
from reference import blur_reference as bref

CUT = 1e-7


def _short(p):
    return lambda nx, ny: turb.mtf(np.stack([nx, ny], -1), p, "short")


@pytest.fixture(scope="module")
def dctx():
    try:
        return turb.Context(fft="fftw")
    except turb.UnsupportedError:
        pytest.skip("libturb built without FFTW (-DTURB_WITH_FFTW=OFF): no DCT path")


def _band(p, H, W):
    """(first left-out column, largest OTF left out) by the rule: columns kx (frequency
    kx / 2W) whose OTF is below CUT at every ky / 2H go, from the top down to the first that
    holds a value >= CUT."""
    kx, ky = np.meshgrid(np.arange(W) / (2.0 * W), np.arange(H) / (2.0 * H), indexing="ij")
    T = turb.mtf(np.stack([kx, ky], -1), p, "short")  # (W, H)
    keep = np.nonzero((T >= CUT).any(axis=1))[0]
    band = max(1, keep.max() + 1) if keep.size else 1
    return band, float(T[band:].max()) if band < W else 0.0


@pytest.mark.parametrize("shape", [(96, 128), (127, 131), (61, 200), (200, 61), (7, 5), (20, 24)])
def test_band_limited_blur_against_exact_numpy(dctx, shape):
    """Max abs error against the exact float64 full-mirror blur (no cut) below 3e-6 for values
    in [0, 1] (the DCT path's float32 rounding, as before the cut), 1 and 3 channels; fig10
    and D/r0 = 50 (the PSF wider than the image at 20 x 24 and 7 x 5)."""
    fig10 = turb.preset("fig10")
    for p in (fig10, fig10.replace(cn2=fig10.cn2 * (50 / fig10.d_over_r0) ** (5 / 3))):
        sim = turb.Simulator(p, shape, context=dctx, blur="mean", seed=3, measure_error=False, geometry="paper")
        info = sim.blur_info
        assert (info["grid_height"], info["grid_width"]) == (2 * shape[0], 2 * shape[1])
        band, dropped = _band(p, *shape)
        assert info["dropped_otf"] == pytest.approx(dropped, rel=1e-5, abs=1e-12)
        assert info["dropped_otf"] < CUT
        rng = np.random.default_rng(shape[0])
        for c in (1, 3):
            img = rng.random(shape + (c,)).astype(np.float32)
            warped = sim.render(img, 2, stages=("warp",))
            want = bref.blur(warped, _short(p), 2 * shape[0], 2 * shape[1])
            got = sim.render(img, 2)
            assert np.max(np.abs(got - want)) < 3e-6
        sim.close()


def test_fig10_leaves_out_a_third_of_the_columns(dctx):
    """At fig10 the OTF is below 1e-7 beyond 0.33 cycles/px: at 256 x 320 the columns from
    kx = 2W x 0.33 = 213 on are left out, and the report says so."""
    p = turb.preset("fig10")
    band, dropped = _band(p, 256, 320)
    assert 0.6 < band / 320 < 0.7 and 0 < dropped < CUT
    sim = turb.Simulator(p, (256, 320), context=dctx, blur="mean", measure_error=False, geometry="paper")
    assert sim.blur_info["dropped_otf"] == pytest.approx(dropped, rel=1e-5)
    assert f"frequency columns {band}..319 of 320 left out" in sim.plan_report()


def test_tones_inside_the_band_keep_their_factor_and_beyond_it_vanish(dctx):
    """x_j = cos(pi k (j + 1/2) / W), constant down the columns: the exact blur is
    T(k / 2W, 0) x. Inside the band (T from 0.9 down to 1e-6) the output is that to 2e-7
    absolute (float32 rounding of a unit tone); beyond the band the exact factor is below the
    cut and the output is 0 to the same rounding."""
    p = turb.preset("fig10")
    H, W = 32, 400
    band, dropped = _band(p, H, W)
    sim = turb.Simulator(p, (H, W), context=dctx, blur="mean", measure_error=False, geometry="paper")
    j = np.arange(W)
    inside = [k for k in range(1, band) if turb.mtf([[k / (2 * W), 0]], p, "short")[0] > 1e-6]
    assert len(inside) > 100
    for k in inside[:: len(inside) // 12] + [inside[-1], band, band + 7, W - 1]:
        x = np.cos(np.pi * k * (j + 0.5) / W)
        img = np.repeat(x[None, :, None], H, axis=0).astype(np.float32)
        out = sim.render(img, 0, stages=("blur",))
        t = float(turb.mtf([[k / (2 * W), 0]], p, "short")[0])
        want = (t if k < band else 0.0) * img.astype(np.float64)
        assert np.max(np.abs(out - want)) < 2e-7, (k, t)
        if k >= band:
            assert t < CUT  # what the cut left out was below it


def test_nothing_left_out_when_the_psf_is_narrow(dctx):
    """Diffraction only (Cn^2 = 0): the OTF is above 1e-7 over the whole band, so every column
    is filtered (dropped_otf 0) and the frame is the exact blur."""
    p = turb.preset("fig10").replace(cn2=0.0)
    sim = turb.Simulator(p, (40, 56), context=dctx, blur="mean", measure_error=False, geometry="paper")
    assert sim.blur_info["dropped_otf"] == 0
    assert "left out" not in sim.plan_report()
    img = np.random.default_rng(9).random((40, 56, 3)).astype(np.float32)
    want = bref.blur(img, _short(p), 80, 112)
    assert np.max(np.abs(sim.render(img, 0) - want)) < 3e-6
