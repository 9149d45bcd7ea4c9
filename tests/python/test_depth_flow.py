"""Frozen flow with depth (docs/depth.md, "Frozen flow with depth"; python/turb/depth_flow.py):
the layers are cut once from the farthest range's path and move once, for every range plane.

References: the flat frozen-flow scene at the constant range (bit for bit), the identity
e(x, t + 1) = e(x - d, t) of a rigidly moving layer (whole-pixel shifts), the layer table's
boundaries in absolute distance, and for the two-range space-time covariance an independent
thin-layer quadrature of each slab's spectrum (tests/reference/depth_flow.py: geometric
optics, only turb.spectrum for the path's total), Hankel-transformed with scipy's Bessel
functions, against a Monte Carlo of rendered plane fields (z-scores).
"""
import math

import numpy as np
import pytest

import turb
from turb import _turb
from turb._errors import UnsupportedError
from turb.depth_flow import layer_table, plane_rows, _plane_simulator

from reference import depth_flow as ref

P = turb.preset("fig10")
L = P.distance
FR = 30.0


def depth_scene(depth, shape, **kw):
    kw.setdefault("measure_error", False)
    kw.setdefault("blur", "none")  # the tilt: the flat references below render none
    return turb.Simulator(P, shape, depth=depth, frame_rate=FR, **kw)


def flat(R, shape, **kw):
    p = P if R == L else P.replace(distance=R)
    return turb.Simulator(p, shape, geometry="spherical", blur="none", measure_error=False, frame_rate=FR, **kw)


# ------------------------------------------------------------------ the layer table
def test_rows_are_the_far_layers_cut_at_each_range():
    """Plane rows in xi_R = z / R from the far path's boundaries in absolute distance: the
    layer R falls in ends at xi_R = 1, layers beyond R keep rows with xi_a >= 1, the far
    plane's rows are turb.layers' own values; the shifts are the far layers' for every R."""
    table = layer_table(P, L, 3, np.array([[0.0, 0.15, 0.0]]), FR)
    own = turb.layers(P, 3, (0.15, 0.0), FR, geometry="spherical")
    z = [0.0] + [t["xi_b"] * L for t in own]  # absolute boundaries [m]
    far = plane_rows(table, L, L)
    assert np.array_equal(far[:, 0], [t["xi_a"] for t in own]) and np.array_equal(far[:, 1], [t["xi_b"] for t in own])
    for R in (1500.0, 500.0, 0.5 * z[1], z[1]):  # 500 m straddles layer 1; below layer 0; on a boundary
        rows = plane_rows(table, L, R)
        inside = [j for j in range(3) if z[j] < R]
        for j in range(3):
            assert rows[j, 2:] == pytest.approx(own[j]["shift"], abs=0)
            if j in inside:
                assert rows[j, 0] == pytest.approx(z[j] / R, rel=1e-14)
                assert rows[j, 1] == (1.0 if j == inside[-1] else pytest.approx(z[j + 1] / R, rel=1e-14))
            else:
                assert rows[j, 0] >= 1.0
    # a range a rounding error past a boundary: no sliver layer (its share would be ~1e-12)
    rows = plane_rows(table, L, z[1] * (1 + 1e-12))
    assert rows[0, 0] == 0.0 and rows[0, 1] == 1.0 and rows[1, 0] >= 1.0 and rows[2, 0] >= 1.0
    with pytest.raises(ValueError, match="range"):
        plane_rows(table, L, 2 * L)


# ------------------------------------------------------------------ limits, bit for bit
@pytest.mark.parametrize("R", [L, 0.3 * L, math.inf])
def test_constant_depth_is_the_flat_flow_scene_bit_for_bit(R):
    """A constant depth R: one plane at min(R, L), its layers the flat scene's own (the far
    path is R's), so every frame is the flat frozen-flow scene at min(R, L) bit for bit."""
    shape, wind = (24, 32), np.array([[0.0, 0.12, -0.05], [1.0, -0.2, 0.03]])  # a reversing profile
    s = depth_scene(np.full(shape, R), shape, wind=wind, layers=3, seed=11)
    f = flat(min(R, L), shape, wind=wind, layers=3, seed=11)
    assert len(s.planes) == 1 and s.depth_noise == "layers"
    for t in (0, 1, 7, 1000):
        assert np.array_equal(s.field(t), f.field(t)), t
    img = np.random.default_rng(0).random(shape)
    assert np.array_equal(s.render(img, 5), f.render(img, 5))
    assert [l["shift"] for l in s.layers] == [l["shift_px_per_frame"] for l in f.layers]
    s.close(), f.close()


