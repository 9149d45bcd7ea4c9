"""The continuous physics' space-time covariance of one frozen-flow layer at sub-pixel
shifts, for tests/python/test_alias_phase.py.

One layer (layers=1) is the whole path (share 1), moved rigidly by d px/frame, so between
frames t and t + tau the continuous field's covariance at lag v is C(v - d tau) with
    C(l) = (2 pi)^-2 int S(|k|) khat khat^T cos(k.l) d^2k
         = (4 pi)^-1 int_0^inf S(k) k [J0(k r) I -+ J2(k r) (...)] dk,
the Hankel transforms of Eq. (13)'s spectrum: along l C_par = (4 pi)^-1 int S k (J0 - J2) dk,
across C_perp with J0 + J2. Computed here from turb.spectrum alone by Gauss-Legendre
panels (geometric in k, no wider than a Bessel half period), so it shares nothing with the
plan's realised sums (flow_error.c) or its correlation tables. Its alias sum is the
continuous one: every q carries its own phase, which is what the plan's alias phase groups
must reproduce.
"""
import numpy as np
import scipy.special

import turb


def _nodes(k_hi, r_max, n_gl=16):
    x, w = np.polynomial.legendre.leggauss(n_gl)
    edges = list(np.geomspace(1e-9, 1e-2, 40))
    k = 1e-2
    width = np.pi / max(r_max, 1e-3)
    while k < k_hi:
        k_next = min(k_hi, k + min(width, 0.1 * k))
        edges.append(k_next)
        k = k_next
    e = np.array(edges)
    a, b = e[:-1, None], e[1:, None]
    return ((b - a) / 2 * x + (a + b) / 2).ravel(), ((b - a) / 2 * w).ravel()


def layer_covariance(params, geometry, r):
    """(C_par, C_perp) of the continuous field at lags r [px] (array), unit variance."""
    r = np.atleast_1d(np.asarray(r, float))
    k_hi = 1.5 * max(400.0 / params.f_theta_d_px, 4 * np.pi * 3) * 4
    k, w = _nodes(k_hi, r.max())
    g = turb.spectrum(k, params, geometry=geometry) * k * w / (4 * np.pi)
    kr = np.outer(r, k)
    J0, J2 = scipy.special.j0(kr), scipy.special.jv(2, kr)
    return (J0 - J2) @ g, (J0 + J2) @ g


def space_time(params, geometry, d, lag_x, dt):
    """B_xx, B_yy of one layer moving d = (dx, 0) px/frame at lags (lag_x, 0), frame lags dt:
    the continuous C(v - d dt) (the lag along x: xx is C_par, yy is C_perp)."""
    l = np.asarray(lag_x, float) - d * np.asarray(dt, float)
    par, perp = layer_covariance(params, geometry, np.abs(l))
    return par, perp
