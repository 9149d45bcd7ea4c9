/* Two-range cross-covariance of the distortion: scenes with depth (docs/depth.md).
 *
 * Two image directions theta1, theta2 whose scene points lie at ranges R1, R2 from the
 * camera share the layers of the path. A layer at distance z < min(R1, R2, L) (the
 * turbulent path ends at L = params.distance) sits at image angle theta independent of
 * the range: the two beams' centrelines are z |theta1 - theta2| apart there, and beam i
 * has the footprint D u_i, u_i = 1 - z / R_i, with its tilt scaled by u_i. Summing the
 * Z-tilt filters of both footprints over the von Karman layer spectrum and substituting
 * kappa = K D / 2 = y, t = s D / L (s = K z, the image's angular wavenumber) gives
 *
 *   B_par,perp(eta) = C s(R1) s(R2) \int_0^inf G12(t) [J0 -/+ J2](eta t) dt,
 *   G12(t) = \int_{y0}^inf c(xi) (y^2 + a^2)^(-11/6) j(y - y1) j(y - y2) dy,
 *
 * with j(x) = J2(x) / x, a = 1 / (2 rho), y_i = t L / (2 R_i), y0 = t L / (2 R_m),
 * R_m = min(R1, R2, L), xi = z / L = t / (2 y), c the Cn^2 profile and eta = theta / theta_D
 * of the scene (theta_D = D / L). For R1 = R2 = L it is the spherical geometry's G(t)
 * (docs/geometry.md) times 2, so B / sigma^2 = b_par, b_perp exactly. C normalises
 * B(0; L, L) to sigma^2 of Eq. (1); s(R) = sqrt(gamma(q_R) / gamma(q_L)) carries Eq. (3)'s
 * diffraction correction to range R (q_R = D / sqrt(lambda R)), the one part of sigma(R)
 * that geometric optics does not give.
 *
 * Numerics. In t' = y0 (t' = t L / (2 R_m)) every feature of G12 has scale O(1), so G12 is
 * tabulated once per range pair as Chebyshev pieces in t': [0, a 2^-8], geometric up to 1,
 * width 1 up to 16 and 2 up to 64 (the beat cos(y1 - y2) has frequency <= 1 in t'), doubling
 * up to 2^14 (G12 falls like t'^(-11/3) beyond). Each G12(t') is
 * a Gauss-Legendre sum over y - y0 on panels: geometric below 2 (the outer scale a),
 * width pi up to 200 (the J2 oscillations), and beyond that the large-argument form
 * j(x) j(x + d) ~ cos(d) / (pi (x (x + d))^(3/2)) without its oscillating half (whose
 * integral from 200 on is below 1e-6 of G12). The transform uses the curl-free pair
 * 2 J1(x)/x (perp) and J0 - J2 (par) on sub-panels at most 1.5 Bessel periods wide; for
 * eta' >= 1 it stops at t' = 64 (the rest is below 1e-7 of the variance). Measured
 * accuracy: docs/depth.md. */
#define _DEFAULT_SOURCE 1 /* j0, j1 (XSI) */
#include "physics/correlation_internal.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#define DCHEB 16       /* Chebyshev points per G12 piece */
#define DGL_Y 10       /* Gauss-Legendre points per y panel */
#define DGL_T 12       /* Gauss-Legendre points per transform sub-panel */
#define D_X_OSC 200.0  /* end of the oscillation-resolving y panels (in y - y0) */
#define D_T_UNI 64.0   /* end of the width-1 pieces in t' */
#define D_T_MAX 16384.0

typedef struct depth_pair {
    double a;          /* 1 / (2 rho) */
    double u1, u2;     /* R_m / R_1, R_m / R_2: y_i = t' u_i */
    double rm_l;       /* R_m / L */
    const double *prof;
    int n_prof;
    int n_piece;
    double *pa;        /* n_piece + 1 boundaries in t' */
    double *pc;        /* n_piece * DCHEB coefficients */
    double gy_x[DGL_Y], gy_w[DGL_Y], gt_x[DGL_T], gt_w[DGL_T];
} depth_pair;

