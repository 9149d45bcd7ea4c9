/* Two-scale synthesis of the curl-free distortion field (method `exact`).
 *
 * docs/two_scale.md derives and measures the method; tests/reference/two_scale.py
 * is its numpy reference, and this file follows it step by step.
 *
 * The field's spectral matrix S(|k|) khat khat^T (S ~ 1/k at k -> 0, so the
 * covariance decays like 1/r) is split with two smooth low-passes, w (cut kc)
 * and w2 (cut k2 << kc), into three pieces, each centre-sampled on its own
 * uniform lattice (Poisson summation: the realised covariance is the
 * periodised continuous one):
 *   S (1 - w)       high: the pixel grid (H + m) x (W + m), 2x2 alias fold;
 *   S w (1 - w2)    mid:  a coarse FFT grid of spacing s px over ~F U px;
 *   S w w2          low:  a (2J+1)^2 wave lattice of period lo2 U px, with
 *                   moment-corrected weights at k = 0 and its 8 neighbours.
 * Mid and low are drawn as coefficients on the coarse nodes (the cubic
 * B-spline's transfer sinc^4 divided out of their power) and interpolated to
 * pixels. The realised covariance is computed exactly, at every lag inside
 * the image and every sub-cell position (the low part is cyclostationary with
 * period s). */
#define _POSIX_C_SOURCE 200809L
#include "synthesis/two_scale.h"

#include "synthesis/alias_fold.h"
#include "core/parallel.h"
#include "core/prefetch.h"
#include "synthesis/flow_alias.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>


/* ------------------------------------------------------------- design */

/* Tolerance tiers (docs/two_scale.md, Sec. 6), calibrated exactly on fig10/11/12
 * at 256^2 and 1024^2. alpha: erf step of w (flat below beta kc); mc = kc m,
 * the high grid's wrap margin; theta = kc s; F: coarse domain F U; k2c: second
 * split k2 = k2c / (N s - U); lo2: wave lattice period lo2 U. */
/* Calibrated exactly on fig10/11/12 at 256^2 and 1024^2 (docs/two_scale.md,
 * Sec. 6); the last column is the worst error / tol measured. */
static const turb__ts_tier TIERS[] = {
    {3e-3, 1.5, 0.35, 13.0, 1.8, 3, 40, 8, 0.46},    /* measured <= 1.4e-3 */
    {1e-3, 1.5, 0.35, 16.0, 1.4, 4, 45, 12, 0.53},   /* <= 5.3e-4 */
    {3e-4, 2.0, 0.25, 20.0, 1.25, 4, 45, 14, 0.62},  /* <= 1.9e-4 */
    {1e-4, 2.0, 0.25, 22.0, 1.1, 4, 50, 16, 0.85},   /* <= 8.5e-5 */
    {5e-5, 2.0, 0.25, 28.0, 0.9, 5, 55, 24, 0.66},   /* <= 3.3e-5 */
};
#define N_TIERS ((int)(sizeof TIERS / sizeof *TIERS))

static double w_hi(const turb__ts_design *d, double k) { return turb__lowpass(k, d->kc, d->tier.beta, d->tier.alpha); }
static double w_2(const turb__ts_design *d, double k) { return turb__lowpass(k, d->k2, 0.5, 0); }

/* Per-axis amplitude gain of the cubic B-spline, sinc^4(theta / 2). */
static double spline_gain(double theta)
{
    if (theta == 0) return 1;
    double x = theta / 2, s = sin(x) / x;
    return s * s * s * s;
}


/* The 2-3-5-7-smooth sides in [need, 1.25 need] (up to 16), smallest first. */
static int candidates(int need, int out[16])
{
    int k = 0;
    for (int n = turb__smooth_size(need); n <= need + need / 4 + 1 && k < 16; n = turb__smooth_size(n + 1)) out[k++] = n;
    return k;
}

/* The grid sides >= the needed ones that clFFT transforms fastest here: the
 * per-point cost differs up to 5x between neighbouring smooth sides (1120 vs
 * 1296 on PoCL), and a larger margin only moves the wrap further away. */
static double best_grid(turb_context *ctx, int ny, int nx, int *My, int *Mx)
{
    int cy[16], cx[16], ky = candidates(ny, cy), kx = candidates(nx, cx);
    double best = -1;
    for (int i = 0; i < ky; ++i)
        for (int j = 0; j < kx; ++j) {
            double t = turb__fft_time(ctx, cy[i], cx[j]);
            if (best < 0 || t < best) best = t, *My = cy[i], *Mx = cx[j];
        }
    return best;
}

