"""Rendering scenes with depth: Simulator(..., depth=...) (docs/depth.md, "Rendering").

References: the flat spherical Simulator at the plane's range (bit for bit where a pixel
sits on a plane), Eq. (1) at the pixel's range (turb.Params(distance=R).sigma_px), the
spherical correlation b(eta) (turb.correlation) and scipy's Bessel functions for the
Hankel transforms, and a Monte Carlo of rendered fields against the realised two-range
covariance.
"""

import numpy as np
import pytest

import turb
from turb import depth_render as dr

scipy = pytest.importorskip("scipy")
from scipy import special  # noqa: E402

SHAPE = (32, 48)


def flat(p, R, ctx, seed=5, shape=SHAPE):
    return turb.Simulator(p.replace(distance=R) if R != p.distance else p, shape, seed=seed, context=ctx,
                          geometry="spherical", blur="none", measure_error=False)


def test_constant_depth_is_the_flat_scene_bit_for_bit(p, ctx):
    L = p.distance
    for R in (L, 0.3 * L):
        sim = turb.Simulator(p, SHAPE, depth=np.full(SHAPE, R), seed=5, context=ctx, measure_error=False,
                             blur="none")
        assert len(sim.planes) == 1 and sim.depth_interpolation_error == 0
        ref = flat(p, R, ctx)
        for i in (0, 1, 4):
            assert np.array_equal(sim.field(i), ref.field(i))
        img = np.random.default_rng(0).random(SHAPE + (3,)).astype(np.float32)
        assert np.array_equal(sim.render(img, 2), ref.render(img, 2))
        sim.close(), ref.close()


def test_beyond_the_path_is_the_path_length_field(p, ctx):
    L = p.distance
    d = np.full(SHAPE, np.inf)
    d[:, ::2] = 3 * L
    sim = turb.Simulator(p, SHAPE, depth=d, seed=5, context=ctx, measure_error=False)
    ref = flat(p, L, ctx)
    assert np.array_equal(sim.field(3), ref.field(3))
    sim.close(), ref.close()


def test_range_to_zero_gives_no_distortion(p, ctx):
    L = p.distance
    d = np.zeros(SHAPE)
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, blur="none")
    img = np.random.default_rng(1).random(SHAPE).astype(np.float32)
    assert not np.any(sim.field(0)) and np.array_equal(sim.render(img, 0), img)
    sim.close()
    # a near range: the field's spread follows Eq. (1) at that range (-> 0 with R)
    d = np.full(SHAPE, L)
    d[:, :24] = 1e-3 * L
    # below the first plane (>= 0.01 L) the field is the first plane's scaled by sigma(R) / sigma_1,
    # whatever the plane count: 2 planes keep the planner out of it
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_planes=2)
    s_near = p.replace(distance=1e-3 * L).sigma_px
    assert s_near < 0.05 * p.sigma_px
    f = np.stack([sim.field(i)[:, :24] for i in range(40)])
    assert np.std(f) == pytest.approx(s_near, rel=0.25)
    sim.close()


def _hankel_scipy(spec, r):
    """(4 pi)^-1 \\int S k [J0 -+ J2](k r) dk: 24-point Gauss-Legendre panels (geometric below 1
    rad/px, a quarter Bessel period wide above, out to 4000 rad/px), scipy's Bessel functions;
    spec(k) is called once on every node."""
    edges = [np.geomspace(1e-9, 1, 60)]
    step = np.pi / (2 * max(r, 1))
    edges.append(np.arange(1, 40 + step, step))
    edges.append(np.geomspace(40, 4000, 60))
    e = np.unique(np.concatenate(edges))
    x, w = np.polynomial.legendre.leggauss(24)
    a, b = e[:-1, None], e[1:, None]
    k = (0.5 * (b - a) * x + 0.5 * (a + b)).ravel()
    wk = (0.5 * (b - a) * w).ravel()
    f = spec(k) * k * wk / (4 * np.pi)
    j0, j2 = special.j0(k * r), special.jv(2, k * r)
    return float(np.sum(f * (j0 - j2))), float(np.sum(f * (j0 + j2)))


