"""First-principles reference for the two-source tilt correlation (docs/geometry.md).

Nothing here uses the spectral form of Eqs. (13)-(15) (no H, no J0/J2, no M): the
covariance of the two angles of arrival is built in real space from the ray
geometry and the phase covariance of one thin layer.

Geometry (camera aperture, a disc of radius R = D/2 centred at the origin in the
plane z = 0; two point sources at distance L, at angles 0 and theta along x):
the ray from aperture point x to the source at angle theta crosses the layer at
z = xi L at the transverse position

    p(x) = (1 - xi) x + xi L theta e_x          (straight line from x to (L theta, L)).

Geometric optics: the phase that source n leaves in the aperture is the layer's
phase at p_n(x). The Zernike tilt (least-squares plane) of that aperture phase is
a_n = (4 / (pi R^4)) \\int_disc x phi(p_n(x)) d^2x, so

    Cov(a_1,i, a_2,j) = \\int\\int W_i(x) W_j(y) B(|p_1(x) - p_2(y)|) d^2x d^2y,
    W(x) = 4 x / (pi R^4),

with B the layer's phase covariance. For a von Karman spectrum (K^2 + 1/L0^2)^(-11/6)
(the convention of Eq. 14, (2 rho kappa)^2 = (K L0)^2 for kappa = K D/2),
B(r) = C (r/L0)^(5/6) K_5/6(r/L0); the constant C and B(0) drop out because
\\int W = 0 (only B(r) - B(0) is used, from its power series at small r/L0).
Layers are summed with Cn^2(xi L) dxi. The (1 - xi) scaling of the tilt, the
footprint D (1 - xi) and the outer-scale ratio L0 / (D (1 - xi)) all come out of
p(x) by themselves; nothing about them is put in by hand.

Quadrature: polar Gauss-Legendre on each disc (radial in r^2, which is smooth for
the linear weight), Gauss-Legendre in xi on panels graded towards xi = 1, where the
footprint shrinks. Accuracy ~1e-5 (checked by refinement in the tests).
"""
import math

import numpy as np
from scipy import special

_NU = 5.0 / 6.0


def _b_minus_b0(x):
    """(x^nu K_nu(x) - lim_{x->0} x^nu K_nu(x)) for nu = 5/6, x = r/L0 >= 0.

    x < 2: the series x^nu K_nu = pi / (2 sin nu pi) [x^nu I_-nu - x^nu I_nu],
    x^nu I_+-nu = 2^nu sum (x/2)^(2k (+ 2 nu)) / (k! Gamma(k +- nu + 1)), with its
    constant term (the k = 0 term of I_-nu, 2^(nu-1) Gamma(nu)) left out.
    x >= 2: scipy's kv."""
    x = np.asarray(x, float)
    out = np.empty_like(x)
    small = x < 2.0
    xs = x[small]
    h2 = (0.5 * xs) ** 2
    pref = math.pi * 2.0 ** _NU / (2.0 * math.sin(_NU * math.pi))
    # terms by recurrence: t-_k = h2^k / (k! Gamma(k - nu + 1)), t+_k = (x/2)^(2 nu) h2^k / (k! Gamma(k + nu + 1))
    tm = h2 / math.gamma(2 - _NU)
    tp = (0.5 * xs) ** (2 * _NU) / math.gamma(1 + _NU)
    s_minus = tm.copy()
    s_plus = tp.copy()
    for k in range(1, 24):
        tm = tm * h2 / ((k + 1) * (k + 1 - _NU))
        tp = tp * h2 / (k * (k + _NU))
        s_minus += tm
        s_plus += tp
    out[small] = pref * (s_minus - s_plus)
    xb = x[~small]
    out[~small] = xb ** _NU * special.kv(_NU, xb) - 2.0 ** (_NU - 1) * math.gamma(_NU)
    return out


def _disc_rule(n_r, n_phi, R=0.5):
    """Nodes (n, 2) and weights of a polar rule on the disc |x| <= R (weights sum to pi R^2)."""
    u, wu = np.polynomial.legendre.leggauss(n_r)
    r2 = 0.5 * (u + 1.0) * R * R  # uniform in r^2: d^2x = (1/2) d(r^2) dphi
    wr = 0.5 * wu * R * R * 0.5
    phi = 2 * math.pi * (np.arange(n_phi) + 0.5) / n_phi
    r = np.sqrt(r2)
    X = (r[:, None] * np.cos(phi)[None, :]).ravel()
    Y = (r[:, None] * np.sin(phi)[None, :]).ravel()
    W = (wr[:, None] * np.full(n_phi, 2 * math.pi / n_phi)[None, :]).ravel()
    return np.stack([X, Y], axis=1), W