/* fx: frozen flow's extra wrap margins (NULL: independent frames). */
static void design(turb_context *ctx, turb__ts_design *d, int H, int W, double tol, const turb__flow_extra *fx)
{
    int ex = fx ? fx->x : 0, ey = fx ? fx->y : 0, ecoarse = fx ? (fx->coarse_x > fx->coarse_y ? fx->coarse_x : fx->coarse_y) : 0;
    int U = H > W ? H : W;
    const turb__ts_tier *tier = &TIERS[N_TIERS - 1];
    for (int i = 0; i < N_TIERS; ++i)
        if (TIERS[i].tol <= tol) {
            tier = &TIERS[i];
            break;
        }
    memset(d, 0, sizeof *d);
    d->tier = *tier;
    d->tol = tol;
    /* kc minimising the predicted FFT time of both grids (the dominant cost). */
    double best = -1;
    for (int i = 0; i <= 30; ++i) {
        double kc = (10 + i) / 100.0;
        int s = (int)floor(tier->theta / kc + 1e-9);
        if (s < 2) continue;
        int m = (int)ceil(tier->mc / kc), Mhy = H + m, Mhx = W + m, N = 0, cn[16];
        /* rigid frozen flow: a window reaches the margin m beyond every view (flow_rigid.c) */
        int ry = fx && fx->rigid && ey > 0 ? m + 1 : 0, rx = fx && fx->rigid && ex > 0 ? m + 1 : 0;
        double c = best_grid(ctx, H + m + ey + ry, W + m + ex + rx, &Mhy, &Mhx), cl = -1;
        for (int k = 0, nk = candidates((int)ceil((tier->F * U + ecoarse) / s), cn); k < nk; ++k) /* square */
            if (cl < 0 || turb__fft_time(ctx, cn[k], cn[k]) < cl) cl = turb__fft_time(ctx, cn[k], cn[k]), N = cn[k];
        c += cl;
        if (best < 0 || c < best) {
            best = c, d->kc = kc, d->s = s, d->margin = m;
            d->Mhy = Mhy, d->Mhx = Mhx, d->N = N;
        }
    }
    /* the second split sees the coarse domain without flow's extra margin, so the
     * mid part's covariance decays as in independent frames */
    d->k2 = tier->k2c / ((double)d->N * d->s - U - ecoarse);
    d->M2 = (int)lround(tier->lo2 * U);
    /* The lattice must cover |k| <= k2: J >= ceil(k2 M2 / 2 pi) + 1. Since N s >= F U,
     * k2 M2 / 2 pi <= k2c lo2 / ((F - 1) 2 pi), so one J per tier covers every
     * scene: the extra waves lie beyond k2 and carry no power, and one lattice
     * side per tier means one compiled program per tier, not one per scene size. */
    d->J = (int)floor(tier->k2c * tier->lo2 / ((tier->F - 1) * TURB_TWO_PI)) + 2;
    if (d->J < (int)ceil(d->k2 * d->M2 / TURB_TWO_PI) + 1) d->J = (int)ceil(d->k2 * d->M2 / TURB_TWO_PI) + 1;
    d->ncy = (H - 1) / d->s + 4;
    d->ncx = (W - 1) / d->s + 4;
}

static double finer(const void *state)
{
    const turb__two_scale *ts = state;
    for (int i = 0; i + 1 < N_TIERS; ++i)
        if (TIERS[i].tol == ts->d.tier.tol) return TIERS[i + 1].tol;
    return 0;
}

static void footprint(const turb__method_env *env, int *My, int *Mx, size_t *device_bytes, size_t *plan_bytes)
{
    turb__ts_design d;
    turb__flow_extra fx;
    int flow = turb__flow_extra_of(env, &fx);
    design(env->ctx, &d, env->H, env->W, env->opts->tolerance, flow ? &fx : NULL);
    *My = d.Mhy, *Mx = d.Mhx;
    size_t cells = (size_t)d.Mhy * d.Mhx + (size_t)d.N * d.N;
    *device_bytes = cells * 2 * 2 * sizeof(float) + cells * 4 * sizeof(float);
    *plan_bytes = (size_t)d.Mhy * d.Mhx * 3 * 2 * sizeof(double);
    if (flow) { /* per layer: filters and three screens on the device, the spectra on the host */
        *device_bytes += (size_t)fx.n_layers * cells * 4 * 4 * sizeof(float) + cells * 4 * sizeof(float);
        *plan_bytes += (size_t)fx.n_layers * d.Mhy * d.Mhx * 3 * sizeof(double);
    }
}

/* ------------------------------------------------------------- build */

