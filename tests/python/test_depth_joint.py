"""Range planes drawn jointly (depth_noise="joint", the default; docs/depth.md, "Joint draw").

References: the two-range physics B(r; R1, R2) (turb.depth_covariance, itself checked
against a first-principles ray reference in test_depth.py), the target coherence
S12 / sqrt(S11 S22) (turb.depth_spectrum), the flat spherical Simulator at a range (bit
for bit where a depth map has one range), and Monte Carlo of rendered fields with
batch-means standard errors.
"""

import numpy as np
import pytest

import turb
from turb import _turb

SHAPE = (32, 48)


def test_coherence_table_against_the_target(p, ctx):
    """The coherence the C plan realises (its table, as the device interpolates it) against
    S_pq / sqrt(S_pp S_qq) from turb.depth_spectrum, between the table's nodes, over the
    cells' wavenumbers (the wave lattice's spacing h to the pixel grid's corner)."""
    d = dict(p._inputs)
    d["cn2_profile"] = None
    R = [200.0, 632.0, 2000.0]
    dp = _turb.DepthPlan(ctx._ctx, d, 24, 24, 1e-3, False, False, R)
    h = 2 * np.pi / dp.info(0)["wave_lattice_period"]  # every nonzero cell has |k| >= h
    k = np.concatenate([np.geomspace(h, 0.05, 7), np.linspace(0.05, 4.4, 400) + 0.00125])
    for a, b in [(1, 0), (2, 0), (2, 1)]:
        S = turb.depth_spectrum(p, k, np.full(k.size, R[a]), np.full(k.size, R[b]))
        Sa = turb.depth_spectrum(p, k, np.full(k.size, R[a]), np.full(k.size, R[a]))
        Sb = turb.depth_spectrum(p, k, np.full(k.size, R[b]), np.full(k.size, R[b]))
        err = np.abs(dp.coherence(a, b, k) - S / np.sqrt(Sa * Sb))
        assert err.max() < 2e-4, (a, b, err.max(), k[err.argmax()])
    np.testing.assert_array_equal(dp.coherence(1, 1, k), 1.0)
    dp.close()


