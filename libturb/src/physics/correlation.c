/* Correlation functions b_par, b_perp of Eqs. (13)-(15) through the
 * xi-integrated kernel G(s).
 *
 * Swapping the integrals of Eq. (13) and substituting s = m(xi) kappa gives
 *   N0 b_par,perp(eta) = \int_0^inf G(s) [J0(eta s) -/+ J2(eta s)] ds,
 *   G(s) = \int_0^1 w(xi) H(s/m(xi)) / m(xi) dxi,   N0 = \int G = (\int w)(\int H),
 * with w = Cn^2 Q (Eq. 12) and H of Eq. (14). G does not depend on eta, so it is
 * tabulated once per model (piecewise Chebyshev) and every eta then costs one
 * Hankel-type transform. With J0 + J2 = 2 J1(x)/x and J0 - J2 = 2 J1'(x):
 *   b_perp = (2/N0) \int G J1(eta s)/(eta s) ds,   b_par = (2/N0) \int G J1'(eta s) ds,
 * so b_par = d(eta b_perp)/d eta holds by construction (the field is curl-free),
 * and b_perp -> (2 G(0)/N0)/eta because \int_0^inf J1(x)/x dx = 1.
 *
 * Error budget (measured: |b - reference| <= 1.2e-10 for rho in [1, 1e4], eta <= 2000):
 *   - H is dropped above kappa_max = 64 pi / min(rho, 1) + 2 (\int_K^inf H / \int H ~ K^(-14/3):
 *     8e-11 at rho = 1). N0 uses the same truncated H, so b(0+) = 1 continuously.
 *     Hence G(s) = 0 exactly for s >= kappa_max/2 (kappa >= 2 s at every xi).
 *   - H is interpolated (Chebyshev, 20 points per panel) to < 2e-14 of \int H, G to
 *     2e-14 N0 + 1e-13 |G|; the quadratures in t and s are good to ~1e-13.
 *   - For eta >= 16 the transform stops where a bound on its tail drops below 1e-9
 *     (trunc_end; measured tails <= 6e-11).
 */
/* j0, j1 are XSI extensions of <math.h>, hidden by -std=c11 without this. */
#define _DEFAULT_SOURCE 1
#include "physics/physics.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>



#include "physics/correlation_internal.h"

/* ------------------------------------------------------------------------
 * Path geometry, Eq. (12): M_eta = eta m(xi). Everything that depends on the
 * form of m lives in this block. NOTES.md questions whether xi/(1-xi) is meant;
 * changing m means changing these functions together:
 *   - geom_m: m(xi) itself.
 *   - the parametrisation xi(t) with dxi/dt = m(xi), which turns
 *     G(s) = \int w H(s/m)/m dxi into \int w(xi(t)) H(s/m(xi(t))) dt with no
 *     Jacobian. For m = 2 xi (1-xi): xi(t) = 1/(1 + e^(-2t)), and m(xi(t)) =
 *     m(xi(-t)) = 2e/(1+e)^2 with e = e^(-2|t|), so the two branches xi+-
 *     (one each side of the maximum m = 1/2) share the same kappa = s/m.
 *   - the s -> 0 limit G(0) = sum over zeros z of m of w(z)/|m'(z)| \int H/kappa.
 * ---------------------------------------------------------------------- */
/* m(xi) = 2 xi (1 - xi); 1 - xi passed separately to keep precision near xi = 1. */
static double geom_m(double xi, double one_minus_xi) { return 2.0 * xi * one_minus_xi; }

/* For t >= 0: kappa/s = 1/m(xi(t)) and the two branches xi_hi = xi(t), xi_lo = xi(-t),
 * given with their complements to avoid cancellation near xi = 1. */
static void geom_branch(double t, double *kappa_over_s, double *xi_lo, double *one_minus_xi_lo,
                        double *xi_hi, double *one_minus_xi_hi)
{
    double e = exp(-2.0 * t), q = 1.0 / (1.0 + e);
    *xi_lo = e * q;
    *one_minus_xi_lo = q;
    *xi_hi = q;
    *one_minus_xi_hi = e * q;
    *kappa_over_s = 1.0 / geom_m(q, e * q);
}

/* Inverse of the above: t >= 0 at which kappa = s / m(xi(t)) (kappa >= s / m_max = 2 s). */
static double geom_t_of_kappa(double kappa_over_s) { return acosh(sqrt(0.5 * kappa_over_s)); }

/* t >= 0 of the branch that passes through xi (xi_hi if xi >= 1/2, else xi_lo). */
static double geom_t_of_xi(double xi) { return 0.5 * fabs(log(xi / (1.0 - xi))); }

