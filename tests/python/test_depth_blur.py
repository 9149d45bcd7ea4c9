"""The mean blur with depth: Simulator(depth=..., blur="mean" | "auto") (docs/depth.md, "Blur
with depth").

References: the flat spherical Simulator with blur="mean" at a plane's range (bit for bit where
a pixel sits on a plane, beyond L the flat scene at L); the mean PSF at a range between planes
computed in numpy (tests/reference/blur_reference.py: the mirror-extended DFT) with the OTF
turb.mtf(kind="short") of the scene moved to that range (checked against first principles in
test_optics.py); the circular aperture's diffraction OTF in closed form,
(2/pi)(acos s - s sqrt(1 - s^2)), s = nu lambda f / (D p); the photon-transfer stage
identities of test_depth_camera.py.
"""

import time

import numpy as np
import pytest

import turb
from turb import depth_blur as db
from reference import blur_reference as bref

SHAPE = (32, 48)


@pytest.fixture(scope="module")
def p():
    return turb.preset("fig10")


def flat(p, R, ctx, seed=5, shape=SHAPE, **kw):
    q = p if R >= p.distance else p.replace(distance=R)
    return turb.Simulator(q, shape, seed=seed, context=ctx, geometry="spherical", blur="mean", measure_error=False,
                          **kw)


def texture(seed=1, shape=SHAPE, channels=3):
    return np.random.default_rng(seed).random(shape + (channels,)).astype(np.float32)


def test_constant_depth_is_the_flat_mean_blur_bit_for_bit(p, ctx):
    """On a plane (R = L, R = 0.3 L) and beyond the path (3 L, inf: the scene at L), the
    whole frame and the blur stage alone equal the flat blur="mean" scene at that range."""
    L = p.distance
    img = texture()
    t0 = time.perf_counter()
    for R, at in ((L, L), (0.3 * L, 0.3 * L), (3 * L, L), (np.inf, L)):
        sim = turb.Simulator(p, SHAPE, depth=np.full(SHAPE, R), blur="mean", seed=5, context=ctx,
                             measure_error=False)
        assert sim.blur == "mean" and sim.blur_info["blur_planes"] == [min(R, L)]
        ref = flat(p, at, ctx)
        for stages in (None, ("blur",)):
            assert np.array_equal(sim.render(img, 2, stages=stages), ref.render(img, 2, stages=stages)), (R, stages)
        # not the tilt-only frame: the blur is there
        assert np.max(np.abs(sim.render(img, 2) - sim.render(img, 2, stages=("warp",)))) > 0.05
        sim.close()
        ref.close()
    assert time.perf_counter() - t0 < 60


def test_point_source_between_planes_is_the_mean_psf_at_its_range(p, ctx):
    """Tilt planes at 0.2 L and L; the middle columns at 0.6 L, between the blur planes (the
    blur refines [0.2 L, L] at 0.447 L and 0.669 L to meet depth_tolerance 1e-2). The blur of
    a point source there against the mean PSF at 0.6 L in numpy: within 4 x the OTF
    interpolation error the scene reports (the point's mirror grid has |DFT| <= 4, so
    |frame error| <= 4 max|T_blend - T|), and far nearer to it than the PSF of either end."""
    L = p.distance
    shape = (48, 64)
    Rm = 0.6 * L
    d = np.full(shape, L)
    d[:, :8] = 0.2 * L
    d[:, 16:48] = Rm
    sim = turb.Simulator(p, shape, depth=d, blur="mean", depth_planes=2, depth_noise="shared", context=ctx,
                         measure_error=False)
    assert np.allclose(sim.planes, [0.2 * L, L])
    assert np.allclose(sim.blur_info["blur_planes"], [0.2 * L, np.sqrt(0.2) * L, np.sqrt(np.sqrt(0.2)) * L, L])
    err = sim.blur_info["otf_interpolation_error"]
    assert 0 < err <= 1e-2  # depth_tolerance: the blur planes are refined to it
    img = np.zeros(shape + (1,), np.float32)
    img[24, 32] = 1.0
    got = sim.render(img, 0, stages=("blur",))[..., 0].astype(np.float64)

    def psf(R):
        q = p.replace(distance=R) if R < L else p
        T = lambda nx, ny: turb.mtf(np.stack([nx, ny], -1), q, "short")  # noqa: E731
        return bref.blur(img, T, 2 * shape[0], 2 * shape[1])[..., 0]

    want, near, far = psf(Rm), psf(0.2 * L), psf(L)
    win = (slice(None), slice(16, 48))
    miss = np.max(np.abs(got - want)[win])
    assert miss <= 4 * err * 1.0, (miss, err)
    gap = min(np.max(np.abs(want - near)[win]), np.max(np.abs(want - far)[win]))
    assert miss < 0.1 * gap, (miss, gap)
    assert abs(got[win].sum() - want[win].sum()) < 1e-3 * want[win].sum()