def layer_tilt_covariance(xi, eta, rho, n_r=12, n_phi=24, D=1.0):
    """(Cov_xx, Cov_yy) of the Zernike tilts of two sources at eta = theta L / D,
    through one layer at xi (distance from the camera / L), outer scale L0 = rho D.
    Units: the phase covariance C (r/L0)^(5/6) K_5/6 with C = 1."""
    R = 0.5 * D
    P, w = _disc_rule(n_r, n_phi, R)
    Wx = 4.0 * P[:, 0] / (math.pi * R ** 4) * w
    Wy = 4.0 * P[:, 1] / (math.pi * R ** 4) * w
    L0 = rho * D
    sep = xi * eta * D  # xi L theta with theta = eta D / L
    # p_1(x) - p_2(y) = (1 - xi)(x - y) - sep e_x
    dx = (1.0 - xi) * (P[:, None, 0] - P[None, :, 0]) - sep
    dy = (1.0 - xi) * (P[:, None, 1] - P[None, :, 1])
    Bm = _b_minus_b0(np.hypot(dx, dy) / L0)
    return float(Wx @ Bm @ Wx), float(Wy @ Bm @ Wy)


def _xi_rule(n_panels=24, n_gl=8):
    """Gauss-Legendre on [0, 1] with panels graded geometrically towards xi = 1."""
    edges = 1.0 - np.concatenate([[1.0], 0.5 ** np.arange(1, n_panels), [0.0]])
    u, wu = np.polynomial.legendre.leggauss(n_gl)
    a, b = edges[:-1], edges[1:]
    x = (0.5 * (a + b))[:, None] + (0.5 * (b - a))[:, None] * u[None, :]
    wx = (0.5 * (b - a))[:, None] * wu[None, :]
    return x.ravel(), wx.ravel()


def b_first_principles(eta, rho, cn2=None, n_r=12, n_phi=24, n_panels=24, n_gl=8):
    """b_par, b_perp at eta from the real-space two-beam integral, summed over the path.

    cn2: None (constant) or a callable of xi."""
    xs, wx = _xi_rule(n_panels, n_gl)
    num = np.zeros(2)
    den = np.zeros(2)
    for x, w in zip(xs, wx):
        c = 1.0 if cn2 is None else float(cn2(x))
        if c == 0.0:
            continue
        num += w * c * np.array(layer_tilt_covariance(x, eta, rho, n_r, n_phi))
        den += w * c * np.array(layer_tilt_covariance(x, 0.0, rho, n_r, n_phi))
    return num[0] / den[0], num[1] / den[1]


def b_spherical_printed_order(eta, rho, profile=None, n_panels=14, n_gl=10):
    """b_par, b_perp of the derived (spherical) geometry in the printed order of Eq. (13):

        num = \\int_0^1 Cn^2 Q(xi) (1-xi)^(-11/3) { \\int H(kappa; rho/(1-xi)) [J0 -/+ J2](M kappa) dkappa } dxi,
        M = 2 eta xi / (1 - xi),  H(kappa; rho') = [(2 rho' kappa)^2 + 1]^(-11/6) J2^2 / kappa,

    ((1-xi)^(-11/3) H(kappa; rho/(1-xi)) = (2 rho)^(-11/3) (kappa^2 + ((1-xi)/(2 rho))^2)^(-11/6) J2^2/kappa,
    the von Karman term on the footprint D (1-xi)); the denominator is the same at eta = 0.
    The inner integral is tests/python/reference_correlation.inner (panels split at the
    half periods of J(M kappa) and J2^2); the outer one is Gauss-Legendre on panels graded
    towards xi = 1 and, for eta > 0, at the xi where M = 1/8 ... 8. It stops at
    xi = 1 - 2^-n_panels: beyond, the weight Q H_xi ~ (1 - xi)^(5/3) holds a fraction
    ~ 2^(-8 n_panels / 3) of the variance (1e-11 for 14), while M -> inf there."""
    edges = 1.0 - np.concatenate([[1.0], 0.5 ** np.arange(1, n_panels + 1)])
    if eta > 0:
        Ms = np.concatenate([np.arange(1, 33) / 8.0, [5.0, 6.0, 7.0, 8.0]])
        edges = np.union1d(edges, Ms / (Ms + 2.0 * eta))  # xi of M = 2 eta xi / (1 - xi)
    if profile is not None:
        profile = np.asarray(profile, float)
        edges = np.union1d(edges, np.linspace(0.0, 1.0, profile.size))
    cn2 = None if profile is None else (lambda x: np.interp(x, np.linspace(0.0, 1.0, profile.size), profile))
    return _spherical_outer(edges, lambda x: eta, rho, n_gl, cn2)


