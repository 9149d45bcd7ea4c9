r"""b_par, b_perp of the spherical geometry with each layer's first-order wave-optics
(Rytov) phase filter (docs/geometry.md, "Limit of the model near the object"), by direct
quadrature in the printed order of Eq. (13): xi outside, kappa inside. No libturb code,
and none of tests/python/reference_correlation.py's panels (its H only).

    num(eta) = \int_0^1 Q(xi) (1-xi)^(-11/3) { \int H(kappa; rho/(1-xi)) F(kappa, xi)
                                                 [J0 -/+ J2](M kappa) dkappa } dxi,
    M = 2 eta xi / (1 - xi),   F = cos^2(kappa^2 xi / (pi q^2 (1 - xi))),

b = num(eta) / num(0). kappa = K R' is the wavenumber on the footprint R' = (1-xi) D/2, and
F = cos^2(K^2 r_F^2 / 4 pi), r_F^2 = lambda L xi (1-xi), q = D / sqrt(lambda L) (Eq. 2): the
Rytov phase filter of a layer for a spherical wave, the factor whose path integral gives the
paper's gamma(q) (tests/python/reference_gamma.py, step a). F = 1 (q = None) is the
geometric form (tests/reference/geometry.py, b_spherical_printed_order).

Inner integral: with F = 1/2 + cos(2 A kappa^2)/2, A = xi / (pi q^2 (1 - xi)), the
kappa panels are split at the half periods of J2^2 (pi/2), of J(M kappa) (pi/M), below
kappa = 2 geometrically (the outer-scale knee), and at kappa_n = sqrt(n pi / (2 A)), the
half periods of the chirp, for n <= N_CHIRP. Beyond kappa_c = kappa_(N_CHIRP) the chirp's
half is dropped (F -> 1/2): its part, bounded after one integration by parts (_inner), is
accumulated and returned as `dropped` (relative to num(0)). At the presets' q that only
happens for layers at 1 - xi < ~1e-3 (A kappa_c^2 = N_CHIRP pi / 2 with kappa_c >= 10), which hold
< 1e-8 of the weight. The xi panels are graded towards the object (1 - 2^-j, j <= 10, then
stop: beyond, the weight holds ~2^(-8*10/3) = 1e-8, an error < 1e-7 in b), towards the
camera where the filter turns on (_xi_edges) and split where M = 1/8 ... 8.

Its own error, measured by refining the rules: n_gl 8 -> 12 with N_CHIRP 3000 -> 8000 moves
b by < 1e-13 (rho = 4, q = 1.62, eta = 3); N_CHIRP 3000 -> 30000 by 5e-12 (q = 0.1);
n_panels 10 -> 14 by ~1e-8. It agrees with libturb to 2e-7 (q = 0.1) and 3e-8 (q = 1.62).
"""
import numpy as np
from scipy import special

N_CHIRP = 3000


def _kappa_max(M, rho):
    r"""Truncation of the inner integral. M K < 1: \int_K^inf H / \int H ~ K^(-14/3), K = 400
    leaves ~3e-12. Else the tail oscillates and is ~ H(K) sqrt(2/(pi M K)) / M with the
    envelope H ~ (2 rho K)^(-11/3) / (pi K^2): the smallest K >= 20 (growing by 10 %) that
    puts it below 1e-13 of \int H ~ 0.1 (2 rho)^(-11/3) (F <= 1 only lowers it)."""
    if M < 1.0:
        return 400.0
    K = 20.0
    while K < 400.0:
        tail = (2 * rho * K) ** (-11.0 / 3.0) / (np.pi * K * K) * np.sqrt(2 / (np.pi * M * K)) / M
        if tail < 1e-14 * (2 * rho) ** (-11.0 / 3.0):
            break
        K *= 1.1
    return K


def _j2(x):
    """J2; 2 J1/x - J0 cancels below x = 1, where scipy's jv is used."""
    out = 2.0 * special.j1(x) / x - special.j0(x)
    small = x < 1.0
    out[small] = special.jv(2, x[small])
    return out


def _H(kappa, rho):
    """Eq. (14) with the outer scale rho (here rho / (1 - xi): the footprint's)."""
    j2 = _j2(kappa)
    return ((2.0 * rho * kappa) ** 2 + 1.0) ** (-11.0 / 6.0) * j2 * j2 / kappa