/* kappa / s at the fold t = 0: 1/m_max. */
static double geom_fold(void) { return 2.0; }

/* G(0) / \int H/kappa: zeros of m at xi = 0 and 1, |m'| = 2 at both. */
static double geom_g0_factor(double w_at_0, double w_at_1) { return 0.5 * (w_at_0 + w_at_1); }

/* --- TURB_GEOMETRY_SPHERICAL (docs/geometry.md): the two-beam geometry derived from
 * first principles. A layer at xi (distance from the camera / L) sees the beam to a
 * source with footprint diameter D (1 - xi) (the spherical wave converges on the
 * source) and the two beams' centrelines xi L theta apart, so the Bessel argument of
 * Eq. (13) is kappa times separation / footprint radius:
 *   m(xi) = 2 xi / (1 - xi)                 (instead of 2 xi (1 - xi)),
 * and kappa = K D (1 - xi) / 2 measures K on the footprint, so the outer-scale term of
 * H becomes (K L0)^2 = (2 rho kappa / (1 - xi))^2:
 *   H_xi(kappa) = H(kappa) [(kappa^2 + a^2 (1-xi)^2) / (kappa^2 + a^2)]^(-11/6), a = 1/(2 rho),
 * which keeps the weight Q = (1 - xi)^(5/3) of Eq. (12) exact for von Karman spectra
 * (for rho -> inf the factor is 1). m is monotone (one branch, no fold) with m(0) = 0,
 * |m'(0)| = 2 and m(1) = inf, and with kappa = s/m the substitution gives
 *   G(s) = \int_0^inf w(xi) H_xi(kappa) 2 kappa / (s + 2 kappa)^2 dkappa,
 *   xi = s / (s + 2 kappa),  1 - xi = 2 kappa / (s + 2 kappa)   (no endpoint singularity).
 * G then has no compact support: G ~ s^(-11/3) (layers near the object, xi -> 1). */
static double sph_xi_of_kappa(double s, double kappa, double *one_minus_xi)
{
    double d = 1.0 / (s + 2.0 * kappa);
    *one_minus_xi = 2.0 * kappa * d;
    return s * d;
}
/* kappa at which the beam through xi meets separation s (xi in (0, 1]). */
static double sph_kappa_of_xi(double s, double xi) { return s * (1.0 - xi) / (2.0 * xi); }
/* H_xi / H: the outer scale seen on the footprint D (1 - xi). */
static double sph_outer_ratio(double kappa, double one_minus_xi, double rho)
{
    double a2 = 0.25 / (rho * rho), k2 = kappa * kappa;
    return pow((k2 + a2 * one_minus_xi * one_minus_xi) / (k2 + a2), -11.0 / 6.0);
}
/* G(0) / \int H/kappa: the one zero of m at xi = 0 (H_0 = H). */
static double sph_g0_factor(double w_at_0) { return 0.5 * w_at_0; }
/* Velocity mapping of a layer (layers.c): a transverse displacement u at the layer moves
 * the beam pattern by the angle u / scale(xi), scale = separation per unit angle of the
 * layer's own correlation: xi L (spherical), xi (1 - xi) L for the paper's m (which
 * reads kappa on the full aperture D: separation M D / 2 = eta D xi (1 - xi)). */
double turb__geom_layer_scale(int geometry, double xi)
{
    return geometry == TURB_GEOMETRY_PAPER ? xi * (1.0 - xi) : xi;
}

static inline double prof_eval(const turb__corr_model *m, double xi)
{
    double u = xi * (m->n_prof - 1);
    int i = (int)u;
    if (i >= m->n_prof - 1) i = m->n_prof - 2;
    if (i < 0) i = 0;
    double f = u - i;
    return m->prof[i] + f * (m->prof[i + 1] - m->prof[i]);
}

/* w(xi_lo) + w(xi_hi) at parameter t. */
static inline double wsum_at(const turb__corr_model *m, double t, double *kappa_over_s)
{
    double xl, oxl, xh, oxh;
    geom_branch(t, kappa_over_s, &xl, &oxl, &xh, &oxh);
    if (!m->prof) {
        /* Q = (1-xi)^(5/3) (Eq. 12) on both branches: oxl = q, oxh = e q with e = e^(-2t),
         * so Q_lo + Q_hi = q^(5/3) (1 + e^(5/3)); one cbrt and one exp instead of two cbrt */
        double cq = cbrt(oxl), e53 = exp(-10.0 / 3.0 * t);
        return oxl * cq * cq * (1.0 + e53);
    }
    double ql = oxl * cbrt(oxl * oxl), qh = oxh * cbrt(oxh * oxh);
    return prof_eval(m, xl) * ql + prof_eval(m, xh) * qh;
}

