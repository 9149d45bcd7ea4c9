"""The library's two-scale synthesis (method "exact") against the numpy reference.

* the plan's design (grids, spacing, waves, alias rings) is the reference's
  ``design`` for the same scene and tolerance;
* its exactly measured error equals the reference's ``error`` (every lag, every
  sub-cell position) and its realised covariance equals the reference's mean over
  positions;
* the device's fields equal the reference sampler fed with the same Philox noise
  (a direct slow implementation of every stage: filters, both FFTs, waves,
  coarse nodes, spline), to float32 rounding;
* the method's targets (docs/two_scale.md): within 1e-3 at every lag and in the variance for fig10/11/12
  at 256^2 and 1024^2; every tolerance tier meets its tolerance (exact metric and
  Monte Carlo).
"""


import numpy as np
import pytest
import scipy.fft

import turb
from reference import paper_recipe as ref
from reference import two_scale as ts


def _ref(p, shape, tol=1e-3, sim=None):
    """The reference design; with ``sim``, for the library plan's choices (the planner
    picks kc, s and grid sides by measured FFT cost; the reference then builds the
    same method with them)."""
    if sim is None:
        d = ts.design(p, *shape, tol)
    else:
        i = sim.info
        kc = i["kc"]
        J = (i["wave_lattice_side"] - 1) // 2
        d = ts.design(p, *shape, tol, kc=kc, s=i["coarse_spacing"], M_hi_override=(i["grid_height"], i["grid_width"]),
                      N_lo_override=(i["coarse_grid"], i["coarse_grid"]), J2_override=(J, J))
    return d, ts.build(p, *shape, d)


@pytest.mark.parametrize("name, shape", [("fig10", (40, 56)), ("fig11", (37, 23)), ("fig12", (48, 48)),
                                         ("fig10", (1, 50))])
def test_design_and_exact_error_match_the_reference(ctx, name, shape):
    p = turb.preset(name)
    sim = turb.Simulator(p, shape, context=ctx, geometry="paper")
    d, b = _ref(p, shape, sim=sim)
    info = sim.info
    assert (info["grid_height"], info["grid_width"]) == tuple(d["M_hi"])
    assert info["coarse_grid"] == d["N_lo"][0] and info["coarse_spacing"] == d["s"]
    assert info["n_waves"] == (2 * d["J2"][0] + 1) ** 2
    assert info["alias_terms"] == (2 * d["alias"] + 1) ** 2 - 1
    e = ts.error(b)
    assert sim.covariance_error == pytest.approx(max(e["max_error"], e["variance_error"]), abs=2e-7)
    assert sim.variance_error == pytest.approx(e["variance_error"], abs=2e-7)
    # realised covariance = mean over the s^2 sub-cell positions, any signed lag
    H, W = shape
    vy = np.array([0, min(1, H - 1), min(3, H - 1), H - 1, 0, -min(2, H - 1)])
    vx = np.array([min(1, W - 1), 0, min(5, W - 1), -(W - 1), 0, min(7, W - 1)])
    C = np.stack([ts.realised_cov(b, "all", vy=[a], vx=[c])[:, 0, 0].mean(0) for a, c in zip(vy, vx)])
    r = np.hypot(vx, vy)
    ux = np.where(r > 0, vx / np.where(r > 0, r, 1), 1.0)
    uy = np.where(r > 0, vy / np.where(r > 0, r, 1), 0.0)
    par = ux * ux * C[:, 0] + 2 * ux * uy * C[:, 1] + uy * uy * C[:, 2]
    perp = uy * uy * C[:, 0] - 2 * ux * uy * C[:, 1] + ux * ux * C[:, 2]
    par[r == 0] = perp[r == 0] = 0.5 * (C[r == 0, 0] + C[r == 0, 2])
    cp, cq = sim._plan.realised_correlation(vx.astype(np.int32), vy.astype(np.int32))
    np.testing.assert_allclose(cp, par, atol=2e-6)
    np.testing.assert_allclose(cq, perp, atol=2e-6)


def _philox_complex(ctx, seed, pair, first, n):
    """Two complex normals (z1, z2) of Philox blocks first .. first + n - 1."""
    g = ctx.gaussian_noise(4 * (first + n), seed=seed, stream=pair).astype(np.float64)[4 * first:]
    g = g.reshape(n, 4)
    return g[:, 0] + 1j * g[:, 1], g[:, 2] + 1j * g[:, 3]


def _filters(P, sigma):
    F = np.stack(ts.sqrt2x2(*np.moveaxis(P, -1, 0)), -1)
    cut = 1e-12 * np.sqrt(np.max(P[..., 0] + P[..., 2]))
    F = np.where(np.abs(F) < cut, 0.0, F)
    return (sigma * F).astype(np.float32).astype(np.float64)


