"""Independent reference for frozen flow with depth (docs/depth.md, "Frozen flow with depth").

A thin layer at distance z seen from range R (geometric optics, docs/depth.md "Derivation")
gives the image tilt u iK tau(K D u / 2) phi_hat(K) at angular wavenumber s = K z, u = 1 - z/R,
tau(x) = 8 J2(x) / x^2, phase spectrum (K^2 + L0^-2)^(-11/6). Its power per unit z in the
image's angular wavenumber is

    g(z; s, R) = u^2 K^2 tau(K D u / 2)^2 (K^2 + L0^-2)^(-11/6) / z^2,   K = s / z,

(the 1/z^2 is d^2K = d^2s / z^2), with direction khat khat^T. A slab [z_a, z_b] of the path
of range R has the spectrum S(k) int_slab g dz / int_0^R g dz, S the whole path's spectrum
sigma(R)^2 turb.spectrum(k, scene at R) (the diffraction factor of Eq. 3 is one number per
range, so it cancels in the ratio). Nothing here uses the library's layers, correlation
models or plans: only turb.spectrum (checked against this quadrature's shape in the test)
and the scene's numbers.

Two planes p, q fed by shared layers with the per-layer filters sqrt(S_j,p), sqrt(S_j,q) on
one noise per layer, layer j moving by d_j px/frame, have the space-time cross covariance

    C_pq(v, tau) = sum_j C[sqrt(S_j,p S_j,q)](v - d_j tau),

C[S](v) = B_perp I - (B_perp - B_par) vhat vhat^T with B_par, perp = (4 pi)^-1 int S k
(J0 -+ J2)(k |v|) dk, the convention of turb.spectrum: C(v) = (2 pi)^-2 int S khat khat^T
e^{ik.v} d^2k.
"""
import numpy as np
from scipy.special import j0, j1


def _tau(x):
    x = np.asarray(x, dtype=np.float64)
    small = x < 1e-3
    xs = np.where(small, 1.0, x)
    j2 = 2 * j1(xs) / xs - j0(xs)
    return np.where(small, 1.0 - x * x / 12.0, 8 * j2 / xs ** 2)


def slab_power(params, R, za, zb, k, nodes=160):
    """int_{za}^{zb} g(z; s, R) dz at pixel wavenumbers k [rad/px] (s = k f / pitch), by
    Gauss-Legendre on 4 equal panels."""
    D, L0 = params.aperture_m, params.outer_scale_m
    s = np.asarray(k, dtype=np.float64)[:, None] * params.focal_length / params.pixel_pitch
    x, w = np.polynomial.legendre.leggauss(nodes)
    out = np.zeros(s.shape[0])
    edges = np.linspace(za, zb, 5)
    for a, b in zip(edges[:-1], edges[1:]):
        z = 0.5 * (b - a) * x + 0.5 * (b + a)
        K = s / z[None, :]
        u = 1 - z / R
        g = u ** 2 * K ** 2 * _tau(K * D * u / 2) ** 2 * (K ** 2 + L0 ** -2) ** (-11 / 6) / z[None, :] ** 2
        out += g @ (w * 0.5 * (b - a))
    return out


class Layers:
    """The per-layer spectra S_j,R(k) of the slabs [z_j, z_j+1] ∩ [0, R] on a wavenumber grid."""

    def __init__(self, params, bounds_z, k_grid, coarse=96):
        import turb
        self.params, self.z = params, np.asarray(bounds_z, dtype=np.float64)
        self.k = np.asarray(k_grid, dtype=np.float64)
        self.kc = np.geomspace(max(self.k[self.k > 0].min(), 1e-6), self.k.max(), coarse)
        self._turb = turb

    def spectra(self, R):
        """(n_layers, nk): S_j at range R [px^2 (rad/px)^-2], sum_j S_j = sigma(R)^2 s_R."""
        p = self.params if R == self.params.distance else self.params.replace(distance=R)
        S = p.sigma_px ** 2 * self._turb.spectrum(self.k, p, geometry="spherical")
        parts = []
        for za, zb in zip(self.z[:-1], self.z[1:]):
            if za >= R:
                parts.append(np.zeros(self.kc.size))
                continue
            parts.append(slab_power(p, R, za, min(zb, R), self.kc))
        parts = np.array(parts)
        ratio = parts / parts.sum(axis=0)  # smooth in log k: interpolated onto the fine grid
        lk = np.log(np.maximum(self.k, self.kc[0]))
        return np.array([np.interp(lk, np.log(self.kc), r) for r in ratio]) * S[None, :]


def hankel_grid():
    """Wavenumbers [rad/px] and trapezoid weights: geometric below 0.05 (S k is flat there),
    steps of 0.004 up to 40 (the lags here are <= 16 px)."""
    k = np.concatenate([np.geomspace(1e-6, 0.05, 400), np.arange(0.05, 40.0, 0.004)[1:]])
    w = np.empty_like(k)
    w[1:-1] = 0.5 * (k[2:] - k[:-2])
    w[0], w[-1] = 0.5 * (k[1] - k[0]), 0.5 * (k[-1] - k[-2])
    return k, w


def cov_tensor(k, w, S, v):
    """C[S](v) (2x2) at the real lag v = (vx, vy) [px]."""
    r = float(np.hypot(*v))
    x = k * r
    if r == 0:
        J0, J2 = np.ones_like(k), np.zeros_like(k)
    else:
        xs = np.maximum(x, 1e-300)
        J0 = j0(x)
        J2 = np.where(x < 1e-4, x * x / 8, 2 * j1(xs) / xs - J0)
    base = w * k * S / (4 * np.pi)
    bpar, bperp = float(np.sum(base * (J0 - J2))), float(np.sum(base * (J0 + J2)))
    if r == 0:
        return np.eye(2) * bpar
    e = np.array(v, dtype=np.float64) / r
    return bperp * np.eye(2) - (bperp - bpar) * np.outer(e, e)


def cross_covariance(k, w, Sp, Sq, shifts, v, tau):
    """C_pq(v, tau) = sum_j C[sqrt(S_j,p S_j,q)](v - d_j tau), shifts (n_layers, 2) px/frame."""
    out = np.zeros((2, 2))
    for j in range(Sp.shape[0]):
        Sj = np.sqrt(Sp[j] * Sq[j])
        if not np.any(Sj):
            continue
        out += cov_tensor(k, w, Sj, (v[0] - shifts[j][0] * tau, v[1] - shifts[j][1] * tau))
    return out