/* The same restricted to the layer [xi_a, xi_b] (layers.c): w = 0 outside. */
static inline double wsum_layer(const turb__corr_model *m, double t, double *kappa_over_s)
{
    double xl, oxl, xh, oxh;
    geom_branch(t, kappa_over_s, &xl, &oxl, &xh, &oxh);
    double sum = 0;
    if (xl >= m->xi_a && xl <= m->xi_b) sum += (m->prof ? prof_eval(m, xl) : 1.0) * oxl * cbrt(oxl * oxl);
    if (xh >= m->xi_a && xh <= m->xi_b) sum += (m->prof ? prof_eval(m, xh) : 1.0) * oxh * cbrt(oxh * oxh);
    return sum;
}

static inline int is_layer(const turb__corr_model *m) { return m->xi_a > 0.0 || m->xi_b < 1.0; }

/* ------------------------------------------------------------------------
 * G(s) by quadrature in t: G(s) = \int_0^inf [w(xi_lo) + w(xi_hi)] H(kappa(t)) dt.
 * Panels follow the H panels mapped to t (so each holds at most one period of
 * J2^2) and the profile knots (w has kinks there).
 * ---------------------------------------------------------------------- */
typedef struct { double *t; int cap; } gscratch;

static double G_direct(const turb__corr_model *m, double s, gscratch *sc)
{
    if (s <= 0) return m->G0;
    double kfold = geom_fold() * s;
    if (kfold >= m->kap_max) return 0.0;
    int nb = 0, cap = sc->cap / 3;
    double *t = sc->t, *kt = sc->t + cap;
    unsigned char *ord = (unsigned char *)(sc->t + 2 * cap); /* rule of [t[j], t[j+1]] */
    double tmax = geom_t_of_kappa(m->kap_max / s);
    t[nb++] = 0.0;
    /* below kappa_lo (H ~ kappa^3/64) continue the geometric panels down to the fold */
    if (kfold < m->kap_lo) {
        double kb = m->kap_lo;
        int j = 0;
        while (kb > 2.0 * kfold && j < 60) kb *= 0.5, j++;
        for (; j > 0; j--, kb *= 2.0) ord[nb - 1] = 2, t[nb++] = geom_t_of_kappa(kb / s);
    }
    int nkt = 0, ik = 0;
    if (m->prof) {
        /* knots of w: each xi_i lies on one branch */
        for (int i = 1; i < m->n_prof - 1; i++) kt[nkt++] = geom_t_of_xi((double)i / (m->n_prof - 1));
    }
    if (is_layer(m)) {
        /* the layer's ends are jumps of w */
        if (m->xi_a > 0.0) kt[nkt++] = geom_t_of_xi(m->xi_a);
        if (m->xi_b < 1.0) kt[nkt++] = geom_t_of_xi(m->xi_b);
    }
    if (nkt > 1) {
        for (int i = 1; i < nkt; i++) {
            double v = kt[i];
            int j = i - 1;
            while (j >= 0 && kt[j] > v) kt[j + 1] = kt[j], j--;
            kt[j + 1] = v;
        }
    }
    int nk = m->n_geo + m->n_uni + 1;
    for (int i = 0; i < nk && nb < cap - 2; i++) {
        double kb = m->kbp[i];
        if (kb <= kfold) continue;
        unsigned char o = i == 0 ? 2 : m->kord[i - 1];
        double tb = i == nk - 1 ? tmax : geom_t_of_kappa(kb / s);
        while (ik < nkt && kt[ik] < tb && nb < cap - 2) {
            if (kt[ik] > t[nb - 1]) ord[nb - 1] = o, t[nb++] = kt[ik];
            ik++;
        }
        if (tb > t[nb - 1]) ord[nb - 1] = o, t[nb++] = tb;
    }
    double sum = 0;
    for (int i = 0; i + 1 < nb; i++) {
        /* a kappa panel near the fold maps to a wide t interval; keep t panels <= 0.4 */
        double a0 = t[i], b0 = t[i + 1];
        int nsub = (int)ceil((b0 - a0) / 0.4), r = ord[i], ng = m->gl_n[r];
        const double *gx = m->gl_x[r], *gw = m->gl_w[r];
        double hs = (b0 - a0) / nsub;
        for (int q = 0; q < nsub; q++) {
            double a = a0 + q * hs, hm = 0.5 * hs, c = a + hm, ps = 0;
            for (int j = 0; j < ng; j += 2) { /* ng is even */
                double k1, k2, h1, h2;
                double w1, w2;
                if (!is_layer(m))
                    w1 = wsum_at(m, c + hm * gx[j], &k1), w2 = wsum_at(m, c + hm * gx[j + 1], &k2);
                else
                    w1 = wsum_layer(m, c + hm * gx[j], &k1), w2 = wsum_layer(m, c + hm * gx[j + 1], &k2);
                H_interp2(m, k1 * s, k2 * s, &h1, &h2);
                ps += gw[j] * w1 * h1 + gw[j + 1] * w2 * h2;
            }
            sum += hm * ps;
        }
    }
    return sum;
}

