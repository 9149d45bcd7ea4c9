/* Bessel transforms of the kernel G(s) (correlation.c): b_par, b_perp of
 * Eqs. (13)-(15) at one eta or, through a plan sharing the Bessel values, at
 * many (the tables), and the public turb_correlation entry points. */
/* j0, j1 are XSI extensions of <math.h>, hidden by -std=c11 without this. */
#define _DEFAULT_SOURCE 1
#include "physics/correlation_internal.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------------------
 * Transforms
 * ---------------------------------------------------------------------- */

/* Kernels at x = eta s: J1(x)/x, J1'(x), -J2(x)/x = d/dx[J1/x], J1''(x).
 * Power series below x = 2, where J2 = 2J1/x - J0 and J1'' cancel. */
static inline void kernels(double x, double *k_perp, double *k_par, double *k_dperp, double *k_dpar)
{
    if (x < 2.0) {
        /* J1 = sum a_k x^(2k+1), a_k = (-1)^k / (2^(2k+1) k! (k+1)!) */
        double y = -0.25 * x * x;
        double t = 0.5;           /* a_k x^(2k): J1/x */
        double s_j1x = 0, s_j1p = 0, s_j1pp = 0, s_j2x = 0;
        double t2 = 0.125 * x;    /* term of J2/x = (x/4) sum (-y)^k/(k!(k+2)!) * ... */
        for (int k = 0; k < 16; k++) {
            s_j1x += t;
            s_j1p += (2 * k + 1) * t;
            if (k > 0) s_j1pp += (2 * k + 1) * (2 * k) * t / x;
            s_j2x += t2;
            t *= y / ((k + 1.0) * (k + 2.0));
            t2 *= y / ((k + 1.0) * (k + 3.0));
        }
        *k_perp = s_j1x;
        *k_par = s_j1p;
        *k_dperp = -s_j2x;
        *k_dpar = s_j1pp;
        return;
    }
    double J0 = j0(x), J1 = j1(x), ix = 1.0 / x;
    double j1x = J1 * ix, j1p = J0 - j1x;
    *k_perp = j1x;
    *k_par = j1p;
    *k_dperp = -(2.0 * j1x - J0) * ix;
    *k_dpar = -j1p * ix - (1.0 - ix * ix) * J1;
}

/* Index of the first G piece beyond which the transform is truncated at this eta.
 * Beyond S = pa[p] the tail \int_S^inf G(s) K(eta s) ds is bounded by integration by
 * parts against the Bessel asymptote sqrt(2/(pi x)) cos(x - phi):
 *   |tail| <~ sup|G| sqrt(2/(pi eta S)) (3 + S) / eta  (x (1 + S) for the s-weighted
 * derivative kernels), from |G'/G| <~ 4 + 6/s (period ~pi/2, s^-5.5 decay). This
 * needs eta well above G's frequency 4. Measured, the bound is 100-1000x pessimistic:
 * at the 1e-9 threshold the tails were <= 6e-11 for rho in [1, 1e4], eta in [16, 2000]. */
static int trunc_end(const turb__corr_model *m, double eta)
{
    if (m->geometry == TURB_GEOMETRY_SPHERICAL) {
        /* Spherical (docs/geometry.md): beyond s_mono, G s^(1/2) and G s^(3/2) decrease
         * (G ~ s^(-11/3), no ripple; checked at build), and so do the kernels' Hankel
         * amplitudes A(x) = sqrt(2/(pi x)); one integration by parts bounds the tail of
         * \int G(s) {1, s} A(eta s) cos(eta s - phi) ds by 2 G(S) {1, S} A(eta S) / eta. */
        for (int p = 0; p < m->n_piece; p++) {
            double S = m->pa[p];
            if (S < m->s_mono || S * eta < 20.0) continue;
            double bound = 2.0 / m->N0 * 2.0 * m->gsup[p] * fmax(1.0, S) * sqrt(2.0 / (TURB_PI * eta * S)) / eta;
            if (bound < 1e-9) return p;
        }
        return m->n_piece;
    }
    if (eta < 16.0) return m->n_piece;
    for (int p = 0; p < m->n_piece; p++) {
        double S = m->pa[p];
        if (S * eta < 20.0 || S < 1.0) continue;
        double bound =
            2.0 / m->N0 * m->gsup[p] * sqrt(2.0 / (TURB_PI * eta * S)) * (3.0 + S) / eta * (1.0 + S);
        if (bound < 1e-9) return p;
    }
    return m->n_piece;
}

/* acc += \int over [0, s_hi] of pieces < p_end of G(s) {J1/x, J1', s (J1/x)', s J1''}(eta s) ds.
 * Sub-panels of at most 1.5 periods of the Bessel functions, 12 GL points each (exact
 * for the degree-19 G pieces times a smooth kernel). */
