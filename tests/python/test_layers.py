"""Frozen-flow layers and the theoretical space-time correlation (docs/frozen_flow.md).

Independent references: the whole-path correlation (an identity: the layers split the
xi integral), the printed-order quadrature of each layer's part of Eq. (13)
(tests/reference/geometry.layer_parts_printed_order), the frozen-flow geometry
v f / (z p) written out here, and the low-frequency limit of the temporal spectrum.
"""
import os
import sys

import numpy as np
import pytest

import turb

sys.path.insert(0, os.path.dirname(__file__))
from reference import geometry as geo  # noqa: E402

P = turb.preset("fig10")
LAGS = np.array([[0, 0], [1, 0], [0, 2], [3, -4], [25, 10], [-300, 120]], float)


def spatial(params, lags, geometry, profile=None):
    r = np.hypot(lags[:, 0], lags[:, 1])
    bp, bq = turb.correlation(r / params.f_theta_d_px, params.rho, geometry=geometry, profile=profile)
    out = np.empty((len(r), 2, 2))
    for i in range(len(r)):
        u = lags[i] / r[i] if r[i] > 0 else np.zeros(2)
        out[i] = bq[i] * np.eye(2) - (bq[i] - bp[i]) * np.outer(u, u)
    return out


@pytest.mark.parametrize("geometry", ["spherical", "paper"])
@pytest.mark.parametrize("n_layers", [1, 3, 8])
def test_layers_sum_to_the_spatial_correlation_at_tau_0(geometry, n_layers):
    B = turb.space_time_correlation(P, LAGS, 0.0, n_layers, (3.0, -1.0), 25.0, geometry=geometry)
    assert np.max(np.abs(B - spatial(P, LAGS, geometry))) < 1e-9
    L = turb.layers(P, n_layers, (3.0, -1.0), 25.0, geometry=geometry)
    assert abs(sum(l["share"] for l in L) - 1) < 1e-10
    assert L[0]["xi_a"] == 0 and L[-1]["xi_b"] == 1
    assert all(a["xi_b"] == b["xi_a"] for a, b in zip(L, L[1:]))


def test_layers_sum_with_a_profile():
    prof = np.array([4e-14, 1e-14, 2e-14, 0.5e-14])
    p = P.replace(cn2=0.0, cn2_profile=prof) if hasattr(P, "replace") else None
    if p is None:
        pytest.skip("Params.replace not available")
    B = turb.space_time_correlation(p, LAGS, 0.0, 5, (1.0, 1.0), 30.0, geometry="spherical")
    assert np.max(np.abs(B - spatial(p, LAGS, "spherical", profile=prof))) < 1e-9


@pytest.mark.parametrize("geometry", ["spherical", "paper"])
def test_layer_shares_centres_and_shifts_against_quadrature(geometry):
    v, fr = (2.0, -0.5), 60.0
    L = turb.layers(P, 3, v, fr, geometry=geometry)
    for l in L:
        _, _, share, xc = geo.layer_parts_printed_order(0.0, P.rho, l["xi_a"], l["xi_b"], geometry)
        assert abs(l["share"] - share) < 1e-7, (l, share)
        assert abs(l["xi"] - xc) < 1e-5, (l, xc)
        # frozen flow: the beam of direction theta crosses the layer at xi L theta
        # (spherical) or, for the printed M, reads separations as xi (1 - xi) L theta
        scale = l["xi"] if geometry == "spherical" else l["xi"] * (1 - l["xi"])
        px_per_frame = np.array(v) * P.focal_length / (P.pixel_pitch * P.distance * scale * fr)
        assert np.allclose(l["shift"], px_per_frame, rtol=1e-12)


