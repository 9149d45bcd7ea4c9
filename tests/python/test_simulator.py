"""Field synthesis: reproducibility, shapes, hard cases, bad input, and the
covariance each method realises against independent references (the paper's
recipe in numpy; Monte Carlo of Eq. 41; b of Eq. 15)."""

import numpy as np
import pytest

import turb
from reference import paper_recipe as ref


@pytest.fixture(scope="module")
def fig10():
    return turb.preset("fig10")


def test_field_shape_dtype_and_reproducible(ctx, fig10):
    sim = turb.Simulator(fig10, (48, 80), seed=5, context=ctx, geometry="paper")
    f3 = sim.field(3)
    assert f3.shape == (48, 80, 2) and f3.dtype == np.float32 and np.all(np.isfinite(f3))
    f0 = sim.field(0)
    f1 = sim.field(1)
    assert not np.array_equal(f0, f1)                      # real and imaginary parts differ
    assert np.array_equal(sim.field(3), f3)                # order does not matter
    sim2 = turb.Simulator(fig10, (48, 80), seed=5, context=ctx, geometry="paper")
    assert np.array_equal(sim2.field(1), f1)               # a fresh plan gives the same bits
    assert np.array_equal(sim2.field(0), f0)
    assert not np.array_equal(sim.field(0, seed=6), f0)


def test_programs_are_cached_across_plans(ctx, fig10):
    for m in ("exact", "paper"):
        turb.Simulator(fig10, (16, 16), context=ctx, method=m, geometry="paper")
    n = ctx.programs_built
    for m in ("exact", "paper"):
        turb.Simulator(fig10, (20, 24), context=ctx, method=m, geometry="paper")
    assert ctx.programs_built == n


def test_zero_turbulence_gives_zero_field(ctx, fig10):
    sim = turb.Simulator(fig10.replace(cn2=0.0), (32, 32), context=ctx, geometry="paper")
    f = sim.field(0)
    assert np.all(f == 0)
    assert sim.sigma_px == 0


@pytest.mark.parametrize("shape", [(1, 64), (37, 101), (61, 1), (1, 1)])
def test_odd_and_prime_sizes(ctx, fig10, shape):
    sim = turb.Simulator(fig10, shape, context=ctx, geometry="paper")
    f = sim.field(0)
    assert f.shape == shape + (2,) and np.all(np.isfinite(f))
    assert sim.info["grid_height"] >= shape[0] and sim.info["grid_width"] >= shape[1]


def test_bad_input(ctx, fig10):
    with pytest.raises(ValueError, match="height"):
        turb.Simulator(fig10, (0, 5), context=ctx, geometry="paper")
    with pytest.raises(ValueError, match="method"):
        turb.Simulator(fig10, (8, 8), method="fast", context=ctx, geometry="paper")
    with pytest.raises(TypeError):
        turb.Simulator(fig10, (8.5, 8), context=ctx, geometry="paper")
    with pytest.raises(TypeError):
        turb.Simulator({"cn2": 1}, (8, 8), context=ctx, geometry="paper")
    with pytest.raises(ValueError, match="tolerance"):
        turb.Simulator(fig10, (8, 8), tolerance=0, context=ctx, geometry="paper")
    with pytest.raises(ValueError, match="seed"):
        turb.Simulator(fig10, (8, 8), seed=-1, context=ctx, geometry="paper")
    with pytest.raises(turb.TooLargeError, match="MB"):
        turb.Simulator(fig10, (16384, 16384), context=ctx, method="paper", geometry="paper")
    sim = turb.Simulator(fig10, (8, 8), context=ctx, geometry="paper")
    with pytest.raises(ValueError, match="index"):
        sim.field(-1)
    with pytest.raises(TypeError):
        sim.field(1.5)
    with pytest.raises(ValueError, match="lags"):
        sim.realised_correlation([8])
    with pytest.raises(ValueError, match="direction"):
        sim.realised_correlation([1], direction="z")


def _b(params):
    return lambda eta: turb.correlation(eta, params.rho, geometry="paper")


def test_paper_method_realises_the_numpy_recipe(ctx, fig10):
    """Independent reference: the recipe in numpy (double precision FFTs)."""
    H, W = 40, 56
    sim = turb.Simulator(fig10, (H, W), method="paper", context=ctx, geometry="paper")
    My, Mx = sim.info["grid_height"], sim.info["grid_width"]
    assert (My, Mx) == (80, 112)
    P = ref.paper_power(My, Mx, fig10.f_theta_d_px, _b(fig10))
    Cxx, Cxy, Cyy = ref.realised_cov(*P[:3])
    lags = np.arange(0, W)
    cp, cq = sim.realised_correlation(lags, "x")
    np.testing.assert_allclose(cp[1:], Cxx[0, lags[1:]], atol=2e-6)
    np.testing.assert_allclose(cq[1:], Cyy[0, lags[1:]], atol=2e-6)
    lags = np.arange(1, H)
    cp, cq = sim.realised_correlation(lags, "diag")
    par = 0.5 * (Cxx[lags, lags] + Cyy[lags, lags]) + Cxy[lags, lags]
    np.testing.assert_allclose(cp, par, atol=2e-6)
    assert abs(sim.info["clipped_fraction"] - P[3]) < 0.01