/* G(s) for TURB_GEOMETRY_SPHERICAL, by quadrature in kappa (see the geometry block):
 *   G(s) = \int w(xi) H_xi(kappa) 2 kappa / (s + 2 kappa)^2 dkappa,  xi = s / (s + 2 kappa),
 * over the kappa of the layer [xi_a, xi_b] (kappa(xi_b) .. kappa(xi_a)). Panels: the H
 * panels (at most one period of J2^2, geometric towards 0), split at the kappa of the
 * profile knots and of the layer's ends; 10 Gauss-Legendre points each. Below kap_lo
 * the integrand is ~kappa^2 (H ~ kappa^3, w H_xi / (s + 2 kappa)^2 bounded): one panel. */
static double G_direct_sph(const turb__corr_model *m, double s, gscratch *sc)
{
    if (s <= 0) return m->G0;
    double klo = m->xi_b < 1.0 ? sph_kappa_of_xi(s, m->xi_b) : 0.0;
    double khi = m->xi_a > 0.0 ? sph_kappa_of_xi(s, m->xi_a) : m->kap_max;
    if (khi > m->kap_max) khi = m->kap_max;
    if (klo >= khi) return 0.0;
    int cap = sc->cap, nb = 0, nk = m->n_geo + m->n_uni + 1;
    double *t = sc->t;
    /* merge the sorted H panel ends (with 0) and the profile knots (increasing kappa
     * means decreasing xi) */
    int ip = m->prof ? m->n_prof - 2 : 0; /* interior knot index, xi_i = ip / (n-1) */
    t[nb++] = klo;
    for (int i = -1; i < nk && nb < cap - 2; i++) {
        double kb = i < 0 ? 0.0 : m->kbp[i];
        while (m->prof && ip >= 1 && nb < cap - 2) {
            double kk = sph_kappa_of_xi(s, (double)ip / (m->n_prof - 1));
            if (kk >= kb) break;
            if (kk > t[nb - 1] && kk < khi) t[nb++] = kk;
            ip--;
        }
        if (kb > t[nb - 1] && kb < khi) t[nb++] = kb;
    }
    t[nb++] = khi;
    const double *gx = m->gl_x[2], *gw = m->gl_w[2];
    /* Rytov (near_object, docs/geometry.md): the layer's phase filter cos^2(K^2 r_F^2 / 4 pi)
     * on the footprint is cos^2(kappa^2 xi / (pi q^2 (1 - xi))) = cos^2(omega kappa / 2),
     * omega = s / (pi q^2), since xi / (1 - xi) = s / (2 kappa): a plain cosine in kappa at
     * fixed s. Sub-panels keep one period of the fastest frequency omega + 2 (with J2^2's 2)
     * per 10 points, as the H panels do for J2^2 alone. Beyond rytov_s_cut the
     * oscillating half is dropped: G = G_geometric / 2 there. */
    double omega = s * m->rytov_w, half = 1.0;
    int ryt = omega > 0.0;
    if (ryt && s > rytov_s_cut(m->rytov_w)) ryt = 0, half = 0.5;
    double sum = 0;
    for (int i = 0; i + 1 < nb; i++) {
        int nsub = ryt ? (int)ceil((t[i + 1] - t[i]) * (omega + 2.0) / (2.0 * TURB_PI)) : 1;
        double hs = (t[i + 1] - t[i]) / nsub;
        for (int u = 0; u < nsub; u++) {
            double a = t[i] + u * hs, hm = 0.5 * hs, c = a + hm, ps = 0;
            for (int j = 0; j < GL_G; j++) {
                double k = c + hm * gx[j], om, xi = sph_xi_of_kappa(s, k, &om), d = s + 2.0 * k;
                double w = om * cbrt(om * om) * (m->prof ? prof_eval(m, xi) : 1.0);
                double v = gw[j] * w * H_interp(m, k) * sph_outer_ratio(k, om, m->rho) * (2.0 * k / (d * d));
                if (ryt) {
                    double cf = cos(0.5 * omega * k);
                    v *= cf * cf;
                }
                ps += v;
            }
            sum += hm * ps;
        }
    }
    return half * sum;
}