static double f_hi(const turb__ts_model *m, double k) { return turb__s_table_eval(&m->t, k) * (1 - w_hi(&m->d, k)); }
static double f_hi_of(const void *m, double k) { return f_hi(m, k); }
static double f_mid(const turb__ts_model *m, double k)
{
    return turb__s_table_eval(&m->t, k) * w_hi(&m->d, k) * (1 - w_2(&m->d, k));
}
static double f_low(const turb__ts_model *m, double k)
{
    return turb__s_table_eval(&m->t, k) * w_hi(&m->d, k) * w_2(&m->d, k);
}

/* High grid power at FFT cell (kx, ky), folded over the aliases q = k + 2 pi n:
 * the first ring directly, the rings beyond from the table `far` (alias_fold.c). */
static void fold(const turb__ts_model *m, const turb__alias_far *far, double kx, double ky, double P[3])
{
    int na = m->d.n_alias < 1 ? m->d.n_alias : 1;
    for (int ny = -na; ny <= na; ++ny)
        for (int nx = -na; nx <= na; ++nx) {
            double qx = kx + TURB_TWO_PI * nx, qy = ky + TURB_TWO_PI * ny, q2 = qx * qx + qy * qy;
            if (q2 == 0) continue;
            double g = f_hi(m, sqrt(q2)) / q2;
            P[0] += g * qx * qx, P[1] += g * qx * qy, P[2] += g * qy * qy;
        }
    turb__alias_far_add(far, kx, ky, P);
}

typedef struct {
    turb__ts_model *m;
    const turb__alias_far *far;
} fold_rows;

/* Cell (iy, ix) of the high part's power P = (Mx My)^-1 fold(S (1 - w)), Nyquist rows/columns
 * averaged over their two representatives (keeps the grid symmetric per axis). */
static void fold_cell(const fold_rows *r, int iy, int ix)
{
    turb__ts_model *m = r->m;
    int Mx = m->d.Mhx, My = m->d.Mhy;
    double ky = TURB_TWO_PI * turb__wrap(iy, My) / My;
    int ny_sign = (My % 2 == 0 && iy == My / 2) ? 2 : 1;
    double kx = TURB_TWO_PI * turb__wrap(ix, Mx) / Mx;
    int nx_sign = (Mx % 2 == 0 && ix == Mx / 2) ? 2 : 1;
    double *P = m->P_hi + 3 * ((size_t)iy * Mx + ix);
    /* written before the sums read it: a first read of calloc's fresh pages maps the shared zero page,
     * and the write after it a copy-on-write fault with a TLB shootdown to every thread (a tenth of a
     * 1024^2 frozen-flow plan on a 2-core VM) */
    P[0] = P[1] = P[2] = 0;
    for (int a = 0; a < ny_sign; ++a)
        for (int b = 0; b < nx_sign; ++b) fold(m, r->far, b ? -kx : kx, a ? -ky : ky, P);
    double norm = 1.0 / ((double)ny_sign * nx_sign * Mx * My);
    P[0] *= norm, P[1] *= norm, P[2] *= norm;
}

static void fold_row(void *arg, int iy)
{
    const fold_rows *r = arg;
    for (int ix = 0; ix < r->m->d.Mhx; ++ix) fold_cell(r, iy, ix);
}

/* Rows iy <= My / 2 of fold_row over columns ix <= Mx / 2, each cell also written to its mirrors
 * (My - iy, Mx - ix): S is isotropic and the grid's frequencies are symmetric (k(M - i) = -k(i)
 * exactly), so a cell's mirror in kx or in ky negates P_xy and keeps P_xx, P_yy. The values agree
 * with the full fold to rounding (the alias sums run in mirrored order, the far table is read at
 * mirrored positions). A quarter of the spectrum evaluations: the frozen-flow layers' folds, one
 * per layer, are most of a plan with wind. */
static void fold_row_mirrored(void *arg, int iy)
{
    const fold_rows *r = arg;
    const turb__ts_model *m = r->m;
    int Mx = m->d.Mhx, My = m->d.Mhy, iym = (My - iy) % My;
    for (int ix = 0; ix <= Mx / 2; ++ix) {
        fold_cell(r, iy, ix);
        int ixm = (Mx - ix) % Mx;
        const double *P = m->P_hi + 3 * ((size_t)iy * Mx + ix);
        double *Q[3] = {ixm != ix ? m->P_hi + 3 * ((size_t)iy * Mx + ixm) : NULL,
                        iym != iy ? m->P_hi + 3 * ((size_t)iym * Mx + ix) : NULL,
                        ixm != ix && iym != iy ? m->P_hi + 3 * ((size_t)iym * Mx + ixm) : NULL};
        for (int q = 0; q < 3; ++q)
            if (Q[q]) Q[q][0] = P[0], Q[q][1] = q == 2 ? P[1] : -P[1], Q[q][2] = P[2];
    }
}

