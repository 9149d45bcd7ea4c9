"""Per-pixel weights of joint range planes (depth_weights="blup", the default with
depth_noise="joint"; docs/depth.md, "Weights in range").

References: the two-range physics B(r; R1, R2) (turb.depth_covariance, checked against a
first-principles ray reference in test_depth.py) for the predictor's formula and for the
error at ranges the planner never evaluates; the exact covariance of the construction
(realised_depth_covariance: Hankel transforms with the plan's coherence) against a Monte
Carlo of rendered fields; the plane fields themselves, bit for bit, on the planes.
"""

import numpy as np
import pytest

import turb
from turb import depth_render as dr

SHAPE = (32, 48)


def bands(L, ranges):
    d = np.empty(SHAPE)
    w = SHAPE[1] // len(ranges)
    for i, r in enumerate(ranges):
        d[:, i * w:(i + 1) * w] = r
    return d


def predictor(p, planes, R, lag):
    """c = B_PP^-1 b(R) from turb.depth_covariance at the predictor's lag (0: B par; else
    par + perp) and s = sigma(R) / sqrt(c B_PP(0) c), the variance-restoring factor."""
    X = np.append(planes, R)
    n = X.size
    i, j = np.triu_indices(n)
    bp0, _ = turb.depth_covariance(p, np.zeros(i.size), X[i], X[j])
    bp, bq = turb.depth_covariance(p, np.full(i.size, float(lag)), X[i], X[j])
    B0, Bw = np.zeros((n, n)), np.zeros((n, n))
    B0[i, j] = B0[j, i] = bp0
    Bw[i, j] = Bw[j, i] = bp0 if lag == 0 else bp + bq
    P = n - 1
    c = np.linalg.solve(Bw[:P, :P], Bw[:P, P])
    return c, np.sqrt(B0[P, P] / (c @ B0[:P, :P] @ c))


@pytest.mark.parametrize("weights", ["blup", "blup0"])
def test_predictor_formula_and_planes_bit_for_bit(p, ctx, weights):
    """Two planes (0.1 L, L) and a band at their geometric midpoint: its weights are
    s^g B_PP(r0)^-1 b(r0) with B_PP(r0) = B(r0; R_p, R_q), b_p = B(r0; R_p, R_m) (r0 = 0: the
    par component, else par + perp), s = sigma(R_m) / sqrt(c B_PP(0) c), all from
    turb.depth_covariance here, g the plan's variance power in [0, 1], r0 the plan's predictor
    lag ("blup0": 0); the band's field is that blend of the plane fields; the bands on the
    planes are the plane fields bit for bit (a given depth_planes keeps the planes on the
    range's ends)."""
    L = p.distance
    Rm = np.sqrt(0.1) * L
    d = bands(L, [0.1 * L, Rm, L])
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_planes=2, seed=13,
                         **({} if weights == "blup" else dict(depth_weights=weights)))
    assert sim.depth_weights == weights and sim.info["depth_weights"] == weights
    np.testing.assert_array_equal(sim.planes, [0.1 * L, L])
    g, lag = sim._rp.weight_power, sim._rp.weight_lag
    assert 0 <= g <= 1 and lag in ((0.0,) if weights == "blup0" else (0.0, 1.0, 2.0))
    c, s = predictor(p, np.array([0.1 * L, L]), Rm, lag)
    ref = c * s ** g
    np.testing.assert_allclose(sim._W[:, 0, 20], ref, rtol=2e-5)
    pf, f = sim.plane_fields(3), sim.field(3)
    blend = ref[0] * pf[0][:, 16:32].astype(np.float64) + ref[1] * pf[1][:, 16:32]
    assert np.max(np.abs(f[:, 16:32] - blend)) < 1e-4 * p.sigma_px
    np.testing.assert_array_equal(f[:, :16], pf[0][:, :16])
    np.testing.assert_array_equal(f[:, 32:], pf[1][:, 32:])
    sim.close()


def quarter_error(p, sim, ranges):
    """Largest |realised - turb.depth_covariance| / (sigma sigma') over all pairs of ``ranges``."""
    worst = 0.0
    for a, R1 in enumerate(ranges):
        for R2 in ranges[a:]:
            lags, bp, bq = sim.realised_depth_covariance(R1, R2)
            tp, tq = turb.depth_covariance(p, lags.astype(float), np.full(lags.size, R1), np.full(lags.size, R2))
            s = turb.sigma_at_range(p, R1) * turb.sigma_at_range(p, R2)
            worst = max(worst, np.max(np.abs(bp - tp)) / s, np.max(np.abs(bq - tq)) / s)
    return worst


