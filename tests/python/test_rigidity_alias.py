"""Rigid frozen flow where the pixel grid folds aliases (docs/frozen_flow.md, "Rigid fine
part"): the cell power is a 2x2 matrix of rank two there, drawn from two white noises of
the layer's positions through the symmetric square root (libturb/src/synthesis/flow_rigid.c).

References:
- rigidity: the identity e(x, t + 1) = e(x - d, t) of a rigidly moving field at whole-pixel
  shifts (no interpolation floor; unrelated frames give sqrt(2)), as in test_rigidity.py;
- the realised covariance: a Monte Carlo of rendered fields (structure function, and the
  variance of the lattice curl, which a rank-one field lacks: the second noise's power);
- whole-pixel shifts: the continuous physics (the plan's theory, itself checked against the
  printed-order quadrature in test_frozen_flow.py), since an alias q = k + 2 pi n then moves
  with its cell's phase exactly.
Every test names its geometry: the expected values depend on it.
"""
import numpy as np
import pytest

import turb
from test_frozen_flow import _mc, structure

FR = 30.0


def unit_shift(P, geometry):
    return turb.layers(P, 1, (1.0, 0.0), FR, geometry=geometry)[0]["shift"][0]


def one_layer(preset, geometry, shape, d, seed=3):
    P = turb.preset(preset)
    u = unit_shift(P, geometry)
    return turb.Simulator(P, shape, blur="none", wind=(d[0] / u, d[1] / u), frame_rate=FR, layers=1, boiling=0.0,
                          seed=seed, measure_error=False, geometry=geometry)


def residuals(s, d, pairs, start=1000):
    """Interior rms residual of frame t + 1 against frame t moved by d, over the frame's rms."""
    H, W = s.shape
    dx, dy = d
    m = 2 * max(abs(dx), abs(dy)) + 8
    out = []
    for t in range(start, start + pairs):
        a, b = s.field(t), s.field(t + 1)
        r = b[m + dy:H - m + dy, m + dx:W - m + dx] - a[m:H - m, m:W - m]
        out.append(np.sqrt(np.mean(r ** 2)) / np.sqrt(np.mean(a[m:H - m, m:W - m] ** 2)))
    return np.array(out)


SCENES = [("fig12", "paper"), ("fig10", "spherical"), ("fig11", "spherical")]
CASES = [((192, 192), (4, 0), 20), ((192, 192), (4, 4), 20), ((512, 512), (8, 0), 6), ((512, 512), (-8, 4), 6)]


@pytest.mark.parametrize("preset, geometry", SCENES)
@pytest.mark.parametrize("shape, d, pairs", CASES)
def test_aliased_grid_translates_rigidly(preset, geometry, shape, d, pairs):
    """Grids that fold aliases (fig12 under the paper geometry: one ring, 8 terms; every
    preset under the spherical one) translate rigidly: residual <= 0.02, as rank-one grids.
    The 192^2 runs span a window change (every window_frames frames)."""
    s = one_layer(preset, geometry, shape, d)
    (L,) = s.layers
    assert L["shift_px_per_frame"] == pytest.approx(d, abs=1e-9)
    assert s.info["alias_rings"] > 0 and L["rigid"] and L["screen_life_frames"] == 0
    assert L["rigid_noises"] == 2
    r = residuals(s, d, pairs)
    print(f"{preset} {geometry} {shape} {d}: {s.info['alias_rings']} rings, windows of {L['window_frames']} frames: "
          f"residual median {np.median(r):.4f}, max {r.max():.4f}")
    if shape[0] == 192:
        assert L["window_frames"] < pairs
    assert np.all(np.isfinite(r)) and r.max() <= 0.02, r


def test_window_changes_of_an_aliased_grid_do_not_show():
    """Both noises are pure functions of (seed, layer, position): the pairs that straddle a
    new window stay rigid (<= 0.02). They show the kernel's tail beyond its reach more than
    on rank-one grids: measured 0.0146 against a median of 0.0067 at 192^2, (4, 4) px/frame
    (rank one, test_rigidity.py: 0.014 against 0.008), so within 2.5x of the median."""
    d = (4, 4)
    s = one_layer("fig10", "spherical", (192, 192), d)
    r = residuals(s, d, 40)
    T = s.layers[0]["window_frames"]
    at_change = [i for i, t in enumerate(range(1000, 1040)) if (t + 1) % T == 0]
    assert at_change and r[at_change].max() <= 2.5 * np.median(r) and r.max() <= 0.02, (T, r)