@pytest.mark.parametrize("method", ["exact", "paper"])
def test_reported_error_matches_its_definition(ctx, fig10, method):
    """covariance_error is the max over lags of |realised - b|; check it along two
    directions against b computed independently of the plan."""
    H, W = 64, 64
    sim = turb.Simulator(fig10, (H, W), method=method, context=ctx, geometry="paper")
    worst = 0.0
    for direction, scale in (("x", 1.0), ("diag", np.sqrt(2.0))):
        lags = np.arange(1, 64)
        cp, cq = sim.realised_correlation(lags, direction)
        bp, bq = turb.correlation(lags * scale / fig10.f_theta_d_px, fig10.rho, geometry="paper")
        worst = max(worst, np.max(np.abs(cp - bp)), np.max(np.abs(cq - bq)))
    assert worst <= sim.covariance_error + 1e-6
    assert sim.covariance_error < 0.5 * worst + 0.5   # the reported value is not absurdly large
    c0 = sim.realised_correlation([0])
    assert abs(c0[0][0] - 1) <= sim.variance_error + 1e-6


def test_exact_beats_paper_at_256(ctx, fig10):
    exact = turb.Simulator(fig10, (256, 256), context=ctx, geometry="paper")
    paper = turb.Simulator(fig10, (256, 256), method="paper", context=ctx, geometry="paper")
    # NOTES.md measured 0.165 for the paper's recipe at U = 256
    assert 0.05 < paper.covariance_error < 0.3
    assert exact.covariance_error < paper.covariance_error / 4


@pytest.mark.parametrize("method", ["exact", "paper"])
def test_monte_carlo_agrees_with_realised_covariance(ctx, fig10, method):
    """Eq. 41 over many independent fields agrees with the realised covariance
    within its standard error: the device really draws what the plan says."""
    H, W = 32, 64
    sim = turb.Simulator(fig10, (H, W), method=method, context=ctx, seed=11, geometry="paper")
    fields = np.stack([sim.field(i) for i in range(600)])
    lags = np.array([1, 2, 4, 8, 16, 32])
    cp, cq, sp, sq = ref.empirical_correlation(fields, lags, sim.sigma_px)
    rp, rq = sim.realised_correlation(lags, "x")
    assert np.all(np.abs(cp - rp) < 5 * sp + 1e-3), (cp, rp, sp)
    assert np.all(np.abs(cq - rq) < 5 * sq + 1e-3), (cq, rq, sq)
    var = np.mean(fields.astype(np.float64) ** 2, axis=(0, 1, 2)) / sim.sigma_px**2
    r0 = sim.realised_correlation([0])[0][0]
    assert np.all(np.abs(var - r0) < 0.1)


def test_sub_pixel_correlation_length_folds_aliases(ctx, fig10):
    """f theta_D = 0.3 px: the spectrum reaches far beyond Nyquist, so the plan
    must fold aliases; the realised variance stays right."""
    p = fig10.replace(focal_length=0.3 * 0.3 / 2.009)
    assert p.f_theta_d_px < 0.35
    sim = turb.Simulator(p, (32, 32), context=ctx, geometry="paper")
    assert sim.info["alias_terms"] > 0
    assert sim.variance_error < 0.02
    f = sim.field(0)
    assert np.all(np.isfinite(f))


def test_huge_outer_scale_and_large_f_theta_d(ctx, fig10):
    for p in (fig10.replace(height=4e3), fig10.replace(focal_length=15.0)):
        sim = turb.Simulator(p, (24, 40), context=ctx, geometry="paper")
        assert np.all(np.isfinite(sim.field(0)))
        assert np.isfinite(sim.covariance_error)


def test_outer_scale_extremes(ctx, fig10):
    """rho from ~1 to ~1e6 works; below the supported range a clear error names rho."""
    for h in (0.2, 1e5):
        p = fig10.replace(height=h)
        sim = turb.Simulator(p, (32, 32), context=ctx, geometry="paper")
        assert np.all(np.isfinite(sim.field(0))) and sim.covariance_error < 0.2
    with pytest.raises(ValueError, match="rho"):
        turb.Simulator(fig10.replace(height=0.01), (16, 16), context=ctx, geometry="paper")


def test_closed_simulator_raises(ctx, fig10):
    with turb.Simulator(fig10, (16, 16), context=ctx, geometry="paper") as sim:
        sim.field(0)
    for call in (lambda: sim.field(0), lambda: sim.realised_correlation([1]),
                 lambda: sim.render(np.zeros((16, 16), np.float32), 0)):
        with pytest.raises(ValueError, match="closed"):
            call()
    sim.close()  # idempotent


def test_two_scale_is_the_exact_method_by_name():
    """method="two_scale" names the default method: the same plan and the same bits as "exact"."""
    img = np.random.default_rng(3).random((24, 30)).astype(np.float32)
    a = turb.Simulator(turb.preset("fig10"), (24, 30), method="exact", blur="none", seed=5, measure_error=False, geometry="paper")
    b = turb.Simulator(turb.preset("fig10"), (24, 30), method="two_scale", blur="none", seed=5, measure_error=False, geometry="paper")
    assert b.method == "exact"
    assert a.render(img, 7).tobytes() == b.render(img, 7).tobytes()
    with pytest.raises(ValueError, match="method"):
        turb.Simulator(turb.preset("fig10"), (24, 30), method="two-scale", geometry="paper")


def test_realized_correlation_is_the_earlier_spelling():
    s = turb.Simulator(turb.preset("fig10"), (32, 32), geometry="paper")
    lags = np.arange(0, 6)
    for a, b in zip(s.realised_correlation(lags, "x"), s.realized_correlation(lags, "x")):
        assert np.array_equal(a, b)
