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


def test_predictor_formula_and_planes_bit_for_bit(p, ctx):
    """Two planes (0.1 L, L) and a band at their geometric midpoint: its weights are
    s^g B_PP^-1 b with B_PP = B(0; R_p, R_q), b_p = B(0; R_p, R_m), s = sigma(R_m) / sqrt(c B_PP c),
    all from turb.depth_covariance here, g the plan's variance power in [0, 1]; the band's
    field is that blend of the plane fields; the bands on the planes are the plane fields
    bit for bit."""
    L = p.distance
    Rm = np.sqrt(0.1) * L
    d = bands(L, [0.1 * L, Rm, L])
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_planes=2, seed=13)
    assert sim.depth_weights == "blup" and sim.info["depth_weights"] == "blup"
    g = sim._rp.weight_power
    assert 0 <= g <= 1
    R = np.array([0.1 * L, L, Rm])
    i, j = np.triu_indices(3)
    b, _ = turb.depth_covariance(p, np.zeros(i.size), R[i], R[j])
    B = np.zeros((3, 3))
    B[i, j] = B[j, i] = b
    c = np.linalg.solve(B[:2, :2], B[:2, 2])
    s = np.sqrt(B[2, 2] / (c @ B[:2, :2] @ c))
    ref = c * s ** g
    np.testing.assert_allclose(sim._W[:, 0, 20], ref, rtol=2e-5)
    pf, f = sim.plane_fields(3), sim.field(3)
    blend = ref[0] * pf[0][:, 16:32].astype(np.float64) + ref[1] * pf[1][:, 16:32]
    assert np.max(np.abs(f[:, 16:32] - blend)) < 1e-4 * p.sigma_px
    np.testing.assert_array_equal(f[:, :16], pf[0][:, :16])
    np.testing.assert_array_equal(f[:, 32:], pf[1][:, 32:])
    sim.close()


# 85 s and 107 s on the 2-core EPYC at load ~10 (most of it the two-range tables of the planner's
# trials); the only checks of the planner's count and of the error between the nodes
@pytest.mark.slow
@pytest.mark.parametrize("tol", [0.05, 0.03])
def test_tolerance_honoured_with_the_fewest_planes(p, ctx, tol):
    """depth_tolerance over 10x in range (0.05: met at 3 planes, the planner's first trial;
    0.03: not at 3, so it jumps to the count the P^-2 fall predicts): the planner takes the
    fewest planes whose error (planes and midpoints) meets it, one plane fewer does not; and
    at ranges the planner never evaluated (quarter points of two intervals, where the
    weights are interpolated) the construction's covariance is within the tolerance of the
    physics."""
    L = p.distance
    d = np.tile(np.geomspace(0.1 * L, L, SHAPE[1]), (SHAPE[0], 1))
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_tolerance=tol)
    P = len(sim.planes)
    assert sim.depth_tolerance_met and sim.depth_interpolation_error <= tol and P >= 2
    fewer = dr.JointPlanes(sim._model, dr.plane_set(sim.planes[0], sim.planes[-1], P - 1), weights="blup")
    assert fewer.interpolation_error() > tol
    # quarter points: 1/4 of the first interval and 3/4 of the last (in log R)
    Ra = sim.planes[0] * (sim.planes[1] / sim.planes[0]) ** 0.25
    Rb = sim.planes[-2] * (sim.planes[-1] / sim.planes[-2]) ** 0.75
    worst = 0.0
    for R1, R2 in ((Ra, Ra), (Ra, Rb), (Rb, Rb)):
        lags, bp, bq = sim.realised_depth_covariance(R1, R2)
        tp, tq = turb.depth_covariance(p, lags.astype(float), np.full(lags.size, R1), np.full(lags.size, R2))
        s = turb.sigma_at_range(p, R1) * turb.sigma_at_range(p, R2)
        worst = max(worst, np.max(np.abs(bp - tp)) / s, np.max(np.abs(bq - tq)) / s)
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
])
def test_bad_input(p, ctx, kw, word):
    with pytest.raises(ValueError, match=word):
        turb.Simulator(p, SHAPE, depth=np.full(SHAPE, 500.0), context=ctx, measure_error=False, **kw)