static double G_eval_direct(const turb__corr_model *m, double s, gscratch *sc)
{
    return m->geometry == TURB_GEOMETRY_SPHERICAL ? G_direct_sph(m, s, sc) : G_direct(m, s, sc);
}

/* Adds the 16-point Gauss-Legendre integrals of H and H/kappa over [a, b]
 * (Eq. 14, evaluated directly) to *IH and *IHk. */
static double lin_q_integral(double alpha, double beta, double x0, double x1)
{
    double u0 = 1 - x0, u1 = 1 - x1;
    double F0 = (alpha + beta) * pow(u0, 8.0 / 3) * 3.0 / 8 - beta * pow(u0, 11.0 / 3) * 3.0 / 11;
    double F1 = (alpha + beta) * pow(u1, 8.0 / 3) * 3.0 / 8 - beta * pow(u1, 11.0 / 3) * 3.0 / 11;
    return F0 - F1;
}

static inline double G_piece(const turb__corr_model *m, int p, double s);

static turb_status build_G(turb__corr_model *m)
{
    /* Initial pieces: [0, s0], geometric (ratio 2) up to 1 (the outer-scale knee sits
     * near s ~ 1/(4 rho), where G changes on the scale of s itself), then widths 2-4
     * (G oscillates with period ~pi/2 there); then adaptive bisection until the
     * trailing Chebyshev coefficients are below tol. */
    double s0 = ldexp(fmin(0.25, 1.0 / (4.0 * m->rho)), -4);
    m->s_max = 0.5 * m->kap_max; /* paper geometry: kappa >= 2 s, so G = 0 beyond */
    int cap = 64, n = 0;
    double *stack_a = malloc(sizeof(double) * 4096), *stack_b = malloc(sizeof(double) * 4096);
    int *stack_d = malloc(sizeof(int) * 4096);
    int ns = 0;
    m->pa = malloc(sizeof(double) * (size_t)(cap + 1));
    m->pc = malloc(sizeof(double) * (size_t)cap * GCHEB);
    gscratch sc;
    sc.cap = 3 * (m->n_geo + m->n_uni + 80 + (m->prof ? 2 * m->n_prof : 0));
    sc.t = malloc(sizeof(double) * (size_t)sc.cap);
    if (!stack_a || !stack_b || !stack_d || !m->pa || !m->pc || !sc.t) {
        free(stack_a), free(stack_b), free(stack_d), free(sc.t);
        return turb__fail(TURB_ERR_NO_MEMORY, "correlation model: out of memory");
    }
    int sph = m->geometry == TURB_GEOMETRY_SPHERICAL;
    if (sph) {
        /* G ~ A s^(-11/3) for large s (xi -> 1), so \int_s^inf G ~ (3/8) s G(s): stop at the
         * first s = kap_max 2^j where that is below 1e-12 N0 (the dropped tail changes b by
         * at most that much: |J1(x)/x|, |J1'(x)| <= 1/2). Faster-decaying G (profiles that
         * vanish at the object, layers short of xi = 1) stop earlier. */
        double sm = m->kap_max;
        while (sm < 1e7 && 0.375 * sm * G_direct_sph(m, sm, &sc) > 1e-12 * m->N0) sm *= 2.0;
        m->s_max = sm;
    }
    /* initial breakpoints, pushed in reverse so they pop in increasing order */
    double bp[512];
    int nbp = 0;
    bp[nbp++] = 0;
    double s = s0;
    while (s < 1.0) bp[nbp++] = s, s *= 2;
    /* then 1, 1.5, 2, 3 and steps of 2 up to 23, 4 beyond: the widths that the
     * bisection below settles on for rho in [1, 1e4], so few pieces are wasted */
    bp[nbp++] = 1.0, bp[nbp++] = 1.5, bp[nbp++] = 2.0;
    s = 3.0;
    /* spherical: no fold, so G has no period-pi/2 ripple at large s and is smooth on the
     * scale of s itself there (geometric pieces beyond 23) */
    while (s < m->s_max && nbp < 500) bp[nbp++] = s, s += s < 23.0 ? 2.0 : (sph ? 0.25 * s : 4.0);
    bp[nbp++] = m->s_max;
    if (m->rytov_w > 0.0) {
        /* no piece straddles the Rytov cut (G jumps there by the dropped half) */
        double sc = rytov_s_cut(m->rytov_w);
        int i = nbp - 1;
        while (i > 0 && bp[i - 1] > sc) i--;
        if (sc > 0.0 && sc < m->s_max && bp[i - 1] < sc && nbp < 512) {
            memmove(bp + i + 1, bp + i, sizeof(double) * (size_t)(nbp - i));
            bp[i] = sc, nbp++;
        }
    }
    for (int i = nbp - 2; i >= 0; i--) {
        stack_a[ns] = bp[i], stack_b[ns] = bp[i + 1], stack_d[ns] = 0, ns++;
    }
    double tol_abs = 2e-14 * m->N0;
    double f[GCHEB], c[GCHEB];
    turb_status st = TURB_OK;
    while (ns > 0) {
        ns--;
        double a = stack_a[ns], b = stack_b[ns];
        int d = stack_d[ns];
        double fmax = 0;
        for (int j = 0; j < GCHEB; j++) {
            double u = cos(TURB_PI * (j + 0.5) / GCHEB);
            f[j] = G_eval_direct(m, 0.5 * (a + b) + 0.5 * (b - a) * u, &sc);
            fmax = fmax > fabs(f[j]) ? fmax : fabs(f[j]);
        }
        turb__cheb_coefs(GCHEB, f, c);
        double est = fabs(c[GCHEB - 1]) + fabs(c[GCHEB - 2]) + fabs(c[GCHEB - 3]);
        if (est > tol_abs + 1e-13 * fmax && d < 40 && ns + 2 < 4096) {
            double mid = 0.5 * (a + b);
            stack_a[ns] = mid, stack_b[ns] = b, stack_d[ns] = d + 1, ns++;
            stack_a[ns] = a, stack_b[ns] = mid, stack_d[ns] = d + 1, ns++;
            continue;
        }
        if (n == cap) {
            cap *= 2;
            double *na = realloc(m->pa, sizeof(double) * (size_t)(cap + 1));
            if (na) m->pa = na;
            double *nc = realloc(m->pc, sizeof(double) * (size_t)cap * GCHEB);
            if (nc) m->pc = nc;
            if (!na || !nc) {
                st = turb__fail(TURB_ERR_NO_MEMORY, "correlation model: out of memory");
                break;
            }
        }
        m->pa[n] = a;
        m->pa[n + 1] = b;
        memcpy(m->pc + (size_t)n * GCHEB, c, sizeof c);
        n++;
    }
    free(stack_a), free(stack_b), free(stack_d), free(sc.t);
    m->n_piece = n;
    if (st != TURB_OK) return st;
    m->gsup = malloc(sizeof(double) * (size_t)(n + 1));
    if (!m->gsup) return turb__fail(TURB_ERR_NO_MEMORY, "correlation model: out of memory");
    m->gsup[n] = 0;
    for (int p = n - 1; p >= 0; p--) {
        double b = 0;
        for (int k = 0; k < GCHEB; k++) b += fabs(m->pc[(size_t)p * GCHEB + k]);
        m->gsup[p] = b > m->gsup[p + 1] ? b : m->gsup[p + 1];
    }
    if (sph) {
        /* s_mono: the smallest piece end from which G s^(3/2), sampled 8 times per piece,
         * decreases up to s_max (trunc_end's bound needs it; s_max = no truncation) */
        m->s_mono = m->s_max;
        double prev = 0;
        for (int p = n - 1; p >= 0; p--) {
            int ok = 1;
            for (int j = 8; j >= 0 && ok; j--) {
                double x = m->pa[p] + (m->pa[p + 1] - m->pa[p]) * j / 8.0;
                double v = G_piece(m, p, x) * x * sqrt(x);
                if (v < prev * (1 - 1e-12)) ok = 0;
                else prev = v;
            }
            if (!ok) break;
            m->s_mono = m->pa[p];
        }
    }
    return TURB_OK;
}

