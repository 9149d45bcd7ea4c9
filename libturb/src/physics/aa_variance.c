/* Angle-of-arrival (AA) variance coefficient gamma(q) of Eq. (3), corrected
 * reading, and the Fresnel number of Eq. (2).
 *
 *   gamma(q) = P [3/8 + (6/17) Re X],  P = sqrt(3)/16 Gamma(1/6) Gamma(8/3) (2/beta)^(1/3),
 *   X = zeta^(1/6) 2F1(1/6, 17/6; 23/6; 1 - zeta),  zeta = j pi (beta q)^2 / 2.
 *
 * The printed Eq. (3) is P [1 + (6/17)(8/3) Re X], exactly 8/3 times this at
 * every q; its q >> 1 limit 2P = 2.838 contradicts Eq. (6) (gamma ~ 1.09). A
 * direct derivation (G-tilt of a spherical wave, Kolmogorov spectrum, Gaussian
 * aperture exp(-beta^2 u^2), see tests/python/reference_gamma.py) gives the
 * form above, whose limits are 3P/8 (q -> 0) and 3P/4 = 1.0643 (q -> inf).
 *
 * Evaluation. Write zeta = j y, y = pi (beta q)^2 / 2 >= 0. The 2F1 argument
 * z = 1 - zeta has |z| = sqrt(1 + y^2) > 1 for every q > 0, so the power
 * series of Eq. (5) never converges there; we use two exact connection
 * formulas whose remaining series converge geometrically for every y:
 *
 *   y <= 1: the 1 - z formula (series variable zeta). Its first 2F1 has
 *     c' = a, so it is (1 - zeta)^(-17/6) in closed form; the second,
 *     2F1(11/3, 1; 11/6; zeta), is rewritten by Pfaff's transformation as
 *     (1 - zeta)^(-1) 2F1(-11/6, 1; 11/6; w1), w1 = zeta / (zeta - 1), which
 *     converges at rate |w1| = y / sqrt(1 + y^2) <= 1/sqrt(2):
 *       X = A1 zeta^(1/6) (1 - zeta)^(-17/6) - A2 w1 2F1(-11/6, 1; 11/6; w1).
 *   y > 1: the 1/z formula. Its second 2F1 has b - c + 1 = 0, so it is 1:
 *       X = (zeta / (zeta - 1))^(1/6) [B1 2F1(1/6, -8/3; -5/3; w2) + B2 (zeta - 1)^(-8/3)],
 *     w2 = 1 / (1 - zeta), rate |w2| = 1 / sqrt(1 + y^2) < 1/sqrt(2).
 *
 * The switch at y = 1 (q_s = sqrt(2/pi)/beta = 1.5297; tests/c/test_gamma.c
 * checks continuity there) balances the two rates: at most ~100 terms. All powers are written in polar form from y with explicit
 * arguments, which fixes the principal branches (arg zeta^(1/6) = +pi/12,
 * arg(1 - zeta) = -atan y, arg(zeta - 1) = pi/2 + atan(1/y)) and keeps the
 * large-q branch free of overflow: with r = 1/y it stays exact up to q = inf
 * (r = 0 gives X = B1 = 17/16, the q -> inf limit of the hypergeometric term).
 * Measured against mpmath (30 digits, ~4250 q in [1e-3, 1e5], dense around the
 * switch): max relative error of gamma 1.04e-15, of X 2.3e-15; the two series
 * agree to 2e-15 for y in [0.5, 2]. 0.1-0.7 us per call (the most near y = 1).
 */
#include "physics/physics.h"

#include <complex.h>
#include <math.h>

/* beta of Eq. (3): the Gaussian aperture filter exp(-beta^2 u^2), u = kappa D / 2;
 * 0.5216 makes its G-tilt equal the hard circular aperture's to 6e-6. */
#define TURB_BETA 0.5216

/* P of Eq. (3): sqrt(3)/16 Gamma(1/6) Gamma(8/3) (2/beta)^(1/3). */
static double gamma_prefactor(void)
{
    return sqrt(3.0) / 16.0 * tgamma(1.0 / 6.0) * tgamma(8.0 / 3.0) * cbrt(2.0 / TURB_BETA);
}

/* Sum of sum_m t_m with t_0 = 1, t_{m+1} = t_m (m + a)(m + b) / ((m + c)(m + 1)) w,
 * i.e. 2F1(a, b; c; w) for |w| <= 1/sqrt(2) (the only use here). Stops when a
 * term is below 2^-56 of the sum; the cap is never reached for |w| <= 0.71. */
static double complex hyp_series(double a, double b, double c, double complex w)
{
    double complex t = 1.0, s = 1.0;
    for (int m = 0; m < 400; ++m) {
        t *= (m + a) * (m + b) / ((m + c) * (m + 1.0)) * w;
        s += t;
        double at = creal(t) * creal(t) + cimag(t) * cimag(t);
        double as = creal(s) * creal(s) + cimag(s) * cimag(s);
        if (at <= 1.9e-34 * as) break; /* |t| <= 2^-56 |s| */
    }
    return s;
}