def test_monte_carlo_against_the_two_range_physics(p, ctx):
    """Two bands on the planes (0.1 L, L): the sample covariance of rendered fields across
    the bands (lags 0, 4, 16 px) and within them against B(r; R1, R2), z-scores < 5 (batch
    means over frames). One shared noise would give 0.83 sigma sigma' at zero lag where the
    physics has 0.42 (test_depth_render.py), a z-score in the tens here."""
    L = p.distance
    d = np.empty(SHAPE)
    d[:, :24], d[:, 24:] = 0.1 * L, L
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_planes=2, seed=21)
    assert sim.depth_noise == "joint" and list(sim.planes) == pytest.approx([0.1 * L, L])
    pairs = [(20, 0.1, 24, 1.0, 4), (23, 0.1, 23 + 16, 1.0, 16), (22, 0.1, 30, 1.0, 8),
             (10, 0.1, 10, 0.1, 0), (30, 1.0, 30, 1.0, 0), (26, 1.0, 30, 1.0, 4)]
    # zero lag across ranges: the same pixel cannot have two ranges, so compare the plane fields
    n, batches = 1200, 12
    est = np.zeros((batches, len(pairs) + 1, 2))
    for b in range(batches):
        acc = np.zeros((len(pairs) + 1, 2))
        for i in range(n // batches):
            pf = sim.plane_fields(b * (n // batches) + i)
            f = sim.field(b * (n // batches) + i)
            for j, (c1, _, c2, _, _) in enumerate(pairs):
                acc[j] += (np.mean(f[:, c1, 0] * f[:, c2, 0]), np.mean(f[:, c1, 1] * f[:, c2, 1]))
            acc[-1] += (np.mean(pf[0, :, :, 0] * pf[1, :, :, 0]), np.mean(pf[0, :, :, 1] * pf[1, :, :, 1]))
        est[b] = acc / (n // batches)
    mean, se = est.mean(0), est.std(0, ddof=1) / np.sqrt(batches)
    refs = pairs + [(0, 0.1, 0, 1.0, 0)]
    r = np.array([float(lag) for *_, lag in refs])
    bp, bq = turb.depth_covariance(p, r, np.array([a * L for _, a, _, _, _ in refs]),
                                   np.array([b * L for _, _, _, b, _ in refs]))
    for j in range(len(refs)):
        for c, ref in enumerate((bp[j], bq[j])):
            z = (mean[j, c] - ref) / se[j, c]
            assert abs(z) < 5, (refs[j], c, mean[j, c], ref, se[j, c])
    # the cross-range zero lag: the physics' 0.42, far from the shared noise's 0.83
    s = sim._model.sigma(0.1 * L) * sim._model.sigma(L)
    assert abs(mean[-1, 0] / s - bp[-1] / s) < 0.06
    sim.close()


def test_depth_error_is_the_interpolation_error(p, ctx):
    """depth_error (the realised covariance of the construction against B(r; R, R') over five
    ranges) at 3 planes: the shared noise's 0.41 gone to the interpolation level (the exact
    range-interpolation table of docs/depth.md: 0.075-0.079 at 3 planes over 10x); on the
    planes alone (5 planes, 5 ranges: every range a plane) it is the construction's own
    error."""
    L = p.distance
    d = np.full(SHAPE, L)
    d[:, :16], d[:, 16:32] = 0.1 * L, 0.3 * L
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, depth_planes=3)
    assert sim.depth_error < 0.12, sim.depth_error_at
    shared = turb.Simulator(p, SHAPE, depth=d, context=ctx, depth_planes=3, depth_noise="shared")
    assert shared.depth_error > 0.3
    sim5 = turb.Simulator(p, SHAPE, depth=d, context=ctx, depth_planes=5)
    assert sim5.depth_error < 1e-3, sim5.depth_error_at  # 5 ranges = the 5 planes
    for s in (sim, shared, sim5):
        s.close()


def test_constant_depth_and_limits(p, ctx):
    """A constant depth R is the flat spherical scene at R bit for bit (one plane, plane 0);
    beyond the path the field at L; R = 0 no distortion; the near plane of a joint set is
    the flat field at its range bit for bit (its coherence row is (1))."""
    L = p.distance
    for R in (0.3 * L, L):
        sim = turb.Simulator(p, SHAPE, depth=np.full(SHAPE, R), seed=5, context=ctx, measure_error=False)
        ref = turb.Simulator(p.replace(distance=R) if R != L else p, SHAPE, seed=5, context=ctx,
                             geometry="spherical", blur="none", measure_error=False)
        np.testing.assert_array_equal(sim.field(3), ref.field(3))
        sim.close(), ref.close()
    d = np.full(SHAPE, 3 * L)
    d[:, :8] = np.inf
    sim = turb.Simulator(p, SHAPE, depth=d, seed=5, context=ctx, measure_error=False)
    ref = turb.Simulator(p, SHAPE, seed=5, context=ctx, geometry="spherical", blur="none", measure_error=False)
    np.testing.assert_array_equal(sim.field(2), ref.field(2))
    sim.close()
    d = np.zeros(SHAPE)
    d[:, 24:] = L
    sim = turb.Simulator(p, SHAPE, depth=d, seed=5, context=ctx, measure_error=False)
    f = sim.field(0)
    assert np.all(f[:, :24] == 0) and np.all(np.isfinite(f)) and np.std(f[:, 24:]) > 0
    np.testing.assert_array_equal(f[:, 24:], ref.field(0)[:, 24:])  # one plane at L: plane 0
    sim.close()
    d = np.full(SHAPE, L)
    d[:, :16] = 0.1 * L
    sim = turb.Simulator(p, SHAPE, depth=d, seed=9, context=ctx, measure_error=False, depth_planes=2)
    near = turb.Simulator(p.replace(distance=0.1 * L), SHAPE, seed=9, context=ctx, geometry="spherical",
                          blur="none", measure_error=False)
    np.testing.assert_array_equal(sim.plane_fields(4)[0], near.field(4))
    np.testing.assert_array_equal(sim.field(4)[:, :16], near.field(4)[:, :16])
    # frame t is a pure function of (seed, t)
    a = sim.field(7)
    sim.field(2)
    np.testing.assert_array_equal(sim.field(7), a)
    for s in (sim, near, ref):
        s.close()


@pytest.mark.parametrize("ranges, word", [
    ([600.0, 200.0], "ranges\\[1\\]"),
    ([200.0, 4000.0], "ranges\\[1\\]"),
    ([float("nan")], "ranges\\[0\\]"),
    ([], "n_planes"),
    ([200.0] * 40, "n_planes"),
])
def test_bad_input(p, ctx, ranges, word):
    d = dict(p._inputs)
    d["cn2_profile"] = None
    with pytest.raises(ValueError, match=word):
        _turb.DepthPlan(ctx._ctx, d, 16, 16, 1e-3, False, False, ranges)


def test_bad_calls(p, ctx):
    d = dict(p._inputs)
    d["cn2_profile"] = None
    dp = _turb.DepthPlan(ctx._ctx, d, 16, 16, 1e-3, False, False, [500.0, 2000.0])
    with pytest.raises(ValueError, match="p, q"):
        dp.coherence(0, 2, np.array([0.1]))
    with pytest.raises(ValueError, match="k\\[0\\]"):
        dp.coherence(0, 1, np.array([np.nan]))
    with pytest.raises(ValueError, match="p = 5"):
        dp.info(5)
    dp.close()
    dp.close()
    with pytest.raises(ValueError, match="closed"):
        dp.fields(0, 0)
    with pytest.raises(ValueError, match="depth_noise"):
        turb.Simulator(p, SHAPE, context=ctx, depth=np.ones(SHAPE), depth_noise="coherent")
