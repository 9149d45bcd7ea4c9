/* H(kappa) of Eq. (14) for the correlation model: direct evaluation, its
 * piecewise Chebyshev interpolant and its integrals (correlation.c builds G from
 * it). */
/* j0, j1 are XSI extensions of <math.h>, hidden by -std=c11 without this. */
#define _DEFAULT_SOURCE 1
#include "physics/correlation_internal.h"

#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------------------
 * Small numerical tools
 * ---------------------------------------------------------------------- */
/* Chebyshev coefficients of f sampled at x_j = cos(pi (j + 1/2)/n), j = 0..n-1. */
void turb__cheb_coefs(int n, const double *f, double *c)
{
    for (int k = 0; k < n; k++) {
        double s = 0;
        for (int j = 0; j < n; j++) s += f[j] * cos(TURB_PI * k * (j + 0.5) / n);
        c[k] = (k == 0 ? 1.0 : 2.0) * s / n;
    }
}


/* J2(x): power series below 2 (2 J1/x - J0 cancels for small x). */
static double bessel_j2(double x)
{
    if (x < 2.0) {
        double y = -0.25 * x * x, term = 0.125 * x * x, sum = term;
        for (int k = 1; k < 30; k++) {
            term *= y / (k * (k + 2.0));
            sum += term;
            if (fabs(term) < 1e-18 * fabs(sum)) break;
        }
        return sum;
    }
    return 2.0 * j1(x) / x - j0(x);
}

/* H(kappa) of Eq. (14), directly. */
double turb__H_direct(double rho, double k)
{
    double a = 2.0 * rho * k, j2 = bessel_j2(k);
    return pow(a * a + 1.0, -11.0 / 6.0) * j2 * j2 / k;
}

/* Panel of the H interpolant holding kappa in [kap_lo, kap_max). The geometric
 * panels are [2^j, 2^(j+1)), so the index is read off the binary exponent. */
static void add_H_integrals(double rho, double a, double b, const double *xg, const double *wg, double *IH,
                            double *IHk)
{
    double s0 = 0, s1 = 0;
    for (int j = 0; j < 16; j++) {
        double k = 0.5 * (a + b) + 0.5 * (b - a) * xg[j], h = turb__H_direct(rho, k);
        s0 += wg[j] * h;
        s1 += wg[j] * h / k;
    }
    *IH += 0.5 * (b - a) * s0;
    *IHk += 0.5 * (b - a) * s1;
}

turb_status turb__corr_build_H(turb__corr_model *m)
{
    double kl_target = ldexp(fmin(1e-3, 1.0 / (2.0 * m->rho)), -10);
    int n_geo = 1;
    while (ldexp(2.0, -n_geo) > kl_target) n_geo++;
    m->n_geo = n_geo;
    m->kap_lo = ldexp(2.0, -n_geo);
    m->lo_exp = 1 - n_geo;
    /* kappa_max ~ 64 pi beyond the outer-scale knee (see header comment). */
    m->n_uni = (int)ceil(64.0 / fmin(m->rho, 1.0));
    m->kap_max = 2.0 + m->n_uni * TURB_PI;
    int np = m->n_geo + m->n_uni;
    m->hcoef = malloc(sizeof(double) * (size_t)np * HCHEB);
    m->kbp = malloc(sizeof(double) * (size_t)(np + 1));
    m->kord = malloc((size_t)np);
    m->hmap = malloc(sizeof(double) * 2 * (size_t)np);
    if (!m->hcoef || !m->kbp || !m->kord || !m->hmap) return turb__fail(TURB_ERR_NO_MEMORY, "correlation model: out of memory");
    double f[HCHEB], xg[16], wg[16];
    turb__gauss_legendre(16, xg, wg);
    double IH = 0, IHk = 0;
    for (int p = 0; p < np; p++) {
        double a, b;
        if (p < n_geo) {
            a = m->kap_lo * ldexp(1.0, p);
            b = 2 * a;
        } else {
            a = 2.0 + (p - n_geo) * TURB_PI;
            b = a + TURB_PI;
        }
        m->kbp[p] = a;
        m->kbp[p + 1] = p == np - 1 ? m->kap_max : b;
        m->hmap[2 * p] = 2.0 / (b - a);
        m->hmap[2 * p + 1] = -(a + b) / (b - a);
        for (int j = 0; j < HCHEB; j++) {
            double u = cos(TURB_PI * (j + 0.5) / HCHEB);
            f[j] = turb__H_direct(m->rho, 0.5 * (a + b) + 0.5 * (b - a) * u);
        }
        double *c = m->hcoef + (size_t)p * HCHEB;
        turb__cheb_coefs(HCHEB, f, c);
        /* integrals from direct values (independent of the interpolant) */
        add_H_integrals(m->rho, a, b, xg, wg, &IH, &IHk);
    }
    /* below kappa_lo, H ~ kappa^3/64: 40 halvings leave < 2^-120 of that piece */
    for (int p = 0; p < 40; p++) {
        double b = ldexp(m->kap_lo, -p), a = 0.5 * b;
        add_H_integrals(m->rho, a, b, xg, wg, &IH, &IHk);
    }
    m->IH = IH;
    m->IHk = IHk;
    /* GL order per H panel from its share of \int H: 10 points on a width-pi panel are
     * good to ~1e-14 of the panel's mass, 6 to ~2e-6 and 4 to ~4e-3 (J2^2 has
     * frequency 2), so panels holding < 1e-9 (1e-12) of \int H get 6 (4) points. */
    for (int p = 0; p < np; p++) {
        const double *c = m->hcoef + (size_t)p * HCHEB;
        double hmax = 0;
        for (int k = 0; k < HCHEB; k++) hmax += fabs(c[k]);
        double mass = hmax * (m->kbp[p + 1] - m->kbp[p]) / IH;
        m->kord[p] = mass > 1e-9 ? 2 : mass > 1e-12 ? 1 : 0;
    }
    return TURB_OK;
}

/* \int_0^1 (alpha + beta xi) (1 - xi)^(5/3) dxi over [x0, x1], exactly. */
