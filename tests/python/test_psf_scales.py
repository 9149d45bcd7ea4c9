"""The planner's spatial scales of the short-exposure PSF (libturb/src/physics/psf_scales.c) and
blur="random", blur_model="physical"'s pooled layout (blur_subpixel.c, kernels/blur_subpixel.cl); docs/blur.md
"Spatial scales".

Independent references: the scales' integrals by scipy quadrature and root finding (not the
library's midpoint sums and bisection); the blend's half-correlation by Monte Carlo; the
layered-pupil reference's measured half-decorrelation lengths (docs/blur.md) for the model's
agreement; the pooled device sum against a float64 numpy direct sum written from the
documented hash (tests/reference/blur_pooled_reference.py)."""

import math

import numpy as np
import pytest
from scipy import integrate, optimize, special

import turb
from reference import blur_layered_measure as bm
from reference import blur_pooled_reference as pref
from reference import layered_pupil as lp

K_SCALE = 1.14  # psf_scales.c: fitted to the long-focal reference's ~10 px (the one fitted number)


def _scales(params):
    return turb.Simulator(params, (16, 16), geometry="paper", blur="mean").blur_info["scales"]


def _overlap(u):
    u = min(abs(u), 1.0)
    return 2 / math.pi * (math.acos(u) - u * math.sqrt(1 - u * u))


def _c_point(d, kappa_px):
    # \int (1 - xi)^{5/3} A(kappa d xi / (1 - xi))^2 dxi / (3/8), constant Cn^2
    f = lambda xi: (1 - xi) ** (5 / 3) * _overlap(kappa_px * d * xi / (1 - xi)) ** 2  # noqa: E731
    brk = 1 / (1 + kappa_px * d) if d > 0 else 1.0  # A = 0 beyond the kink u = 1
    return integrate.quad(f, 0, brk, limit=200, epsabs=1e-11)[0] / 0.375


def _c_box(d, kappa_px, n=6):
    o = (np.arange(n) + 0.5) / n - 0.5
    acc = 0.0
    for ax in o:
        for bx in o:
            for ay in o:
                for by in o:
                    acc += _c_point(math.hypot(d + ax - bx, ay - by), kappa_px)
    return acc / n ** 4


def _kappa_px(p):
    fd = p.focal_length / p.f_number / p.distance * p.focal_length / p.pixel_pitch
    return K_SCALE * math.sqrt(p.d_over_r0) / fd, fd


@pytest.mark.parametrize("name", ["fig10", "fig11"])
def test_scales_against_quadrature(name):
    p = turb.preset(name)
    s = _scales(p)
    kp, fd = _kappa_px(p)
    assert abs(s["footprint_px"] / fd - 1) < 1e-12
    half = optimize.brentq(lambda d: _c_point(d, kp) - 0.5, 1e-3, 100, xtol=1e-8)
    assert abs(s["decorrelation_px"] / half - 1) < 0.01  # 128 midpoint cells of the path
    c0 = _c_box(0, kp, n=4)  # 4 x 4: quadrature cost; the library's 6 x 6 is checked against it below
    assert abs(s["n_eff"] * c0 - 1) < 0.08
    # the speckle CV: Hankel transform of turb.mtf(short) and the radial integrals by quad
    R = 0.5 * p.wavelength / p.r0 * p.focal_length / p.pixel_pitch
    nuc = p.focal_length / p.f_number * p.pixel_pitch / (p.wavelength * p.focal_length)
    nus = np.linspace(0, min(nuc, math.sqrt(0.5)), 1201)
    Tn = np.asarray(turb.mtf(nus, p, "short"), float).ravel()
    I = lambda r: integrate.simpson(2 * math.pi * Tn * special.j0(2 * math.pi * nus * r) * nus, x=nus)  # noqa: E731
    a = lambda r: I(r) * math.exp(-r * r / (2 * R * R))  # noqa: E731
    s1 = integrate.quad(lambda r: 2 * math.pi * r * a(r), 0, 6 * R, limit=200)[0]
    s2 = integrate.quad(lambda r: 2 * math.pi * r * a(r) ** 2, 0, 6 * R, limit=200)[0]
    cv = math.sqrt(s2 / (s1 * s1 * math.pi * nuc * nuc / 4)) * (1 - math.exp(-0.134 * p.d_over_r0 ** (5 / 3)))
    print(name, s, "quad half", half, "cv", cv, "n_eff(4x4)", 1 / c0)
    assert abs(s["sharpness_cv"] / cv - 1) < 0.02
    assert abs(s["pixel_sharpness_cv"] - s["sharpness_cv"] / math.sqrt(s["n_eff"])) < 1e-12


