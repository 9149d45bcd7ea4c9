"""blur="random"'s physical patch PSFs with an exposure (libturb/src/imaging/blur_random_exposure.c,
docs/exposure.md "Blur"): a frame exposed over [t, t + E] carries the mean of the instantaneous PSFs
over its exposure, at Kx midpoint times that the planner places where the point phase changes by
at most 1 rad rms.

References:
- an identity: the exposed plan's PSFs are the mean of an instantaneous plan's PSFs at the same
  times, the instantaneous plan run at a frame rate N times higher so that those times are whole
  frames of it (the layers' reads then coincide: the same motion per unit of time);
- the rule: Kx from the model's temporal structure function of the point phase, computed here from
  the path's cut (the layers' shares of int Cn^2 (1 - xi)^(5/3) and their motion factors);
- the physics: the fall of the sharpness variance with exposure against the layered-pupil
  reference (tests/reference/layered_pupil.py: 12 frozen-flow layers, per-direction pupil PSFs,
  each time's PSF centroid-removed and then averaged over the exposure)."""

import math

import numpy as np
import pytest

import turb
from reference import blur_layered_measure as bm
from reference import layered_pupil as lp

RATE = 30.0
WIND = (0.5, 0.0)
SHAPE = (64, 96)


@pytest.fixture(scope="module")
def lf():
    return lp.long_focal_scene()


def _sim(lf, ctx, **kw):
    kw.setdefault("frame_rate", RATE)
    return turb.Simulator(bm.turb_params(lf), SHAPE, blur="random", blur_model="physical", wind=WIND, seed=3,
                          context=ctx, **kw)


def _point_phase_structure_per_frame(sim, lf):
    """D(1) [rad^2]: the model's point-phase temporal structure function over one frame,
    6.88 r0^(-5/3) sum_j share_j (v f_j / rate)^(5/3), from the flow's cut of a constant-Cn^2 path
    (share_j and f_j^(5/3) = int_j Cn^2 / int_j Cn^2 (1 - xi)^(5/3) as docs/blur.md "With wind")."""
    S, I = [], []
    for L in sim.layers:
        a, b = L["xi_a"], L["xi_b"]
        S.append(3 / 8 * ((1 - a) ** (8 / 3) - (1 - b) ** (8 / 3)))
        I.append(b - a)
    S, I = np.array(S), np.array(I)
    f = (I / S) ** 0.6
    share = S / S.sum()
    return lp.K688 * lf.r0 ** (-5 / 3) * np.sum(share * (math.hypot(*WIND) * f / RATE) ** (5 / 3))


def test_exposed_psfs_are_the_mean_over_the_exposure(lf, ctx):
    """Exposure half a frame: Kx = 2 times t + 1/8, t + 3/8, i.e. frames 8 t + 1 and 8 t + 3 of the
    same scene at 8 x the frame rate. Measured: within 1e-7 of the peak (float sums)."""
    E = 0.5
    ex = _sim(lf, ctx, exposure=E / RATE)
    Kx = ex.blur_info["random"]["exposure_times"]
    assert Kx == 2
    N = int(round(2 * Kx / E))
    fine = _sim(lf, ctx, frame_rate=RATE * N)
    inst = _sim(lf, ctx)
    for t in (0, 5, 1000003):
        got = ex.blur_psfs(t)["psfs"].astype(np.float64)
        want = np.mean([fine.blur_psfs(N * t + 2 * k + 1)["psfs"] for k in range(Kx)], 0, dtype=np.float64)
        one = inst.blur_psfs(t)["psfs"].astype(np.float64)
        err = np.abs(got - want).max() / want.max()
        print("t", t, "identity", err, "exposed vs instant", np.abs(got - one).max() / want.max())
        assert err < 1e-6
        assert np.abs(got - one).max() > 100 * np.abs(got - want).max()  # the exposure changes them
        # the host's double path averages the same times
        ref = ex.blur_psfs(t, reference=True)["psfs"].astype(np.float64)
        assert np.abs(ref - want).max() / want.max() < 1e-6
        # each PSF still sums to 1
        assert np.allclose(got.sum((-2, -1)), 1, atol=1e-5)


def test_psf_times_follow_the_point_phase_step(lf, ctx):
    """Kx is the smallest count with D(E / Kx) <= 1 rad^2, D(h) = h^(5/3) D(1) from the path's cut
    (computed here); the report says so; exposure 0 and a still atmosphere keep the frame's own PSFs."""
    inst = _sim(lf, ctx)
    D1 = _point_phase_structure_per_frame(inst, lf)
    assert inst.blur_info["random"]["exposure_times"] == 0
    for E in (0.1, 0.3, 1.2, 3.0):
        sim = _sim(lf, ctx, exposure=E / RATE)
        ri = sim.blur_info["random"]
        K = ri["exposure_times"]
        step = math.sqrt(D1 * (E / K) ** (5 / 3))
        print("E", E, "Kx", K, "step", step, ri["exposure_phase_step"])
        assert abs(ri["exposure_phase_step"] / step - 1) < 1e-6
        assert step <= 1 + 1e-9
        if K > 1:
            assert D1 * (E / (K - 1)) ** (5 / 3) > 1
        assert f"the mean over {K} time" in sim.plan_report()
    # the same frame rate, no wind: no motion within the exposure, so the frame's own PSFs
    still = turb.Simulator(bm.turb_params(lf), SHAPE, blur="random", blur_model="physical", wind=(0.0, 0.0),
                           frame_rate=RATE, exposure=0.05, seed=3, context=ctx)
    assert still.blur_info["random"]["exposure_times"] == 0
    ref = turb.Simulator(bm.turb_params(lf), SHAPE, blur="random", blur_model="physical", wind=(0.0, 0.0),
                         frame_rate=RATE, seed=3, context=ctx)
    assert np.array_equal(still.blur_psfs(4)["psfs"], ref.blur_psfs(4)["psfs"])