static void transform_pieces(const turb__corr_model *m, double eta, double s_hi, int p_end,
                             double acc[4])
{
    for (int p = 0; p < p_end; p++) {
        double a = m->pa[p], b = m->pa[p + 1];
        if (a >= s_hi) break;
        double ipw = 1.0 / (b - a), cen = a + b;
        if (b > s_hi) b = s_hi;
        const double *c = m->pc + (size_t)p * GCHEB;
        double width = b - a;
        int nsub = (int)ceil(width * eta / SUB_X);
        if (nsub < 1) nsub = 1;
        double h = width / nsub, hm = 0.5 * h;
        for (int q = 0; q < nsub; q++) {
            double sc = a + q * h + hm;
            double s_perp = 0, s_par = 0, s_dperp = 0, s_dpar = 0;
            for (int j = 0; j < GL_T; j++) {
                double s = sc + hm * m->glt_x[j];
                double g = m->glt_w[j] * cheb_eval(GCHEB, c, (2 * s - cen) * ipw);
                double kp, kq, kdp, kdq;
                kernels(eta * s, &kp, &kq, &kdp, &kdq);
                s_perp += g * kp;
                s_par += g * kq;
                s_dperp += g * s * kdp;
                s_dpar += g * s * kdq;
            }
            acc[0] += hm * s_par;
            acc[1] += hm * s_dpar;
            acc[2] += hm * s_perp;
            acc[3] += hm * s_dperp;
        }
    }
}

/* b_par, b_par', b_perp, b_perp' at eta > 0. */
void turb__corr_eval4(const turb__corr_model *m, double eta, double out[4]);
void turb__corr_eval4(const turb__corr_model *m, double eta, double out[4])
{
    double acc[4] = {0, 0, 0, 0};
    transform_pieces(m, eta, INFINITY, trunc_end(m, eta), acc);
    double sc = 2.0 / m->N0;
    for (int i = 0; i < 4; i++) out[i] = sc * acc[i];
}

/* ------------------------------------------------------------------------
 * Plan for many eta (tables): beyond x = eta s >= X0 the transform runs over a
 * fixed grid in x whose Bessel values are computed once, so each eta costs only
 * G evaluations there: \int G(s) K(eta s) ds = (1/eta) \int G(x/eta) K(x) dx.
 * Below X0 (and for eta < 16, where G's own period pi/2 is not long against the
 * grid's 3 pi / eta) the direct path is used.
 * ---------------------------------------------------------------------- */
#define PLAN_X0 (6.0 * TURB_PI)

typedef struct turb__corr_plan {
    size_t n;        /* x nodes */
    double x_max;
    double *x, *w;   /* nodes and weights */
    double *k;       /* 4 per node: J1/x, J1', x (J1/x)', x J1'' */
} turb__corr_plan;


void turb__corr_plan_destroy(turb__corr_plan *pl)
{
    if (!pl) return;
    free(pl->x);
    free(pl->w);
    free(pl->k);
    free(pl);
}


turb_status turb__corr_plan_create(const turb__corr_model *m, double eta_max, turb__corr_plan **out)
{
    *out = NULL;
    if (eta_max < 16.0) return TURB_OK; /* no plan: every eta takes the direct path */
    int pe = trunc_end(m, eta_max);
    double S = pe < m->n_piece ? m->pa[pe] : m->s_max;
    double x_max = 1.25 * eta_max * S;
    size_t np = (size_t)ceil((x_max - PLAN_X0) / SUB_X);
    if (np > (size_t)1 << 18) return TURB_OK; /* > 150 MB: keep the direct path */
    turb__corr_plan *pl = calloc(1, sizeof *pl);
    if (!pl) return turb__fail(TURB_ERR_NO_MEMORY, "correlation plan: out of memory");
    pl->n = np * GL_T;
    pl->x_max = PLAN_X0 + (double)np * SUB_X;
    pl->x = malloc(sizeof(double) * pl->n);
    pl->w = malloc(sizeof(double) * pl->n);
    pl->k = malloc(sizeof(double) * 4 * pl->n);
    if (!pl->x || !pl->w || !pl->k) {
        turb__corr_plan_destroy(pl);
        return turb__fail(TURB_ERR_NO_MEMORY, "correlation plan: out of memory");
    }
    for (size_t p = 0; p < np; p++) {
        double c = PLAN_X0 + ((double)p + 0.5) * SUB_X, hm = 0.5 * SUB_X;
        for (int j = 0; j < GL_T; j++) {
            size_t i = p * GL_T + j;
            double x = c + hm * m->glt_x[j];
            pl->x[i] = x;
            pl->w[i] = hm * m->glt_w[j];
            double kp, kq, kdp, kdq;
            kernels(x, &kp, &kq, &kdp, &kdq);
            pl->k[4 * i] = kq;
            pl->k[4 * i + 1] = x * kdq;
            pl->k[4 * i + 2] = kp;
            pl->k[4 * i + 3] = x * kdp;
        }
    }
    *out = pl;
    return TURB_OK;
}

void turb__corr_eval4_plan(const turb__corr_model *m, const turb__corr_plan *pl, double eta,
                           double out[4]);