/* Solve the n x n system A x = b (partial pivoting); 0 if singular. */
static int solve(int n, double *A, double *b)
{
    for (int c = 0; c < n; ++c) {
        int p = c;
        for (int r = c + 1; r < n; ++r)
            if (fabs(A[r * n + c]) > fabs(A[p * n + c])) p = r;
        if (A[p * n + c] == 0) return 0;
        for (int k = 0; k < n; ++k) {
            double t = A[c * n + k];
            A[c * n + k] = A[p * n + k], A[p * n + k] = t;
        }
        double t = b[c];
        b[c] = b[p], b[p] = t;
        for (int r = c + 1; r < n; ++r) {
            double f = A[r * n + c] / A[c * n + c];
            for (int k = c; k < n; ++k) A[r * n + k] -= f * A[c * n + k];
            b[r] -= f * b[c];
        }
    }
    for (int c = n - 1; c >= 0; --c) {
        for (int k = c + 1; k < n; ++k) b[c] -= A[c * n + k] * b[k];
        b[c] /= A[c * n + c];
    }
    return 1;
}

/* Moment corrections of the wave lattice (docs/two_scale.md, 2.4): a diagonal
 * term at the origin (a random constant vector) and radial terms c10, c01, c11
 * on its 8 neighbours, so that the lattice's zeroth and second moments equal
 * the continuous ones -- the v^0 and v^2 Taylor terms of its covariance error.
 * The centre samples alone miss the k -> 0 singularity of S. */
static turb_status moment_correction(turb__ts_model *m)
{
    const turb__ts_design *d = &m->d;
    int J = d->J, side = m->side;
    double h = TURB_TWO_PI / d->M2;
    /* breaks of the piecewise-smooth f_low on [0, k2] */
    /* f_low has kinks where w bends: at beta kc and, when the planner put the
     * second split above the first (k2 > kc, small images on some backends'
     * cost tables), at kc itself; each is a break, sorted. */
    double br[5] = {0, 0.5 * d->k2, d->k2, 0, 0};
    int nb = 3;
    if (d->tier.beta * d->kc < d->k2) br[nb++] = d->tier.beta * d->kc;
    if (d->kc < d->k2) br[nb++] = d->kc;
    for (int i = 1; i < nb; ++i)
        for (int j = i; j > 0 && br[j] < br[j - 1]; --j) {
            double t = br[j];
            br[j] = br[j - 1], br[j - 1] = t;
        }
    /* Continuous moments J_n = int_0^k2 S w w2 k^n dk, n = 1, 3. S k is finite
     * at 0 but varies on the scale 1/(f theta_D), which can be far below k2 (a
     * field much wider than the image): the first interval is split
     * geometrically down to 1e-8 / (f theta_D), then Gauss-Legendre on each piece. */
    enum { NG = 48 };
    double x[NG], wt[NG];
    turb__gauss_legendre(NG, x, wt);
    double J1 = 0, J3 = 0;
    double k_lo = fmin(1e-8 / m->t.fthd, 1e-3 * br[1]);
    double a = 0, b = k_lo;
    for (int seg = 1; seg < nb;) {
        for (int i = 0; i < NG; ++i) {
            double k = (x[i] + 1) / 2 * (b - a) + a, f = f_low(m, k) * k * wt[i] * (b - a) / 2;
            J1 += f, J3 += f * k * k;
        }
        a = b;
        if (a >= br[seg]) {
            if (++seg >= nb) break;
        }
        b = seg == 1 ? fmin(2 * a, br[1]) : br[seg];
    }
    /* equations: M0 (2,0), M0 (0,2), M2 (0,4), (2,2), (4,0) */
    static const int EQ[5][3] = {{0, 2, 0}, {0, 0, 2}, {1, 0, 4}, {1, 2, 2}, {1, 4, 0}};
    static const int ORB[3][2] = {{1, 0}, {0, 1}, {1, 1}};
    double A[25] = {0}, rhs[5];
    for (int e = 0; e < 5; ++e) {
        int p = EQ[e][1], q = EQ[e][2];
        double ang = (p + q == 2) ? TURB_PI : (p == 2 ? TURB_PI / 4 : 3 * TURB_PI / 4); /* int nx^p ny^q dphi */
        double cont = (p + q == 2 ? J1 : J3) * ang / (TURB_TWO_PI * TURB_TWO_PI), latt = 0;
        for (int a = 0; a < side; ++a)
            for (int b = 0; b < side; ++b) {
                double kx = m->wk[b], ky = m->wk[a], k2 = kx * kx + ky * ky;
                if (k2 == 0) continue;
                const double *P = m->wP + 3 * ((size_t)a * side + b);
                latt += (P[0] + P[2]) / k2 * pow(kx, p) * pow(ky, q);
            }
        rhs[e] = cont - latt;
        if (EQ[e][0] == 0) A[e * 5 + (p == 2 ? 0 : 1)] = 1;
        for (int o = 0; o < 3; ++o)
            for (int sa = -1; sa <= 1; sa += 2)
                for (int sb = -1; sb <= 1; sb += 2) {
                    if ((ORB[o][0] == 0 && sa < 0) || (ORB[o][1] == 0 && sb < 0)) continue; /* distinct points */
                    double kx = sa * ORB[o][0] * h, ky = sb * ORB[o][1] * h;
                    A[e * 5 + 2 + o] += pow(kx, p) * pow(ky, q) / (kx * kx + ky * ky);
                }
    }
    if (!solve(5, A, rhs)) return turb__fail(TURB_ERR_INTERNAL, "two-scale moment correction: singular system");
    memcpy(m->corr, rhs, sizeof m->corr);
    double *P0 = m->wP + 3 * ((size_t)J * side + J);
    P0[0] += rhs[0], P0[2] += rhs[1];
    for (int o = 0; o < 3; ++o)
        for (int sa = -1; sa <= 1; sa += 2)
            for (int sb = -1; sb <= 1; sb += 2) {
                if ((ORB[o][0] == 0 && sa < 0) || (ORB[o][1] == 0 && sb < 0)) continue;
                int jx = sa * ORB[o][0], jy = sb * ORB[o][1];
                double kx = jx * h, ky = jy * h, q2 = kx * kx + ky * ky;
                double *P = m->wP + 3 * ((size_t)(jy + J) * side + (jx + J));
                P[0] += rhs[2 + o] * kx * kx / q2, P[1] += rhs[2 + o] * kx * ky / q2, P[2] += rhs[2 + o] * ky * ky / q2;
            }
    return TURB_OK;
}