/* \int_a^b w dxi for the model's (normalised) profile, exactly (piecewise linear x Q). */
static double w_integral(const turb__corr_model *m, double a, double b)
{
    if (!m->prof) return lin_q_integral(1.0, 0.0, a, b);
    double sum = 0;
    for (int i = 0; i + 1 < m->n_prof; i++) {
        double x0 = (double)i / (m->n_prof - 1), x1 = (double)(i + 1) / (m->n_prof - 1);
        double lo = fmax(x0, a), hi = fmin(x1, b);
        if (hi <= lo) continue;
        double beta = (m->prof[i + 1] - m->prof[i]) / (x1 - x0), alpha = m->prof[i] - beta * x0;
        sum += lin_q_integral(alpha, beta, lo, hi);
    }
    return sum;
}

/* \int of the Chebyshev pieces of G (\int_-1^1 T_k = 2/(1-k^2), k even). */
static double G_pieces_integral(const turb__corr_model *m)
{
    double sum = 0;
    for (int p = 0; p < m->n_piece; p++) {
        const double *c = m->pc + (size_t)p * GCHEB;
        double q = 0;
        for (int k = 0; k < GCHEB; k += 2) q += c[k] * 2.0 / (1.0 - (double)k * k);
        sum += 0.5 * (m->pa[p + 1] - m->pa[p]) * q;
    }
    return sum;
}