/* J2(x) / x: power series below 2, where 2 J1/x - J0 cancels. */
static double j2_over_x(double x)
{
    if (x < 2.0) {
        double y = -0.25 * x * x, term = 0.125 * x, sum = term;
        for (int k = 1; k < 30; k++) {
            term *= y / (k * (k + 2.0));
            sum += term;
            if (fabs(term) < 1e-18 * fabs(sum)) break;
        }
        return sum;
    }
    return (2.0 * j1(x) / x - j0(x)) / x;
}

/* Cn^2 profile at xi in [0, 1], linear between samples at i / (n - 1); 1 without profile. */
static double prof_at(const depth_pair *p, double xi)
{
    if (!p->prof) return 1.0;
    double u = xi * (p->n_prof - 1);
    int i = (int)u;
    if (i >= p->n_prof - 1) return p->prof[p->n_prof - 1];
    if (i < 0) i = 0;
    double f = u - i;
    return p->prof[i] * (1 - f) + p->prof[i + 1] * f;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* G12 at t' (module comment). */
static double g12(const depth_pair *p, double tp, double *edges, int cap)
{
    double y0 = tp, y1 = tp * p->u1, y2 = tp * p->u2;
    int n = 0;
    edges[n++] = 0.0;
    for (double x = p->a * 0x1p-8; x < 2.0; x *= 2.0) edges[n++] = x;
    for (double x = 2.0; x < D_X_OSC; x += TURB_PI) edges[n++] = x;
    edges[n++] = D_X_OSC;
    /* the profile's kinks: xi_i = t (R_m / L) / (2 y) ... in t' units xi = t' R_m/L / y */
    if (p->prof && tp > 0) {
        for (int i = 1; i < p->n_prof - 1 && n < cap - 24; i++) {
            double xi = (double)i / (p->n_prof - 1);
            if (xi >= p->rm_l) break;
            double x = tp * p->rm_l / xi - y0;
            if (x > 0 && x < D_X_OSC) edges[n++] = x;
        }
        qsort(edges, (size_t)n, sizeof *edges, cmp_double);
    }
    double sum = 0;
    for (int e = 0; e + 1 < n; e++) {
        double lo = edges[e], hi = edges[e + 1];
        if (hi <= lo) continue;
        double c = 0.5 * (lo + hi), h = 0.5 * (hi - lo);
        for (int g = 0; g < DGL_Y; g++) {
            double x = c + h * p->gy_x[g], y = y0 + x;
            double xi = y > 0 ? tp * p->rm_l / y : 0.0;
            sum += h * p->gy_w[g] * prof_at(p, xi) * pow(y * y + p->a * p->a, -11.0 / 6.0) *
                   j2_over_x(y - y1) * j2_over_x(y - y2);
        }
    }
    /* beyond D_X_OSC: the non-oscillating half of the large-argument form, on doubling
     * panels out to where (y^2 + a^2)^(-11/6) x^(-3) has lost 1e-16 of its start */
    double d = fabs(y1 - y2), cd = cos(d);
    for (double lo = D_X_OSC; lo < D_X_OSC * 0x1p30; lo *= 2.0) {
        double hi = 2.0 * lo, c = 0.5 * (lo + hi), h = 0.5 * (hi - lo), part = 0;
        for (int g = 0; g < DGL_Y; g++) {
            double x = c + h * p->gy_x[g], y = y0 + x;
            double xa = y - (y1 > y2 ? y1 : y2), xb = xa + d;
            part += h * p->gy_w[g] * prof_at(p, tp * p->rm_l / y) * pow(y * y + p->a * p->a, -11.0 / 6.0) * cd /
                    (TURB_PI * pow(xa * xb, 1.5));
        }
        sum += part;
        if (fabs(part) < 1e-17 * fabs(sum) || part == 0) break;
    }
    return sum;
}

static void pair_destroy(depth_pair *p)
{
    if (!p) return;
    free(p->pa);
    free(p->pc);
    memset(p, 0, sizeof *p);
}

/* The tables already built in this process (pieces and coefficients), keyed by what
 * pair_build reads: rho, the profile's samples, L, R1, R2. The error model's range
 * planes (Python, turb.depth_spectrum and turb.depth_covariance: every trial plane
 * count, the weights and the reported error) and the C depth plan's coherence table
 * ask for the same pairs, and every call normalises with the (L, L) table; each table
 * costs 0.2-0.4 s of quadrature (docs/depth.md, "Cost"), a hit a copy of ~8 kB. A table is
 * a deterministic function of the key, so a hit gives the bits a rebuild would. */
#define TABLE_CACHE 512
typedef struct {
    double rho, L, R1, R2;
    int n_prof, n_piece;
    double *prof, *pa, *pc; /* owned copies */
} cached_table;
static cached_table table_cache[TABLE_CACHE];
static int table_next; /* round-robin replacement */
static pthread_mutex_t table_lock = PTHREAD_MUTEX_INITIALIZER;

static int same_key(const cached_table *e, double rho, const double *prof, int n_prof, double L, double R1, double R2)
{
    return e->pa && e->rho == rho && e->L == L && e->R1 == R1 && e->R2 == R2 && e->n_prof == (prof ? n_prof : 0) &&
           (!prof || memcmp(e->prof, prof, sizeof(double) * (size_t)n_prof) == 0);
}

/* p's pieces from the cache (fresh copies p owns); 0 where the key is not there. */
static int table_lookup(depth_pair *p, double rho, const double *prof, int n_prof, double L, double R1, double R2)
{
    int hit = 0;
    pthread_mutex_lock(&table_lock);
    for (int i = 0; i < TABLE_CACHE && !hit; ++i) {
        const cached_table *e = &table_cache[i];
        if (!same_key(e, rho, prof, n_prof, L, R1, R2)) continue;
        p->pa = malloc(sizeof(double) * (size_t)(e->n_piece + 1));
        p->pc = malloc(sizeof(double) * (size_t)e->n_piece * DCHEB);
        if (p->pa && p->pc) {
            memcpy(p->pa, e->pa, sizeof(double) * (size_t)(e->n_piece + 1));
            memcpy(p->pc, e->pc, sizeof(double) * (size_t)e->n_piece * DCHEB);
            p->n_piece = e->n_piece;
            hit = 1;
        } else {
            free(p->pa), free(p->pc);
            p->pa = p->pc = NULL;
        }
    }
    pthread_mutex_unlock(&table_lock);
    return hit;
}

/* A copy of p's pieces into the cache (nothing where memory runs out: the cache is only a speed-up). */
static void table_store(const depth_pair *p, double rho, const double *prof, int n_prof, double L, double R1,
                        double R2)
{
    cached_table e = {rho, L, R1, R2, prof ? n_prof : 0, p->n_piece, NULL, NULL, NULL};
    e.pa = malloc(sizeof(double) * (size_t)(p->n_piece + 1));
    e.pc = malloc(sizeof(double) * (size_t)p->n_piece * DCHEB);
    e.prof = prof ? malloc(sizeof(double) * (size_t)n_prof) : NULL;
    if (!e.pa || !e.pc || (prof && !e.prof)) {
        free(e.pa), free(e.pc), free(e.prof);
        return;
    }
    memcpy(e.pa, p->pa, sizeof(double) * (size_t)(p->n_piece + 1));
    memcpy(e.pc, p->pc, sizeof(double) * (size_t)p->n_piece * DCHEB);
    if (prof) memcpy(e.prof, prof, sizeof(double) * (size_t)n_prof);
    pthread_mutex_lock(&table_lock);
    cached_table *old = &table_cache[table_next];
    free(old->pa), free(old->pc), free(old->prof);
    *old = e;
    table_next = (table_next + 1) % TABLE_CACHE;
    pthread_mutex_unlock(&table_lock);
}

static turb_status pair_compute(depth_pair *p, const double *prof, int n_prof);

/* Tabulates G12 of the range pair as Chebyshev pieces in t' (or takes them from the cache). */
static turb_status pair_build(depth_pair *p, double rho, const double *prof, int n_prof, double L, double R1,
                              double R2)
{
    memset(p, 0, sizeof *p);
    double rm = fmin(fmin(R1, R2), L);
    p->a = 0.5 / rho;
    p->u1 = rm / R1;
    p->u2 = rm / R2;
    p->rm_l = rm / L;
    p->prof = prof;
    p->n_prof = n_prof;
    turb__gauss_legendre(DGL_Y, p->gy_x, p->gy_w);
    turb__gauss_legendre(DGL_T, p->gt_x, p->gt_w);
    if (table_lookup(p, rho, prof, n_prof, L, R1, R2)) return TURB_OK;
    turb_status st = pair_compute(p, prof, n_prof);
    if (st == TURB_OK) table_store(p, rho, prof, n_prof, L, R1, R2);
    return st;
}

static turb_status pair_compute(depth_pair *p, const double *prof, int n_prof)
{
    int cap = 256;
    p->pa = malloc(sizeof(double) * (size_t)(cap + 1));
    if (!p->pa) return turb__fail(TURB_ERR_NO_MEMORY, "depth covariance: out of memory");
    int n = 0;
    p->pa[n++] = 0.0;
    for (double t = p->a * 0x1p-8; t < 1.0; t *= 2.0) p->pa[n++] = t;
    for (double t = 1.0; t < D_T_UNI; t += t < 16.0 ? 1.0 : 2.0) p->pa[n++] = t;
    for (double t = D_T_UNI; t <= D_T_MAX; t *= 2.0) p->pa[n++] = t;
    p->n_piece = n - 1;
    p->pc = malloc(sizeof(double) * (size_t)p->n_piece * DCHEB);
    int ecap = 64 + (int)(D_X_OSC / TURB_PI) + 64 + (prof ? n_prof : 0);
    double *edges = malloc(sizeof(double) * (size_t)ecap);
    if (!p->pc || !edges) {
        free(edges);
        pair_destroy(p);
        return turb__fail(TURB_ERR_NO_MEMORY, "depth covariance: out of memory");
    }
    for (int k = 0; k < p->n_piece; k++) {
        double lo = p->pa[k], hi = p->pa[k + 1], f[DCHEB];
        for (int j = 0; j < DCHEB; j++) {
            double u = cos(TURB_PI * (j + 0.5) / DCHEB);
            f[j] = g12(p, 0.5 * (lo + hi) + 0.5 * (hi - lo) * u, edges, ecap);
        }
        turb__cheb_coefs(DCHEB, f, p->pc + (size_t)k * DCHEB);
    }
    free(edges);
    return TURB_OK;
}

static double pair_g(const depth_pair *p, int k, double t)
{
    double lo = p->pa[k], hi = p->pa[k + 1], u = (2.0 * t - lo - hi) / (hi - lo);
    const double *c = p->pc + (size_t)k * DCHEB;
    double b1 = 0, b2 = 0, u2 = 2 * u;
    for (int i = DCHEB - 1; i >= 1; i--) {
        double b0 = c[i] + u2 * b1 - b2;
        b2 = b1;
        b1 = b0;
    }
    return c[0] + u * b1 - b2;
}

/* \int G12(t') K(t' e) dt' for the pair, K = 2 J1(x)/x (perp) and J0 - J2 = 2 J1'(x) (par). */
static void pair_transform(const depth_pair *p, double e, double *par, double *perp)
{
    double sp = 0, sq = 0, t_end = e >= 1.0 ? D_T_UNI : D_T_MAX;
    for (int k = 0; k < p->n_piece && p->pa[k] < t_end; k++) {
        double lo = p->pa[k], hi = p->pa[k + 1];
        int nsub = e > 0 ? (int)ceil((hi - lo) * e / (3.0 * TURB_PI)) : 1;
        if (nsub < 1) nsub = 1;
        double w = (hi - lo) / nsub;
        for (int s = 0; s < nsub; s++) {
            double c = lo + (s + 0.5) * w, h = 0.5 * w;
            for (int g = 0; g < DGL_T; g++) {
                double t = c + h * p->gt_x[g], x = t * e, G = h * p->gt_w[g] * pair_g(p, k, t);
                if (x < 1e-4) {
                    sq += G * (1.0 - x * x / 8.0);
                    sp += G * (1.0 - 3.0 * x * x / 8.0);
                } else {
                    double J0 = j0(x), J1 = j1(x);
                    sq += G * 2.0 * J1 / x;
                    sp += G * (2.0 * J0 - 2.0 * J1 / x);
                }
            }
        }
    }
    *par = sp;
    *perp = sq;
}

/* The scene, validated, and B(0; L, L) = sigma^2 normalisation: scale such that
 * B = scale s(R1) s(R2) (2 R_m / L) \int G12 K dt'. */
static turb_status depth_setup(const turb_params *params, turb_params *p, const double **prof, double *scale)
{
    turb_status st;
    if ((st = turb__check_ptr(params, "params"))) return st;
    *p = *params;
    if ((st = turb_params_derive(p))) return st;
    *prof = p->cn2_profile_len > 0 ? p->cn2_profile : NULL;
    *scale = 0;
    if (p->sigma_px == 0) return TURB_OK;
    depth_pair ref;
    if ((st = pair_build(&ref, p->rho, *prof, p->cn2_profile_len, p->distance, p->distance, p->distance))) return st;
    double I0, I0_perp;
    pair_transform(&ref, 0.0, &I0, &I0_perp);
    pair_destroy(&ref);
    *scale = p->sigma_px * p->sigma_px / (2.0 * I0); /* I0 was in t' = t / 2 */
    return TURB_OK;
}

static turb_status check_ranges(const turb_params *p, size_t n, const double *range1, const double *range2)
{
    double L = p->distance;
    for (size_t i = 0; i < n; i++)
        for (int k = 0; k < 2; k++) {
            double R = k ? range2[i] : range1[i];
            if (!(isfinite(R) && R >= 1e-6 * L && R <= 1e6 * L))
                return turb__fail(TURB_ERR_INVALID_ARG, "range%d[%zu] = %g m: must be in [1e-6 L, 1e6 L] = [%g, %g] m "
                                  "(L = distance)", k + 1, i, R, 1e-6 * L, 1e6 * L);
        }
    return TURB_OK;
}

/* Rebuilds cur for the pair (R1, R2) unless it already holds it; amp: the pair's factor
 * scale s(R1) s(R2) (2 R_m / L). */
static turb_status pair_use(depth_pair *cur, int *have, double *c1, double *c2, double *amp, const turb_params *p,
                            const double *prof, double scale, double R1, double R2)
{
    if (*have && R1 == *c1 && R2 == *c2) return TURB_OK;
    if (*have) pair_destroy(cur);
    *have = 0;
    turb_status st = pair_build(cur, p->rho, prof, p->cn2_profile_len, p->distance, R1, R2);
    if (st) return st;
    *have = 1, *c1 = R1, *c2 = R2;
    double L = p->distance, gL = turb__gamma_q(p->fresnel_number);
    double q1 = p->aperture_m / sqrt(p->wavelength * R1), q2 = p->aperture_m / sqrt(p->wavelength * R2);
    /* t = sD/L and t' = t L / (2 R_m): dt = (2 R_m / L) dt' */
    *amp = scale * sqrt(turb__gamma_q(q1) * turb__gamma_q(q2)) / gL * 2.0 * fmin(R1, L) / L;
    return TURB_OK;
}

turb_status turb_depth_covariance(const turb_params *params, size_t n, const double *r_px, const double *range1,
                                  const double *range2, double *b_par, double *b_perp)
{
    turb_status st;
    turb__clear_error();
    if ((st = turb__check_ptr(params, "params"))) return st;
    if (n == 0) return TURB_OK;
    if ((st = turb__check_ptr(r_px, "r_px")) || (st = turb__check_ptr(range1, "range1")) ||
        (st = turb__check_ptr(range2, "range2")) || (st = turb__check_ptr(b_par, "b_par")) ||
        (st = turb__check_ptr(b_perp, "b_perp")))
        return st;
    turb_params p = *params;
    const double *prof;
    double scale;
    if ((st = turb_params_derive(&p))) return st;
    for (size_t i = 0; i < n; i++)
        if (!(isfinite(r_px[i]) && r_px[i] >= 0 && r_px[i] <= 1e5 * p.f_theta_d_px))
            return turb__fail(TURB_ERR_INVALID_ARG, "r_px[%zu] = %g: must be in [0, 1e5 f theta_D] = [0, %g] px", i,
                              r_px[i], 1e5 * p.f_theta_d_px);
    if ((st = check_ranges(&p, n, range1, range2))) return st;
    if ((st = depth_setup(params, &p, &prof, &scale))) return st;
    if (scale == 0) {
        for (size_t i = 0; i < n; i++) b_par[i] = b_perp[i] = 0;
        return TURB_OK;
    }
    depth_pair cur;
    double c1 = -1, c2 = -1, amp = 0, L = p.distance;
    int have = 0;
    for (size_t i = 0; i < n; i++) {
        double R1 = fmin(range1[i], range2[i]), R2 = fmax(range1[i], range2[i]), bp, bq;
        if ((st = pair_use(&cur, &have, &c1, &c2, &amp, &p, prof, scale, R1, R2))) return st;
        double e = r_px[i] / p.f_theta_d_px * 2.0 * fmin(R1, L) / L;
        pair_transform(&cur, e, &bp, &bq);
        b_par[i] = amp * bp;
        b_perp[i] = amp * bq;
    }
    if (have) pair_destroy(&cur);
    return TURB_OK;
}

/* S12(k) = 4 pi amp G12(t') L f theta_D / (2 R_m k), t' = k L f theta_D / (2 R_m): the
 * transform above read as (1/4 pi) \int S12 k [J0 -/+ J2](k r) dk (module comment). */
turb_status turb_depth_spectrum(const turb_params *params, size_t n, const double *k, const double *range1,
                                const double *range2, double *S)
{
    turb_status st;
    turb__clear_error();
    if ((st = turb__check_ptr(params, "params"))) return st;
    if (n == 0) return TURB_OK;
    if ((st = turb__check_ptr(k, "k")) || (st = turb__check_ptr(range1, "range1")) ||
        (st = turb__check_ptr(range2, "range2")) || (st = turb__check_ptr(S, "S")))
        return st;
    for (size_t i = 0; i < n; i++)
        if (!(isfinite(k[i]) && k[i] >= 0))
            return turb__fail(TURB_ERR_INVALID_ARG, "k[%zu] = %g rad/px: must be finite and >= 0", i, k[i]);
    turb_params p = *params;
    if ((st = turb_params_derive(&p))) return st;
    if ((st = check_ranges(&p, n, range1, range2))) return st;
    const double *prof;
    double scale;
    if ((st = depth_setup(params, &p, &prof, &scale))) return st;
    depth_pair cur;
    double c1 = -1, c2 = -1, amp = 0, L = p.distance, ftd = p.f_theta_d_px;
    int have = 0;
    for (size_t i = 0; i < n; i++) {
        if (scale == 0) {
            S[i] = 0;
            continue;
        }
        double R1 = fmin(range1[i], range2[i]), R2 = fmax(range1[i], range2[i]), rm = fmin(R1, L);
        if ((st = pair_use(&cur, &have, &c1, &c2, &amp, &p, prof, scale, R1, R2))) return st;
        if (k[i] == 0) {
            S[i] = INFINITY;
            continue;
        }
        double tp = k[i] * L * ftd / (2.0 * rm), G = 0;
        if (tp < cur.pa[cur.n_piece]) {
            int lo = 0, hi = cur.n_piece - 1;
            while (lo < hi) { /* the piece holding tp */
                int mid = (lo + hi + 1) / 2;
                if (cur.pa[mid] <= tp) lo = mid;
                else hi = mid - 1;
            }
            G = pair_g(&cur, lo, tp);
        }
        S[i] = 4.0 * TURB_PI * amp * G * L * ftd / (2.0 * rm * k[i]);
    }
    if (have) pair_destroy(&cur);
    return TURB_OK;
}