def _reference_pair(ctx, b, sigma, seed, pair):
    """The device's sampler, stage by stage in float64, with its own noise."""
    H, W = b["H"], b["W"]
    Fh, Fl, Fw = _filters(b["P_hi"], sigma), _filters(b["P_lo"], sigma), _filters(b["wave_P"], sigma)
    n_hi, n_lo, n_w = Fh[..., 0].size, Fl[..., 0].size, Fw[..., 0].size
    z1, z2 = _philox_complex(ctx, seed, pair, 0, n_hi + n_lo + n_w)
    parts = []
    for F, o, n in ((Fh, 0, n_hi), (Fl, n_hi, n_lo), (Fw, n_hi + n_lo, n_w)):
        a, c = z1[o:o + n].reshape(F.shape[:2]), z2[o:o + n].reshape(F.shape[:2])
        parts.append((F[..., 0] * a + F[..., 1] * c, F[..., 1] * a + F[..., 2] * c))
    hi = [scipy.fft.ifft2(x, norm="forward")[:H, :W] for x in parts[0]]
    crop = b["crop"]
    s, Nl = crop["s"], b["P_lo"].shape[0]
    iy = np.mod(crop["n0"] + np.arange(crop["ny"]), Nl)
    ix = np.mod(crop["n0"] + np.arange(crop["nx"]), Nl)
    Ey = np.exp(1j * np.outer((crop["n0"] + np.arange(crop["ny"])) * s, b["wave_ky"]))
    Ex = np.exp(1j * np.outer((crop["n0"] + np.arange(crop["nx"])) * s, b["wave_kx"]))
    out = np.empty((2, H, W, 2))
    for a in range(2):
        co = scipy.fft.ifft2(parts[1][a], norm="forward")[np.ix_(iy, ix)] + Ey @ parts[2][a] @ Ex.T
        f = hi[a] + b["Wy"] @ co @ b["Wx"].T
        out[0, ..., a], out[1, ..., a] = f.real, f.imag
    return out


@pytest.mark.parametrize("name, shape", [("fig10", (40, 56)), ("fig12", (33, 20))])
def test_device_field_equals_the_reference_sampler(ctx, name, shape):
    p = turb.preset(name)
    sim = turb.Simulator(p, shape, context=ctx, seed=5, measure_error=False, geometry="paper")
    _, b = _ref(p, shape, sim=sim)
    for pair in (0, 3):
        want = _reference_pair(ctx, b, sim.sigma_px, 5, pair)
        for par in range(2):
            got = sim.field(2 * pair + par).astype(np.float64)
            err = np.max(np.abs(got - want[par]))
            assert err < 2e-5 * sim.sigma_px * 10, (pair, par, err)


@pytest.mark.parametrize("shape", [(256, 256), (1024, 1024)])
@pytest.mark.parametrize("name", ["fig10", "fig11", "fig12"])
def test_issue_targets(ctx, name, shape):
    """Within 1e-3 of the variance at every lag inside the image and in each
    component's variance (measured exactly over every lag and sub-cell position)."""
    sim = turb.Simulator(turb.preset(name), shape, context=ctx, tolerance=1e-3, geometry="paper")
    assert sim.covariance_error < 1e-3 and sim.variance_error < 1e-3, sim.plan_report()
    assert "two-scale" in sim.plan_report()


@pytest.mark.parametrize("tol", [3e-3, 1e-3, 3e-4, 1e-4])
def test_every_tier_meets_its_tolerance(ctx, tol):
    """The planner's choice for each tolerance reaches it (exact metric), and a
    Monte Carlo of Eq. 41 agrees with the realised covariance within its standard
    error, on a small non-square grid."""
    p = turb.preset("fig11")
    H, W = 24, 48
    sim = turb.Simulator(p, (H, W), context=ctx, tolerance=tol, seed=3, geometry="paper")
    assert sim.covariance_error <= tol and sim.info["tier"] <= tol, sim.plan_report()
    fields = np.stack([sim.field(i) for i in range(400)])
    lags = np.array([1, 3, 8, 20, 40])
    cp, cq, sp, sq = ref.empirical_correlation(fields, lags, sim.sigma_px)
    rp, rq = sim.realised_correlation(lags, "x")
    assert np.all(np.abs(cp - rp) < 5 * sp + 1e-3), (cp, rp, sp)
    assert np.all(np.abs(cq - rq) < 5 * sq + 1e-3), (cq, rq, sq)


