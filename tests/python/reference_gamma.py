r"""Independent references for the AA variance coefficient gamma(q) (Eqs. 1-3, 6).

Two references, neither of which shares code with libturb:

1. ``gamma_mpmath``: the corrected reading of Eq. (3),
       gamma(q) = P [3/8 + (6/17) Re X],
       P = sqrt(3)/16 Gamma(1/6) Gamma(8/3) (2/beta)^(1/3),
       X = zeta^(1/6) 2F1(1/6, 17/6; 23/6; 1 - zeta),  zeta = j pi (beta q)^2 / 2,
   in 30-digit mpmath, with mpmath.hyp2f1's own analytic continuation (the
   argument 1 - zeta lies outside the unit disc for every q > 0).
   ``gamma_printed_mpmath`` is Eq. (3) exactly as printed, P [1 + (6/17)(8/3) Re X].

2. ``gamma_integral``: a derivation from the physics with no hypergeometric
   function, evaluated by quadrature (scipy):

   Derivation (one-axis G-tilt of a spherical wave; xi = distance of a
   turbulent layer from the camera / L, as in the paper's Q(xi) of Eq. 12)
   a. Point source at distance L. A layer at xi lies (1 - xi) L from the source;
      the diverging wave magnifies it by 1/(1 - xi), so a screen wavenumber
      kappa' appears at the aperture as kappa = (1 - xi) kappa'. The Rytov phase
      filter of a layer is cos^2(kappa'^2 s (L - s) / (2 k L)), s = (1 - xi) L,
      i.e. cos^2(kappa^2 L xi / (2 k (1 - xi))). So the 2-D phase spectrum on
      the aperture is
        W(kappa) = 2 pi k^2 L \int_0^1 (1 - xi)^-2 Phi_n(kappa / (1 - xi))
                   cos^2(kappa^2 L xi / (2 k (1 - xi))) dxi,
      and with Phi_n = c_K Cn^2 kappa^(-11/3) the xi weight becomes (1 - xi)^(5/3)
      (the paper's Q(xi)). c_K = Gamma(8/3) sin(pi/3) / (4 pi^2) = 0.0330054 is
      the constant that "0.033" rounds.
   b. G-tilt along x: alpha_x = (1/k) <d phi / dx> over the aperture, so
        sigma^2 = k^-2 \int d^2kappa kappa_x^2 W(kappa) |A(kappa)|^2,
      with the Gaussian aperture |A|^2 = exp(-beta^2 u^2), u = kappa D / 2 (a fit
      of the hard-aperture filter [2 J1(u)/u]^2: beta = 0.5216 makes the two
      geometric-optics tilt integrals \int u^(-2/3) |A|^2 du agree to 6e-6).
   c. The angular integral gives pi kappa^3 dkappa; substitute kappa = 2u/D and
      note kappa^2 L / (2k) = u^2 / (pi q^2) with q = D / sqrt(lambda L) (Eq. 2):
      sigma^2 = gamma(q) Cn^2 L D^(-1/3) (Eq. 1) with

        gamma(q) = 2^(4/3) pi^2 c_K \int_0^inf du u^(-2/3) exp(-beta^2 u^2)
                   \int_0^1 dxi (1 - xi)^(5/3) cos^2( u^2 xi / (pi q^2 (1 - xi)) ).

   d. Limits: cos^2 -> 1 for q -> inf and averages to 1/2 for q -> 0. With
      \int (1-xi)^(5/3) = 3/8 and \int u^(-2/3) e^(-beta^2 u^2) = Gamma(1/6) / (2 beta^(1/3)),
      gamma(inf) = 3P/4 = 1.0643 and gamma(0) = 3P/8. (Writing cos^2 = (1 + cos 2a)/2,
      the u integral of the cos part is a Gamma function of a complex argument and the
      remaining xi integral is Euler's integral of the 2F1 above with c = b + 1; that is
      where P [3/8 + (6/17) Re X] comes from. The printed bracket [1 + (6/17)(8/3) Re X]
      is 8/3 times it at every q, and tends to 2P = 2.838, contradicting Eq. 6.)

   Evaluation: t = xi / (1 - xi) turns the xi integral into
       \int_0^inf (1 + t)^(-11/3) cos^2(u^2 t / (pi q^2)) dt = 3/16 + C(2 u^2 / (pi q^2)) / 2,
       C(w) = \int_0^inf (1 + t)^(-11/3) cos(w t) dt.
   C is evaluated after rotating t -> i y (Cauchy; the integrand is analytic in
   the first quadrant and e^(i w t) decays there), which removes the oscillation:
       C(w) = \int_0^inf e^(-w y) (1 + y^2)^(-11/6) sin((11/3) arctan y) dy;
   ``C_direct`` evaluates the oscillatory form with QUADPACK's Fourier routine
   (QAWF) to check the rotation. u = v^3 removes the u^(-2/3) singularity.
   Agreement with ``gamma_mpmath``: ~2e-16 relative for q in [1e-3, 1e4].
"""
import math