def _spherical_outer(edges, eta_of_x, rho, n_gl, cn2_of_x=None):
    """The outer xi integral of the spherical printed order (b_spherical_printed_order): Gauss-
    Legendre on the panels `edges`, weight Cn^2 (1 - xi)^(5/3 - 11/3), the inner integral
    reference_correlation.inner at M = 2 eta(xi) xi / (1 - xi) and footprint rho / (1 - xi);
    (b_par, b_perp) normalised by the same sum at M = 0."""
    import reference_correlation as rc  # tests/python (on sys.path in the tests)
    u, wu = np.polynomial.legendre.leggauss(n_gl)
    num = np.zeros(2)
    den = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        for ui, wi in zip(u, wu):
            x = 0.5 * (a + b) + 0.5 * (b - a) * ui
            w = 0.5 * (b - a) * wi * (1.0 - x) ** (5.0 / 3.0 - 11.0 / 3.0)
            if cn2_of_x is not None:
                w *= cn2_of_x(x)
            r = rho / (1.0 - x)
            num += w * np.array(rc.inner(2.0 * eta_of_x(x) * x / (1.0 - x), r))
            den += w * rc.inner(0.0, r)[0]
    return num[0] / den, num[1] / den


def layer_parts_printed_order(eta, rho, xi_a, xi_b, geometry="spherical", n_gl=10):
    """Layer [xi_a, xi_b]'s part of b_par, b_perp at eta (the printed order of Eq. 13 with
    the xi integral restricted; normalised by the whole path's denominator), and its
    variance share and variance-weighted centre: (b_par_part, b_perp_part, share, xi_c).
    Constant Cn^2. The xi panels are graded towards both ends of the layer."""
    import reference_correlation as rc
    sph = geometry == "spherical"

    def parts(a, b, eta_):
        g = np.concatenate([[0.0], 0.5 ** np.arange(12, 0, -1)])
        edges = np.union1d(a + (b - a) * 0.5 * g, b - (b - a) * 0.5 * g)
        if sph and b == 1.0:
            edges = edges[edges < 1.0 - 2.0 ** -14]
            edges = np.append(edges, 1.0 - 2.0 ** -14)
        u, wu = np.polynomial.legendre.leggauss(n_gl)
        num = np.zeros(2)
        den = 0.0
        mom = 0.0
        for lo, hi in zip(edges[:-1], edges[1:]):
            for ui, wi in zip(u, wu):
                x = 0.5 * (lo + hi) + 0.5 * (hi - lo) * ui
                if sph:
                    w = 0.5 * (hi - lo) * wi * (1.0 - x) ** (-2.0)
                    r, M = rho / (1.0 - x), 2.0 * eta_ * x / (1.0 - x)
                else:
                    w = 0.5 * (hi - lo) * wi * (1.0 - x) ** (5.0 / 3.0)
                    r, M = rho, 2.0 * eta_ * x * (1.0 - x)
                i0 = rc.inner(0.0, r)[0]
                den += w * i0
                mom += w * i0 * x
                if eta_ > 0:
                    num += w * np.array(rc.inner(M, r))
        return num, den, mom

    num, den, mom = parts(xi_a, xi_b, eta)
    _, den_all, _ = parts(0.0, 1.0, 0.0)
    if eta == 0:
        num = np.array([den, den])
    return num[0] / den_all, num[1] / den_all, den / den_all, mom / den


def path_same_pixel_printed_order(tau, rho, shift_of_x, f_theta_d_px, n_panels=240, n_gl=10, lag_px=0.0):
    """The space-time correlation B_xx(lag, tau), B_yy(lag, tau) of the whole path for a wind along
    x that varies along it, at a lag (lag_px, 0) along x (0: the same pixel), with no layer cut: the
    printed order of Eq. (13) (spherical geometry, constant Cn^2) with each xi's own image shift,
    eta(xi) = |lag_px - shift_of_x(xi) tau| / f_theta_D. shift_of_x(xi) [px per frame] is
    v(xi) f / (xi L p F); M = 2 eta xi / (1 - xi). The continuum that a cut into ever more
    frozen-flow layers tends to."""
    g = np.concatenate([[0.0], 0.5 ** np.arange(14, 0, -1)])
    edges = np.union1d(np.union1d(0.5 * g, 1.0 - 0.5 * g), np.linspace(0.0, 1.0, n_panels + 1))
    edges = edges[edges < 1.0 - 2.0 ** -14]
    edges = np.append(edges, 1.0 - 2.0 ** -14)
    return _spherical_outer(edges, lambda x: abs(lag_px - shift_of_x(x) * tau) / f_theta_d_px, rho, n_gl)