turb_status turb__corr_model_create(double rho, const double *profile, int n_profile,
                                    turb__corr_model **out)
{
    return turb__corr_model_create_ex(rho, profile, n_profile, TURB_GEOMETRY_PAPER, 0.0, 1.0, out);
}

static turb_status model_create(double rho, const double *profile, int n_profile, int geometry, double xi_a,
                                double xi_b, double q, turb__corr_model **out);

turb_status turb__corr_model_create_ex(double rho, const double *profile, int n_profile, int geometry,
                                       double xi_a, double xi_b, turb__corr_model **out)
{
    return model_create(rho, profile, n_profile, geometry, xi_a, xi_b, INFINITY, out);
}

turb_status turb__corr_model_create_rytov(double rho, double q, const double *profile, int n_profile,
                                          turb__corr_model **out)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out"))) return st;
    *out = NULL;
    if (!(q >= RYTOV_Q_MIN && q <= RYTOV_Q_MAX) && !(q == INFINITY))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "q = %g: the Fresnel number D / sqrt(lambda L) (Eq. 2) must be in [%g, %g] or +inf "
                          "(geometric optics)",
                          q, RYTOV_Q_MIN, RYTOV_Q_MAX);
    return model_create(rho, profile, n_profile, TURB_GEOMETRY_SPHERICAL, 0.0, 1.0, q, out);
}

static turb_status model_create(double rho, const double *profile, int n_profile, int geometry, double xi_a,
                                double xi_b, double q, turb__corr_model **out)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out"))) return st;
    *out = NULL;
    if (!isfinite(rho) || !(rho >= RHO_MIN && rho <= RHO_MAX))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "rho = %g: the normalised outer scale L0/D (Eq. 11) must be in [%g, %g]",
                          rho, RHO_MIN, RHO_MAX);
    if (geometry != TURB_GEOMETRY_SPHERICAL && geometry != TURB_GEOMETRY_PAPER)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "geometry = %d: must be TURB_GEOMETRY_SPHERICAL (%d) or TURB_GEOMETRY_PAPER (%d)",
                          geometry, TURB_GEOMETRY_SPHERICAL, TURB_GEOMETRY_PAPER);
    if (!(xi_a >= 0.0 && xi_b <= 1.0 && xi_a < xi_b))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "layer [xi_a, xi_b] = [%g, %g]: needs 0 <= xi_a < xi_b <= 1", xi_a, xi_b);
    turb__corr_model *m = calloc(1, sizeof *m);
    if (!m) return turb__fail(TURB_ERR_NO_MEMORY, "correlation model: out of memory");
    m->rho = rho;
    m->geometry = geometry;
    m->xi_a = xi_a;
    m->xi_b = xi_b;
    m->rytov_w = q == INFINITY ? 0.0 : 1.0 / (TURB_PI * q * q);
    if (profile) {
        if (n_profile < 2) {
            free(m);
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "n_profile = %d: a Cn^2 profile needs at least 2 samples", n_profile);
        }
        for (int i = 0; i < n_profile; i++) {
            if (!isfinite(profile[i]) || !(profile[i] >= 0)) {
                free(m);
                return turb__fail(TURB_ERR_INVALID_ARG,
                                  "profile[%d] = %g: Cn^2 samples must be finite and >= 0", i,
                                  profile[i]);
            }
        }
        double wi = 0;
        for (int i = 0; i + 1 < n_profile; i++) {
            double x0 = (double)i / (n_profile - 1), x1 = (double)(i + 1) / (n_profile - 1);
            double beta = (profile[i + 1] - profile[i]) / (x1 - x0), alpha = profile[i] - beta * x0;
            wi += lin_q_integral(alpha, beta, x0, x1);
        }
        if (!(wi > 0) || !isfinite(wi)) {
            free(m);
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "profile: the Q-weighted mean of the Cn^2 samples (Eq. 13) must be > 0");
        }
        double mean = wi / (3.0 / 8.0); /* Q-weighted mean; \int Q = 3/8 */
        m->prof = malloc(sizeof(double) * (size_t)n_profile);
        if (!m->prof) {
            free(m);
            return turb__fail(TURB_ERR_NO_MEMORY, "correlation model: out of memory");
        }
        for (int i = 0; i < n_profile; i++) m->prof[i] = profile[i] / mean;
        m->n_prof = n_profile;
        m->w_int = 3.0 / 8.0;
    } else {
        m->w_int = 3.0 / 8.0;
    }
    m->gl_n[0] = 4, m->gl_n[1] = 6, m->gl_n[2] = GL_G;
    for (int r = 0; r < 3; r++) turb__gauss_legendre(m->gl_n[r], m->gl_x[r], m->gl_w[r]);
    turb__gauss_legendre(GL_T, m->glt_x, m->glt_w);
    if ((st = turb__corr_build_H(m)) != TURB_OK) {
        turb__corr_model_destroy(m);
        return st;
    }
    /* a layer's N0 is its share of the path's (same H, w restricted to [xi_a, xi_b]) */
    if (is_layer(m)) m->w_int = w_integral(m, xi_a, xi_b);
    m->N0 = m->w_int * m->IH;
    double w0 = xi_a == 0.0 ? (m->prof ? m->prof[0] : 1.0) : 0.0, w1 = 0.0; /* Q(1) = 0 */
    m->G0 = (geometry == TURB_GEOMETRY_SPHERICAL ? sph_g0_factor(w0) : geom_g0_factor(w0, w1)) * m->IHk;
    m->c_inf = 2.0 * m->G0 / m->N0;
    if ((st = build_G(m)) != TURB_OK) {
        turb__corr_model_destroy(m);
        return st;
    }
    if (geometry == TURB_GEOMETRY_SPHERICAL) {
        /* H_xi depends on xi, so N0 = \int w \int H_xi is not (\int w)(\int H): take the
         * integral of G's pieces, which also makes b(0+) = 1 exactly as for the paper form.
         * (The estimate above, <= the true N0, only set G's tolerance.) */
        m->N0 = G_pieces_integral(m);
        m->c_inf = 2.0 * m->G0 / m->N0;
    }
    *out = m;
    return TURB_OK;
}

