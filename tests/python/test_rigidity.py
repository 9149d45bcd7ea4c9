"""Rigid frozen flow (docs/frozen_flow.md, "Rigid fine part"): under boiling = 0 one layer
translates rigidly for as long as the video runs. Measured as the interior rms residual
of frame t + 1 against frame t moved by the layer's shift, over the rms of the frame
(both components).

The shifts are whole pixels (the wind is chosen so), so the best shift is exactly the
layer's and the moved frame needs no interpolation: the residual is the frames'
non-rigidity alone, with no interpolation floor. Its reference is the identity
e(x, t + 1) = e(x - d, t) of a rigidly moving field; unrelated frames give sqrt(2).
What is left is the coarse part's crossfade (its screens live >= 96 frames, a residual
of about pi / (2 T) of its rms) and the fine kernel's tail beyond its reach.
"""
import numpy as np
import pytest

import turb

P = turb.preset("fig10")
FR = 30.0


def unit_shift():
    return turb.layers(P, 1, (1.0, 0.0), FR, geometry="paper")[0]["shift"][0]


def residuals(shape, d, pairs=24, start=1000, boiling=0.0, step=1):
    """Residual of frame t + step against frame t moved by step d = (dx, dy) px, for `pairs`
    t from `start` on (they span several fine windows), interior (margin 2 |d| step + 8)."""
    H, W = shape
    u = unit_shift()
    s = turb.Simulator(P, shape, blur="none", wind=(d[0] / u, d[1] / u), frame_rate=FR, layers=1, boiling=boiling,
                       seed=3, measure_error=False, geometry="paper")
    (L,) = s.layers
    assert L["shift_px_per_frame"] == pytest.approx(d, abs=1e-9)
    dx, dy = d[0] * step, d[1] * step
    m = 2 * max(abs(dx), abs(dy)) + 8
    out = []
    for t in range(start, start + pairs * step, step):
        a, b = s.field(t), s.field(t + step)
        # frame t + step at (y + dy, x + dx) is frame t at (y, x)
        r = b[m + dy:H - m + dy, m + dx:W - m + dx] - a[m:H - m, m:W - m]
        out.append(np.sqrt(np.mean(r ** 2)) / np.sqrt(np.mean(a[m:H - m, m:W - m] ** 2)))
    return np.array(out), L


CASES = [((192, 192), (4, 0)), ((192, 192), (8, 0)), ((512, 512), (4, 0)), ((512, 512), (8, 0)),
         ((192, 192), (4, 4)), ((512, 512), (-8, 4)), ((160, 224), (0, 8)), ((224, 160), (6, -2))]


@pytest.mark.parametrize("shape, d", CASES)
def test_one_layer_translates_rigidly(shape, d):
    r, L = residuals(shape, d)
    print(f"{shape}, {d} px/frame, fine windows of {L['window_frames']} frames, coarse life "
          f"{L['screen_life_frames_coarse']}: residual median {np.median(r):.4f}, max {r.max():.4f}")
    assert L["rigid"] and L["screen_life_frames"] == 0
    assert np.all(np.isfinite(r)) and r.max() <= 0.02


def test_window_changes_do_not_show_and_far_frames_stay_rigid():
    """A new fine window (every window_frames frames) holds the same field where it
    overlaps the last: the pairs that straddle a change are no worse than the others
    (only the kernel's tail beyond its reach differs: measured 0.014 against 0.008 at the
    diagonal wind, within 2x); frames near 10^6 keep it."""
    for d in [(4, 4), (0, 8)]:
        r, L = residuals((192, 192), d, pairs=40)
        T = L["window_frames"]
        at_change = [i for i, t in enumerate(range(1000, 1040)) if (t + 1) % T == 0]
        assert at_change and r[at_change].max() <= 2 * np.median(r) and r.max() <= 0.02, (d, T, r)
    r, _ = residuals((192, 192), (4, 0), pairs=4, start=1_000_003)
    assert r.max() <= 0.02, r


def test_boiling_keeps_its_crossfade():
    """boiling > 0 keeps its documented meaning: the fine screens are crossfaded (not rigid)
    over 2 F / boiling frames, so consecutive frames differ more than under rigid flow."""
    r0, _ = residuals((192, 192), (4, 0), pairs=6)
    r1, L = residuals((192, 192), (4, 0), pairs=6, boiling=3.0)
    assert not L["rigid"] and L["screen_life_frames"] > 0
    assert np.median(r1) > 2 * np.median(r0), (r0, r1)


def test_monte_carlo_of_rigid_frames_against_the_exact_realised_covariance():
    """The exact realised space-time covariance of rigid frames (fine part C_hi(v - d dt),
    no envelope) against a Monte Carlo of rendered fields (structure function over 48
    seeds at random frames), on the layer's track out to the lag 2 T at which a crossfaded
    fine screen (T = its wrap-limited epoch here) would have died; the crossfaded plan's
    covariance (boiling 1e-3, wrap-limited lives) is rejected by the same frames."""
    from test_frozen_flow import _mc, structure
    u = unit_shift()
    kw = dict(blur="none", wind=(3.0 / u, 1.0 / u), frame_rate=FR, layers=1, seed=0, geometry="paper")
    sim = turb.Simulator(P, (64, 96), **kw)
    old = turb.Simulator(P, (64, 96), boiling=1e-3, **kw)
    (L,), (Lo,) = sim.layers, old.layers
    assert L["rigid"] and not Lo["rigid"]
    dts = [1, 6, Lo["epoch_frames"], 2 * Lo["epoch_frames"], 2 * Lo["epoch_frames"]]
    # one pixel off the track at short lags (on it, the structure function is the float
    # rounding of identical values), on it and two pixels off at 2 T
    lags = [(4, 1), (19, 6), (3 * dts[2], dts[2]), (3 * dts[3], dts[3]), (3 * dts[4] + 2, dts[4])]
    lx, ly = np.array([l[0] for l in lags]), np.array([l[1] for l in lags])
    real, theory = sim.space_time_correlation(lx, ly, np.array(dts))
    assert np.max(np.abs(real - theory)) < 1e-3 and sim.temporal_error < 1e-3
    (C0,), _ = sim.space_time_correlation(np.array([0]), np.array([0]), np.array([0]))
    mean, se = _mc(sim, lags, dts)
    z = (mean - structure(real, C0)) / se
    print("rigid: max |z|", np.abs(z).max(), "structure", np.round(structure(real, C0)[:, 0, 0], 4),
          "se", np.round(se[:, 0, 0], 4))
    assert np.all(np.abs(z) < 4.5), z
    real_old, _ = old.space_time_correlation(lx, ly, np.array(dts))
    (C0o,), _ = old.space_time_correlation(np.array([0]), np.array([0]), np.array([0]))
    z_old = (mean - structure(real_old, C0o)) / se
    print("crossfaded: max |z|", np.abs(z_old).max())
    assert np.abs(z_old).max() > 6, z_old