def test_pixel_decorrelation_against_quadrature():
    p = turb.preset("fig10")
    s = _scales(p)
    kp, _ = _kappa_px(p)
    c0 = _c_box(0, kp)
    half = optimize.brentq(lambda d: _c_box(d, kp) / c0 - 0.5, 0.3, 5, xtol=1e-4)
    print(s["pixel_decorrelation_px"], half, s["n_eff"], 1 / c0)
    assert abs(s["pixel_decorrelation_px"] / half - 1) < 0.01
    assert abs(s["n_eff"] * c0 - 1) < 0.01


# the layered reference's half-decorrelation of pixel-wide sources (docs/blur.md: 20 x 17 px at the
# fig presets, 200 x 49 px at the long-focal scene) and the model's stated error: the long-focal
# number is the one the constant is fitted to; fig10 / fig11 within 15 %, fig12 is 38 % long
REFERENCE_HALF = {"fig10": (1.1, 0.15), "fig11": (1.8, 0.15), "fig12": (0.8, 0.45), "long_focal": (10.0, 0.05)}


@pytest.mark.parametrize("name", sorted(REFERENCE_HALF))
def test_decorrelation_agrees_with_the_layered_reference(name):
    p = bm.turb_params(lp.long_focal_scene()) if name == "long_focal" else turb.preset(name)
    ref, err = REFERENCE_HALF[name]
    got = _scales(p)["pixel_decorrelation_px"]
    print(name, got, ref)
    assert abs(math.log(got / ref)) < err


def test_blend_half_correlation_by_monte_carlo(ctx):
    # the pooled lattice's spacing is l / h with h the half-correlation of the normalised bilinear
    # blend of i.i.d. nodes: check h through the planner's numbers, by Monte Carlo of the blend
    sim = turb.Simulator(turb.preset("fig10"), (64, 96), geometry="paper", blur="random", blur_model="physical", context=ctx)
    ri, sc = sim.blur_info["random"], sim.blur_info["scales"]
    h = sc["pixel_decorrelation_px"] / ri["cell_spacing"]
    rng = np.random.default_rng(4)
    n, reps = 400, 400
    x = rng.random(reps)[:, None] + np.arange(0, 40, 1 / 8)[None]  # positions in cells
    nodes = rng.standard_normal((reps, 64))

    def blend(xx):
        i = np.floor(xx).astype(int)
        f = xx - i
        r = np.arange(reps)[:, None]
        return ((1 - f) * nodes[r, i] + f * nodes[r, i + 1]) / np.sqrt((1 - f) ** 2 + f ** 2)

    a, b = blend(x), blend(x + h)
    c = np.mean(a * b) / math.sqrt(np.mean(a * a) * np.mean(b * b))
    print("h", h, "corr", c)
    assert abs(c - 0.5) < 0.02
    del n


def test_layouts(ctx):
    # fig10: pool PSFs on a lattice at the physical scale; n_eff >= 1 shrinks the deviations
    ri = turb.Simulator(turb.preset("fig10"), (40, 48), geometry="paper", blur="random", blur_model="physical", context=ctx).blur_info["random"]
    assert ri["layout"] == "pooled" and ri["cell_spacing"] >= 1 and 0 < ri["pixel_shrink"] <= 1
    assert ri["patches"] == (17, 17)
    # Cn^2 = 0: one PSF everywhere, the patch layout; the scales say nothing decorrelates
    p0 = turb.preset("fig10").replace(cn2=0.0)
    s = turb.Simulator(p0, (24, 24), geometry="paper", blur="random", blur_model="physical", context=ctx)
    assert s.blur_info["random"]["layout"] == "patches"
    assert math.isinf(s.blur_info["scales"]["decorrelation_px"]) and s.blur_info["scales"]["n_eff"] == 1


def test_report_says_when_the_patch_cap_makes_the_grid_coarser_than_the_design(ctx):
    """The patch layout's design is a grid half a pixel decorrelation length apart; where the
    17 x 17 cap makes it coarser the report says so (long focal: 9.85 px, so 4.92 px; with wind
    at 256^2 the patches are 15.9 px apart). At 64 x 96 the design fits (4.85 / 4.75 px)."""
    p = bm.turb_params(lp.long_focal_scene())
    fits = turb.Simulator(p, (64, 96), blur="random", blur_model="physical", context=ctx)
    coarse = turb.Simulator(p, (256, 256), blur="random", blur_model="physical", wind=(0.5, 0.0), frame_rate=30.0,
                            context=ctx)
    half = 0.5 * coarse.blur_info["scales"]["pixel_decorrelation_px"]
    assert fits.blur_info["random"]["layout"] == coarse.blur_info["random"]["layout"] == "patches"
    assert max(fits.blur_info["random"]["spacing"]) < half < max(coarse.blur_info["random"]["spacing"])
    assert "coarser than" not in fits.plan_report()
    r = coarse.plan_report()
    assert f"patches {max(coarse.blur_info['random']['spacing']):.3g} px apart: coarser than the {half:.3g} px" in r
    assert "the blend over-correlates the blur within a spacing" in r
    # the rest of the blur's report survives the longer sentence (its last part, the convolution's)
    assert "PSFs made on the" in r and "convolution by 289 patch tiles" in r