static void model_free(turb__ts_model *m)
{
    if (!m) return;
    turb__s_table_free(&m->t);
    free(m->P_hi);
    free(m->P_lo);
    free(m->wk);
    free(m->wP);
    free(m);
}

/* The S table of a correlation model over the wavenumbers the design samples. */
static turb_status s_table(const turb__method_env *env, const turb__ts_design *d, const turb__corr_model *model,
                           turb__s_table *t)
{
    double fthd = env->params->f_theta_d_px, h = TURB_TWO_PI / d->M2;
    return turb__s_table_build(t, model, fthd, 0.5 * h, 1.5 * fmax(400.0 / fthd, 4 * TURB_PI * 3));
}

/* The three parts' spectra of m->t on m->d's grids (m->P_hi, P_lo, wk, wP, side, corr). */
static turb_status spectra(turb_context *ctx, turb__ts_model *m)
{
    const turb__ts_design *d = &m->d;
    double h = TURB_TWO_PI / d->M2;
    turb_status st;

    /* high part: P = (Mx My)^-1 fold(S (1 - w)), Nyquist rows/columns averaged
     * over their two representatives (keeps the grid symmetric per axis) */
    int Mx = d->Mhx, My = d->Mhy;
    size_t cells = (size_t)Mx * My;
    m->P_hi = calloc(cells * 3, sizeof(double));
    if (!m->P_hi) goto nomem;
    /* kind 1: this grid's folded power, a function of the S table and these only */
    /* (kind 2: the mirrored fold, equal to kind 1 to rounding) */
    const double key[TURB_FOLD_KEY] = {m->mirror ? 2 : 1, Mx, My, d->kc, d->tier.beta, d->tier.alpha, d->n_alias};
    if (!turb__fold_cache_get(ctx, &m->t, key, m->P_hi, cells * 3 * sizeof(double))) {
        turb__alias_far far;
        if ((st = turb__alias_far_build_cached(ctx, &far, &m->t, d->n_alias)) != TURB_OK) return st;
        /* each row of cells on its own thread's turn (a cell's sum does not depend on it) */
        fold_rows job = {m, &far};
        if (m->mirror) turb__parallel_for(My / 2 + 1, fold_row_mirrored, &job);
        else
            turb__parallel_for(My, fold_row, &job);
        turb__alias_far_free(&far);
        turb__fold_cache_put(ctx, &m->t, key, m->P_hi, cells * 3 * sizeof(double));
    }

    /* mid part: centre samples of S w (1 - w2) on the coarse grid */
    int N = d->N, s = d->s;
    m->P_lo = calloc((size_t)N * N * 3, sizeof(double));
    if (!m->P_lo) goto nomem;
    double dk = TURB_TWO_PI / ((double)N * s), area = dk * dk / (TURB_TWO_PI * TURB_TWO_PI);
    for (int iy = 0; iy < N; ++iy)
        for (int ix = 0; ix < N; ++ix) {
            double kx = dk * turb__wrap(ix, N), ky = dk * turb__wrap(iy, N), k2 = kx * kx + ky * ky;
            if (k2 == 0) continue;
            double gain = spline_gain(kx * s) * spline_gain(ky * s);
            double g = f_mid(m, sqrt(k2)) / k2 * area / (gain * gain);
            double *P = m->P_lo + 3 * ((size_t)iy * N + ix);
            P[0] = g * kx * kx, P[1] = g * kx * ky, P[2] = g * ky * ky;
        }

    /* low part: centre samples of S w w2 on the wave lattice, moment-corrected */
    int J = d->J, side = 2 * J + 1;
    m->side = side;
    m->wk = malloc(sizeof(double) * side);
    m->wP = calloc((size_t)side * side * 3, sizeof(double));
    if (!m->wk || !m->wP) goto nomem;
    for (int i = 0; i < side; ++i) m->wk[i] = (i - J) * h;
    for (int a = 0; a < side; ++a)
        for (int b = 0; b < side; ++b) {
            double kx = m->wk[b], ky = m->wk[a], k2 = kx * kx + ky * ky;
            if (k2 == 0) continue;
            double g = f_low(m, sqrt(k2)) / k2 * h * h / (TURB_TWO_PI * TURB_TWO_PI);
            double *P = m->wP + 3 * ((size_t)a * side + b);
            P[0] = g * kx * kx, P[1] = g * kx * ky, P[2] = g * ky * ky;
        }
    if ((st = moment_correction(m)) != TURB_OK) return st;
    for (int a = 0; a < side; ++a)
        for (int b = 0; b < side; ++b) {
            double gain = spline_gain(m->wk[b] * s) * spline_gain(m->wk[a] * s);
            double *P = m->wP + 3 * ((size_t)a * side + b);
            for (int c = 0; c < 3; ++c) P[c] /= gain * gain;
        }
    return TURB_OK;
nomem:
    return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (two-scale spectra)");
}