def _inner(M, rho, A, n_gl, n_chirp):
    """(\\int H F [J0 - J2](M k), \\int H F [J0 + J2](M k), dropped bound) over k in [0, K]."""
    lo = 1e-5 * min(1.0, 1.0 / (2.0 * rho))
    geo = lo * 2.0 ** np.arange(0, 80)
    geo = geo[geo < 2.0]
    step = min(np.pi / 2.0, np.pi / M) if M > 0 else np.pi / 2.0
    K = _kappa_max(M, rho)
    parts = [[0.0], geo, [2.0], np.arange(0.0, K, step), [K]]
    kc = 0.0
    if A is not None and A > 0:
        n = np.arange(1, n_chirp + 1)
        kn = np.sqrt(n * np.pi / (2.0 * A))
        kc = min(kn[-1], K)
        parts.append(kn[kn < K])
    bps = np.unique(np.concatenate(parts))
    bps = bps[np.concatenate([[True], np.diff(bps) > 1e-13 * np.maximum(1.0, bps[1:])])]
    x, w = np.polynomial.legendre.leggauss(n_gl)
    a, b = bps[:-1], bps[1:]
    h = 0.5 * (b - a)
    k = ((a + b) / 2)[:, None] + h[:, None] * x
    wk = (h[:, None] * w).ravel()
    k = k.ravel()
    Hk = _H(k, rho)
    hw = Hk * wk
    if M > 0:
        y = M * k
        j0 = special.j0(y)
        j2 = _j2(y)
        kers = (j0 - j2, j0 + j2)
    else:
        kers = (1.0,)
    dropped = 0.0
    if A is not None and A > 0:
        F = np.where(k < kc, np.cos(A * k * k) ** 2, 0.5)
        if kc < K:
            # the dropped (1/2) \int_kc^K g cos(2 A k^2), g = H x kernel, after one integration
            # by parts against d sin(2 A k^2) = 4 A k cos(2 A k^2) dk: <= (|g/k| at both ends
            # + total variation of g/k) / (8 A), the variation summed over the nodes
            sel = k >= kc
            for ker in kers:
                g = (Hk * ker)[sel] / k[sel] if M > 0 else Hk[sel] / k[sel]
                tv = abs(g[0]) + abs(g[-1]) + float(np.sum(np.abs(np.diff(g))))
                dropped = max(dropped, tv / (8.0 * A))
        hw = hw * F
    if M > 0:
        return float(np.sum(hw * kers[0])), float(np.sum(hw * kers[1])), dropped
    s = float(np.sum(hw))
    return s, s, dropped


def _xi_edges(n_panels, q):
    """xi panels graded towards the object (1 - 2^-j, j <= n_panels) and, with the filter,
    towards the camera: F turns from 1 to its mean 1/2 where A kappa^2 ~ 1, i.e. at
    xi ~ pi q^2 / kappa^2, on the scale of xi itself (2^-j down to 1e-7 pi q^2 / 4)."""
    edges = 1.0 - np.concatenate([[1.0], 0.5 ** np.arange(1, n_panels + 1)])
    if q is not None:
        lo = 0.5 ** np.arange(1, 60)
        edges = np.union1d(edges, lo[lo > 2.5e-8 * np.pi * q * q])
    return edges


_DEN = {}


def b_rytov_printed_order(eta, rho, q=None, n_panels=10, n_gl=8, n_chirp=None):
    """(b_par, b_perp, dropped) at eta for outer scale rho and Fresnel number q (None: F = 1).

    Constant Cn^2. `dropped` bounds the part of the chirp left out near the object,
    relative to the denominator."""
    n_chirp = N_CHIRP if n_chirp is None else n_chirp
    edges = _xi_edges(n_panels, q)
    if eta > 0:
        Ms = np.concatenate([np.arange(1, 33) / 8.0, [5.0, 6.0, 7.0, 8.0]])
        edges = np.union1d(edges, Ms / (Ms + 2.0 * eta))
    u, wu = np.polynomial.legendre.leggauss(10)
    num = np.zeros(2)
    key = (rho, q, n_panels, n_gl, n_chirp)
    if key not in _DEN:
        _DEN[key] = _denominator(rho, q, n_panels, n_gl, n_chirp)
    den, drop = _DEN[key]
    for a, b in zip(edges[:-1], edges[1:]):
        for ui, wi in zip(u, wu):
            x = 0.5 * (a + b) + 0.5 * (b - a) * ui
            w = 0.5 * (b - a) * wi * (1.0 - x) ** (5.0 / 3.0 - 11.0 / 3.0)
            r = rho / (1.0 - x)
            A = None if q is None else x / (np.pi * q * q * (1.0 - x))
            if eta > 0:
                p, s, dr = _inner(2.0 * eta * x / (1.0 - x), r, A, n_gl, n_chirp)
                num += w * np.array([p, s])
                drop += w * dr
    if eta == 0:
        return 1.0, 1.0, drop / den
    return num[0] / den, num[1] / den, drop / den


def _denominator(rho, q, n_panels, n_gl, n_chirp):
    """(\\int Q \\int H_xi F, dropped part) on the same xi rule at eta = 0."""
    edges = _xi_edges(n_panels, q)
    u, wu = np.polynomial.legendre.leggauss(10)
    den = drop = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        for ui, wi in zip(u, wu):
            x = 0.5 * (a + b) + 0.5 * (b - a) * ui
            w = 0.5 * (b - a) * wi * (1.0 - x) ** (-2.0)
            A = None if q is None else x / (np.pi * q * q * (1.0 - x))
            d = _inner(0.0, rho / (1.0 - x), A, n_gl, n_chirp)
            den += w * d[0]
            drop += w * d[2]
    return den, drop


def variance_kept(rho, q, n_panels=10, n_gl=8):
    """N0(q) / N0(inf): the share of the geometric Z-tilt variance the Rytov filter keeps,
    \\int Q \\int H_xi F / \\int Q \\int H_xi (the denominators above)."""
    return _denominator(rho, q, n_panels, n_gl, N_CHIRP)[0] / _denominator(rho, None, n_panels, n_gl, N_CHIRP)[0]


if __name__ == "__main__":
    import time
    for rho, q, eta in ((4.0, 1.62, 0.5), (4.0, 1.62, 3.0)):
        t = time.time()
        a = b_rytov_printed_order(eta, rho, q)
        b = b_rytov_printed_order(eta, rho, q, n_gl=12, n_chirp=12000)
        print(f"rho {rho} q {q} eta {eta}: {a[0]:.10f} {a[1]:.10f} (dropped {a[2]:.1e}); refined "
              f"{b[0]:.10f} {b[1]:.10f}; diff {abs(a[0]-b[0]):.1e} {abs(a[1]-b[1]):.1e}  {time.time()-t:.1f} s")