def test_wind_zero_holds_every_plane_still():
    shape = (24, 32)
    d = np.full(shape, L)
    d[:, :12] = 0.2 * L
    s = depth_scene(d, shape, wind=(0.0, 0.0), layers=2, depth_planes=2, seed=4)
    a, b = s.plane_fields(0), s.plane_fields(6)
    assert np.array_equal(a, b) and np.all(np.isfinite(a)) and a.std() > 0.1
    s.close()


# ------------------------------------------------------------------ rigidity, one shift
def test_planes_move_rigidly_by_one_shared_shift():
    """One layer (boiling 0), 2 px/frame at the far path's centre: both planes' fields at
    t + 1 equal their fields at t moved by the same 2 px (interior rms residual / rms, as
    tests/python/test_rigidity.py measures); a 1 or 3 px shift leaves a large residual."""
    shape = (48, 64)
    unit = turb.layers(P, 1, (1.0, 0.0), FR, geometry="spherical")[0]["shift"][0]
    d = np.full(shape, L)
    d[:, :30] = 600.0
    s = depth_scene(d, shape, wind=(2.0 / unit, 0.0), layers=1, depth_planes=2, seed=9)
    assert s.planes.tolist() == [600.0, L]
    for sim in s._plane_sims:
        assert sim.layers[0]["shift_px_per_frame"][0] == pytest.approx(2.0, abs=1e-9)
    m = 12

    def resid(a, b, dx):
        r = b[:, m + dx:shape[1] - m + dx] - a[:, m:shape[1] - m]
        return np.sqrt(np.mean(r ** 2)) / np.sqrt(np.mean(a[:, m:shape[1] - m] ** 2))

    worst, wrong = 0.0, np.inf
    for t in range(1000, 1012):
        a, b = s.plane_fields(t), s.plane_fields(t + 1)
        for p in range(2):
            worst = max(worst, resid(a[p], b[p], 2))
            wrong = min(wrong, resid(a[p], b[p], 1), resid(a[p], b[p], 3))
    print(f"residual at the shared shift {worst:.4f}; at 1 or 3 px {wrong:.3f}")
    assert worst <= 0.02 and wrong > 0.1  # measured 0.014 and 0.22
    s.close()