import mpmath
import numpy as np
from scipy import integrate, special

BETA = 0.5216

# Sec. 4.3 worked example (Table 1, "Fig. 10").
EXAMPLE = dict(wavelength=550e-9, focal_length=0.300, f_number=5.6, distance=2000.0,
               cn2=3.6e-13, pixel_pitch=4e-6)

_DPS = 30


def prefactor_mp():
    """P of Eq. (3) in mpmath."""
    with mpmath.workdps(_DPS):
        b = mpmath.mpf("0.5216")
        return (mpmath.sqrt(3) / 16 * mpmath.gamma(mpmath.mpf(1) / 6) * mpmath.gamma(mpmath.mpf(8) / 3)
                * (2 / b) ** (mpmath.mpf(1) / 3))


def X_mpmath(q):
    """X(q) = zeta^(1/6) 2F1(1/6, 17/6; 23/6; 1 - zeta), zeta = j pi (beta q)^2/2, principal branch."""
    with mpmath.workdps(_DPS):
        q = mpmath.mpf(q)
        b = mpmath.mpf("0.5216")
        zeta = mpmath.mpc(0, 1) * mpmath.pi * (b * q) ** 2 / 2
        third = mpmath.mpf(1) / 6
        return zeta ** third * mpmath.hyp2f1(third, mpmath.mpf(17) / 6, mpmath.mpf(23) / 6, 1 - zeta)


def gamma_mpmath(q):
    """Corrected Eq. (3): P [3/8 + (6/17) Re X] (an mpf)."""
    with mpmath.workdps(_DPS):
        if q == 0:
            return prefactor_mp() * mpmath.mpf(3) / 8
        return prefactor_mp() * (mpmath.mpf(3) / 8 + mpmath.mpf(6) / 17 * mpmath.re(X_mpmath(q)))


def gamma_printed_mpmath(q):
    """Eq. (3) exactly as printed: P [1 + (6/17)(8/3) Re X] (an mpf)."""
    with mpmath.workdps(_DPS):
        return prefactor_mp() * (1 + mpmath.mpf(6) / 17 * mpmath.mpf(8) / 3 * mpmath.re(X_mpmath(q)))


# ---------------------------------------------------------------- hypergeometric-free reference
C_K = math.gamma(8.0 / 3.0) * math.sin(math.pi / 3.0) / (4.0 * math.pi ** 2)  # "0.033"


def _g(y):
    return (1.0 + y * y) ** (-11.0 / 6.0) * math.sin(11.0 / 3.0 * math.atan(y))


def _quad(f, pieces):
    return sum(integrate.quad(f, a, b, epsabs=1e-17, epsrel=1e-13, limit=200)[0] for a, b in pieces)


def C_rotated(w):
    """C(w) = int_0^inf (1+t)^(-11/3) cos(w t) dt, via the rotated (non-oscillatory) contour."""
    if w > 1.0:  # the weight e^(-w y) lives on y ~ 1/w: integrate in s = w y
        return _quad(lambda s: math.exp(-s) * _g(s / w), [(0, 1), (1, 10), (10, 50), (50, 800)]) / w
    return _quad(lambda y: math.exp(-w * y) * _g(y), [(0, 1), (1, 10), (10, 100), (100, np.inf)])