/* Frozen flow drops the power of an even grid's Nyquist row and column: a cell there
 * is its own mirror along that axis, where no phase ramp of a sub-pixel shift keeps
 * the frame's spectrum Hermitian (docs/frozen_flow.md). The measured error includes
 * what this removes (odd grids would keep it, at 3-5x the FFT cost per point). */
static void nyquist_zero(double *P, int My, int Mx)
{
    if (My % 2 == 0)
        for (int ix = 0; ix < Mx; ++ix) memset(P + 3 * ((size_t)(My / 2) * Mx + ix), 0, 3 * sizeof(double));
    if (Mx % 2 == 0)
        for (int iy = 0; iy < My; ++iy) memset(P + 3 * ((size_t)iy * Mx + Mx / 2), 0, 3 * sizeof(double));
}

/* Per frozen-flow layer j: its own S table on the same design, and its spectra. */
static turb_status layer_spectra(const turb__method_env *env, const turb__ts_design *d, const turb__corr_model *model,
                                 turb__ts_model **out)
{
    turb__ts_model *mj = calloc(1, sizeof *mj);
    if (!mj) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (layer spectra)");
    mj->d = *d;
    mj->mirror = 1; /* a layer's frames move, their bits are not the independent frames' */
    turb_status st = s_table(env, d, model, &mj->t);
    if (st == TURB_OK) st = spectra(env->ctx, mj);
    if (st != TURB_OK) {
        model_free(mj);
        return st;
    }
    *out = mj;
    return TURB_OK;
}

