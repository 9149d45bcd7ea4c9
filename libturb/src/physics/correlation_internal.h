/* The correlation model's internals, shared by correlation.c (the kernel G(s):
 * H, the path integral, its tables) and correlation_transform.c (the Bessel
 * transforms of G that give b_par, b_perp, and the public entry points). */
#ifndef TURB_CORRELATION_INTERNAL_H
#define TURB_CORRELATION_INTERNAL_H

#include "physics/physics.h"

#include <string.h>

#define HCHEB 20   /* Chebyshev points per H panel: error < 2e-14 of \int H (measured) */
#define GCHEB 20   /* Chebyshev points per G piece */
#define GL_G 10    /* Gauss-Legendre points per t panel of the G integral (most orders) */
#define GL_T 12    /* Gauss-Legendre points per transform sub-panel (exact to degree 23 > G's 19) */
#define SUB_X (3.0 * TURB_PI) /* transform sub-panel width in x = eta s: 12 GL points per 1.5 periods */

/* Rytov filter (correlation_rytov.c): beyond omega = s / (pi q^2) = RYTOV_OMEGA_CUT the
 * oscillating half of cos^2 = (1 + cos omega kappa) / 2 is dropped from G (measured
 * |G_osc / G| <= 2e-9 there; it decays as omega^-4) */
#define RYTOV_OMEGA_CUT 64.0
/* ... and omega s > RYTOV_OMEGA_S_CUT: at small s, G's integrand varies on the scale
 * kappa ~ s, so the decay needs omega s large too (q = 0.1: |G_osc / G| = 7e-6 at
 * omega s = 140, 2e-8 at 800) */
#define RYTOV_OMEGA_S_CUT 800.0
#define RYTOV_Q_MIN 0.05
#define RYTOV_Q_MAX 1e6

#define RHO_MIN 0.1
#define RHO_MAX 1e6

struct turb__corr_model {
    double rho;
    /* weight w(xi) = Cn^2(xi) Q(xi); prof == NULL for constant Cn^2 */
    int n_prof;
    double *prof;     /* samples normalised to unit Q-weighted mean */
    double w_int;     /* \int_0^1 w dxi */
    /* H(kappa) interpolant: n_geo panels [kl 2^i, kl 2^(i+1)] up to 2, then n_uni of width pi */
    double kap_lo, kap_max;
    int n_geo, n_uni;
    double *hcoef;    /* (n_geo + n_uni) * HCHEB */
    double *hmap;     /* per panel: u = hmap[2p] kappa + hmap[2p+1] maps it to [-1, 1] */
    int lo_exp;       /* binary exponent of kap_lo */
    double *kbp;      /* n_geo + n_uni + 1 panel boundaries */
    double IH, IHk;   /* \int H, \int H / kappa over [kap_lo, kap_max] */
    double N0, G0, c_inf;
    /* G(s) on [0, s_max]: n_piece Chebyshev pieces */
    int n_piece;
    double *pa;       /* n_piece + 1 boundaries */
    double *pc;       /* n_piece * GCHEB coefficients */
    double *gsup;     /* gsup[p] >= max |G| on [pa[p], s_max] */
    double s_max;
    double s_mono;    /* spherical: G s^(3/2) decreases on [s_mono, s_max] (trunc_end) */
    unsigned char *kord; /* per H panel: index into the G rules below */
    /* geometry (TURB_GEOMETRY_*) and the path interval [xi_a, xi_b] this model integrates
     * over (layers, layers.c); [0, 1] for the whole path */
    int geometry;
    double xi_a, xi_b;
    /* spherical, near_object Rytov (correlation_rytov.c): 1/(pi q^2), so that each layer's
     * Rytov phase filter is cos^2(omega kappa / 2) with omega = s rytov_w; 0: geometric */
    double rytov_w;
    int gl_n[3];
    double gl_x[3][GL_G], gl_w[3][GL_G], glt_x[GL_T], glt_w[GL_T];
};




/* s beyond which the Rytov model's G is half the geometric one (rytov_w > 0). */
static inline double rytov_s_cut(double rytov_w)
{
    return fmax(RYTOV_OMEGA_CUT / rytov_w, sqrt(RYTOV_OMEGA_S_CUT / rytov_w));
}

/* Clenshaw evaluation of a Chebyshev series at u in [-1, 1]. */
static inline double cheb_eval(int n, const double *c, double u)
{
    double b1 = 0, b2 = 0, u2 = 2 * u;
    for (int k = n - 1; k >= 1; k--) {
        double b0 = c[k] + u2 * b1 - b2;
        b2 = b1;
        b1 = b0;
    }
    return c[0] + u * b1 - b2;
}

/* Chebyshev coefficients of f sampled at x_j = cos(pi (j + 1/2)/n) (correlation_h.c). */
void turb__cheb_coefs(int n, const double *f, double *c);
/* H(kappa) of Eq. (14) evaluated directly (correlation_h.c). */
double turb__H_direct(double rho, double k);
/* The H interpolant of the model: panels, coefficients, integrals (correlation_h.c). */
turb_status turb__corr_build_H(turb__corr_model *m);

static inline int H_panel(const turb__corr_model *m, double k)
{
    int p;
    if (k < 2.0) {
        uint64_t bits;
        memcpy(&bits, &k, sizeof bits);
        p = (int)((bits >> 52) & 0x7ff) - 1023 - m->lo_exp;
        if (p >= m->n_geo) p = m->n_geo - 1;
    } else {
        p = (int)((k - 2.0) * (1.0 / TURB_PI));
        if (p >= m->n_uni) p = m->n_uni - 1;
        p += m->n_geo;
    }
    return p;
}

static inline double H_interp(const turb__corr_model *m, double k)
{
    if (k < m->kap_lo || k >= m->kap_max) return k < m->kap_lo ? turb__H_direct(m->rho, k) : 0.0;
    int p = H_panel(m, k);
    return cheb_eval(HCHEB, m->hcoef + (size_t)p * HCHEB, m->hmap[2 * p] * k + m->hmap[2 * p + 1]);
}

/* Two interpolations at once: the Clenshaw recurrences are serial chains of FMAs,
 * and interleaving two independent chains nearly doubles the throughput. */
static inline void H_interp2(const turb__corr_model *m, double k1, double k2, double *h1, double *h2)
{
    int ok1 = k1 >= m->kap_lo && k1 < m->kap_max, ok2 = k2 >= m->kap_lo && k2 < m->kap_max;
    if (!ok1 || !ok2) {
        *h1 = H_interp(m, k1);
        *h2 = H_interp(m, k2);
        return;
    }
    int p1 = H_panel(m, k1), p2 = H_panel(m, k2);
    const double *c1 = m->hcoef + (size_t)p1 * HCHEB, *c2 = m->hcoef + (size_t)p2 * HCHEB;
    double u1 = m->hmap[2 * p1] * k1 + m->hmap[2 * p1 + 1], u2 = m->hmap[2 * p2] * k2 + m->hmap[2 * p2 + 1];
    double a1 = 0, b1 = 0, a2 = 0, b2 = 0, v1 = 2 * u1, v2 = 2 * u2;
    for (int k = HCHEB - 1; k >= 1; k--) {
        double n1 = c1[k] + v1 * a1 - b1, n2 = c2[k] + v2 * a2 - b2;
        b1 = a1, a1 = n1;
        b2 = a2, a2 = n2;
    }
    *h1 = c1[0] + u1 * a1 - b1;
    *h2 = c2[0] + u2 * a2 - b2;
}

/* Cn^2 profile, linear interpolation at xi_i = i/(n-1). */

#endif
