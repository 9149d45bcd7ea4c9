"""The correlation of a short-exposure PSF's sharpness between two field directions, derived to
second order in the tilt-removed pupil phase (numpy, float64; nothing here calls libturb or
draws a random number). The layered Monte Carlo reference (layered_pupil.py) is what it is
checked against (tests/python/test_blur_layered_reference.py).

Sharpness s = sum_u PSF(u) g(u - c), g = exp(-|u|^2 / 2R^2), R = lambda / (2 r0), c the
centroid (layered_pupil.sharpness). By Parseval s = int OTF_c(nu) G(nu) d^2nu, G the transform
of g; in pupil lags rho = lambda f nu this is

    s = (pi / (2 r0^2)) int d^2rho exp(-(pi^2 / 2) (rho / r0)^2) OTF_c(rho)

(independent of the pixel pitch; OTF_c = 1 gives s = 1). With phi the pupil phase less piston
and tilt (the centroid's part), OTF(rho) = (1/A) int P(x) P(x + rho) exp(i (phi(x) - phi(x + rho))) dx;
to second order its real part is OTF_0(rho) - (1/2A) int P P (phi(x) - phi(x + rho))^2 dx, and
the first-order (imaginary, odd in rho) part integrates to 0 against the even weight. So
s = s_0 - Q[phi], Q a quadratic form phi^T M phi, and for a Gaussian phase

    Cov(Q[phi_1], Q[phi_2]) = 2 tr(M C_12 M C_21),

C_12 the cross-covariance of the two directions' residual phases over the pupil samples. In the
layered model (layered_pupil.py: layer j read at x + t_j L theta in pupil units, structure
function 6.88 (r / r0_j)^{5/3}), C_12 = Pi (-1/2 sum_j D_j(x - y + t_j L (theta_1 - theta_2))) Pi,
Pi the projector that removes piston and tilt over the pupil (the -1/2 D form is the covariance
once piston is removed). A pixel-wide source averages n_sub^2 sub-pixel directions, so its
covariance is the mean over the pairs of sub-directions.

Frozen flow (every layer moved by v dt in its own plane, v dt (1 + t_j) in pupil units) enters
the same cross-covariance, so the theory gives the correlation in space and time alike.

The correlation Cov / Var is what this returns. The variance itself is not used: second order
overstates it where D/r0 is a few (long focal: CV 0.14 against the Monte Carlo's 0.078),
while the correlation's shape holds (docs/blur.md, "What the gap is")."""

from __future__ import annotations

import numpy as np

from .layered_pupil import K688, Scene


def _pupil(scene: Scene, n):
    D = scene.aperture
    dx = D / n
    c = (np.arange(n) - (n - 1) / 2) * dx
    X, Y = np.meshgrid(c, c)
    mask = X ** 2 + Y ** 2 <= (D / 2) ** 2
    return dx, mask, np.stack([X[mask], Y[mask]], 1)


def _quadratic_form(scene: Scene, n, dx, mask):
    """M of Q = phi^T M phi up to a constant factor (the correlation does not need it)."""
    Np = int(mask.sum())
    idx = -np.ones(mask.shape, int)
    idx[mask] = np.arange(Np)
    iy, ix = np.nonzero(mask)
    M = np.zeros((Np, Np))
    K = int(np.ceil(1.5 * scene.r0 / dx))  # the weight below is 1.5e-5 at 1.5 r0
    for a in range(-K, K + 1):
        for b in range(-K, K + 1):
            w = np.exp(-(np.pi ** 2 / 2) * (np.hypot(a, b) * dx / scene.r0) ** 2)
            if w < 1e-5 or (a == 0 and b == 0):
                continue
            jy, jx = iy + a, ix + b
            ok = (jy >= 0) & (jy < n) & (jx >= 0) & (jx < n)
            ok[ok] &= mask[jy[ok], jx[ok]]
            p, q = np.arange(Np)[ok], idx[jy[ok], jx[ok]]
            # w (e_p - e_q)(e_p - e_q)^T for every pupil pair (x, x + rho) inside the pupil
            np.add.at(M, (p, p), w)
            np.add.at(M, (q, q), w)
            np.add.at(M, (p, q), -w)
            np.add.at(M, (q, p), -w)
    return M


def sharpness_correlation(scene: Scene, seps_px, n=20, n_sub=1, flow_m=0.0):
    """Correlation of the sharpness at separations seps_px (px, along x) from the second-order
    theory above: point sources (n_sub = 1) or pixel-wide ones (n_sub^2 sub-directions), the
    pupil sampled n across. flow_m: every layer moved by this much along x in its own plane
    between the two (frozen flow, v dt), i.e. by flow_m (1 + t_j) in pupil units (layered_pupil.py);
    or an (n_layers, 2) array, layer j moved by flow_m[j] (x, y) [m] (a wind profile:
    layered_pupil.profile_shifts of one frame)."""
    dx, mask, xy = _pupil(scene, n)
    Np = len(xy)
    A = np.stack([np.ones(Np), xy[:, 0], xy[:, 1]], 1)
    Pi = np.eye(Np) - A @ np.linalg.pinv(A)
    M = _quadratic_form(scene, n, dx, mask)
    L, px = scene.distance, scene.px_angle
    nl = len(scene.layers["t"])

    def flows(f):
        a = np.asarray(f, np.float64)
        if a.ndim == 0:
            return np.stack([np.full(nl, float(a)), np.zeros(nl)], 1)
        if a.shape != (nl, 2):
            raise ValueError(f"flow_m must be a float or ({nl}, 2), got shape {a.shape}")
        return a

    def cross(shift_px, flow):
        C = np.zeros((Np, Np))
        for j in range(nl):
            t, r0 = scene.layers["t"][j], scene.r0_layers[j]
            if scene.layers["w"][j] <= 0:
                continue
            s = t * L * shift_px * px + flow[j] * (1 + t)
            d = np.hypot(xy[:, None, 0] - xy[None, :, 0] + s[0], xy[:, None, 1] - xy[None, :, 1] + s[1])
            C -= 0.5 * K688 * (d / r0) ** (5 / 3)
        return Pi @ C @ Pi

    sub = (np.arange(n_sub) + 0.5) / n_sub - 0.5
    offs = np.array([[a, b] for a in sub for b in sub])

    def cov(d, flow):
        v = 0.0
        for o1 in offs:
            for o2 in offs:
                C = cross(np.array([d, 0.0]) + o2 - o1, flow)
                v += 2 * np.trace(M @ C @ M @ C.T)
        return v

    v0 = cov(0.0, flows(0.0))
    return np.array([cov(float(d), flows(flow_m)) / v0 for d in seps_px])
