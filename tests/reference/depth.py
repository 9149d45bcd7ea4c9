"""First-principles reference for the two-range tilt cross-covariance (docs/depth.md).

The ray construction of tests/reference/geometry.py with a range per source: no
spectrum, no H, no Bessel function, no footprint put in by hand. Camera aperture: a
disc of radius D/2 at z = 0. Source n at range R_n (in units of L, r_n = R_n / L) and
image angle theta_n along x. The ray from aperture point x to source n is the straight
line to (R_n theta_n, R_n); it crosses the layer at z = xi L at

    p_n(x) = (1 - z / R_n) x + z theta_n e_x,

so the layer sits at image angle theta for every range, the beam's footprint is
D (1 - z / R_n), and only layers with z < R_n are crossed. The Zernike tilts of the
two aperture phases phi(p_n(x)) then have the covariance

    Cov(a_1,i, a_2,j) = \\int\\int W_i(x) W_j(y) [B(|p_1(x) - p_2(y)|) - B(0)] d^2x d^2y

per layer (von Karman phase covariance B), summed over the path [0, min(L, R_1, R_2)]
with Cn^2 (the turbulent path ends at L). In units D = 1, L = 1: z = xi, theta L / D = eta.
"""
import math

import numpy as np

from .geometry import _b_minus_b0, _disc_rule


def layer_cross_covariance(xi, eta, r1, r2, rho, n_r=8, n_phi=16):
    """(Cov_par, Cov_perp) of the tilts of two sources eta apart at ranges r1, r2 (/ L)
    through one layer at xi (/ L); phase covariance (r/L0)^(5/6) K_5/6 with C = 1, D = 1."""
    P, w = _disc_rule(n_r, n_phi, 0.5)
    R4 = 0.5 ** 4
    Wx = 4.0 * P[:, 0] / (math.pi * R4) * w
    Wy = 4.0 * P[:, 1] / (math.pi * R4) * w
    u1, u2 = 1.0 - xi / r1, 1.0 - xi / r2
    dx = u1 * P[:, None, 0] - u2 * P[None, :, 0] - xi * eta
    dy = u1 * P[:, None, 1] - u2 * P[None, :, 1]
    Bm = _b_minus_b0(np.hypot(dx, dy) / rho)
    return float(Wx @ Bm @ Wx), float(Wy @ Bm @ Wy)


def _path_rule(end, n_panels, n_gl):
    """Gauss-Legendre on [0, end], panels graded geometrically towards end (the smaller
    footprint vanishes there)."""
    edges = end * (1.0 - np.concatenate([[1.0], 0.5 ** np.arange(1, n_panels), [0.0]]))
    u, wu = np.polynomial.legendre.leggauss(n_gl)
    a, b = edges[:-1], edges[1:]
    x = (0.5 * (a + b))[:, None] + (0.5 * (b - a))[:, None] * u[None, :]
    wx = (0.5 * (b - a))[:, None] * wu[None, :]
    return x.ravel(), wx.ravel()


def cross_covariance(eta, r1, r2, rho, cn2=None, n_r=8, n_phi=16, n_panels=16, n_gl=6):
    """Unnormalised (Cov_par, Cov_perp) summed over the path (geometric optics only).

    eta: separation in units of theta_D = D / L of the scene; r1, r2: ranges / L;
    cn2: None (constant on [0, 1]) or a callable of xi = z / L."""
    end = min(1.0, r1, r2)
    xs, wx = _path_rule(end, n_panels, n_gl)
    out = np.zeros(2)
    for x, w in zip(xs, wx):
        c = 1.0 if cn2 is None else float(cn2(x))
        if c != 0.0:
            out += w * c * np.array(layer_cross_covariance(x, eta, r1, r2, rho, n_r, n_phi))
    return out


def correlation_coefficient(eta, r1, r2, rho, cn2=None, **kw):
    """(par, perp) of Cov12(eta) / sqrt(Cov11(0) Cov22(0)): the cross-correlation of the
    two ranges' fields (geometric optics; the per-range diffraction factor cancels)."""
    c12 = cross_covariance(eta, r1, r2, rho, cn2, **kw)
    v1 = cross_covariance(0.0, r1, r1, rho, cn2, **kw)[0]
    v2 = cross_covariance(0.0, r2, r2, rho, cn2, **kw)[0]
    return c12 / math.sqrt(v1 * v2)
