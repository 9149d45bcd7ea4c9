"""blur="random", blur_model="physical" without wind where the layered screens would not fit
(RB_MAX_SCREEN) but the physical patch grid does: the 4 layers as position-keyed screens shared by
the patches (blur_random_keyed.c, turb__rbk_layers; docs/blur.md "Spatial scales and the pooled
layout"). The long-focal scene (f = 1 m, f/8, 1 km, D/r0 = 3.07, theta0 = 2.56 px) is the case.
- the layout: the patch grid at half the pixel decorrelation length, 4 keyed layers;
- an identity: a patch at the same image angle in two differently sized simulators reads the same
  layer windows, so its raw phase is the same bit for bit (the patches share the layers exactly,
  whatever other patches exist);
- the raw phase difference between patches against the shared keyed screens' exact structure
  function at the footprint offsets (a numpy model of the documented construction);
- the device's float32 phases and PSFs against the host's double path;
- frame t a pure function of (seed, t); bad input.
Against the layered reference (spread, correlation with separation, the mean PSF):
test_blur_layered_reference.py."""

import numpy as np
import pytest

import turb
from reference import blur_layered_measure as bm
from reference import layered_pupil as lp


@pytest.fixture(scope="module")
def lf():
    return bm.turb_params(lp.long_focal_scene())


def _keyed(lf, shape, ctx, seed=3):
    sim = turb.Simulator(lf, shape, blur="random", blur_model="physical", seed=seed, context=ctx, geometry="paper")
    ri = sim.blur_info["random"]
    assert ri["layout"] == "patches" and ri["layers"] == 4
    assert "position-keyed layer screens shared by the patches" in sim.plan_report()
    return sim, ri


def test_layout_is_the_physical_grid(ctx, lf):
    sim, ri = _keyed(lf, (64, 96), ctx)
    half = 0.5 * sim.blur_info["scales"]["pixel_decorrelation_px"]
    assert ri["patches"] == (14, 21) and max(ri["spacing"]) <= half
    # the layered FFT screens still serve where they fit (40 x 56: 9 x 13 patches)
    small = turb.Simulator(lf, (40, 56), blur="random", blur_model="physical", context=ctx, geometry="paper")
    assert "4 layered screens shared by the patches" in small.plan_report()


def test_patches_share_the_layers_exactly(ctx, lf):
    # 97 and 129 px wide: 21 and 27 patch columns, each with a column at the image centre (angle 0)
    # and the same rows; that column's raw phases are the same windows of the same screens
    a, ra = _keyed(lf, (4, 97), ctx)
    b, rb = _keyed(lf, (4, 129), ctx)
    assert ra["patches"] == (2, 21) and rb["patches"] == (2, 27)
    for f in (0, 7):
        pa = a.blur_psfs(f, phases=True, raw_phase=True, reference=True)["phases"][:, 10]
        pb = b.blur_psfs(f, phases=True, raw_phase=True, reference=True)["phases"][:, 13]
        assert np.array_equal(pa, pb)
    # and the other columns differ (other footprints)
    pb = b.blur_psfs(0, phases=True, raw_phase=True, reference=True)["phases"]
    assert not np.array_equal(pb[:, 12], pb[:, 13])


def _layer_t(n=4):
    """The blur's layer cut for a constant Cn^2 (docs/blur.md "Phase"): boundaries at equal shares
    of int (1 - xi)^(5/3) = (3/8)(1 - (1 - xi)^(8/3)), t_j^(5/3) = int_j xi^(5/3) / int_j (1 - xi)^(5/3)."""
    xb = 1 - (1 - np.arange(n + 1) / n) ** (3 / 8)
    W = lambda x: 0.375 * (1 - (1 - x) ** (8 / 3))  # noqa: E731
    return ((0.375 * np.diff(xb ** (8 / 3))) / np.diff(W(xb))) ** 0.6