def test_pooled_device_sum_against_numpy(ctx):
    p = turb.preset("fig10")
    for shape in [(20, 24), (7, 9)]:
        sim = turb.Simulator(p, shape, context=ctx, geometry="paper", blur="random", blur_model="physical", seed=11)
        none = turb.Simulator(p, shape, context=ctx, geometry="paper", blur="none", seed=11)
        ri = sim.blur_info["random"]
        assert ri["layout"] == "pooled"
        mean = pref.mean_psf(p, ri["support"])
        rng = np.random.default_rng(3)
        for c in (1, 3):
            img = rng.random(shape + (c,)).astype(np.float32)
            got = sim.render(img, 3)
            want = pref.blur(none.render(img, 3), sim.blur_psfs(3)["psfs"], mean, ri, 11, 3)
            print(shape, c, np.abs(got - want).max())
            assert np.abs(got - want).max() < 2e-5
        const = np.full(shape + (3,), 0.37, np.float32)
        assert np.abs(sim.render(const, 4) - 0.37).max() < 2e-6


def test_pooled_frames_are_pure_functions_of_seed_and_index(ctx):
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (24, 32), geometry="paper", blur="random", blur_model="physical", seed=9, context=ctx)
    img = np.random.default_rng(2).random((24, 32, 3)).astype(np.float32)
    a5 = sim.render(img, 5)
    a2 = sim.render(img, 2)
    assert np.array_equal(sim.render(img, 5), a5)
    assert np.array_equal(turb.Simulator(p, (24, 32), geometry="paper", blur="random", blur_model="physical", seed=9, context=ctx).render(img, 5), a5)
    assert not np.array_equal(a2, a5)
    # the frame's keys and lattice offset differ between frames and seeds
    assert pref.frame_keys(9, 2) != pref.frame_keys(9, 5) != pref.frame_keys(10, 5)


def test_pooled_sharpness_pixel_psfs_are_convex(ctx):
    # every applied PSF is a convex combination of PSFs: sums to 1 and has no new negative taps
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (32, 48), geometry="paper", blur="random", blur_model="physical", seed=2, context=ctx)
    K = bm.library_psfs(sim, 1, 16, np.arange(48))
    assert np.allclose(K.sum((-2, -1)), 1, atol=1e-5)
    d = sim.blur_psfs(1)["psfs"]
    assert K.min() >= min(d.min(), pref.mean_psf(p, d.shape[-1]).min()) - 1e-7


# ---- what auto picks (docs/blur.md "What auto picks") ----------------------------------------

@pytest.mark.parametrize("name", ["fig10", "fig11", "fig12"])
def test_auto_unchanged_and_auto_random_at_the_presets(name):
    p = turb.preset(name)
    sim = turb.Simulator(p, (32, 32), geometry="paper", blur="auto")
    assert sim.blur == "mean"  # the default's frames are unchanged
    cv2 = sim.blur_info["scales"]["pixel_sharpness_cv"] ** 2
    assert cv2 > 1e-3 and "blur auto_random picks it" in sim.plan_report()
    s = turb.Simulator(p, (32, 32), geometry="paper", blur="auto_random")
    assert s.blur == "random" and "auto random" in s.plan_report()
    # the threshold is the tolerance: above the predicted CV^2 auto_random falls back to mean
    s2 = turb.Simulator(p, (32, 32), geometry="paper", blur="auto_random", tolerance=min(0.5, 1.5 * cv2))
    assert s2.blur == "mean"


def test_auto_random_weak_scene_and_colour():
    weak = turb.preset("fig10").replace(cn2=1e-16, distance=500.0)  # D/r0 0.058
    s = turb.Simulator(weak, (32, 32), geometry="paper", blur="auto_random")
    assert s.blur_info["scales"]["pixel_sharpness_cv"] ** 2 < 1e-3 and s.blur == "mean"
    # colour: the random blur has one wavelength, so auto_random picks mean where random is wanted
    c = turb.Simulator(turb.preset("fig10"), (32, 32), geometry="paper", blur="auto_random", wavelengths=[450e-9, 550e-9, 650e-9])
    assert c.blur == "mean"


def test_bad_blur_names_the_choices():
    with pytest.raises(ValueError, match="auto_random"):
        turb.Simulator(turb.preset("fig10"), (16, 16), geometry="paper", blur="auto-random")