def test_depth_edge_each_side_is_its_own_flat_blur(p, ctx):
    """A near object (0.1 L) against the sky (inf): every pixel on either side, up to the edge,
    is the flat blur of its own range of the same image, bit for bit; no third value anywhere."""
    L = p.distance
    d = np.full(SHAPE, np.inf)
    d[:, :20] = 0.1 * L
    sim = turb.Simulator(p, SHAPE, depth=d, blur="mean", depth_planes=2, context=ctx, measure_error=False)
    img = texture(2)
    got = sim.render(img, 0, stages=("blur",))
    near = flat(p, 0.1 * L, ctx).render(img, 0, stages=("blur",))
    far = flat(p, L, ctx).render(img, 0, stages=("blur",))
    assert np.array_equal(got[:, :20], near[:, :20])
    assert np.array_equal(got[:, 20:], far[:, 20:])
    assert np.max(np.abs(near - far)) > 0.05  # the two blurs differ: the test can see a seam
    # a constant image stays constant through the whole frame (the weights sum to 1)
    c = np.full(SHAPE + (3,), 0.25, np.float32)
    assert np.max(np.abs(sim.render(c, 1) - 0.25)) < 1e-6


def _diffraction(p, nx, ny):
    s = np.minimum(np.hypot(nx, ny) * p.wavelength * p.focal_length / (p.aperture_m * p.pixel_pitch), 1.0)
    return (2 / np.pi) * (np.arccos(s) - s * np.sqrt(1 - s * s))


def test_range_to_zero_is_diffraction_only(p, ctx):
    """R = 0: no air between camera and object, no tilt: the frame is the image blurred by the
    aperture alone (closed-form OTF), beside pixels at L that keep the flat blur at L."""
    L = p.distance
    img = texture(3)
    sim = turb.Simulator(p, SHAPE, depth=np.zeros(SHAPE), blur="mean", context=ctx, measure_error=False)
    assert sim.blur_info["blur_planes"] == [0.0]
    want = bref.blur(img, lambda nx, ny: _diffraction(p, nx, ny), 2 * SHAPE[0], 2 * SHAPE[1])
    got = sim.render(img, 4)
    assert np.max(np.abs(got - want)) < 2e-6
    assert np.max(np.abs(img - want)) > 0.05
    d = np.full(SHAPE, L)
    d[:, :10] = 0.0
    sim = turb.Simulator(p, SHAPE, depth=d, blur="mean", context=ctx, measure_error=False)
    assert sim.blur_info["blur_planes"] == [0.0, L]
    assert sim.blur_info["otf_interpolation_error"] == 0  # no pixel between the two planes
    got = sim.render(img, 0, stages=("blur",))
    assert np.max(np.abs(got[:, :10] - want[:, :10])) < 2e-6
    assert np.array_equal(got[:, 10:], flat(p, L, ctx).render(img, 0, stages=("blur",))[:, 10:])


def test_sensor_and_colour_compose_with_the_blur(p, ctx):
    """warp, then the range blur, then the sensor (stage identities bit for bit); with
    wavelengths, a constant depth equals the flat colour blur at that range."""
    L = p.distance
    d = np.full(SHAPE, np.inf)
    d[:, :20] = 0.15 * L
    sensor = {"electrons_per_unit": 2000.0, "full_well": 20000.0, "gain": 2.0, "read_noise": 3.0}
    sim = turb.Simulator(p, SHAPE, depth=d, depth_planes=1, blur="mean", sensor=sensor, seed=4, context=ctx,
                         measure_error=False)
    img = 0.05 + 0.75 * texture(4)
    y = sim.render(img, 3)
    wb = sim.render(img, 3, stages=("warp", "blur"))
    assert np.array_equal(sim.render(sim.render(img, 3, stages=("warp",)), 3, stages=("blur",)), wb)
    assert np.array_equal(sim.render(wb, 3, stages=("sensor",)), y)
    assert not np.array_equal(wb, sim.render(img, 3, stages=("warp",)))
    wl = (610e-9, 550e-9, 465e-9)
    sim = turb.Simulator(p, SHAPE, depth=np.full(SHAPE, 0.3 * L), blur="mean", wavelengths=wl, seed=5, context=ctx,
                         measure_error=False)
    ref = flat(p, 0.3 * L, ctx, wavelengths=wl)
    assert np.array_equal(sim.render(img, 1), ref.render(img, 1))
    # the channels differ: each got its own wavelength's blur
    one = sim.render(np.repeat(img[..., :1], 3, axis=2), 1)
    assert np.max(np.abs(one[..., 0] - one[..., 2])) > 1e-3
    with pytest.raises(ValueError, match="channel"):
        sim.render(img[..., :2], 0)