def _keyed_structure(G, B, dx, r0j):
    """The keyed screen's exact structure function D(l) = 2 (c(0) - c(l)) on lags |l| < 2G, from its
    documented construction (blur_random_keyed.c): amplitudes A(f) = sqrt(0.0229 r0^(-5/3)
    |f|^(-11/3)) df on the G x G grid (0 at f = 0), kernel k = (1/G) sum_f A(f) e^(2 pi i f.u) cut
    to |u| <= R = (G - B) / 2, covariance c(l) = sum_u k(u) k(u + l) (the linear autocorrelation)."""
    f = np.fft.fftfreq(G, dx)
    FX, FY = np.meshgrid(f, f)
    f2 = FX ** 2 + FY ** 2
    A = np.zeros((G, G))
    A[f2 > 0] = np.sqrt(lp.psd(np.sqrt(f2[f2 > 0]), r0j)) / (G * dx)
    k = np.real(np.fft.ifft2(A)) * G
    u = np.fft.fftfreq(G, 1 / G)
    U, V = np.meshgrid(u, u)
    k[U ** 2 + V ** 2 > ((G - B) // 2) ** 2] = 0
    kp = np.zeros((2 * G, 2 * G))
    kp[:G, :G] = np.fft.fftshift(k)
    c = np.real(np.fft.ifft2(np.abs(np.fft.fft2(kp)) ** 2))
    return lambda ly, lx: 2 * (c[0, 0] - c[ly % (2 * G), lx % (2 * G)])


def test_phase_structure_between_patches_is_the_screens(ctx, lf):
    """Raw (tilt included) phase difference between patches, averaged over the pupil: the shared
    layers give sum_j D_k(o_pj - o_qj), D_k the keyed screens' exact structure function and o the
    footprint offsets round(theta t_j L / dx) (a numpy model from the documented construction);
    within 4 Monte Carlo sigma over the frames. Against (theta/theta0)^(5/3) it is 0.5-0.6 (printed):
    the kernel's cut at 2 pupils is an outer scale of ~2 D, and the far layer's footprints (t_4 = 2.17)
    lie 0.3-1.3 D apart at these separations."""
    shape = (4, 112)
    sim, ri = _keyed(lf, shape, ctx)
    npy, npx = ri["patches"]
    sy, sx = ri["spacing"]
    B, G, dx = ri["pupil_grid"], ri["screen_side"], ri["pupil_dx"]
    Dk = _keyed_structure(G, B, dx, sim.params.r0 * 4 ** 0.6)
    t, rad = _layer_t(), lf.pixel_pitch / lf.focal_length
    off = lambda iy, ix: np.rint(np.outer(t, [iy * sy - (shape[0] - 1) / 2, ix * sx - (shape[1] - 1) / 2])  # noqa: E731
                                 * rad * lf.distance / dx).astype(int)
    pairs = [(dy, dx_) for dy in range(npy) for dx_ in range(4) if dy or dx_]
    want = np.array([sum(Dk(*(off(dy, 4 + dx_) - off(0, 4))[j]) for j in range(4)) for dy, dx_ in pairs])
    frames = 16
    est = np.zeros((frames, len(pairs)))
    for f in range(frames):
        d = sim.blur_psfs(f, phases=True, raw_phase=True, reference=True)
        ph = d["phases"].astype(np.float64)[..., d["pupil"] > 0]  # (py, px, pupil samples)
        est[f] = [np.mean((ph[dy, 4 + dx_] - ph[0, 4]) ** 2) for dy, dx_ in pairs]
    m, e = est.mean(0), est.std(0, ddof=1) / np.sqrt(frames)
    sep = np.array([np.hypot(dy * sy, dx_ * sx) for dy, dx_ in pairs]) / lf.isoplanatic_angle_px
    print("theta/theta0", sep, "z", (m - want) / e, "exact / (theta/theta0)^(5/3)", want / sep ** (5 / 3))
    assert np.all(np.abs(m - want) < 4 * e)


def test_device_phases_against_the_host(ctx, lf):
    """The device's float32 keyed kernels (blur_phase.cl, with the patches' footprint offsets)
    against the host's double path (blur_random_keyed.c), frames 0 and 3: measured 5.9e-7 / 8.7e-7
    of the rms raw phase and 4.2e-7 / 5.0e-7 of the peak PSF."""
    sim, _ = _keyed(lf, (64, 96), ctx)
    assert "phases on the device (position-keyed layer screens" in sim.plan_report()
    for f in (0, 3):
        d = sim.blur_psfs(f, phases=True, raw_phase=True)
        h = sim.blur_psfs(f, phases=True, raw_phase=True, reference=True)
        P = d["pupil"] > 0
        a, b = d["phases"][..., P].astype(np.float64), h["phases"][..., P].astype(np.float64)
        assert np.abs(a - b).max() < 2e-6 * np.sqrt(np.mean(b ** 2))
        peak = h["psfs"].max((-2, -1))
        assert np.all(np.abs(d["psfs"] - h["psfs"]).max((-2, -1)) < 2e-6 * peak)


def test_frames_are_pure_functions_of_seed_and_index(ctx, lf):
    img = np.random.default_rng(2).random((64, 96)).astype(np.float32)
    sim, _ = _keyed(lf, (64, 96), ctx, seed=9)
    a5, a2 = sim.render(img, 5), sim.render(img, 2)
    assert np.array_equal(sim.render(img, 5), a5)
    again, _ = _keyed(lf, (64, 96), ctx, seed=9)
    assert np.array_equal(again.render(img, 5), a5)
    assert not np.array_equal(a2, a5)
    other, _ = _keyed(lf, (64, 96), ctx, seed=10)
    assert not np.array_equal(other.render(img, 5), a5)
    d = sim.blur_psfs(5)["psfs"]
    assert np.all(np.isfinite(d)) and np.allclose(d.sum((-2, -1)), 1, atol=1e-5)
    const = np.full((64, 96), 0.37, np.float32)
    assert np.abs(sim.render(const, 4) - 0.37).max() < 2e-6


def test_bad_input(ctx, lf):
    sim, _ = _keyed(lf, (64, 96), ctx)
    with pytest.raises(ValueError, match="index"):
        sim.blur_psfs(-1)
    with pytest.raises(ValueError):
        sim.render(np.zeros((64, 95), np.float32), 0)