# 0.05: 16-50 s, 0.01: 41-98 s on the 2-core EPYC at load 4.5-8 (most of it the two-range tables of
# the planner's trials); the only checks of the planner's count, of the default tolerance's count
# and of the error between the nodes
@pytest.mark.slow
@pytest.mark.parametrize("tol, most", [(0.05, 3), (0.01, 5)])
def test_tolerance_honoured_with_the_fewest_planes(p, ctx, tol, most):
    """depth_tolerance over 10x in range (0.05: met at 3 planes, the planner's first trial;
    0.01, the default: not at 3, so it jumps to the count the P^-2 fall predicts, 5): the
    planner takes the fewest planes whose error (knots and midpoints) meets it, one plane
    fewer does not; the last plane lies inside the far end and the far end's weights are the
    predictor's from turb.depth_covariance; and at ranges the planner never evaluated (quarter
    points of the first, the last and the far end's intervals, where the weights are
    interpolated) the construction's covariance is within the tolerance of the physics."""
    L = p.distance
    d = np.tile(np.geomspace(0.1 * L, L, SHAPE[1]), (SHAPE[0], 1))
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_tolerance=tol)
    P = len(sim.planes)
    assert sim.depth_tolerance_met and sim.depth_interpolation_error <= tol and 2 <= P <= most
    lo, hi = d.min(), d.max()
    np.testing.assert_allclose(sim.planes, lo * (hi / lo) ** (np.arange(P) / (P - 1 + 1 / 6)), rtol=1e-12)
    fewer = dr.JointPlanes(sim._model, dr.far_plane_set(lo, hi, P - 1), weights="blup", far=hi)
    assert fewer.interpolation_error() > tol
    if P == 3:  # the far end's pixels: the predictor extrapolated from the planes
        c, s = predictor(p, sim.planes, hi, sim._rp.weight_lag)
        np.testing.assert_allclose(sim._W[:, 0, -1], c * s ** sim._rp.weight_power, rtol=2e-5)
    R = sim.planes
    quarters = [R[0] * (R[1] / R[0]) ** 0.25, R[-2] * (R[-1] / R[-2]) ** 0.75, R[-1] * (hi / R[-1]) ** 0.25]
    worst = quarter_error(p, sim, quarters)
    assert worst <= tol, worst
    sim.close()


def test_monte_carlo_against_the_realised_covariance(p, ctx):
    """A band between two planes (0.1 L, L) blends them with the predictor's weights: the
    sample covariance of rendered fields within that band and across to the far band
    (lags 0, 4, 8 px) against the construction's exact covariance, z-scores < 5 (batch means)."""
    L = p.distance
    Rm = np.sqrt(0.1) * L
    d = bands(L, [Rm, L, 0.1 * L])
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_planes=2, seed=29)
    pairs = [(4, Rm, 4, Rm, 0), (8, Rm, 12, Rm, 4), (12, Rm, 20, L, 8), (15, Rm, 19, L, 4)]
    n, batches = 480, 12
    est = np.zeros((batches, len(pairs), 2))
    for b in range(batches):
        for t in range(n // batches):
            f = sim.field(b * (n // batches) + t)
            for k, (c1, _, c2, _, _) in enumerate(pairs):
                est[b, k] += (np.mean(f[:, c1, 0] * f[:, c2, 0]), np.mean(f[:, c1, 1] * f[:, c2, 1]))
        est[b] /= n // batches
    mean, se = est.mean(0), est.std(0, ddof=1) / np.sqrt(batches)
    for k, (_, R1, _, R2, lag) in enumerate(pairs):
        lags, bp, bq = sim.realised_depth_covariance(R1, R2)
        # columns run across the image: the lag is along the row, the x component is parallel
        i = list(lags).index(lag)
        for c, ref in ((0, bp[i]), (1, bq[i])):
            z = (mean[k, c] - ref) / se[k, c]
            assert abs(z) < 5, (pairs[k], c, mean[k, c], ref, se[k, c])
    sim.close()


@pytest.mark.parametrize("kw, word", [
    (dict(depth_weights="nearest"), "depth_weights"),
    (dict(depth_weights=3), "depth_weights"),
    (dict(depth_weights="blup", depth_noise="shared"), "depth_weights"),
    (dict(depth_weights="blup", depth_noise="slabs"), "depth_weights"),
    (dict(depth_weights="blup0", depth_noise="shared"), "depth_weights"),
    (dict(depth_weights="BLUP"), "depth_weights"),
])
def test_bad_input(p, ctx, kw, word):
    with pytest.raises(ValueError, match=word):
        turb.Simulator(p, SHAPE, depth=np.full(SHAPE, 500.0), context=ctx, measure_error=False, **kw)