def test_auto_picks_the_mean_blur_and_random_is_refused(p, ctx):
    L = p.distance
    d = np.full(SHAPE, 0.5 * L)
    img = texture(5)
    auto = turb.Simulator(p, SHAPE, depth=d, seed=2, context=ctx, measure_error=False)  # blur="auto"
    assert auto.blur == "mean" and "farthest range" in auto.plan_report()
    mean = turb.Simulator(p, SHAPE, depth=d, blur="mean", seed=2, context=ctx, measure_error=False)
    assert np.array_equal(auto.render(img, 0), mean.render(img, 0))
    assert np.array_equal(next(iter(mean.frames(img, 1, start=3)))[1], mean.render(img, 3))
    assert turb.Simulator(p, SHAPE, depth=d, blur="auto_random", context=ctx, measure_error=False).blur == "mean"
    none = turb.Simulator(p, SHAPE, depth=d, blur="none", seed=2, context=ctx, measure_error=False)
    assert none.blur == "none"
    assert np.array_equal(none.render(img, 0), auto.render(img, 0, stages=("warp",)))
    # where the flat rule picks none at the farthest range (a PSF far below a pixel: 1 mm pixels
    # at f/1, test_blur.py's scene), the depth blur stage picks none and is the identity
    q = turb.Params(cn2=1e-16, distance=100, focal_length=0.05, f_number=1.0, pixel_pitch=1e-3, height=5)
    assert turb.Simulator(q, (16, 16), context=ctx, geometry="paper", measure_error=False).blur == "none"
    R = np.full((16, 16), 50.0)
    R[:, :4] = 20.0
    weak = db.DepthBlur(q, (16, 16), R, [20.0, 50.0], mode="auto", tolerance=1e-3, blur_tolerance=1e-2,
                        wavelengths=None, seed=0, context=ctx)
    assert weak.blur == "none" and "below the tolerance" in weak.report()
    small = img[:16, :16]
    assert weak.apply(small, 0, 0) is small
    weak.close()
    with pytest.raises(ValueError, match="random.*not built"):
        turb.Simulator(p, SHAPE, depth=d, blur="random", context=ctx, measure_error=False)
    with pytest.raises(ValueError, match="blur"):
        turb.Simulator(p, SHAPE, depth=d, blur="gaussian", context=ctx, measure_error=False)
    with pytest.raises(ValueError, match="stages"):
        mean.render(img, 0, stages=("blur", "blur"))
    mean.close()
    with pytest.raises(ValueError, match="closed"):
        mean.render(img, 0)


def test_minimax_weights_beat_the_tilt_weights_and_fall_with_planes(p):
    """The blend's OTF error against the exact OTF, from turb.mtf directly: the minimax weights
    are never worse than linear in log R at the same ranges, and the error falls with planes."""
    L = p.distance
    errs = []
    for P in (2, 3):
        R = np.geomspace(0.1 * L, L, P)
        table = db.WeightTable(p, R)
        err, _ = db.otf_interpolation_error(table, per_interval=8)
        T = [db.otf(p, r) for r in R]
        worst_log = 0.0
        for i in range(P - 1):
            for r in np.linspace(R[i], R[i + 1], 10)[1:-1]:
                s = np.log(r / R[i]) / np.log(R[i + 1] / R[i])
                worst_log = max(worst_log, np.max(np.abs((1 - s) * T[i] + s * T[i + 1] - db.otf(p, r))))
        assert err <= worst_log * 1.001, (P, err, worst_log)
        errs.append(err)
    assert errs[1] < 0.5 * errs[0]
