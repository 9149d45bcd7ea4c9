"""Independent references for the correlation functions of Eqs. (13)-(15).

Nothing here shares code or intermediate results with libturb's C implementation
(which swaps the integrals and tabulates G(s)); these evaluate Eq. (15) in its
printed order, so they are a genuinely separate computation:

  b_par,perp(eta) = \\int_0^1 Q(xi) { \\int_0^inf H(kappa) [J0(M kappa) -/+ J2(M kappa)] dkappa } dxi
                    / ( \\int_0^1 Q dxi  \\int_0^inf H dkappa ),
  Q = (1 - xi)^(5/3), M = 2 eta xi (1 - xi)                                (Eq. 12)
  H = [(2 rho kappa)^2 + 1]^(-11/6) J2(kappa)^2 / kappa                    (Eq. 14)

* inner kappa integral: composite Gauss-Legendre on panels split at the half
  periods of J(M kappa) (spacing pi/M) and of J2(kappa)^2 (pi/2), geometric panels
  below kappa = 2 for the outer-scale knee at kappa ~ 1/(2 rho);
* outer xi integral: Gauss-Legendre on panels graded geometrically towards both
  ends, where M -> 0 and the inner integral changes on the scale xi ~ 1/eta;
* the kappa integrals at eta = 0 (\\int H and \\int H/kappa, hence c_inf) with mpmath.
"""
import numpy as np
import mpmath
from scipy import special

_GL = {n: np.polynomial.legendre.leggauss(n) for n in (6, 8, 10, 16)}


def _panels(bps, n):
    """Nodes and weights of n-point Gauss-Legendre on consecutive panels."""
    x, w = _GL[n]
    a = np.asarray(bps[:-1], float)
    b = np.asarray(bps[1:], float)
    h = 0.5 * (b - a)
    c = 0.5 * (a + b)
    return (c[:, None] + h[:, None] * x).ravel(), (h[:, None] * w).ravel()


def _j2(x):
    x = np.asarray(x, float)
    out = special.jv(2, x)  # accurate at small x, where 2 J1/x - J0 cancels
    big = x > 1.0
    xb = x[big]
    out[big] = 2.0 * special.j1(xb) / xb - special.j0(xb)
    return out


def H(kappa, rho):
    """Eq. (14)."""
    kappa = np.asarray(kappa, float)
    return ((2.0 * rho * kappa) ** 2 + 1.0) ** (-11.0 / 6.0) * _j2(kappa) ** 2 / kappa


def _kappa_lo(rho):
    return 1e-5 * min(1.0, 1.0 / (2.0 * rho))


def _kappa_breakpoints(M, rho, K):
    geo = _kappa_lo(rho) * 2.0 ** np.arange(0, 80)
    geo = geo[geo < 2.0]
    step = min(np.pi / 2.0, np.pi / M) if M > 0 else np.pi / 2.0
    uni = np.arange(0.0, K + step, step)
    bps = np.union1d(np.concatenate([[0.0], geo, [2.0]]), uni)
    bps = bps[bps <= K]
    if bps[-1] < K:
        bps = np.append(bps, K)
    # merge breakpoints closer than 1e-3 of the local spacing (duplicates from the union)
    keep = np.concatenate([[True], np.diff(bps) > 1e-12 * np.maximum(1.0, bps[1:])])
    return bps[keep]


def _kappa_max(M, rho):
    r"""Truncation of the inner integral. For M K < 1: \int_K^inf H / \int H ~ K^(-14/3),
    K = 400 leaves ~3e-12. For M K >> 1 the tail oscillates and is ~ H(K) amp(M K) / M
    with the envelope H ~ (2 rho K)^(-11/3) / (pi K^2) and amp = sqrt(2/(pi M K));
    K is the smallest value (>= 20) that puts that below 1e-13 of \int H."""
    if M < 1.0:
        return 400.0
    IH = _IH_ROUGH(rho)
    K = 20.0
    while K < 400.0:
        tail = ((2 * rho * K) ** 2 + 1) ** (-11.0 / 6.0) / (np.pi * K * K) * np.sqrt(2 / (np.pi * M * K)) / M
        if tail < 1e-13 * IH:
            break
        K *= 1.1
    return K


def _IH_ROUGH(rho, _cache={}):
    if rho not in _cache:
        k, w = _panels(_kappa_breakpoints(0.0, rho, 60.0), 8)
        _cache[rho] = float(np.sum(H(k, rho) * w))
    return _cache[rho]


def inner(M, rho):
    """(\\int H [J0 - J2](M kappa), \\int H [J0 + J2](M kappa)) over kappa, for one M."""
    K = _kappa_max(M, rho)
    # 8 points per half period while the J2(kappa)^2 period dominates, 6 once J(M kappa) does
    k, w = _panels(_kappa_breakpoints(M, rho, K), 8 if M < 4 else 6)
    hw = H(k, rho) * w
    x = M * k
    j0 = special.j0(x)
    j2 = _j2(x)
    return float(np.sum(hw * (j0 - j2))), float(np.sum(hw * (j0 + j2)))


def kappa_integrals_numpy(rho, K=2000.0):
    """\\int_0^K H and \\int_0^K H/kappa by composite Gauss-Legendre (numpy)."""
    k, w = _panels(_kappa_breakpoints(0.0, rho, K), 16)
    h = H(k, rho) * w
    return float(np.sum(h)), float(np.sum(h / k))