# ------------------------------------------------------------------ two-range space-time covariance
@pytest.mark.slow  # about 23 s on the loaded 2-core machine; the only check of the claim, so in the default run
def test_two_range_space_time_covariance_against_the_shared_layers():
    """Monte Carlo of rendered plane fields at 500 m (straddling layer 1 of three) and L, at
    lags in space and time, against sum_j C[sqrt(S_j,p S_j,q)](v - d_j tau) from the
    independent thin-layer quadrature; the alternatives "independent planes" and "planes not
    moving together" are rejected."""
    shape, N = (40, 48), 64
    wind = (0.15, 0.0)
    d = np.full(shape, L)
    d[:, :20] = 500.0
    s = depth_scene(d, shape, wind=wind, layers=3, depth_planes=2, seed=0)
    assert s.planes.tolist() == [500.0, L]
    own = turb.layers(P, 3, wind, FR, geometry="spherical")
    # shifts v f / (z p F) at each far layer's centre z = xi L
    shifts = np.array([[wind[0] * P.focal_length / (l["xi"] * L * P.pixel_pitch * FR), 0.0] for l in own])
    z = [0.0] + [l["xi_b"] * L for l in own]
    k, w = ref.hankel_grid()
    lay = ref.Layers(P, z, k)
    S = [lay.spectra(500.0), lay.spectra(L)]
    # the quadrature's shape against turb.spectrum, and the unit variance of the convention
    for R, Sp in zip((500.0, L), S):
        pr = P.replace(distance=R) if R != L else P
        assert np.sum(w * k * Sp.sum(axis=0)) / (4 * np.pi) == pytest.approx(pr.sigma_px ** 2, rel=3e-3)
    assert not np.any(S[0][2]) and np.all(S[1] > 0)
    # structure functions E[(a_p,c(x, t) - a_q,c(x + v, t + tau))^2] (the long-range part
    # cancels, so pixel means of one frame pair scatter little): (p, q, component, v, tau)
    T = 4
    stats = [(0, 1, 0, (0, 0), 0), (0, 1, 1, (0, 0), 0), (0, 1, 0, (2, 0), 0), (0, 0, 0, (11, 0), T),
             (0, 1, 0, (11, 0), T), (1, 0, 0, (3, 0), T), (1, 1, 0, (1, 0), T), (1, 1, 1, (11, 0), T),
             (0, 1, 1, (0, 3), T)]

    def structure(sh, cross=True):
        out = []
        for p, q, c, v, tau in stats:
            var = ref.cross_covariance(k, w, S[p], S[p], sh, (0, 0), 0)[c, c] + \
                ref.cross_covariance(k, w, S[q], S[q], sh, (0, 0), 0)[c, c]
            out.append(var - 2 * (ref.cross_covariance(k, w, S[p], S[q], sh, v, tau)[c, c] if cross else 0.0))
        return np.array(out)

    theory, still, independent = structure(shifts), structure(0 * shifts), structure(shifts, cross=False)
    samples = np.zeros((N, len(stats)))
    H, W = shape
    for i in range(N):
        t0 = 101 + 37 * i
        fr = {0: s.plane_fields(t0, seed=1000 + i), T: s.plane_fields(t0 + T, seed=1000 + i)}
        for n, (p, q, c, (dx, dy), tau) in enumerate(stats):
            a, b = fr[0][p][..., c], fr[tau][q][..., c]
            samples[i, n] = np.mean((a[0:H - dy, 0:W - dx] - b[dy:H, dx:W]) ** 2)
    mean, se = samples.mean(axis=0), samples.std(axis=0, ddof=1) / math.sqrt(N)
    zs, z_ind, z_still = (mean - theory) / se, (mean - independent) / se, (mean - still) / se
    for st, m, e, th, z1, z2, z3 in zip(stats, mean, se, theory, zs, z_ind, z_still):
        print(f"{st}: MC {m:.4f} ± {e:.4f}, shared layers {th:.4f} (z {z1:+.2f}); independent planes z {z2:+.1f}, "
              f"unmoved z {z3:+.1f}")
    assert np.all(np.abs(zs) < 4.5)
    assert np.min(np.abs(z_ind[:3])) > 6                  # the planes are correlated as shared layers make them
    assert np.max(np.abs(z_still[3:])) > 6                # and they move by the layers' shifts,
    assert abs(z_still[4]) > 3.5                          # across the planes too (the fast layer's track)
    s.close()


# ------------------------------------------------------------------ hard cases
@pytest.mark.slow  # 20-40 s on the loaded machine (two measured plans); the only check of these claims
def test_range_below_the_nearest_layer_and_memory():
    """A plane nearer than the first boundary sees layer 0 alone (one built layer, the far
    layer's shift); every plane keeps one grid design; the scene's memory is the planes' sum."""
    shape = (24, 32)
    table = layer_table(P, L, 3, np.array([[0.0, 0.15, 0.0]]), FR)
    R0 = 0.5 * table[0]["xi_b"] * L
    d = np.full(shape, L)
    d[:, :10] = R0
    s = depth_scene(d, shape, wind=(0.15, 0.0), layers=3, depth_planes=2, seed=2, measure_error=True)
    near, far = s._plane_sims
    # the near plane's one layer covers its whole path: its realised spatial covariance is the
    # flat scene's at R0 (the plan's exact error against the path's model)
    assert near.info["covariance_error"] <= 1e-3 and far.info["covariance_error"] <= 1e-3
    # the far plane is the flat flow scene at L bit for bit, also beside a nearer plane
    f = flat(L, shape, wind=(0.15, 0.0), layers=3, seed=2)
    assert np.array_equal(s.plane_fields(3)[1], f.field(3))
    f.close()
    assert len(near.layers) == 1 and len(far.layers) == 3
    assert near.layers[0]["shift_px_per_frame"] == pytest.approx(table[0]["shift"], abs=0)
    assert near.info["grid_width"] == far.info["grid_width"] and near.info["coarse_grid"] == far.info["coarse_grid"]
    assert near.info["memory_device"] < far.info["memory_device"]
    assert s.info["memory_device"] == near.info["memory_device"] + far.info["memory_device"]
    f = s.plane_fields(3)[0]
    assert np.all(np.isfinite(f)) and 0.2 * s._model.sigma(R0) < f.std() < 3 * s._model.sigma(R0)
    s.close()