def test_hankel_numerics_against_scipy_and_the_correlation(p):
    L = p.distance
    m = dr.RangeModel(p, dr.ERROR_LAGS)
    for R in (L, 0.2 * L):
        pr = dr._params_at(p, R)
        bp, bq = m.cov(m.amplitude(R), m.amplitude(R))
        s2 = pr.sigma_px ** 2
        cp, cq = turb.correlation(np.array(dr.ERROR_LAGS) / pr.f_theta_d_px, pr.rho, geometry="spherical")
        assert np.max(np.abs(bp / s2 - cp)) < 2e-4 and np.max(np.abs(bq / s2 - cq)) < 2e-4
    # a cross term of two planes (shared noise: sqrt of the product of the two spectra)
    pa, pb = dr._params_at(p, 0.2 * L), p
    def S(k):
        return pa.sigma_px * pb.sigma_px * np.sqrt(turb.spectrum(k, pa, "spherical") * turb.spectrum(k, pb, "spherical"))
    bp, bq = m.cov(m.amplitude(0.2 * L), m.amplitude(L))
    for i, r in enumerate((0, 4)):
        j = dr.ERROR_LAGS.index(r)
        rp, rq = _hankel_scipy(S, r)
        scale = pa.sigma_px * pb.sigma_px
        assert abs(bp[j] - rp) < 3e-4 * scale and abs(bq[j] - rq) < 3e-4 * scale


def test_planes_honour_the_depth_tolerance(p, ctx):
    """The chosen planes meet depth_tolerance; one plane fewer of the nested set does not;
    and the interpolation error is measured against an independent blend (here in numpy)."""
    L = p.distance
    d = np.tile(np.geomspace(0.1 * L, L, SHAPE[1]), (SHAPE[0], 1))
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_tolerance=0.04, depth_noise="shared")
    assert sim.depth_tolerance_met and sim.depth_interpolation_error <= 0.04
    assert len(sim.planes) == 3 and sim.planes[0] == pytest.approx(0.1 * L) and sim.planes[-1] == L
    m = sim._model
    two = dr.RangePlanes(m, dr.plane_set(0.1 * L, L, 2))
    assert two.interpolation_error() > 0.04
    # the field at a mid range R is c_a alpha_a + c_b alpha_b with var = sigma(R)^2 exactly
    f = np.stack([sim.field(i) for i in range(6)])
    pf = np.stack([sim.plane_fields(i) for i in range(6)])
    col = SHAPE[1] // 3
    R = d[0, col]
    a = np.searchsorted(sim.planes, R) - 1
    t = np.log(R / sim.planes[a]) / np.log(sim.planes[a + 1] / sim.planes[a])
    sa, sb = (p.replace(distance=x).sigma_px if x != L else p.sigma_px for x in sim.planes[a:a + 2])
    bp, _ = m.cov(m.amplitude(sim.planes[a]), m.amplitude(sim.planes[a + 1]))
    var = (1 - t) ** 2 * sa ** 2 + t ** 2 * sb ** 2 + 2 * t * (1 - t) * bp[0]
    s = p.replace(distance=R).sigma_px / np.sqrt(var)
    blend = (1 - t) * s * pf[:, a, :, col] + t * s * pf[:, a + 1, :, col]
    assert np.max(np.abs(f[:, :, col] - blend)) < 1e-4 * p.sigma_px
    sim.close()