@pytest.mark.parametrize("geometry", ["spherical", "paper"])
def test_same_pixel_temporal_correlation_against_quadrature(geometry):
    """B(0, tau) along and across a wind along x, two layers, against the printed-order
    quadrature of each layer's part of Eq. (13) at eta_j = |shift_j tau| / f theta_D."""
    v, fr, tau = (0.02, 0.0), 30.0, 1.0
    L = turb.layers(P, 2, v, fr, geometry=geometry)
    B = turb.space_time_correlation(P, np.zeros((1, 2)), tau, 2, v, fr, geometry=geometry)[0]
    ref = np.zeros(2)
    for l in L:
        eta = abs(l["shift"][0] * tau) / P.f_theta_d_px
        assert 0.01 < eta < 0.6
        bp, bq, _, _ = geo.layer_parts_printed_order(eta, P.rho, l["xi_a"], l["xi_b"], geometry)
        ref += [bp, bq]
    assert abs(B[0, 0] - ref[0]) < 1e-7 and abs(B[1, 1] - ref[1]) < 1e-7, (B, ref)
    assert abs(B[0, 1]) < 1e-15
    assert B[0, 0] < 0.9999  # it did decorrelate


def test_temporal_spectrum_low_frequency_limit():
    """One layer moving at u px/frame along x: B_xx(0, tau) = b_par(u |tau| / f theta_D), so
    the temporal spectrum at zero frequency is sum_tau B_xx = (f theta_D / u) 2 \\int b_par
    d eta = 2 c f theta_D / u, c the 1/eta coefficient of b_perp (b_par = d(eta b_perp)/d eta).
    The sum over |tau| <= T misses (f theta_D/u) 2 (c - X b_perp(X)), X = u T / f theta_D."""
    fr = 30.0
    (l,) = turb.layers(P, 1, (0.004, 0.0), fr, geometry="paper")
    u = l["shift"][0]
    T = 4000
    tau = np.arange(-T, T + 1, dtype=float)
    B = turb.space_time_correlation(P, np.zeros((tau.size, 2)), tau, 1, (0.004, 0.0), fr, geometry="paper")
    X = u * T / P.f_theta_d_px
    c = turb.correlation_table(P.rho, 10.0, geometry="paper").c_inf
    bpX = turb.correlation(X, P.rho, geometry="paper")[1]
    # trapezoid = sum minus half the end points; the sampling step u/f theta_D is small
    s = np.sum(B[:, 0, 0]) - 0.5 * (B[0, 0, 0] + B[-1, 0, 0])
    pred = 2 * c * P.f_theta_d_px / u - 2 * (c - X * bpX) * P.f_theta_d_px / u
    assert abs(s / pred - 1) < 2e-3, (s, pred, u)
    assert abs(B[T, 0, 0] - 1) < 1e-15


def test_hard_cases():
    z = np.zeros((4, 2))
    tau = np.array([0.0, 1.0, 10.0, 1e6])
    # no wind: the field never changes ...
    B = turb.space_time_correlation(P, z, tau, 4, (0.0, 0.0), 30.0, geometry="paper")
    assert np.allclose(B, np.eye(2), atol=1e-15)
    # ... unless it boils: exp(-boiling |tau| / frame_rate)
    B = turb.space_time_correlation(P, z, tau, 4, (0.0, 0.0), 30.0, boiling=3.0, geometry="paper")
    assert np.allclose(B[:, 0, 0], np.exp(-3.0 * tau / 30.0), rtol=1e-12, atol=1e-300)
    # huge wind: consecutive frames decorrelate (b_perp ~ c/eta at the shift)
    B = turb.space_time_correlation(P, z[:2], np.array([0.0, 1.0]), 4, (1e4, 0.0), 30.0, geometry="paper")
    assert np.abs(B[1]).max() < 1e-3
    # layers close to the camera: xi -> 0 gives large but finite shifts
    L = turb.layers(P, 256, (1.0, 0.0), 30.0, geometry="paper")
    assert L[0]["xi_a"] == 0 and 0 < L[0]["xi"] < L[0]["xi_b"] < 1e-2
    assert np.isfinite(L[0]["shift"][0]) and L[0]["shift"][0] > L[1]["shift"][0] > 0
    B = turb.space_time_correlation(P, z[:2], np.array([0.0, 1.0]), 256, (1.0, 0.0), 30.0, geometry="paper")
    assert np.all(np.isfinite(B)) and abs(B[0, 0, 0] - 1) < 1e-9


