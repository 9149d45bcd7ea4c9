"""blur="random", blur_model="physical" with wind (blur_random_flow.c; docs/blur.md, "With wind"): the phase screens
move with the flow's layers. Each check has an independent reference:
- the crossfade of a boiling atmosphere at rest against the documented weights
  cos / sin(pi u / 2), u = (t - e T) / T, T = frame_rate / boiling (an identity);
- a single layer's motion against its closed-form speed in pupil samples,
  v / frame_rate * (8/3)^(3/5) / dx for a constant Cn^2 (the layer's temporal structure function
  equal to the path's: f^(5/3) = \\int Cn^2 / \\int Cn^2 (1 - xi)^(5/3) = 8/3), and its direction
  (a feature drifts with +v, as the tilt layer's image shift does);
- an atmosphere at rest without boiling: one screen for ever (identity);
- the frame average of the PSFs with wind (frames far apart) against turb.mtf "short";
- reproducibility in any order, over threads and plans.
The temporal sharpness correlation against the frozen-flow layered reference is in
test_blur_layered_reference.py."""

import math

import numpy as np
import pytest

import turb
from test_blur_random import _scene  # the constant-Cn^2 scene of a given D/r0


@pytest.fixture(scope="module")
def short():
    """D/r0 = 5, theta0 = 12.7 px: layered screens shared by the patches."""
    return _scene(5.0, 20.0)


@pytest.fixture(scope="module")
def fig10():
    """theta0 = 0.04 px: every patch its own screens."""
    return turb.preset("fig10")


def _raw(sim, t):
    return sim.blur_psfs(t, raw_phase=True, phases=True)["phases"].astype(np.float64)


@pytest.mark.parametrize("which", ["short", "fig10"])
def test_boiling_at_rest_is_the_documented_crossfade(ctx, which, short, fig10):
    """Wind (0, 0), boiling = frame_rate / 8: frames 8 e show screen e alone, and frame 8 e + u
    is cos(pi u / 16) screen e + sin(pi u / 16) screen e + 1, in every patch."""
    p, shape = (short, (24, 40)) if which == "short" else (fig10, (24, 40))
    sim = turb.Simulator(p, shape, context=ctx, blur="random", blur_model="physical", seed=4, wind=(0.0, 0.0), frame_rate=30.0,
                         boiling=30.0 / 8, geometry="paper")
    assert sim.blur_info["random"]["layers"] == (4 if which == "short" else 0)
    a, b = _raw(sim, 24), _raw(sim, 32)
    scale = np.abs(a).max()
    assert scale > 1 and np.abs(a - b).max() > 0.1 * scale  # two different screens
    for u in (1, 3, 6):
        want = math.cos(math.pi * u / 16) * a + math.sin(math.pi * u / 16) * b
        got = _raw(sim, 24 + u)
        assert np.abs(got - want).max() < 1e-5 * scale, u
    # boiling decorrelates: frames a whole life apart share nothing
    c = _raw(sim, 40)
    r = np.corrcoef(a.ravel(), c.ravel())[0, 1]
    assert abs(r) < 0.5


@pytest.mark.parametrize("which", ["short", "fig10"])
def test_at_rest_without_boiling_the_blur_is_frozen(ctx, which, short, fig10):
    p = short if which == "short" else fig10
    sim = turb.Simulator(p, (24, 40), context=ctx, blur="random", blur_model="physical", seed=4, wind=(0.0, 0.0), geometry="paper")
    a = sim.blur_psfs(0)["psfs"]
    assert np.array_equal(sim.blur_psfs(17)["psfs"], a)
    assert np.array_equal(sim.blur_psfs(123456789)["psfs"], a)
    assert "one screen for ever" in sim.plan_report()


