r"""The variance the spherical geometry puts above the pixel Nyquist frequency, and what a
first-order wave-optics (Rytov) phase filter would leave of it (docs/geometry.md, "Limit of
the model near the object"). Direct quadrature of Eq. (13)'s layers; no libturb code.

With m = 2 xi / (1 - xi) and kappa on the footprint (docs/geometry.md), the spectrum of the
spherical geometry is S(k) = (4 pi / N0) (1/k) \int Q H_xi(k f theta_D / m) f theta_D / m dxi,
so the share of the variance (per component) at |k| > k_N is

    \int Q(xi) \int_{k_N f theta_D / m(xi)}^inf H_xi(kappa) F dkappa dxi  /  \int Q \int_0^inf H_xi F dkappa dxi,

H_xi(kappa) = (kappa^2 + ((1 - xi) / 2 rho)^2)^(-11/6) J2(kappa)^2 / kappa, k_N = pi rad/px.

F = 1 is the geometric optics of Eq. (13). F = cos^2(kappa^2 xi / (pi q^2 (1 - xi))) is the
Rytov phase filter of a layer at xi for a spherical wave, cos^2(K^2 r_F^2 / (4 pi)) with
r_F^2 = lambda L xi (1 - xi) and K = kappa / R', R' = (1 - xi) D / 2, q = D / sqrt(lambda L)
(Eq. 2): the same factor whose path integral gives the paper's gamma(q) of Eq. (3)
(tests/python/reference_gamma.py, derivation step a; it reproduces the closed form to 2e-16).
"""
import numpy as np
from scipy import special


def above_nyquist(rho, fthd, q=None, n_xi=200, kappa_max=400.0, n_kappa=400001):
    """Share of the variance at |k| > pi rad/px; q None: geometric (F = 1), else the Rytov filter."""
    t, w = np.polynomial.legendre.leggauss(n_xi)
    t, w = (t + 1) / 2, w / 2
    xi, wx = 1 - (1 - t) ** 3, w * 3 * (1 - t) ** 2        # graded towards the object
    kap = np.linspace(kappa_max / (n_kappa - 1), kappa_max, n_kappa - 1)
    dk = kap[1] - kap[0]
    J2sq = special.jv(2, kap) ** 2 / kap
    tot = above = 0.0
    for x, wq in zip(xi, wx):
        H = (kap ** 2 + ((1 - x) / (2 * rho)) ** 2) ** (-11 / 6) * J2sq
        if q is not None:
            H = H * np.cos(kap ** 2 * x / (np.pi * q * q * (1 - x))) ** 2
        Q = (1 - x) ** (5 / 3)
        kN = np.pi * fthd * (1 - x) / (2 * x)
        tot += wq * Q * H.sum() * dk
        above += wq * Q * H[kap > kN].sum() * dk
    return above / tot


if __name__ == "__main__":
    import turb
    for name in ("fig10", "fig11", "fig12"):
        d = turb.preset(name).as_dict()
        g = above_nyquist(d["rho"], d["f_theta_d_px"])
        r = above_nyquist(d["rho"], d["f_theta_d_px"], d["fresnel_number"])
        print(f"{name}: q = {d['fresnel_number']:.3f}, above Nyquist: geometric {g:.4f}, Rytov {r:.4f}")