def test_reversing_wind_profile():
    """Wind +4 m/s at the camera, -4 m/s at the object: the layers move in opposite
    directions, and the correlation a frame pair carries is found downwind of each:
    B_xx at +shift_j tau exceeds B_xx at -shift_j tau for the nearest and farthest layer."""
    prof = np.array([[0.0, 4.0, 0.0], [1.0, -4.0, 0.0]])
    L = turb.layers(P, 6, prof, 30.0, geometry="paper")
    sx = np.array([l["shift"][0] for l in L])
    xi = np.array([l["xi"] for l in L])
    assert np.all(np.sign(sx) == np.sign(0.5 - xi))
    for j in (0, 5):
        tau = 20.0 / abs(sx[j])  # a 20-pixel displacement of layer j
        lags = np.array([[sx[j] * tau, 0.0], [-sx[j] * tau, 0.0]])
        B = turb.space_time_correlation(P, lags, tau, 6, prof, 30.0, geometry="paper")
        assert B[0, 0, 0] > B[1, 0, 0] + 0.02, (j, B[:, 0, 0], L[j]["share"])
    # and a constant wind's layers all move the same way
    L = turb.layers(P, 6, (4.0, 0.0), 30.0, geometry="paper")
    assert all(l["shift"][0] > 0 for l in L)


def test_layer_cut_against_the_continuous_path():
    """The layered model moves each interval of the path at its centre's image speed; the path
    itself moves each xi at its own, v(xi) f / (xi L p F). B(0, tau) of the continuous path by the
    printed-order quadrature of Eq. (13) with no cut (tests/reference/geometry.py
    path_same_pixel_printed_order), fig10 at 30 frames/s, one frame later: the 128-layer cut is
    that continuum within 1e-3 (the reference bench/flow_layer_error.py compares against), and the
    default 4 layers depart from it by what docs/frozen_flow.md states: 1.5e-3 / 5.0e-3 (xx / yy)
    under a uniform 0.5 m/s, 0.057 / 0.018 under a wind that steps from 0.5 to -0.5 m/s at xi =
    0.31, inside the third layer [0.23, 0.41], which then moves at its centre's -0.06 m/s."""
    fr = 30.0
    for prof, err4 in ((np.array([[0.0, 0.5, 0.0]]), (1.5e-3, 5.0e-3)),
                       (np.array([[0.0, 0.5, 0.0], [0.3, 0.5, 0.0], [0.32, -0.5, 0.0], [1.0, -0.5, 0.0]]),
                        (0.057, 0.018))):
        def shift(x, prof=prof):
            return np.interp(x, prof[:, 0], prof[:, 1]) * P.focal_length / (x * P.distance * P.pixel_pitch * fr)
        q = np.array(geo.path_same_pixel_printed_order(1.0, P.rho, shift, P.f_theta_d_px, n_panels=60, n_gl=6))
        B = {n: turb.space_time_correlation(P, np.zeros((1, 2)), 1.0, n, prof, fr)[0] for n in (4, 128)}
        print(q, {n: (b[0, 0], b[1, 1]) for n, b in B.items()})
        assert np.all(np.abs(np.array([B[128][0, 0], B[128][1, 1]]) - q) < 1e-3)
        d4 = np.abs(np.array([B[4][0, 0], B[4][1, 1]]) - q)
        assert np.all(np.abs(d4 - err4) < 0.1 * np.array(err4) + 2e-4), d4


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="n_layers"):
        turb.layers(P, 0, (1.0, 0.0), 30.0, geometry="paper")
    with pytest.raises(ValueError, match="frame_rate"):
        turb.layers(P, 2, (1.0, 0.0), 0.0, geometry="paper")
    with pytest.raises(ValueError, match="xi"):
        turb.layers(P, 2, [[0.5, 1, 0], [0.2, 1, 0]], 30.0, geometry="paper")
    with pytest.raises(ValueError, match="wind"):
        turb.layers(P, 2, [[0.5, np.nan, 0]], 30.0, geometry="paper")
    with pytest.raises(ValueError, match="boiling"):
        turb.space_time_correlation(P, np.zeros((1, 2)), 1.0, 2, (1.0, 0.0), 30.0, boiling=-1.0, geometry="paper")
    with pytest.raises(ValueError, match="wind"):
        turb.layers(P, 2, (1.0, 0.0, 3.0, 4.0), 30.0, geometry="paper")