@pytest.mark.parametrize("axis", [0, 1])
def test_one_layer_moves_with_its_wind(ctx, fig10, axis):
    """One layer (the whole path): the raw phase of frame t + 1 is frame t's moved by
    d = v / frame_rate * (8/3)^(3/5) / dx pupil samples along the wind. v is chosen for d = 3."""
    probe = turb.Simulator(fig10, (20, 20), context=ctx, blur="random", blur_model="physical", seed=2, wind=(0.01, 0.0), layers=1,
                           geometry="paper")
    dx = probe.blur_info["random"]["pupil_dx"]
    fr, d = 30.0, 3
    v = d * fr * dx / (8 / 3) ** 0.6
    wind = (v, 0.0) if axis == 1 else (0.0, v)
    sim = turb.Simulator(fig10, (20, 20), context=ctx, blur="random", blur_model="physical", seed=2, wind=wind, layers=1, frame_rate=fr,
                         geometry="paper")
    assert sim.blur_info["random"]["pupil_dx"] == dx
    P = sim.blur_psfs(0, phases=True)["pupil"] > 0
    B = P.shape[0]
    yy, xx = np.mgrid[0:B, 0:B].astype(np.float64)
    for t in (5, 6):
        a, b = _raw(sim, t)[0, 0], _raw(sim, t + 1)[0, 0]
        res = {}
        for s in range(-5, 6):
            # b(x) against alpha a(x - s) + piston + tilt over the samples both pupils hold (the fit
            # absorbs the crossfade's small change of weights, whose low orders are large in a raw phase)
            lo, hi = max(s, 0), B + min(s, 0)
            cut = (slice(None), slice(lo, hi)) if axis == 1 else (slice(lo, hi), slice(None))
            src = (slice(None), slice(lo - s, hi - s)) if axis == 1 else (slice(lo - s, hi - s), slice(None))
            m = P[cut] & P[src]
            bb, aa = b[cut][m], a[src][m]
            A = np.stack([aa, np.ones_like(aa), xx[cut][m], yy[cut][m]], 1)
            c = np.linalg.lstsq(A, bb, rcond=None)[0]
            res[s] = np.mean((bb - A @ c) ** 2)
        best = min(res, key=res.get)
        assert best == d, (t, res)
        assert res[d] < 0.3 * min(res[d - 1], res[d + 1]), res


@pytest.mark.parametrize("t", [5, 10 ** 6])
def test_keyed_patch_screens_translate_rigidly_at_any_frame(ctx, fig10, t):
    """Independent patch screens (fig10) are position-keyed (blur_random_keyed.c): with one layer
    moving d = 3 samples per frame along x and no boiling, frame t + 1's raw phase is frame t's
    moved by exactly 3 samples, also a million frames on (no wrap, no epoch crossfade)."""
    probe = turb.Simulator(fig10, (20, 20), context=ctx, blur="random", blur_model="physical", seed=2, wind=(0.01, 0.0), layers=1,
                           geometry="paper")
    dx = probe.blur_info["random"]["pupil_dx"]
    v = 3 * 30.0 * dx / (8 / 3) ** 0.6
    sim = turb.Simulator(fig10, (20, 20), context=ctx, blur="random", blur_model="physical", seed=2, wind=(v, 0.0), layers=1,
                         frame_rate=30.0, geometry="paper")
    assert "position-keyed" in sim.plan_report()
    P = sim.blur_psfs(0, phases=True)["pupil"] > 0
    a, b = _raw(sim, t), _raw(sim, t + 1)  # (patches_y, patches_x, B, B)
    m = P[:, 3:] & P[:, :-3]
    scale = np.abs(a).max()
    assert np.abs(b[..., :, 3:][..., m] - a[..., :, :-3][..., m]).max() < 1e-5 * scale
    # the patches are independent draws (the tilt-removed phases: a raw phase is mostly its tilt)
    c = sim.blur_psfs(t, phases=True)["phases"].astype(np.float64)
    assert abs(np.corrcoef(c[0, 0][P], c[0, 1][P])[0, 1]) < 0.3


def test_residual_variance_with_wind_is_nolls(ctx, fig10):
    """Position-keyed patch screens (fig10, wind): the piston- and tilt-removed residual phase
    variance over the pupil against Noll's 0.134 (D/r0)^(5/3), frames 1000 apart (the layers have
    moved > 10^4 samples, beyond the kernel's reach: independent draws); 3 MC sigma + 3 %, as
    test_blur_random.py's check without wind (the kernel's cut at two pupils: +2.2 % exactly)."""
    sim = turb.Simulator(fig10, (48, 48), context=ctx, blur="random", blur_model="physical", seed=6, wind=(0.5, 0.2), geometry="paper")
    v = []
    for f in range(20):
        d = sim.blur_psfs(1000 * f, phases=True)
        P = d["pupil"] > 0
        ph = d["phases"].reshape(-1, *P.shape).astype(np.float64)
        v.append(ph[:, P].var(1))
    v = np.array(v)
    want = 0.134 * fig10.d_over_r0 ** (5 / 3)
    err = v.std(ddof=1) / np.sqrt(v.size) / want
    rel = v.mean() / want - 1
    print("rel", rel, "mc", err)
    assert abs(rel) < 3 * err + 0.03