# ------------------------------------------------------------------ bad input
ROWS = np.array([[0.0, 0.5, 1.0, 0.0], [0.5, 1.0, 0.2, 0.0], [1.2, 3.0, 0.1, 0.0]])


@pytest.mark.parametrize("rows, word", [
    (np.array([[0.0, 0.4, 1.0, 0.0], [0.5, 1.0, 0.2, 0.0], [1.2, 3.0, 0.1, 0.0]]), "without gaps"),
    (np.array([[0.1, 0.5, 1.0, 0.0], [0.5, 1.0, 0.2, 0.0], [1.2, 3.0, 0.1, 0.0]]), "xi_a"),
    (np.array([[0.0, 0.5, 1.0, 0.0], [0.5, 0.9, 0.2, 0.0], [1.2, 3.0, 0.1, 0.0]]), "cover"),
    (np.array([[0.0, 0.5, 1.0, 0.0], [0.5, 1.5, 0.2, 0.0], [1.5, 3.0, 0.1, 0.0]]), "end at xi = 1"),
    (np.array([[0.0, 0.5, np.nan, 0.0], [0.5, 1.0, 0.2, 0.0], [1.2, 3.0, 0.1, 0.0]]), "shift"),
    (np.array([[0.0, 0.5, 1.0, 0.0], [0.5, 1.0, 0.2, 2e6], [1.2, 3.0, 0.1, 0.0]]), "shift"),
    (np.array([[0.0, 0.5, 1.0, 0.0], [0.5, 1.0, 0.2, 0.0], [0.9, 3.0, 0.1, 0.0]]), "beyond"),
    (np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.2, 0.0], [1.2, 3.0, 0.1, 0.0]]), "xi_a < xi_b"),
])
def test_bad_flow_layers_are_named(rows, word):
    with pytest.raises(ValueError, match="flow_layers") as e:
        _plane_simulator(rows, P, (16, 16), wind=(0.1, 0.0), layers=3, measure_error=False, blur="none")
    assert word in str(e.value)


def test_flow_layers_need_wind_and_their_row_count():
    ctx = turb.Context()
    d = dict(P._inputs)
    with pytest.raises(ValueError, match="n_layers rows"):
        _plane_simulator(ROWS[:2], P, (16, 16), context=ctx, wind=(0.1, 0.0), layers=3, measure_error=False)
    with pytest.raises(ValueError, match="need frozen flow"):
        _turb.Plan(ctx._ctx, d, 16, 16, 0, 1e-3, 0, 1, 3, False, False, n_layers=3, flow_layers=ROWS)
    with pytest.raises(UnsupportedError, match="random"):
        _plane_simulator(ROWS, P, (16, 16), context=ctx, wind=(0.1, 0.0), layers=3, measure_error=False,
                         blur="random")
    ok = _plane_simulator(ROWS, P, (16, 16), context=ctx, wind=(0.1, 0.0), layers=3, measure_error=False, blur="none")
    assert [l["shift_px_per_frame"] for l in ok.layers] == [(1.0, 0.0), (0.2, 0.0)]
    ok.close()


@pytest.mark.parametrize("kw, word", [
    (dict(wind=(0.1, 0.0), layers=17), "layers"),
    (dict(wind=(0.1, 0.0), frame_rate=0.0), "frame_rate"),
    (dict(wind=(0.1, 0.0), boiling=-1.0), "boiling"),
    (dict(wind=(0.1,)), "wind"),
    (dict(wind=(0.1, 0.0), depth_noise="slabs"), "depth_noise"),
    (dict(wind=(0.1, 0.0), exposure=0.01), "exposure"),
    (dict(layers=2), "wind"),
])
def test_bad_depth_flow_options_are_named(kw, word):
    with pytest.raises(ValueError, match=word):
        turb.Simulator(P, (16, 16), depth=np.full((16, 16), L), measure_error=False, **kw)