def C_direct(w):
    """C(w) from the oscillatory integral itself (QUADPACK QAWF); w > 0, not tiny."""
    return integrate.quad(lambda t: (1.0 + t) ** (-11.0 / 3.0), 0.0, np.inf, weight="cos", wvar=w,
                          epsabs=1e-13, limlst=200)[0]


def gamma_integral(q, beta=BETA):
    """gamma(q) from the double integral of the derivation above (float), q > 0."""
    q = float(q)

    def f(v):  # u = v^3: u^(-2/3) du = 3 dv
        return 3.0 * math.exp(-beta ** 2 * v ** 6) * (3.0 / 16.0 + 0.5 * C_rotated(2.0 * v ** 6 / (math.pi * q * q)))

    vmax = (40.0 / beta ** 2) ** (1.0 / 6.0)  # exp(-40) beyond
    return 2.0 ** (4.0 / 3.0) * math.pi ** 2 * C_K * _quad(f, [(0.0, 1.0), (1.0, vmax)])


def hard_aperture_tilt_integral():
    """int_0^inf u^(-2/3) [2 J1(u)/u]^2 du (hard circular aperture, G-tilt), by quadrature.

    [0, 1] with u = v^3 (removes u^(-2/3)); then pieces of 3 pi up to U ~ 9425; beyond U
    J1^2 ~ (1 + sin 2u) / (pi u) leaves the tail (4/pi)(3/8) U^(-8/3) plus O(U^(-11/3)) ~ 1e-14.
    """
    head = integrate.quad(lambda v: 3.0 * (2.0 * special.j1(v ** 3) / v ** 3) ** 2 if v > 0 else 3.0,
                          0.0, 1.0, epsabs=1e-16, epsrel=1e-13)[0]
    edges = np.concatenate([[1.0], np.arange(1, 1001) * 3.0 * math.pi])
    f = lambda u: u ** (-2.0 / 3.0) * (2.0 * special.j1(u) / u) ** 2
    body = sum(integrate.quad(f, a, b, epsabs=1e-17, epsrel=1e-13, limit=100)[0]
               for a, b in zip(edges[:-1], edges[1:]))
    return head + body + (4.0 / math.pi) * (3.0 / 8.0) * edges[-1] ** (-8.0 / 3.0)


def gaussian_tilt_integral(beta=BETA):
    """int_0^inf u^(-2/3) exp(-beta^2 u^2) du = Gamma(1/6) / (2 beta^(1/3))."""
    return math.gamma(1.0 / 6.0) / (2.0 * beta ** (1.0 / 3.0))


def example_numbers():
    """q, gamma (corrected and printed) and sigma in pixels for the Sec. 4.3 example (mpmath)."""
    e = EXAMPLE
    with mpmath.workdps(_DPS):
        D = mpmath.mpf(e["focal_length"]) / mpmath.mpf(e["f_number"])
        q = D / mpmath.sqrt(mpmath.mpf(e["wavelength"]) * mpmath.mpf(e["distance"]))
        out = dict(aperture=D, q=q, gamma=gamma_mpmath(q), gamma_printed=gamma_printed_mpmath(q))
        for key in ("gamma", "gamma_printed"):
            s = mpmath.sqrt(out[key] * mpmath.mpf(e["cn2"]) * e["distance"] * D ** (-mpmath.mpf(1) / 3))
            out["sigma_px" + key[5:]] = s * mpmath.mpf(e["focal_length"]) / mpmath.mpf(e["pixel_pitch"])
        return out


if __name__ == "__main__":
    P = prefactor_mp()
    print("P =", mpmath.nstr(P, 17), " 3P/8 =", mpmath.nstr(3 * P / 8, 17), " 3P/4 =", mpmath.nstr(3 * P / 4, 17))
    for q in (1e-2, 1e-1, 1.0, 10.0, 1e3):
        a, b = gamma_integral(q), float(gamma_mpmath(q))
        print(f"q={q:g}: integral {a:.17g}  mpmath {b:.17g}  rel {abs(a - b) / b:.1e}")
    ex = example_numbers()
    print({k: mpmath.nstr(v, 12) for k, v in ex.items()})