def test_reproducible_in_any_order_with_wind(ctx, short, fig10):
    img = np.random.default_rng(2).random((32, 40, 3)).astype(np.float32)
    kw = dict(context=ctx, blur="random", blur_model="physical", seed=9, wind=(3.0, -1.0), geometry="paper")
    sim = turb.Simulator(short, (32, 40), **kw)
    a5 = sim.render(img, 5)
    a2 = sim.render(img, 2)
    assert np.array_equal(sim.render(img, 5), a5)
    streamed = [f for _, f in sim.frames(img, 4, start=2)]
    assert np.array_equal(streamed[0], a2) and np.array_equal(streamed[3], a5)
    p40 = sim.blur_psfs(40)["psfs"]  # another epoch, then back
    assert np.array_equal(sim.blur_psfs(5)["psfs"], turb.Simulator(short, (32, 40), **kw).blur_psfs(5)["psfs"])
    assert np.array_equal(sim.blur_psfs(40)["psfs"], p40)
    assert np.abs(sim.blur_psfs(5)["psfs"] - sim.blur_psfs(6)["psfs"]).max() > 1e-4
    assert np.abs(sim.blur_psfs(5, seed=10)["psfs"] - sim.blur_psfs(5)["psfs"]).max() > 1e-3
    q = turb.Simulator(fig10, (17, 70), **kw).blur_psfs(7)["psfs"]
    for n in (1, 3):
        tctx = turb.Context(blur_threads=n)
        kn = dict(kw, context=tctx)
        assert np.array_equal(turb.Simulator(fig10, (17, 70), **kn).blur_psfs(7)["psfs"], q)
        assert np.array_equal(turb.Simulator(short, (32, 40), **kn).render(img, 5), a5)


def _otf(psfs):
    return np.real(np.fft.fft2(np.fft.ifftshift(psfs, axes=(-2, -1))))


def test_frame_average_with_wind_is_the_mean_psf(ctx, fig10):
    """Frames 1000 apart (independent epochs): the frame-average OTF against turb.mtf "short"
    (as test_blur_random.py's test without wind)."""
    sim = turb.Simulator(fig10, (48, 48), context=ctx, blur="random", blur_model="physical", seed=5, wind=(0.5, 0.2), geometry="paper")
    M = sim.blur_info["random"]["support"]
    otfs = np.array([_otf(sim.blur_psfs(1000 * f)["psfs"].astype(np.float64)).mean((0, 1)) for f in range(60)])
    k = np.fft.fftfreq(M)
    nx, ny = np.meshgrid(k, k)
    want = turb.mtf(np.stack([nx, ny], -1), fig10, "short")
    mean, se = otfs.mean(0), otfs.std(0, ddof=1) / np.sqrt(len(otfs))
    sel = (np.hypot(nx, ny) > 0) & (se > 0)
    z = (mean - want)[sel] / se[sel]
    print("chi2/dof", np.mean(z ** 2), "max |z|", np.abs(z).max(), "max abs", np.abs(mean - want).max())
    assert np.mean(z ** 2) < 1.6
    assert np.abs(z).max() < 5


def test_bad_input_with_wind(ctx, short):
    with pytest.raises(ValueError, match="layers"):
        turb.Simulator(short, (16, 16), context=ctx, blur="random", blur_model="physical", wind=(1.0, 0.0), layers=17)
    with pytest.raises(ValueError, match="boiling"):
        turb.Simulator(short, (16, 16), context=ctx, blur="random", blur_model="physical", wind=(1.0, 0.0), boiling=-1.0)
    sim = turb.Simulator(short, (16, 16), context=ctx, blur="random", blur_model="physical", wind=(1.0, 0.0), geometry="paper")
    with pytest.raises(ValueError, match="index"):
        sim.blur_psfs(-1)
    # a frame far in the future is still finite and sums to 1
    ps = sim.blur_psfs(2 ** 50)["psfs"]
    assert np.all(np.isfinite(ps)) and np.allclose(ps.sum((2, 3)), 1, atol=1e-5)