void turb__corr_model_destroy(turb__corr_model *m)
{
    if (!m) return;
    free(m->prof);
    free(m->hcoef);
    free(m->kbp);
    free(m->kord);
    free(m->hmap);
    free(m->pa);
    free(m->pc);
    free(m->gsup);
    free(m);
}

double turb__corr_norm(const turb__corr_model *m) { return m->N0; }
double turb__corr_c_inf(const turb__corr_model *m) { return m->c_inf; }

static inline double G_piece(const turb__corr_model *m, int p, double s)
{
    double a = m->pa[p], b = m->pa[p + 1];
    return cheb_eval(GCHEB, m->pc + (size_t)p * GCHEB, (2 * s - a - b) / (b - a));
}

double turb__corr_G(const turb__corr_model *m, double s)
{
    if (!(s >= 0)) return NAN;
    if (s == 0) return m->G0;
    if (s >= m->s_max) return 0.0;
    int lo = 0, hi = m->n_piece; /* pa[lo] <= s < pa[hi] */
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (m->pa[mid] <= s) lo = mid;
        else hi = mid;
    }
    double g = G_piece(m, lo, s);
    return g > 0 ? g : 0.0; /* G >= 0: w >= 0, H >= 0 */
}

/* ------------------------------------------------------------------------
 * For the frozen-flow layers (layers.c)
 * ---------------------------------------------------------------------- */
double turb__corr_w_integral(const turb__corr_model *m, double a, double b) { return w_integral(m, a, b); }

/* w(xi) = Cn^2 (normalised profile) Q(xi). */
double turb__corr_w(const turb__corr_model *m, double xi)
{
    double om = 1.0 - xi;
    return (m->prof ? prof_eval(m, xi) : 1.0) * om * cbrt(om * om);
}

/* \int H_xi dkappa: the variance of the layer at xi per unit w (Eq. 13 at eta = 0). Paper
 * geometry: \int H; spherical: H_xi of the geometry block, on the H panels. */
double turb__corr_IH_xi(const turb__corr_model *m, double xi)
{
    if (m->geometry != TURB_GEOMETRY_SPHERICAL) return m->IH;
    double om = 1.0 - xi, sum = 0;
    int np = m->n_geo + m->n_uni;
    const double *gx = m->gl_x[2], *gw = m->gl_w[2];
    for (int p = -1; p < np; p++) {
        double a = p < 0 ? 0.0 : m->kbp[p], b = p < 0 ? m->kap_lo : m->kbp[p + 1], hm = 0.5 * (b - a), ps = 0;
        for (int j = 0; j < GL_G; j++) {
            double k = a + hm + hm * gx[j];
            ps += gw[j] * H_interp(m, k) * sph_outer_ratio(k, om, m->rho);
        }
        sum += hm * ps;
    }
    return sum;
}