static turb_status build_model_with(const turb__method_env *env, const turb__corr_model *model, double design_tol,
                                    turb__flow *flow, turb__ts_model **out, turb__prefetch **pf)
{
    *out = NULL;
    /* frozen flow: the layers' models stay until the alias pairs are chosen over all layers (flow_alias.c) */
    turb__ts_model *mjs[TURB_FLOW_MAX_LAYERS] = {NULL};
    turb__ts_model *m = calloc(1, sizeof *m);
    if (!m) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (two-scale model)");
    turb__ts_design *d = &m->d;
    turb__flow_extra fx;
    if (flow) turb__flow_margins(flow, env->H, env->W, &fx);
    design(env->ctx, d, env->H, env->W, design_tol, flow ? &fx : NULL);
    /* the tier's wave program (two_scale_device.c) compiles while the spectra are made */
    char side_opt[64];
    snprintf(side_opt, sizeof side_opt, "-DTURB_WAVE_SIDE=%d", 2 * d->J + 1);
    *pf = turb__prefetch_start(env->ctx, "noise.cl+synth.cl", side_opt);
    turb_status st = s_table(env, d, model, &m->t);
    if (st != TURB_OK) goto fail;
    d->n_alias = turb__alias_rings(&m->t, env->params->f_theta_d_px, d->tol);
    if (!flow) {
        if ((st = spectra(env->ctx, m)) != TURB_OK) goto fail;
        *out = m;
        return TURB_OK;
    }
    /* Frozen flow: each layer's spectra on the same grids (the aliases folded as for
     * the whole path); the plan's spectra are their sum, so the measured error is
     * the error of what the layers realise. */
    size_t cells = (size_t)d->Mhx * d->Mhy, nc = (size_t)d->N * d->N;
    for (int j = 0; j < flow->n; ++j) {
        turb__ts_model *mj = NULL;
        if ((st = layer_spectra(env, d, flow->layers.m[j], &mj)) != TURB_OK) goto fail;
        mjs[j] = mj;
        /* a layer's model has unit variance; its part of the path's is its share */
        double share = flow->layers.L[j].share;
        for (size_t c = 0; c < cells * 3; ++c) mj->P_hi[c] *= share;
        for (size_t c = 0; c < nc * 3; ++c) mj->P_lo[c] *= share;
        for (size_t c = 0; c < (size_t)mj->side * mj->side * 3; ++c) mj->wP[c] *= share;
        for (int c = 0; c < 5; ++c) mj->corr[c] *= share;
        nyquist_zero(mj->P_hi, d->Mhy, d->Mhx);
        nyquist_zero(mj->P_lo, d->N, d->N);
        if (j == 0) {
            m->side = mj->side;
            m->P_hi = calloc(cells * 3, sizeof(double)), m->P_lo = calloc(nc * 3, sizeof(double));
            m->wk = malloc(sizeof(double) * m->side), m->wP = calloc((size_t)m->side * m->side * 3, sizeof(double));
            if (!m->P_hi || !m->P_lo || !m->wk || !m->wP) {
                st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (two-scale spectra)");
                goto fail;
            }
            memcpy(m->wk, mj->wk, sizeof(double) * m->side);
        }
        /* the first layer's sum written, not read from calloc's zeros (fold_row) */
        for (size_t c = 0; c < cells * 3; ++c) m->P_hi[c] = (j ? m->P_hi[c] : 0.0) + mj->P_hi[c];
        for (size_t c = 0; c < nc * 3; ++c) m->P_lo[c] = (j ? m->P_lo[c] : 0.0) + mj->P_lo[c];
        for (size_t c = 0; c < (size_t)m->side * m->side * 3; ++c) m->wP[c] = (j ? m->wP[c] : 0.0) + mj->wP[c];
        for (int c = 0; c < 5; ++c) m->corr[c] += mj->corr[c];
        turb__flow_take_spectra(flow, j, &mj->P_hi, &mj->P_lo, &mj->wP);
        /* boiling 0: the fold's groups of equal temporal phase (flow_alias.c) */
        if ((st = turb__flow_alias_prepare(flow, j, d->Mhx, d->Mhy, d->n_alias, f_hi_of, mj)) != TURB_OK) goto fail;
    }
    {
        const turb__s_table *tabs[TURB_FLOW_MAX_LAYERS];
        const void *ctxs[TURB_FLOW_MAX_LAYERS];
        for (int j = 0; j < flow->n; ++j) tabs[j] = &mjs[j]->t, ctxs[j] = mjs[j];
        st = turb__flow_alias_split(flow, d->n_alias, tabs, f_hi_of, ctxs, d->tol);
    }
    for (int j = 0; j < flow->n; ++j) model_free(mjs[j]);
    if (st != TURB_OK) {
        model_free(m);
        return st;
    }
    *out = m;
    return TURB_OK;
fail:
    for (int j = 0; j < TURB_FLOW_MAX_LAYERS; ++j) model_free(mjs[j]);
    model_free(m);
    return st;
}

static void release(void *state);