void turb__corr_eval4_plan(const turb__corr_model *m, const turb__corr_plan *pl, double eta,
                           double out[4])
{
    int pe = trunc_end(m, eta);
    double S = pe < m->n_piece ? m->pa[pe] : m->s_max;
    if (!pl || eta < 16.0 || eta * S > pl->x_max) {
        turb__corr_eval4(m, eta, out);
        return;
    }
    double acc[4] = {0, 0, 0, 0};
    double s0 = PLAN_X0 / eta;
    transform_pieces(m, eta, s0, pe, acc);
    /* x grid: nodes up to the panel holding eta S */
    size_t n = (size_t)ceil((eta * S - PLAN_X0) / SUB_X) * GL_T;
    if (n > pl->n) n = pl->n;
    double ie = 1.0 / eta, b[4] = {0, 0, 0, 0};
    int p = 0;
    while (p + 1 < m->n_piece && m->pa[p + 1] <= s0) p++;
    for (size_t i = 0; i < n; i++) {
        double s = pl->x[i] * ie;
        if (s >= m->s_max) break;
        while (m->pa[p + 1] <= s) p++;
        double a = m->pa[p], bb = m->pa[p + 1];
        double g = pl->w[i] * cheb_eval(GCHEB, m->pc + (size_t)p * GCHEB, (2 * s - a - bb) / (bb - a));
        const double *k = pl->k + 4 * i;
        b[0] += g * k[0];
        b[1] += g * k[1];
        b[2] += g * k[2];
        b[3] += g * k[3];
    }
    /* ds = dx/eta; the derivative kernels carry s = x/eta */
    acc[0] += b[0] * ie;
    acc[1] += b[1] * ie * ie;
    acc[2] += b[2] * ie;
    acc[3] += b[3] * ie * ie;
    double sc = 2.0 / m->N0;
    for (int i = 0; i < 4; i++) out[i] = sc * acc[i];
}

turb_status turb__corr_eval(const turb__corr_model *m, double eta, double *b_par, double *b_perp)
{
    turb_status st;
    if ((st = turb__check_ptr(m, "model")) || (st = turb__check_ptr(b_par, "b_par")) ||
        (st = turb__check_ptr(b_perp, "b_perp")))
        return st;
    if (!isfinite(eta) || !(eta >= 0))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "eta = %g: the normalised separation (Eq. 10) must be finite and >= 0", eta);
    if (eta == 0) {
        *b_par = *b_perp = 1.0; /* Eq. (13): the numerator equals the denominator */
        return TURB_OK;
    }
    double o[4];
    turb__corr_eval4(m, eta, o);
    *b_par = o[0];
    *b_perp = o[2];
    return TURB_OK;
}

static turb_status check_eta(double eta, const char *name, size_t i, int indexed)
{
    if (!isfinite(eta) || !(eta >= 0)) {
        if (indexed)
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "%s[%zu] = %g: the normalised separation (Eq. 10) must be finite and >= 0",
                              name, i, eta);
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "%s = %g: the normalised separation (Eq. 10) must be finite and >= 0", name,
                          eta);
    }
    return TURB_OK;
}

turb_status turb_correlation(double eta, double rho, double *b_par, double *b_perp)
{
    turb_status st;
    if ((st = turb__check_ptr(b_par, "b_par")) || (st = turb__check_ptr(b_perp, "b_perp"))) return st;
    if ((st = check_eta(eta, "eta", 0, 0))) return st;
    if (!isfinite(rho) || !(rho >= RHO_MIN && rho <= RHO_MAX))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "rho = %g: the normalised outer scale L0/D (Eq. 11) must be in [%g, %g]",
                          rho, RHO_MIN, RHO_MAX);
    if (eta == 0) {
        *b_par = *b_perp = 1.0;
        return TURB_OK;
    }
    turb__corr_model *m;
    if ((st = turb__corr_model_create(rho, NULL, 0, &m))) return st;
    st = turb__corr_eval(m, eta, b_par, b_perp);
    turb__corr_model_destroy(m);
    return st;
}

/* The paper's geometry, constant Cn^2: turb_correlation_geom below. */
turb_status turb_correlation_n(double rho, size_t n, const double *eta, double *b_par,
                               double *b_perp)
{
    return turb_correlation_geom(TURB_GEOMETRY_PAPER, rho, NULL, 0, n, eta, b_par, b_perp);
}

turb_status turb_correlation_geom(turb_geometry geometry, double rho, const double *profile, int n_profile,
                                  size_t n, const double *eta, double *b_par, double *b_perp)
{
    turb_status st;
    if (n == 0) return TURB_OK;
    if ((st = turb__check_ptr(eta, "eta")) || (st = turb__check_ptr(b_par, "b_par")) ||
        (st = turb__check_ptr(b_perp, "b_perp")))
        return st;
    for (size_t i = 0; i < n; i++)
        if ((st = check_eta(eta[i], "eta", i, 1))) return st;
    turb__corr_model *m;
    if ((st = turb__corr_model_create_ex(rho, profile, profile ? n_profile : 0, (int)geometry, 0.0, 1.0, &m)))
        return st;
    for (size_t i = 0; i < n && st == TURB_OK; i++) st = turb__corr_eval(m, eta[i], b_par + i, b_perp + i);
    turb__corr_model_destroy(m);
    return st;
}