def _reference_variance_ratio(lf, E, realisations, n_times=16):
    """Var(S_E) / Var(S_0) of the reference: S_0 the instantaneous sharpness, S_E that of the mean over
    n_times midpoints of the exposure of the centroid-removed PSFs (9 sources 16 px apart; the
    jackknife over realisations)."""
    times = (np.arange(n_times) + 0.5) * E / n_times
    shifts = np.vstack([[0.0, 0.0], np.stack([WIND[0] * times / RATE, WIND[1] * times / RATE], 1)])
    S, P = bm.reference_sharpness(lf, 9, realisations, seed=41, shifts_m=shifts, step=16, with_psfs=True)
    R = lp.sharpness_radius(lf)
    SE = lp.sharpness(lp.recentre(P[:, 1:]).mean(1), R)  # (realisations, 9)
    S0 = S[:, 0]
    both = np.stack([S0, SE], 1)  # (realisations, 2, 9)
    return lp.jackknife(lambda s: np.array([np.var(s[:, 1]) / np.var(s[:, 0])]), both)


def _library_variance_ratio(lf, ctx, E, seeds, frames):
    out = []
    for seed in seeds:
        kw = dict(wind=WIND, frame_rate=RATE, seed=seed, context=ctx)
        p = bm.turb_params(lf)
        inst = turb.Simulator(p, SHAPE, blur="random", blur_model="physical", **kw)
        ex = turb.Simulator(p, SHAPE, blur="random", blur_model="physical", exposure=E / RATE, **kw)
        row, cols = SHAPE[0] // 2, np.arange(8, SHAPE[1] - 8, 4)
        R = lp.sharpness_radius(lf)
        S0 = np.array([lp.sharpness(bm.library_psfs(inst, f, row, cols), R) for f in frames])
        SE = np.array([lp.sharpness(bm.library_psfs(ex, f, row, cols), R) for f in frames])
        out.append(np.stack([S0, SE], 0))
    both = np.array(out)  # (seeds, 2, frames, cols)
    both = both.reshape(len(seeds), 2, -1)
    return lp.jackknife(lambda s: np.array([np.var(s[:, 1]) / np.var(s[:, 0])]), both)


def test_sharpness_variance_falls_with_exposure_as_the_reference(lf, ctx):
    """Long focal, 0.5 m/s, 2 frames (67 ms): Var(S_E) / Var(S_0), the share of a pixel's sharpness
    variance an exposure keeps, against the reference's; within 3 MC sigma + 0.05 (the library's
    4 layers against the reference's 12, as the frame-lag tests). Measured: reference 0.698 +- 0.045
    (40 realisations, 16 times), library 0.739 +- 0.038 (Kx = 5; 8 seeds x 24 frames 16 apart)."""
    E = 2.0
    cr, er = _reference_variance_ratio(lf, E, realisations=40)
    cl, el = _library_variance_ratio(lf, ctx, E, seeds=range(1, 9), frames=range(0, 24 * 16, 16))
    print("reference", cr, er, "library", cl, el)
    assert cr[0] < 0.8  # the exposure averages out a good part: the test can fail
    assert abs(cr[0] - cl[0]) < 3 * math.hypot(er[0], el[0]) + 0.05


def test_a_long_exposure_tends_to_the_mean_psf(lf, ctx):
    """Exposure -> long: a single frame's patch PSFs approach the ensemble-mean PSF (the mean of 120
    instantaneous frames 16 apart, independent patches). The rms departure over the patches falls
    with the exposure, as the layers' motion averages the PSFs' fluctuation out. Measured (frames
    0-3): 0 / 1 / 4 / 16 frames -> 1.00 / 0.94 / 0.68 / 0.43 of the instantaneous departure."""
    inst = _sim(lf, ctx)
    mean = np.mean([inst.blur_psfs(t)["psfs"] for t in range(0, 120 * 16, 16)], 0, dtype=np.float64).mean((0, 1))
    dep = {}
    for E in (0.0, 1.0, 4.0, 16.0):
        sim = inst if E == 0 else _sim(lf, ctx, exposure=E / RATE)
        P = np.array([sim.blur_psfs(t)["psfs"] for t in range(4)], np.float64)
        dep[E] = np.sqrt(np.mean((P - mean) ** 2))
    rel = {E: dep[E] / dep[0.0] for E in dep}
    print("departure from the mean PSF / instantaneous:", rel)
    assert rel[1.0] < 0.98 and rel[4.0] < 0.9 * rel[1.0] and rel[16.0] < 0.9 * rel[4.0] and rel[16.0] < 0.55