static turb_status create(const turb__method_env *env, const turb__corr_model *model, const turb_correlation_table *tab,
                          double design_tol, void **state)
{
    turb__two_scale *ts = calloc(1, sizeof *ts);
    if (!ts) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (two-scale state)");
    ts->env = *env;
    turb_status st = turb__flow_create(env, &ts->flow);
    /* the wave program's build runs on until upload needs it (over the exact error) */
    if (st == TURB_OK) st = build_model_with(env, model, design_tol, ts->flow, &ts->m, &ts->wave_prefetch);
    if (st != TURB_OK) {
        turb__prefetch_join(ts->wave_prefetch);
        turb__flow_alias_free(ts->flow), turb__flow_free(ts->flow);
        free(ts);
        return st;
    }
    if (ts->flow) {
        turb__flow_set_epochs(ts->flow, &ts->m->d, env->H, env->W);
        size_t used = strlen(ts->flow->report);
        turb__flow_alias_report(ts->flow, ts->flow->report + used, sizeof ts->flow->report - used);
        if ((st = turb__flow_fine_theory(ts->flow, &ts->m->d)) != TURB_OK) {
            release(ts);
            return st;
        }
    }
    ts->d = ts->m->d;
    ts->side = ts->m->side;
    const turb__ts_design *d = &ts->d;
    const turb__ts_model *m = ts->m;
    double ref = 4.0 * env->H * env->W;
    snprintf(ts->report, sizeof ts->report,
             "method exact (two-scale, docs/two_scale.md): tolerance %.3g -> tier %.0e "
             "(calibrated worst <= %.2g of the tier on fig10/11/12); "
             "high grid %dx%d (margin %d px, low-pass cut kc = %.2f rad/px, erf %.1f step from %.2f kc, %d alias ring%s); "
             "coarse grid %dx%d every %d px (%d x %d crop nodes, cubic B-spline); "
             "second split k2 = %.3g rad/px; wave lattice %dx%d, period %d px, moment corrections "
             "o = (%.3g, %.3g), c10 = %.3g, c01 = %.3g, c11 = %.3g; "
             "FFT points %.3f of one (2H x 2W) grid (%s)",
             env->opts->tolerance, d->tier.tol, d->tier.worst, d->Mhy, d->Mhx, d->margin, d->kc, d->tier.alpha,
             d->tier.beta, d->n_alias, d->n_alias == 1 ? "" : "s", d->N, d->N, d->s, d->ncy, d->ncx, d->k2, m->side,
             m->side, d->M2, m->corr[0], m->corr[1], m->corr[2], m->corr[3], m->corr[4],
             ((double)d->Mhy * d->Mhx + (double)d->N * d->N) / ref, turb__fft_backend_of(env->ctx)->name);
    *state = ts;
    return TURB_OK;
}

static void describe(const void *state, turb_plan_info *info)
{
    const turb__two_scale *ts = state;
    const turb__ts_design *d = &ts->d;
    info->grid_height = d->Mhy, info->grid_width = d->Mhx;
    info->n_waves = ts->side * ts->side;
    info->alias_terms = (2 * d->n_alias + 1) * (2 * d->n_alias + 1) - 1;
    info->alias_rings = d->n_alias;
    info->coarse_spacing = d->s;
    info->coarse_grid = d->N;
    info->tier = d->tier.tol;
    info->kc = d->kc;
    info->k2 = d->k2;
    info->margin = d->margin;
    info->wave_lattice_side = ts->side;
    info->wave_lattice_period = d->M2;
    info->coarse_nodes_y = d->ncy, info->coarse_nodes_x = d->ncx;
    info->n_layers = ts->flow ? ts->flow->n : 0;
}

static void report(const void *state, char *buf, size_t size)
{
    const turb__two_scale *ts = state;
    snprintf(buf, size, "%s%s", ts->report, ts->flow ? ts->flow->report : "");
}

static void release(void *state)
{
    turb__two_scale *ts = state;
    if (!ts) return;
    turb__prefetch_join(ts->wave_prefetch);
    turb__ts_release_device(ts);
    if (ts->flow) turb__flow_release_device(ts->flow);
    turb__flow_alias_free(ts->flow), turb__flow_free(ts->flow);
    model_free(ts->m);
    free(ts);
}

static turb_status upload(void *state)
{
    turb__two_scale *ts = state;
    turb__prefetch_join(ts->wave_prefetch);
    ts->wave_prefetch = NULL;
    turb_status st = turb__ts_upload(ts);
    if (st == TURB_OK && ts->flow) st = turb__flow_upload(ts);
    if (st == TURB_OK) {
        /* the frames need only the device copies */
        model_free(ts->m);
        ts->m = NULL;
    }
    return st;
}

static void extra_bytes(const void *state, size_t *device_bytes, size_t *plan_bytes)
{
    const turb__two_scale *ts = state;
    turb__flow_alias_bytes(ts->flow, device_bytes, plan_bytes);
}

const turb__method_ops turb__method_two_scale = {
    .name = "exact",
    .footprint = footprint,
    .create = create,
    .measure = turb__ts_measure,
    .describe = describe,
    .report = report,
    .finer = finer,
    .upload = upload,
    .synthesise_pair = turb__ts_synthesise_pair,
    .enqueue_field = turb__ts_enqueue_field,
    .release = release,
    .flow_layers = turb__flow_layers_get,
    .space_time = turb__flow_space_time,
    .synthesise_times = turb__ts_synthesise_times,
    .extra_bytes = extra_bytes,
};