def curl_variance(sim):
    """E c^2 of the lattice curl c = [e_y(x + 1, y) - e_y] - [e_x(x, y + 1) - e_x] from the
    plan's realised covariance C(v) = E e(p) e(p + v)^T at dt = 0 (unit sigma)."""
    lx, ly = np.array([0, 1, 0, 1, 0]), np.array([0, 0, 1, -1, -1])
    (C0, C10, C01, C1m, C0m), _ = sim.space_time_correlation(lx, ly, np.zeros(5, int))
    return 2 * (C0[0, 0] + C0[1, 1] - C10[1, 1] - C01[0, 0] - C1m[0, 1] + C10[0, 1] + C0m[0, 1] - C0[0, 1])


def curl_monte_carlo(sim, n=48):
    v = []
    for s in range(n):
        e = sim.field(1000 + 37 * s, seed=s) / sim.sigma_px
        c = (e[:-1, 1:, 1] - e[:-1, :-1, 1]) - (e[1:, :-1, 0] - e[:-1, :-1, 0])
        v.append(np.mean(c ** 2))
    return np.mean(v), np.std(v, ddof=1) / np.sqrt(n)


def test_monte_carlo_of_rank_two_rigid_frames_against_the_exact_realised_covariance():
    """fig10 under the spherical geometry (14 alias rings), one layer at (3, 1) px/frame:
    - the structure function of rendered fields over 48 seeds at random frames, on and off
      the layer's track out to dt = 40 (beyond the old crossfaded lives), |z| < 4.5;
    - the lattice curl's variance, |z| < 4.5. It is the transverse power that only the
      second noise gives: measured 0.136 sigma^2 here against 0.0006 for the rank-one grid
      of the paper geometry (checked too), so a missing or correlated second noise is
      hundreds of standard errors off;
    - at these whole-pixel shifts the realised covariance is the physics to 1e-3."""
    P = turb.preset("fig10")
    u = unit_shift(P, "spherical")
    sim = turb.Simulator(P, (64, 96), blur="none", wind=(3.0 / u, 1.0 / u), frame_rate=FR, layers=1, seed=0,
                         geometry="spherical")
    assert sim.info["alias_rings"] > 0 and sim.layers[0]["rigid"]
    dts = [1, 1, 6, 20, 40]
    lags = [(4, 1), (1, 0), (19, 6), (60, 20), (62, 40)]
    lx, ly = np.array([l[0] for l in lags]), np.array([l[1] for l in lags])
    real, theory = sim.space_time_correlation(lx, ly, np.array(dts))
    assert np.max(np.abs(real - theory)) < 1e-3 and sim.temporal_error < 1e-3
    (C0,), _ = sim.space_time_correlation(np.array([0]), np.array([0]), np.array([0]))
    mean, se = _mc(sim, lags, dts)
    z = (mean - structure(real, C0)) / se
    print("structure: max |z|", np.abs(z).max())
    assert np.all(np.abs(z) < 4.5), z
    for geometry, lo, hi in [("spherical", 0.05, 0.5), ("paper", 0.0, 0.005)]:
        s = sim if geometry == "spherical" else turb.Simulator(
            P, (64, 96), blur="none", wind=(3.0 / unit_shift(P, "paper"), 1.0 / unit_shift(P, "paper")),
            frame_rate=FR, layers=1, seed=0, geometry="paper")
        pred = curl_variance(s)
        m, e = curl_monte_carlo(s)
        print(f"{geometry}: curl variance {pred:.5f}, Monte Carlo {m:.5f} +- {e:.5f}")
        assert lo < pred < hi and abs(m - pred) < 4.5 * e, (geometry, pred, m, e)


def test_sub_pixel_alias_phases_move_with_their_own_phase():
    """The folded aliases move with their own phase e^{-i (k + 2 pi n).d t} (alias phase
    groups, libturb/src/synthesis/flow_alias.c; test_alias_phase.py checks them against the
    continuous physics and a Monte Carlo). The scene of the former limit of
    docs/frozen_flow.md: fig10, spherical, two layers at 0.23 and 0.06 px/frame, where the
    lumped fold put realised - theory of B_xx(0, 6) at 1.3e-2. Now within 1e-3 at every dt
    (measured: |excess| <= 5e-4, the spatial error of this 40x56 grid)."""
    sim = turb.Simulator(turb.preset("fig10"), (40, 56), blur="none", wind=(0.02, 0.0), frame_rate=FR, layers=2,
                         boiling=0.0, geometry="spherical")
    assert all(L["rigid"] for L in sim.layers) and sim.info["alias_rings"] > 0
    assert sum(L["alias_groups"] for L in sim.layers) >= 1
    dts = np.array([1, 3, 6, 12])
    real, theory = sim.space_time_correlation(np.zeros(4, int), np.zeros(4, int), dts)
    excess = real[:, 0, 0] - theory[:, 0, 0]
    assert np.all(np.abs(excess) < 1e-3) and sim.temporal_error <= 1e-3 and sim.covariance_error <= 1e-3, excess