def test_monte_carlo_against_the_realised_two_range_covariance(p, ctx):
    """Three bands (0.2 L, 0.45 L between the planes, L): the sample covariance of rendered
    fields across and within the bands against realised_depth_covariance, within 5
    standard errors (batch means over frames)."""
    L = p.distance
    d = np.empty(SHAPE)
    d[:, :16], d[:, 16:32], d[:, 32:] = 0.2 * L, 0.45 * L, L
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_planes=2, seed=11, depth_noise="shared")
    assert list(sim.planes) == pytest.approx([0.2 * L, L])
    # (column 1, range 1, column 2, range 2): separations along x in ERROR_LAGS
    pairs = [(12, 0.2, 16, 0.45, 4), (14, 0.2, 16, 0.45, 2), (30, 0.45, 32, 1.0, 2), (15, 0.2, 31, 0.45, 16),
             (15, 0.2, 32, 1.0, 16), (20, 0.45, 20, 0.45, 0), (20, 0.45, 24, 0.45, 4), (10, 0.2, 10, 0.2, 0)]
    n, batches = 1200, 12
    est = np.zeros((batches, len(pairs), 2))
    for b in range(batches):
        acc = np.zeros((len(pairs), 2))
        for i in range(n // batches):
            f = sim.field(b * (n // batches) + i)
            for j, (c1, _, c2, _, _) in enumerate(pairs):
                acc[j] += (np.mean(f[:, c1, 0] * f[:, c2, 0]), np.mean(f[:, c1, 1] * f[:, c2, 1]))
        est[b] = acc / (n // batches)
    mean, se = est.mean(0), est.std(0, ddof=1) / np.sqrt(batches)
    for j, (_, r1, _, r2, lag) in enumerate(pairs):
        lags, bp, bq = sim.realised_depth_covariance(r1 * L, r2 * L)
        k = list(lags).index(lag)
        for c, ref in enumerate((bp[k], bq[k])):
            assert abs(mean[j, c] - ref) < 5 * se[j, c] + 0.01 * ref, (pairs[j], c, mean[j, c], ref, se[j, c])
    sim.close()


def test_slabs_monte_carlo_and_physics(p, ctx):
    """depth_noise="slabs": the near plane is its flat field bit for bit; rendered fields
    match the realised two-range covariance (Monte Carlo, 5 standard errors); and the
    correlation of the two planes is near the two-range physics (turb.depth_covariance)
    where one shared noise is far from it."""
    L = p.distance
    d = np.full(SHAPE, L)
    d[:, :24] = 0.1 * L
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_planes=2, seed=9,
                         depth_noise="slabs")
    assert sim.info["depth_syntheses"] == 3
    near = flat(p, 0.1 * L, ctx, seed=9)
    assert np.array_equal(sim.field(2)[:, :24], near.field(2)[:, :24])
    pairs = [(20, 28, 8), (23, 24, 1), (22, 26, 4), (30, 30, 0), (10, 10, 0)]
    n, batches = 600, 10
    est = np.zeros((batches, len(pairs), 2))
    for b in range(batches):
        for i in range(n // batches):
            f = sim.field(b * (n // batches) + i)
            for j, (c1, c2, _) in enumerate(pairs):
                est[b, j] += (np.mean(f[:, c1, 0] * f[:, c2, 0]), np.mean(f[:, c1, 1] * f[:, c2, 1]))
    est /= n // batches
    mean, se = est.mean(0), est.std(0, ddof=1) / np.sqrt(batches)
    for j, (c1, c2, lag) in enumerate(pairs):
        lags, bp, bq = sim.realised_depth_covariance(d[0, c1], d[0, c2])
        k = list(lags).index(lag)
        for c, ref in enumerate((bp[k], bq[k])):
            assert abs(mean[j, c] - ref) < 5 * se[j, c] + 0.01 * abs(ref), (pairs[j], c, mean[j, c], ref, se[j, c])
    s = turb.sigma_at_range(p, [0.1 * L, L])
    phys = turb.depth_covariance(p, 0.0, 0.1 * L, L)[0] / (s[0] * s[1])
    slab_corr = sim.realised_depth_covariance(0.1 * L, L)[1][0] / (s[0] * s[1])
    shared = dr.RangeModel(p, [0])
    shared_corr = shared.cov(shared.amplitude(0.1 * L), shared.amplitude(L))[0][0] / (s[0] * s[1])
    assert abs(slab_corr - phys) < 0.1 < 0.3 < abs(shared_corr - phys)
    sim.close(), near.close()


def test_depth_edge_has_no_seam(p, ctx):
    """A near object (0.1 L) against the sky: each side is exactly its range's flat field
    drawn from the same noise (the planes sit at both ranges), so the field jumps across
    the edge only by the difference of the two ranges' fields."""
    L = p.distance
    d = np.full(SHAPE, np.inf)
    d[8:24, 10:30] = 0.1 * L
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, seed=7, depth_planes=2, depth_noise="shared")
    near, far = flat(p, 0.1 * L, ctx, seed=7), flat(p, L, ctx, seed=7)
    obj = d < L
    for i in (0, 1):
        f = sim.field(i)
        assert np.array_equal(f[obj], near.field(i)[obj]) and np.array_equal(f[~obj], far.field(i)[~obj])
    # the two flat fields are the same noise: strongly correlated at zero lag
    a = np.stack([near.field(i) for i in range(20)]).ravel()
    b = np.stack([far.field(i) for i in range(20)]).ravel()
    lags, bp, _ = sim.realised_depth_covariance(0.1 * L, L)
    rho_real = bp[0] / (near.sigma_px * far.sigma_px)
    assert np.corrcoef(a, b)[0, 1] == pytest.approx(rho_real, abs=0.05)
    sim.close(), near.close(), far.close()


def test_reported_errors(p, ctx):
    L = p.distance
    d = np.tile(np.geomspace(0.2 * L, L, SHAPE[1]), (SHAPE[0], 1))
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, depth_planes=3, depth_noise="shared")
    rep = sim.plan_report()
    assert "3 range plane(s)" in rep and "interpolation error" in rep and "two-range physics" in rep
    assert np.isfinite(sim.depth_error) and sim.info["depth_error"] == sim.depth_error
    # the worst pair's physics correlation is the two-range physics' own value
    at = sim.depth_error_at
    bp, _ = turb.depth_covariance(p, 0.0, at["range1"], at["range2"])
    s = turb.sigma_at_range(p, [at["range1"], at["range2"]])
    assert at["physics_corr"] == pytest.approx(bp / (s[0] * s[1]), rel=1e-3)
    assert sim.depth_error >= abs(at["sampler_corr"] - at["physics_corr"]) - 1e-12
    sim.close()


def test_flat_scene_keeps_its_class(p, ctx):
    sim = turb.Simulator(p, (16, 16), context=ctx, measure_error=False)
    assert type(sim) is turb.Simulator
    sim.close()


@pytest.mark.parametrize("kw, exc, word", [
    (dict(depth="far"), TypeError, "depth"),
    (dict(depth=np.ones((3, 3))), ValueError, "shape"),
    (dict(depth=np.full(SHAPE, np.nan)), ValueError, "NaN"),
    (dict(depth=np.full(SHAPE, -1.0)), ValueError, "negative"),
    (dict(depth=np.full(SHAPE, "a")), TypeError, "dtype"),
    (dict(depth=np.ones(SHAPE), wind=(1, 0), depth_noise="shared"), ValueError, "wind"),
    (dict(depth=np.ones(SHAPE), sensor={"bogus": 1}), ValueError, "sensor"),
    (dict(depth=np.ones(SHAPE), exposure=0.01), ValueError, "exposure"),
    (dict(depth=np.ones(SHAPE), blur="random"), ValueError, "blur"),
    (dict(depth=np.ones(SHAPE), geometry="paper"), ValueError, "geometry"),
    (dict(depth=np.ones(SHAPE), method="paper"), ValueError, "method"),
    (dict(depth=np.ones(SHAPE), depth_tolerance=0.0), ValueError, "depth_tolerance"),
    (dict(depth=np.ones(SHAPE), depth_tolerance="x"), TypeError, "depth_tolerance"),
    (dict(depth=np.ones(SHAPE), depth_planes=0), ValueError, "depth_planes"),
    (dict(depth=np.ones(SHAPE), max_planes=True), TypeError, "max_planes"),
    (dict(depth=np.ones(SHAPE), depth_noise="layers"), ValueError, "depth_noise"),
])
def test_bad_input(p, ctx, kw, exc, word):
    with pytest.raises(exc, match=word):
        turb.Simulator(p, SHAPE, context=ctx, measure_error=False, **kw)


def test_cn2_profile_is_refused_with_depth(p, ctx):
    prof = p.replace(cn2=0.0, cn2_profile=np.full(8, p.cn2))
    with pytest.raises(ValueError, match="cn2_profile"):
        turb.Simulator(prof, SHAPE, context=ctx, depth=np.ones(SHAPE))


def test_bad_calls_after_creation(p, ctx):
    sim = turb.Simulator(p, SHAPE, depth=np.full(SHAPE, 500.0), context=ctx, measure_error=False)
    with pytest.raises(ValueError, match="range1"):
        sim.realised_depth_covariance(-1.0, 100.0)
    with pytest.raises(ValueError, match="depth"):
        sim.realised_correlation([0, 1])
    with pytest.raises(ValueError, match="stages"):
        sim.render(np.zeros(SHAPE, np.float32), 0, stages=("tilt",))
    with pytest.raises(ValueError, match="index"):
        sim.field(-1)
    sim.close()
    with pytest.raises(ValueError, match="closed"):
        sim.field(0)