def test_frame_pairs_are_independent(ctx):
    """Frames 2m (real part) and 2m+1 (imaginary part) are uncorrelated: every
    lattice is symmetric with P(-k) = P(k)."""
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (16, 32), context=ctx, seed=2, measure_error=False, geometry="paper")
    a = np.stack([sim.field(2 * m) for m in range(300)]).astype(np.float64) / sim.sigma_px
    b = np.stack([sim.field(2 * m + 1) for m in range(300)]).astype(np.float64) / sim.sigma_px
    cross = np.mean(a * b, axis=0)                  # per pixel and component
    se = 1 / np.sqrt(300)
    assert np.max(np.abs(cross.mean(axis=(0, 1)))) < 5 * se


def test_more_accuracy_costs_more_points(ctx):
    p = turb.preset("fig10")
    pts = []
    for tol in (3e-3, 1e-4):
        sim = turb.Simulator(p, (200, 300), context=ctx, tolerance=tol, measure_error=False, geometry="paper")
        i = sim.info
        pts.append(i["grid_height"] * i["grid_width"] + i["coarse_grid"] ** 2)
        assert np.isnan(sim.covariance_error)
    assert pts[0] < pts[1]


@pytest.mark.parametrize("case", ["fthd=0.1", "fthd=50", "fthd=1e6", "rho=1.01", "rho=1e4"])
def test_hard_cases_meet_the_tolerance(ctx, case):
    """Sub-pixel and huge correlation lengths (f theta_D 0.1, 50 and 1e6 px: the
    alias fold, and a field almost constant over the image, whose whole variance
    sits in the wave lattice's k = 0 correction -- the moment integrals must resolve
    S on the scale 1/(f theta_D), far below the lattice), and extreme outer scales
    (rho 1.01 and 1e4: the slowest 1/r tail), on a non-square grid: the exact error
    stays within 1e-3 (the plan steps up a tier when its first design misses)."""
    p = turb.preset("fig10")
    key, val = case.split("=")
    val = float(val)
    if key == "fthd":
        p = p.replace(pixel_pitch=p.pixel_pitch * p.f_theta_d_px / val)
    else:
        p = p.replace(height=p.height * val / p.rho)
    sim = turb.Simulator(p, (64, 96), context=ctx, geometry="paper")
    assert sim.covariance_error < 1e-3 and sim.variance_error < 1e-3, sim.plan_report()
    if key == "fthd" and val < 1:
        assert sim.info["alias_terms"] > 0
    f = sim.field(1)
    assert np.all(np.isfinite(f))
    rms = np.sqrt(np.mean(f.astype(np.float64) ** 2)) / sim.sigma_px
    assert 0.02 < rms < 5   # a field of the right scale (one draw: loose), not zeros


@pytest.mark.parametrize("fthd", [0.35, 0.2])
def test_tabulated_alias_fold_matches_the_direct_fold(ctx, fthd):
    """Beyond the first alias ring the plan folds S from a table over the cell
    (libturb/src/synthesis/alias_fold.c); the reference folds every alias directly.
    A sub-pixel f theta_D (2 to 4 rings, the paper geometry, whose spectrum is cheap
    to evaluate in numpy) must give the reference's exactly measured error and
    realised covariance."""
    p = turb.preset("fig10")
    p = p.replace(pixel_pitch=p.pixel_pitch * p.f_theta_d_px / fthd)
    shape = (24, 32)
    sim = turb.Simulator(p, shape, context=ctx, geometry="paper")
    assert sim.info["alias_rings"] >= 2
    d, b = _ref(p, shape, sim=sim)
    assert sim.info["alias_terms"] == (2 * d["alias"] + 1) ** 2 - 1
    e = ts.error(b)
    assert sim.covariance_error == pytest.approx(max(e["max_error"], e["variance_error"]), abs=2e-7)
    vx, vy = np.array([1, 0, 3, 31, 5]), np.array([0, 1, 2, 0, 23])
    C = np.stack([ts.realised_cov(b, "all", vy=[a], vx=[c])[:, 0, 0].mean(0) for a, c in zip(vy, vx)])
    r = np.hypot(vx, vy)
    ux, uy = vx / r, vy / r
    par = ux * ux * C[:, 0] + 2 * ux * uy * C[:, 1] + uy * uy * C[:, 2]
    perp = uy * uy * C[:, 0] - 2 * ux * uy * C[:, 1] + ux * ux * C[:, 2]
    cp, cq = sim._plan.realised_correlation(vx.astype(np.int32), vy.astype(np.int32))
    np.testing.assert_allclose(cp, par, atol=2e-6)
    np.testing.assert_allclose(cq, perp, atol=2e-6)