void turb__gamma_X(double q, double *re, double *im)
{
    const double a = 1.0 / 6.0, b = 17.0 / 6.0, c = 23.0 / 6.0; /* Eq. (3) */
    double complex X;
    /* q -> 0: X -> 0 like zeta^(1/6); q = 0 is exact and avoids 0 * inf below. */
    if (q == 0.0) {
        *re = 0.0;
        *im = 0.0;
        return;
    }
    const double y = 0.5 * TURB_PI * (TURB_BETA * q) * (TURB_BETA * q); /* zeta = j y */

    if (y <= 1.0) {
        /* 1 - z connection (A&S 15.3.6), 1 - z = zeta, |arg zeta| < pi. */
        const double A1 = tgamma(c) * tgamma(c - a - b) / (tgamma(c - a) * tgamma(c - b));
        const double A2 = tgamma(c) * tgamma(a + b - c) / (tgamma(a) * tgamma(b));
        const double d = 1.0 + y * y;
        /* zeta^(1/6) (1 - zeta)^(-17/6): modulus y^(1/6) (1+y^2)^(-17/12),
         * argument pi/12 + (17/6) atan y (principal branches of both powers). */
        const double mod = pow(y, 1.0 / 6.0) * pow(d, -17.0 / 12.0);
        const double arg = TURB_PI / 12.0 + (17.0 / 6.0) * atan(y);
        const double complex w1 = (y * y - I * y) / d; /* zeta / (zeta - 1) */
        /* Pfaff: 2F1(11/3, 1; 11/6; zeta) = (1 - zeta)^-1 2F1(-11/6, 1; 11/6; w1),
         * and zeta (1 - zeta)^-1 = -w1. */
        X = A1 * mod * (cos(arg) + I * sin(arg))
            - A2 * w1 * hyp_series(-11.0 / 6.0, 1.0, 11.0 / 6.0, w1);
    } else {
        /* 1/z connection (A&S 15.3.7), -z = zeta - 1, |arg(zeta - 1)| < pi. */
        const double B1 = tgamma(c) * tgamma(b - a) / (tgamma(b) * tgamma(c - a));
        const double B2 = tgamma(c) * tgamma(a - b) / (tgamma(a) * tgamma(c - b));
        const double r = 1.0 / y;  /* 0 < r < 1; r = 0 for q^2 overflow is exact */
        const double d = 1.0 + r * r;
        const double phi = atan(r); /* arg(zeta - 1) = pi/2 + phi */
        const double complex w2 = (r * r + I * r) / d; /* 1 / (1 - zeta) */
        /* (zeta/(zeta-1))^(1/6): modulus (1 + r^2)^(-1/12), argument -phi/6. */
        const double m6 = pow(d, -1.0 / 12.0);
        const double complex root = m6 * (cos(phi / 6.0) - I * sin(phi / 6.0));
        /* (zeta - 1)^(-8/3): modulus y^(-8/3) (1 + r^2)^(-4/3), argument -(8/3)(pi/2 + phi). */
        const double m83 = pow(r, 8.0 / 3.0) * pow(d, -4.0 / 3.0);
        const double a83 = -(8.0 / 3.0) * (0.5 * TURB_PI + phi);
        /* 2F1(a, a - c + 1; a - b + 1; w2) = 2F1(1/6, -8/3; -5/3; w2). */
        X = root * (B1 * hyp_series(a, -8.0 / 3.0, -5.0 / 3.0, w2)
                    + B2 * m83 * (cos(a83) + I * sin(a83)));
    }
    *re = creal(X);
    *im = cimag(X);
}

double turb__gamma_q(double q)
{
    double re, im;
    turb__gamma_X(q, &re, &im);
    /* Eq. (3), corrected: the bracket is [3/8 + (6/17) Re X], 3/8 of the printed one. */
    return gamma_prefactor() * (0.375 + (6.0 / 17.0) * re);
}

turb_status turb_gamma(double q, double *gamma)
{
    turb_status st;
    if ((st = turb__check_ptr(gamma, "gamma")) != TURB_OK) return st;
    /* q = 0 (no diffraction filtering left) is the valid limit 3P/8. */
    if ((st = turb__check_nonnegative(q, "q")) != TURB_OK) return st;
    *gamma = turb__gamma_q(q);
    return TURB_OK;
}

turb_status turb_fresnel_number(double aperture, double wavelength, double distance, double *q)
{
    turb_status st;
    if ((st = turb__check_ptr(q, "q")) != TURB_OK) return st;
    if ((st = turb__check_positive(aperture, "aperture")) != TURB_OK) return st;
    if ((st = turb__check_positive(wavelength, "wavelength")) != TURB_OK) return st;
    if ((st = turb__check_positive(distance, "distance")) != TURB_OK) return st;
    /* Eq. (2). sqrt of each factor separately so lambda L cannot under/overflow. */
    const double v = aperture / (sqrt(wavelength) * sqrt(distance));
    if (!isfinite(v) || !(v > 0))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "aperture / sqrt(wavelength * distance) = %g: must be finite and > 0 "
                          "(aperture = %g, wavelength = %g, distance = %g)",
                          v, aperture, wavelength, distance);
    *q = v;
    return TURB_OK;
}