def kappa_integrals_mp(rho, dps=20, K_periods=100):
    """(\\int_0^inf H dkappa, \\int_0^inf H/kappa dkappa) with mpmath.

    Panels: geometric below kappa = 2 (the knee at 1/(2 rho)), then one period pi of
    J2^2 each up to K = 2 + 100 pi. Beyond K, J2^2 = M2^2 (1 + cos 2 theta)/2 with the
    Hankel modulus M2^2 = (2/(pi x)) (1 + 15/(8 x^2) + 945/(128 x^4)); the mean part
    is integrated, the oscillating part (a further ~1/K smaller) is dropped.
    """
    with mpmath.workdps(dps):
        r = mpmath.mpf(rho)

        def h(k):
            return ((2 * r * k) ** 2 + 1) ** (mpmath.mpf(-11) / 6) * mpmath.besselj(2, k) ** 2 / k

        def hk(k):
            return h(k) / k

        lo = mpmath.mpf(_kappa_lo(rho)) / 1024
        pts = [mpmath.mpf(0)]
        k = lo
        while k < 2:
            pts.append(k)
            k *= 4
        pts.append(mpmath.mpf(2))
        K = 2 + K_periods * mpmath.pi
        pts += [2 + j * mpmath.pi for j in range(1, K_periods + 1)]
        I0 = mpmath.quad(h, pts)
        I1 = mpmath.quad(hk, pts)

        def mean(k):
            m2 = 2 / (mpmath.pi * k) * (1 + mpmath.mpf(15) / (8 * k ** 2) + mpmath.mpf(945) / (128 * k ** 4))
            return ((2 * r * k) ** 2 + 1) ** (mpmath.mpf(-11) / 6) * m2 / (2 * k)

        T0 = mpmath.quad(mean, [K, 2 * K, 8 * K, mpmath.inf])
        T1 = mpmath.quad(lambda k: mean(k) / k, [K, 2 * K, 8 * K, mpmath.inf])
        return float(I0 + T0), float(I1 + T1)


def c_inf_mp(rho, dps=20):
    """b_perp -> c/eta with c = 2 G(0)/N0 = (8/3) \\int H/kappa / \\int H (constant Cn^2)."""
    I0, I1 = kappa_integrals_mp(rho, dps)
    return 8.0 / 3.0 * I1 / I0


def _xi_breakpoints(eta):
    """Geometric towards both ends (ratio 2) from xi ~ 1e-3/(1 + eta), where the inner
    integral still equals its M = 0 value, to 1/2; plus the xi where M = 2 eta xi (1-xi)
    takes the values 1/8 ... 4 in steps of 1/8 and 5, 6, 7, 8: the
    inner integral changes fastest for M of order 1, and at M = 2 the frequency of
    J(M kappa) meets that of J2(kappa)^2, leaving it only finitely smooth in M - 2."""
    x0 = 1e-3 / (1.0 + eta)
    g = x0 * 2.0 ** np.arange(0, 60)
    g = g[g < 0.5]
    left = np.concatenate([[0.0], g, [0.5]])
    Ms = np.concatenate([np.arange(1, 33) / 8.0, [5.0, 6.0, 7.0, 8.0]])
    Ms = Ms[Ms < eta / 2.0]
    xm = (1.0 - np.sqrt(1.0 - 2.0 * Ms / eta)) / 2.0
    left = np.union1d(left, xm)
    return np.union1d(left, 1.0 - left[::-1])


def b_original_order(eta, rho, IH=None, profile=None):
    """b_par, b_perp of Eq. (15) at one eta, integrals in the printed order.

    IH: \\int H dkappa (computed here with numpy if not given).
    profile: None for constant Cn^2, else samples of Cn^2 at xi_i = i/(n-1), linearly
    interpolated (Eq. 13); the knots become breakpoints of the xi panels."""
    if eta == 0:
        return 1.0, 1.0
    if IH is None:
        IH = kappa_integrals_numpy(rho)[0]
    bps = _xi_breakpoints(eta)
    if profile is not None:
        profile = np.asarray(profile, float)
        bps = np.union1d(bps, np.linspace(0.0, 1.0, profile.size))
    xi, w = _panels(bps, 8)
    q = (1.0 - xi) ** (5.0 / 3.0)
    if profile is not None:
        q = q * np.interp(xi, np.linspace(0.0, 1.0, profile.size), profile)
    num_par = 0.0
    num_perp = 0.0
    for x, wx, qx in zip(xi, w, q):
        ip, iq = inner(2.0 * eta * x * (1.0 - x), rho)
        num_par += wx * qx * ip
        num_perp += wx * qx * iq
    den = float(np.sum(w * q)) * IH  # (int_0^1 w dxi)(int H dkappa); 3/8 IH for constant Cn^2
    return num_par / den, num_perp / den


def hankel_from_spectrum(spectrum, r, k_max, k_knee):
    """C_par(r), C_perp(r) = (1/(4 pi)) \\int_0^k_max S(k) k [J0(kr) -/+ J2(kr)] dk.

    spectrum: vectorised S(k), k > 0. The integrand S k is finite at k = 0. Panels:
    geometric below k_knee (S's outer-scale knee), then half periods of J(kr) (or
    k_knee wide when r is small), 8 Gauss-Legendre points each."""
    geo = k_knee * 2.0 ** np.arange(-40, 1)
    step = min(np.pi / r, k_knee) if r > 0 else k_knee
    uni = np.arange(k_knee, k_max + step, step)
    bps = np.union1d(np.concatenate([[0.0], geo]), uni)
    bps = bps[bps <= k_max]
    if bps[-1] < k_max:
        bps = np.append(bps, k_max)
    k, w = _panels(bps, 8)
    f = np.asarray(spectrum(k), float) * k * w
    if r == 0:
        c = float(np.sum(f)) / (4 * np.pi)
        return c, c
    x = k * r
    j0 = special.j0(x)
    j2 = _j2(x)
    return float(np.sum(f * (j0 - j2))) / (4 * np.pi), float(np.sum(f * (j0 + j2))) / (4 * np.pi)
