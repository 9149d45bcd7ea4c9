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
#include "plan_internal.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define TWO_PI 6.283185307179586476925
#define PI 3.141592653589793238463

/* ------------------------------------------------------------- design */

/* Tolerance tiers (docs/two_scale.md, Sec. 6), calibrated exactly on fig10/11/12
 * at 256^2 and 1024^2. alpha: erf step of w (flat below beta kc); mc = kc m,
 * the high grid's wrap margin; theta = kc s; F: coarse domain F U; k2c: second
 * split k2 = k2c / (N s - U); lo2: wave lattice period lo2 U. */
typedef struct {
    double tol, alpha, beta, mc, theta, F, k2c, lo2;
    double worst; /* worst measured error / tol over the calibration runs */
} ts_tier;
static const ts_tier TIERS[] = {
    {3e-3, 1.5, 0.35, 13.0, 1.8, 3, 40, 8, 0.46},    /* measured <= 1.4e-3 */
    {1e-3, 1.5, 0.35, 16.0, 1.4, 4, 45, 12, 0.53},   /* <= 5.3e-4 */
    {3e-4, 2.0, 0.25, 20.0, 1.25, 4, 45, 14, 0.62},  /* <= 1.9e-4 */
    {1e-4, 2.0, 0.25, 22.0, 1.1, 4, 50, 16, 0.85},   /* <= 8.5e-5 */
    {5e-5, 2.0, 0.25, 28.0, 0.9, 5, 55, 24, 0.66},   /* <= 3.3e-5 */
};
#define N_TIERS ((int)(sizeof TIERS / sizeof *TIERS))

typedef struct {
    ts_tier tier;
    double tol, kc, k2;
    int s, margin, Mhy, Mhx, N, M2, J, n_alias, ncy, ncx;
} ts_design;

struct turb__ts_model {
    ts_design d;
    turb__s_table t;
    double *P_hi; /* Mhy x Mhx x 3, FFT order, unit variance */
    double *P_lo; /* N x N x 3, prefilter gain divided out */
    double *wk;   /* side lattice frequencies (kx = ky lattice) */
    double *wP;   /* side x side x 3 (row: ky index, column: kx index) */
    int side;
    double corr[5]; /* o_x, o_y, c10, c01, c11 */
};

/* Smooth step 0 -> 1 on t in [0, 1]: alpha > 0 the rescaled erf step, 0 the
 * raised cosine. */
static double step(double t, double alpha)
{
    if (t <= 0) return 0;
    if (t >= 1) return 1;
    if (alpha > 0) return 0.5 + 0.5 * erf(alpha * (2 * t - 1)) / erf(alpha);
    return 0.5 - 0.5 * cos(PI * t);
}

/* w(k): 1 below beta kc, 0 above kc. */
static double lowpass(double k, double kc, double beta, double alpha)
{
    return 1.0 - step((k - beta * kc) / ((1 - beta) * kc), alpha);
}

static double w_hi(const ts_design *d, double k) { return lowpass(k, d->kc, d->tier.beta, d->tier.alpha); }
static double w_2(const ts_design *d, double k) { return lowpass(k, d->k2, 0.5, 0); }

/* Per-axis amplitude gain of the cubic B-spline, sinc^4(theta / 2). */
static double spline_gain(double theta)
{
    if (theta == 0) return 1;
    double x = theta / 2, s = sin(x) / x;
    return s * s * s * s;
}

/* Cubic B-spline weights of nodes floor(t) - 1 .. floor(t) + 2 at coordinate t. */
static int spline_weights(double t, double w[4])
{
    double i = floor(t), f = t - i;
    w[0] = (1 - f) * (1 - f) * (1 - f) / 6;
    w[1] = (4 - 6 * f * f + 3 * f * f * f) / 6;
    w[2] = (1 + 3 * f + 3 * f * f - 3 * f * f * f) / 6;
    w[3] = f * f * f / 6;
    return (int)i - 1;
}

/* Alias rings folded on the pixel grid: the first n whose outside |k| >
 * (2n + 1) pi carries less than tol / 100 of the variance. */
static int alias_rings(const turb__s_table *t, double fthd, double tol)
{
    for (int n = 0; n < 64; ++n) {
        double K = PI * (2 * n + 1), kend = fmax(400.0 / fthd, 4 * K), tail = 0;
        const int np = 4000;
        double r = log(kend / K) / (np - 1), k0 = K, f0 = turb__s_table_eval(t, K) * K;
        for (int i = 1; i < np; ++i) {
            double k1 = K * exp(r * i), f1 = turb__s_table_eval(t, k1) * k1;
            tail += 0.5 * (f0 + f1) * (k1 - k0);
            k0 = k1, f0 = f1;
        }
        if (tail / (4 * PI) < tol * 1e-2) return n;
    }
    return 64;
}

/* Predicted time of one complex ny x nx transform (rows and columns), in units
 * of the measured per-point cost table (fft_cost.c). */
static double fft_time(int ny, int nx)
{
    return (double)ny * nx * 0.5 * (turb__fft_cost(ny) + turb__fft_cost(nx));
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
static double best_grid(int ny, int nx, int *My, int *Mx)
{
    int cy[16], cx[16], ky = candidates(ny, cy), kx = candidates(nx, cx);
    double best = -1;
    for (int i = 0; i < ky; ++i)
        for (int j = 0; j < kx; ++j) {
            double t = fft_time(cy[i], cx[j]);
            if (best < 0 || t < best) best = t, *My = cy[i], *Mx = cx[j];
        }
    return best;
}

static void design(ts_design *d, int H, int W, double tol)
{
    int U = H > W ? H : W;
    const ts_tier *tier = &TIERS[N_TIERS - 1];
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
        double c = best_grid(H + m, W + m, &Mhy, &Mhx), cl = -1;
        for (int k = 0, nk = candidates((int)ceil(tier->F * U / s), cn); k < nk; ++k) /* square coarse grid */
            if (cl < 0 || fft_time(cn[k], cn[k]) < cl) cl = fft_time(cn[k], cn[k]), N = cn[k];
        c += cl;
        if (best < 0 || c < best) {
            best = c, d->kc = kc, d->s = s, d->margin = m;
            d->Mhy = Mhy, d->Mhx = Mhx, d->N = N;
        }
    }
    d->k2 = tier->k2c / ((double)d->N * d->s - U);
    d->M2 = (int)lround(tier->lo2 * U);
    /* The lattice must cover |k| <= k2: J >= ceil(k2 M2 / 2 pi) + 1. Since N s >= F U,
     * k2 M2 / 2 pi <= k2c lo2 / ((F - 1) 2 pi), so one J per tier covers every
     * scene: the extra waves lie beyond k2 and carry no power, and one lattice
     * side per tier means one compiled program per tier, not one per scene size. */
    d->J = (int)floor(tier->k2c * tier->lo2 / ((tier->F - 1) * TWO_PI)) + 2;
    if (d->J < (int)ceil(d->k2 * d->M2 / TWO_PI) + 1) d->J = (int)ceil(d->k2 * d->M2 / TWO_PI) + 1;
    d->ncy = (H - 1) / d->s + 4;
    d->ncx = (W - 1) / d->s + 4;
}

double turb__ts_finer_tier(double tier)
{
    for (int i = 0; i + 1 < N_TIERS; ++i)
        if (TIERS[i].tol == tier) return TIERS[i + 1].tol;
    return 0;
}

void turb__ts_sizes(int height, int width, double tolerance, int *Mhy, int *Mhx, int *N)
{
    ts_design d;
    design(&d, height, width, tolerance);
    *Mhy = d.Mhy, *Mhx = d.Mhx, *N = d.N;
}

/* ------------------------------------------------------------- build */

/* Gauss-Legendre nodes and weights on [-1, 1] (Newton on P_n). */
static void gauss_legendre(int n, double *x, double *w)
{
    for (int i = 0; i < (n + 1) / 2; ++i) {
        double z = cos(PI * (i + 0.75) / (n + 0.5)), dp = 1;
        for (int it = 0; it < 100; ++it) {
            double p0 = 1, p1 = z;
            for (int k = 2; k <= n; ++k) {
                double p2 = ((2 * k - 1) * z * p1 - (k - 1) * p0) / k;
                p0 = p1, p1 = p2;
            }
            dp = n * (z * p1 - p0) / (z * z - 1);
            double dz = p1 / dp;
            z -= dz;
            if (fabs(dz) < 1e-16) break;
        }
        x[i] = -z, x[n - 1 - i] = z;
        w[i] = w[n - 1 - i] = 2 / ((1 - z * z) * dp * dp);
    }
}

static double f_hi(const turb__ts_model *m, double k) { return turb__s_table_eval(&m->t, k) * (1 - w_hi(&m->d, k)); }
static double f_mid(const turb__ts_model *m, double k)
{
    return turb__s_table_eval(&m->t, k) * w_hi(&m->d, k) * (1 - w_2(&m->d, k));
}
static double f_low(const turb__ts_model *m, double k)
{
    return turb__s_table_eval(&m->t, k) * w_hi(&m->d, k) * w_2(&m->d, k);
}

/* High grid power at FFT cell (kx, ky), folded over the aliases q = k + 2 pi n. */
static void fold(const turb__ts_model *m, double kx, double ky, double P[3])
{
    int na = m->d.n_alias;
    for (int ny = -na; ny <= na; ++ny)
        for (int nx = -na; nx <= na; ++nx) {
            double qx = kx + TWO_PI * nx, qy = ky + TWO_PI * ny, q2 = qx * qx + qy * qy;
            if (q2 == 0) continue;
            double g = f_hi(m, sqrt(q2)) / q2;
            P[0] += g * qx * qx, P[1] += g * qx * qy, P[2] += g * qy * qy;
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
    const ts_design *d = &m->d;
    int J = d->J, side = m->side;
    double h = TWO_PI / d->M2;
    /* breaks of the piecewise-smooth f_low on [0, k2] */
    double br[4] = {0, 0.5 * d->k2, d->k2, 0};
    int nb = 3;
    if (d->tier.beta * d->kc < d->k2) {
        br[3] = d->k2, br[2] = d->tier.beta * d->kc, nb = 4;
        if (br[2] < br[1]) br[2] = br[1], br[1] = d->tier.beta * d->kc;
    }
    /* Continuous moments J_n = int_0^k2 S w w2 k^n dk, n = 1, 3. S k is finite
     * at 0 but varies on the scale 1/(f theta_D), which can be far below k2 (a
     * field much wider than the image): the first interval is split
     * geometrically down to 1e-8 / (f theta_D), then Gauss-Legendre on each piece. */
    enum { NG = 48 };
    double x[NG], wt[NG];
    gauss_legendre(NG, x, wt);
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
        double ang = (p + q == 2) ? PI : (p == 2 ? PI / 4 : 3 * PI / 4); /* int nx^p ny^q dphi */
        double cont = (p + q == 2 ? J1 : J3) * ang / (TWO_PI * TWO_PI), latt = 0;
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

void turb__ts_model_free(turb__ts_model *m)
{
    if (!m) return;
    free(m->t.ls);
    free(m->P_hi);
    free(m->P_lo);
    free(m->wk);
    free(m->wP);
    free(m);
}

turb_status turb__ts_build(turb_plan *pl, const turb__corr_model *model, double design_tol, turb__ts_model **out)
{
    *out = NULL;
    turb__ts_model *m = calloc(1, sizeof *m);
    if (!m) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (two-scale model)");
    ts_design *d = &m->d;
    int H = pl->H, W = pl->W;
    design(d, H, W, design_tol);
    double fthd = pl->params.f_theta_d_px;
    double h = TWO_PI / d->M2;
    turb_status st = turb__s_table_build(&m->t, model, fthd, 0.5 * h, 1.5 * fmax(400.0 / fthd, 4 * PI * 3));
    if (st != TURB_OK) goto fail;
    d->n_alias = alias_rings(&m->t, fthd, d->tol);

    /* high part: P = (Mx My)^-1 fold(S (1 - w)), Nyquist rows/columns averaged
     * over their two representatives (keeps the grid symmetric per axis) */
    int Mx = d->Mhx, My = d->Mhy;
    size_t cells = (size_t)Mx * My;
    m->P_hi = calloc(cells * 3, sizeof(double));
    if (!m->P_hi) goto nomem;
    for (int iy = 0; iy < My; ++iy) {
        double ky = TWO_PI * turb__wrap(iy, My) / My;
        int ny_sign = (My % 2 == 0 && iy == My / 2) ? 2 : 1;
        for (int ix = 0; ix < Mx; ++ix) {
            double kx = TWO_PI * turb__wrap(ix, Mx) / Mx;
            int nx_sign = (Mx % 2 == 0 && ix == Mx / 2) ? 2 : 1;
            double *P = m->P_hi + 3 * ((size_t)iy * Mx + ix);
            for (int a = 0; a < ny_sign; ++a)
                for (int b = 0; b < nx_sign; ++b) fold(m, b ? -kx : kx, a ? -ky : ky, P);
            double norm = 1.0 / ((double)ny_sign * nx_sign * Mx * My);
            P[0] *= norm, P[1] *= norm, P[2] *= norm;
        }
    }

    /* mid part: centre samples of S w (1 - w2) on the coarse grid */
    int N = d->N, s = d->s;
    m->P_lo = calloc((size_t)N * N * 3, sizeof(double));
    if (!m->P_lo) goto nomem;
    double dk = TWO_PI / ((double)N * s), area = dk * dk / (TWO_PI * TWO_PI);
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
            double g = f_low(m, sqrt(k2)) / k2 * h * h / (TWO_PI * TWO_PI);
            double *P = m->wP + 3 * ((size_t)a * side + b);
            P[0] = g * kx * kx, P[1] = g * kx * ky, P[2] = g * ky * ky;
        }
    if ((st = moment_correction(m)) != TURB_OK) goto fail;
    for (int a = 0; a < side; ++a)
        for (int b = 0; b < side; ++b) {
            double gain = spline_gain(m->wk[b] * s) * spline_gain(m->wk[a] * s);
            double *P = m->wP + 3 * ((size_t)a * side + b);
            for (int c = 0; c < 3; ++c) P[c] /= gain * gain;
        }
    *out = m;
    return TURB_OK;
nomem:
    st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (two-scale spectra)");
fail:
    turb__ts_model_free(m);
    return st;
}

void turb__ts_describe(turb_plan *pl, const turb__ts_model *m)
{
    const ts_design *d = &m->d;
    double ref = 4.0 * pl->H * pl->W;
    snprintf(pl->ts.report, sizeof pl->ts.report,
             "method exact (two-scale, docs/two_scale.md): tolerance %.3g -> tier %.0e "
             "(calibrated worst <= %.2g of the tier on fig10/11/12); "
             "high grid %dx%d (margin %d px, low-pass cut kc = %.2f rad/px, erf %.1f step from %.2f kc, %d alias ring%s); "
             "coarse grid %dx%d every %d px (%d x %d crop nodes, cubic B-spline); "
             "second split k2 = %.3g rad/px; wave lattice %dx%d, period %d px, moment corrections "
             "o = (%.3g, %.3g), c10 = %.3g, c01 = %.3g, c11 = %.3g; "
             "FFT points %.3f of one (2H x 2W) grid",
             pl->opts.tolerance, d->tier.tol,
             d->tier.worst,
             d->Mhy, d->Mhx, d->margin, d->kc, d->tier.alpha, d->tier.beta, d->n_alias, d->n_alias == 1 ? "" : "s",
             d->N, d->N, d->s, d->ncy, d->ncx, d->k2, m->side, m->side, d->M2, m->corr[0], m->corr[1], m->corr[2],
             m->corr[3], m->corr[4], ((double)d->Mhy * d->Mhx + (double)d->N * d->N) / ref);
    pl->Mx = d->Mhx, pl->My = d->Mhy;
    pl->info.n_waves = m->side * m->side;
    pl->info.alias_terms = (2 * d->n_alias + 1) * (2 * d->n_alias + 1) - 1;
    pl->info.coarse_spacing = d->s;
    pl->info.coarse_grid = d->N;
    pl->info.tier = d->tier.tol;
}

/* ------------------------------------------- exact realised covariance */

typedef struct {
    int H, W, s, Ly, Lx;
    const double *Chi;   /* [c][vy][vx] */
    const double *Gam;   /* [(my + Ly) * (2Lx+1) + mx + Lx][c] */
    const double *bp, *bq, *u2, *uxy2; /* [vy][vx] */
    double *T;           /* x pass per phase ax: [ax][my][c][vx] */
    double *Tmean;       /* mean over ax: [my][c][vx] */
    double *mean;        /* realised covariance averaged over positions: [c][vy][vx] */
    pthread_mutex_t lock;
    int next, phase, fail;
    /* results */
    double max_err, var_err, cross_max;
    int worst_vx, worst_vy, worst_ax, worst_ay, var_ax, var_ay;
} ts_meas;

/* Per axis: 7-tap kernel over coarse lags m0 + t for a first point at phase a
 * and the second at a + v (docs/two_scale.md, 4). */
static int lag_kernel(int a, int v, int s, double K[7])
{
    double w1[4], w2[4];
    int i1 = spline_weights((double)a / s, w1), i2 = spline_weights((double)(a + v) / s, w2);
    for (int t = 0; t < 7; ++t) K[t] = 0;
    for (int al = 0; al < 4; ++al)
        for (int be = 0; be < 4; ++be) K[be - al + 3] += w1[al] * w2[be];
    return i2 - i1 - 3;
}

/* The hot loop (s^2 H W lags): C = C_hi + sum_t K_t T_t along one lag row, then
 * the errors of its parallel / perpendicular projections against b. Compiled
 * for AVX2+FMA too where the compiler can dispatch at run time. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && !defined(__SANITIZE_ADDRESS__)
#define TS_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define TS_CLONES
#endif
TS_CLONES static void lag_row(int n, int W, const double *restrict chi, size_t hw, const double *restrict T,
                              const double K[7], const double *restrict bp, const double *restrict bq,
                              const double *restrict u2, const double *restrict uxy2, double *restrict err,
                              double out_max[2])
{
    const size_t r = (size_t)3 * W;
    const double k0 = K[0], k1 = K[1], k2 = K[2], k3 = K[3], k4 = K[4], k5 = K[5], k6 = K[6];
    const double *x = T, *y = T + W, *z = T + 2 * W;
    double emax = 0, cmax = 0;
#pragma omp simd reduction(max : emax, cmax)
    for (int v = 0; v < n; ++v) {
        double cxx = chi[v] + k0 * x[v] + k1 * x[r + v] + k2 * x[2 * r + v] + k3 * x[3 * r + v] + k4 * x[4 * r + v] +
                     k5 * x[5 * r + v] + k6 * x[6 * r + v];
        double cxy = chi[hw + v] + k0 * y[v] + k1 * y[r + v] + k2 * y[2 * r + v] + k3 * y[3 * r + v] +
                     k4 * y[4 * r + v] + k5 * y[5 * r + v] + k6 * y[6 * r + v];
        double cyy = chi[2 * hw + v] + k0 * z[v] + k1 * z[r + v] + k2 * z[2 * r + v] + k3 * z[3 * r + v] +
                     k4 * z[4 * r + v] + k5 * z[5 * r + v] + k6 * z[6 * r + v];
        double a = u2[v], b = 1 - a, q = uxy2[v];
        double dp = a * cxx + q * cxy + b * cyy - bp[v], dq = b * cxx - q * cxy + a * cyy - bq[v];
        dp = dp < 0 ? -dp : dp;
        dq = dq < 0 ? -dq : dq;
        double e = dp > dq ? dp : dq;
        err[v] = e;
        emax = e > emax ? e : emax;
        double c = 0.5 * q * (cyy - cxx) + (a - b) * cxy; /* rotated off-diagonal: 0 in the target */
        c = c < 0 ? -c : c;
        cmax = c > cmax ? c : cmax;
    }
    out_max[0] = emax, out_max[1] = cmax;
}

/* Phase 0: the x pass of every phase ax (work item = ax). Phase 1: lag rows vy
 * (work item = vy) over all positions (ay, ax); the rows of T a vy needs stay
 * in cache across the s^2 positions. */
static void *meas_worker(void *arg)
{
    ts_meas *M = arg;
    int H = M->H, W = M->W, s = M->s, Ly = M->Ly, Lx = M->Lx, nmy = 2 * Ly + 1, nmx = 2 * Lx + 1;
    size_t HW = (size_t)H * W, tsz = (size_t)nmy * 3 * W;
    double *Kx = malloc(sizeof(double) * 7 * W), *err = malloc(sizeof(double) * W);
    int *m0x = malloc(sizeof(int) * W);
    double max_err = 0, var_err = 0, cross_max = 0;
    int wvx = 0, wvy = 0, wax = 0, way = 0, vax = 0, vay = 0;
    int ok = Kx && err && m0x, phase = M->phase;
    {
        for (;;) {
            pthread_mutex_lock(&M->lock);
            if (!ok) M->fail = 1;
            int item = -1;
            if (!M->fail && M->phase == phase && M->next < (phase ? H : s)) item = M->next++;
            pthread_mutex_unlock(&M->lock);
            if (item < 0) break;
            if (phase == 0) {
                int ax = item;
                double *T = M->T + (size_t)ax * tsz;
                for (int vx = 0; vx < W; ++vx) m0x[vx] = lag_kernel(ax, vx, s, Kx + 7 * vx);
                for (int my = 0; my < nmy; ++my)
                    for (int vx = 0; vx < W; ++vx) {
                        double a0 = 0, a1 = 0, a2 = 0;
                        const double *g = M->Gam + 3 * ((size_t)my * nmx + m0x[vx] + Lx);
                        const double *k = Kx + 7 * vx;
                        for (int t = 0; t < 7; ++t)
                            a0 += k[t] * g[3 * t], a1 += k[t] * g[3 * t + 1], a2 += k[t] * g[3 * t + 2];
                        double *o = T + (size_t)my * 3 * W;
                        o[vx] = a0, o[W + vx] = a1, o[2 * W + vx] = a2;
                    }
                continue;
            }
            int vy = item;
            const double *chi = M->Chi + (size_t)vy * W;
            const double *bp = M->bp + (size_t)vy * W, *bq = M->bq + (size_t)vy * W;
            const double *u2 = M->u2 + (size_t)vy * W, *uxy2 = M->uxy2 + (size_t)vy * W;
            double *mean = M->mean + (size_t)vy * W;
            for (int c = 0; c < 3; ++c)
                for (int vx = 0; vx < W; ++vx) mean[c * HW + vx] = chi[c * HW + vx];
            for (int ay = 0; ay < s; ++ay) {
                double Ky[7];
                int m0y = lag_kernel(ay, vy, s, Ky) + Ly;
                /* mean over positions: linear, so the x-mean T and the y-mean of the taps */
                const double *Tm = M->Tmean + (size_t)m0y * 3 * W;
                for (int t = 0; t < 7; ++t)
                    for (int c = 0; c < 3; ++c) {
                        const double *row = Tm + (size_t)t * 3 * W + (size_t)c * W;
                        double k = Ky[t] / s;
                        for (int vx = 0; vx < W; ++vx) mean[c * HW + vx] += k * row[vx];
                    }
                for (int ax = 0; ax < s; ++ax) {
                    const double *T = M->T + (size_t)ax * tsz + (size_t)m0y * 3 * W;
                    int v0 = 0;
                    if (vy == 0) {
                        /* lag 0: the variance, not a correlation */
                        double cxx = chi[0], cyy = chi[2 * HW];
                        for (int t = 0; t < 7; ++t)
                            cxx += Ky[t] * T[(size_t)t * 3 * W], cyy += Ky[t] * T[(size_t)t * 3 * W + 2 * W];
                        double e = fmax(fabs(cxx - 1), fabs(cyy - 1));
                        if (e > var_err) var_err = e, vax = ax, vay = ay;
                        v0 = 1;
                    }
                    double mx[2] = {0, 0};
                    if (W > v0)
                        lag_row(W - v0, W, chi + v0, HW, T + v0, Ky, bp + v0, bq + v0, u2 + v0, uxy2 + v0, err + v0, mx);
                    double rm = mx[0], cm = mx[1];
                    if (cm > cross_max) cross_max = cm;
                    if (rm > max_err) {
                        max_err = rm, wvy = vy, wax = ax, way = ay;
                        for (int v = v0; v < W; ++v)
                            if (err[v] == rm) {
                                wvx = v;
                                break;
                            }
                    }
                }
            }
        }
    }
    pthread_mutex_lock(&M->lock);
    if (max_err > M->max_err)
        M->max_err = max_err, M->worst_vx = wvx, M->worst_vy = wvy, M->worst_ax = wax, M->worst_ay = way;
    if (var_err > M->var_err) M->var_err = var_err, M->var_ax = vax, M->var_ay = vay;
    if (cross_max > M->cross_max) M->cross_max = cross_max;
    pthread_mutex_unlock(&M->lock);
    free(Kx), free(err), free(m0x);
    return NULL;
}

/* Run meas_worker's current phase on up to 8 threads (the caller is one). */
static void run_phase(ts_meas *M, int phase, int items)
{
    M->phase = phase;
    M->next = 0;
    long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
    int nt = ncpu < 1 ? 1 : ncpu > 8 ? 8 : (int)ncpu;
    if (nt > items) nt = items;
    pthread_t th[8];
    int started = 0;
    for (int i = 1; i < nt; ++i)
        if (pthread_create(&th[started], NULL, meas_worker, M) == 0) ++started;
    meas_worker(M);
    for (int i = 0; i < started; ++i) pthread_join(th[i], NULL);
}

turb_status turb__ts_measure(turb_plan *pl, const turb__ts_model *m, const turb_correlation_table *tab)
{
    const ts_design *d = &m->d;
    int H = pl->H, W = pl->W, s = d->s, N = d->N, side = m->side;
    int Ly = (H - 1) / s + 5, Lx = (W - 1) / s + 5, nmy = 2 * Ly + 1, nmx = 2 * Lx + 1;
    size_t HW = (size_t)H * W, cells = (size_t)d->Mhx * d->Mhy, nc = (size_t)N * N;
    ts_meas M;
    memset(&M, 0, sizeof M);
    double *g = calloc(cells * 3 * 2, sizeof(double)), *gl = calloc(nc * 3 * 2, sizeof(double));
    double *Chi = malloc(sizeof(double) * 3 * HW), *Gam = calloc((size_t)nmy * nmx * 3, sizeof(double));
    double *bp = malloc(sizeof(double) * HW), *bq = malloc(sizeof(double) * HW);
    double *u2 = malloc(sizeof(double) * HW), *uxy2 = malloc(sizeof(double) * HW), *eta = malloc(sizeof(double) * HW);
    double *R = malloc(sizeof(double) * 2 * nmy * side * 3);
    size_t tsz = (size_t)nmy * 3 * W;
    M.mean = calloc(3 * HW, sizeof(double));
    M.T = malloc(sizeof(double) * tsz * s);
    M.Tmean = calloc(tsz, sizeof(double));
    pl->cov = malloc((size_t)(2 * W - 1) * H * 3 * sizeof(float));
    turb_status st = TURB_OK;
    if (!g || !gl || !Chi || !Gam || !bp || !bq || !u2 || !uxy2 || !eta || !R || !M.mean || !M.T || !M.Tmean ||
        !pl->cov) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (realised covariance)");
        goto out;
    }
    struct timespec tp[6];
    clock_gettime(CLOCK_MONOTONIC, &tp[0]);
    /* high part: C_hi(v) = sum_j P_hi(j) cos(k_j . v), one inverse DFT */
    for (size_t c = 0; c < cells; ++c)
        for (int a = 0; a < 3; ++a) g[(a * cells + c) * 2] = m->P_hi[3 * c + a];
    if ((st = turb__fft2_double(pl->ctx, d->Mhy, d->Mhx, 3, g, CLFFT_BACKWARD)) != TURB_OK) goto out;
    for (int a = 0; a < 3; ++a)
        for (int vy = 0; vy < H; ++vy)
            for (int vx = 0; vx < W; ++vx)
                Chi[a * HW + (size_t)vy * W + vx] = g[(a * cells + (size_t)(vy % d->Mhy) * d->Mhx + vx % d->Mhx) * 2];
    /* coarse coefficients: Gamma(m) = IDFT of P_lo + sum_waves P_w cos(k_w . m s) */
    for (size_t c = 0; c < nc; ++c)
        for (int a = 0; a < 3; ++a) gl[(a * nc + c) * 2] = m->P_lo[3 * c + a];
    if ((st = turb__fft2_double(pl->ctx, N, N, 3, gl, CLFFT_BACKWARD)) != TURB_OK) goto out;
    for (int my = -Ly; my <= Ly; ++my) {
        size_t iy = (size_t)(((my % N) + N) % N);
        for (int mx = -Lx; mx <= Lx; ++mx) {
            size_t ix = (size_t)(((mx % N) + N) % N);
            for (int a = 0; a < 3; ++a)
                Gam[3 * ((size_t)(my + Ly) * nmx + mx + Lx) + a] = gl[(a * nc + iy * N + ix) * 2];
        }
    }
    /* waves, separably: R(my, b) = sum_a P(a, b) e^{i ky_a my s}, then Re sum_b R e^{i kx_b mx s} */
    for (int my = 0; my < nmy; ++my)
        for (int b = 0; b < side; ++b)
            for (int c = 0; c < 3; ++c) {
                double re = 0, im = 0;
                for (int a = 0; a < side; ++a) {
                    double ph = m->wk[a] * (my - Ly) * s, P = m->wP[3 * ((size_t)a * side + b) + c];
                    re += P * cos(ph), im += P * sin(ph);
                }
                R[2 * (((size_t)my * side + b) * 3 + c)] = re, R[2 * (((size_t)my * side + b) * 3 + c) + 1] = im;
            }
    for (int mx = 0; mx < nmx; ++mx)
        for (int b = 0; b < side; ++b) {
            double ph = m->wk[b] * (mx - Lx) * s, cr = cos(ph), ci = sin(ph);
            for (int my = 0; my < nmy; ++my)
                for (int c = 0; c < 3; ++c) {
                    const double *r = R + 2 * (((size_t)my * side + b) * 3 + c);
                    Gam[3 * ((size_t)my * nmx + mx) + c] += r[0] * cr - r[1] * ci;
                }
        }
    clock_gettime(CLOCK_MONOTONIC, &tp[1]);
    /* targets b_par, b_perp and the lag directions */
    double fthd = pl->params.f_theta_d_px;
    for (int vy = 0; vy < H; ++vy)
        for (int vx = 0; vx < W; ++vx) {
            double r = sqrt((double)vx * vx + (double)vy * vy);
            size_t i = (size_t)vy * W + vx;
            eta[i] = r / fthd;
            double ux = r > 0 ? vx / r : 1, uy = r > 0 ? vy / r : 0;
            u2[i] = ux * ux, uxy2[i] = 2 * ux * uy;
        }
    if ((st = turb_correlation_table_eval(tab, HW, eta, bp, bq)) != TURB_OK) goto out;

    M.H = H, M.W = W, M.s = s, M.Ly = Ly, M.Lx = Lx;
    M.Chi = Chi, M.Gam = Gam, M.bp = bp, M.bq = bq, M.u2 = u2, M.uxy2 = uxy2;
    pthread_mutex_init(&M.lock, NULL);
    clock_gettime(CLOCK_MONOTONIC, &tp[2]);
    run_phase(&M, 0, s);
    for (int ax = 0; ax < s; ++ax)
        for (size_t i = 0; i < tsz; ++i) M.Tmean[i] += M.T[(size_t)ax * tsz + i] / s;
    clock_gettime(CLOCK_MONOTONIC, &tp[3]);
    if (!M.fail) run_phase(&M, 1, H);
    clock_gettime(CLOCK_MONOTONIC, &tp[4]);
    pthread_mutex_destroy(&M.lock);
    if (pl->profiling) {
#define TS_DT(a, b) ((tp[b].tv_sec - tp[a].tv_sec) + 1e-9 * (tp[b].tv_nsec - tp[a].tv_nsec))
        fprintf(stderr, "libturb exact error: covariances %.3f s, targets %.3f s, x pass %.3f s, %d positions x lags %.3f s\n",
                TS_DT(0, 1), TS_DT(1, 2), TS_DT(2, 3), s * s, TS_DT(3, 4));
#undef TS_DT
    }
    if (M.fail) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (realised covariance workers)");
        goto out;
    }
    /* mean over sub-cell positions; C(vy, -vx) = R C(vy, vx) R (reflection) */
    double inv = 1;
    for (int vy = 0; vy < H; ++vy)
        for (int vx = -(W - 1); vx < W; ++vx) {
            size_t i = (size_t)vy * W + (vx < 0 ? -vx : vx);
            float *o = pl->cov + 3 * ((size_t)vy * (2 * W - 1) + vx + W - 1);
            o[0] = (float)(M.mean[i] * inv);
            o[1] = (float)((vx < 0 ? -1 : 1) * M.mean[HW + i] * inv);
            o[2] = (float)(M.mean[2 * HW + i] * inv);
        }
    pl->info.covariance_error = fmax(M.max_err, M.var_err);
    pl->info.variance_error = M.var_err;
    pl->info.cross_error = M.cross_max;
    size_t len = strlen(pl->ts.report);
    snprintf(pl->ts.report + len, sizeof pl->ts.report - len,
             "; measured exactly over all %d sub-cell positions and %d x %d lags: covariance error %.3g "
             "(lag (%d, %d), position (%d, %d)), variance error %.3g",
             s * s, H, W, M.max_err, M.worst_vx, M.worst_vy, M.worst_ax, M.worst_ay, M.var_err);
out:
    free(g), free(gl), free(Chi), free(Gam), free(bp), free(bq), free(u2), free(uxy2), free(eta), free(R), free(M.mean);
    free(M.T), free(M.Tmean);
    return st;
}

/* ------------------------------------------------------------- device */

static turb_status make_buffer(turb_context *ctx, cl_mem *b, cl_mem_flags fl, size_t bytes, void *host, const char *what)
{
    cl_int err;
    *b = clCreateBuffer(ctx->context, fl | (host ? CL_MEM_COPY_HOST_PTR : 0), bytes ? bytes : 16, host, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, what);
    return TURB_OK;
}

/* 2x2 filter F = sigma P^(1/2) per cell as float4; values below 1e-12 of the
 * largest are zeroed (they carry < 1e-24 of the power and would only produce
 * float32 denormals in the FFT). */
static float *filters(const double *P, size_t n, double sigma)
{
    float *f = calloc(n * 4 + 4, sizeof(float));
    if (!f) return NULL;
    double pmax = 0;
    for (size_t c = 0; c < n; ++c) pmax = fmax(pmax, P[3 * c] + P[3 * c + 2]);
    double cut = 1e-12 * sqrt(pmax);
    for (size_t c = 0; c < n; ++c) {
        double F[3];
        turb__sqrt2x2(P + 3 * c, F, NULL);
        for (int a = 0; a < 3; ++a) f[4 * c + a] = fabs(F[a]) < cut ? 0.0f : (float)(sigma * F[a]);
    }
    return f;
}

static turb_status fft_plan(turb_context *ctx, int nx, int ny, clfftPlanHandle *h, int *have, cl_mem *tmp_buf)
{
    size_t len[2] = {(size_t)nx, (size_t)ny}, tmp = 0;
    turb__clfft_lock();
    clfftStatus fs = clfftCreateDefaultPlan(h, ctx->context, CLFFT_2D, len);
    if (fs == CLFFT_SUCCESS) {
        *have = 1;
        clfftSetPlanPrecision(*h, CLFFT_SINGLE);
        clfftSetLayout(*h, CLFFT_COMPLEX_INTERLEAVED, CLFFT_COMPLEX_INTERLEAVED);
        clfftSetResultLocation(*h, CLFFT_INPLACE);
        /* the filters carry sigma and the grid normalisation */
        clfftSetPlanScale(*h, CLFFT_BACKWARD, 1.0f);
        fs = clfftBakePlan(*h, 1, &ctx->queue, NULL, NULL);
        if (fs == CLFFT_SUCCESS) clfftGetTmpBufSize(*h, &tmp);
    }
    turb__clfft_unlock();
    if (fs != CLFFT_SUCCESS) return turb__fft_fail(fs, *have ? "clfftBakePlan" : "clfftCreateDefaultPlan");
    if (tmp) return make_buffer(ctx, tmp_buf, CL_MEM_READ_WRITE, tmp, NULL, "clCreateBuffer (FFT scratch)");
    return TURB_OK;
}

turb_status turb__ts_upload(turb_plan *pl, const turb__ts_model *m)
{
    turb_context *ctx = pl->ctx;
    const ts_design *d = &m->d;
    int H = pl->H, W = pl->W, N = d->N, s = d->s, side = m->side, ncx = d->ncx, ncy = d->ncy;
    size_t cells = (size_t)d->Mhx * d->Mhy, nc = (size_t)N * N, nw = (size_t)side * side;
    double sigma = pl->sigma;
    turb_status st;
    pl->ts.on = 1;
    pl->ts.s = s, pl->ts.N = N, pl->ts.ncx = ncx, pl->ts.ncy = ncy, pl->ts.side = side;
    float *fh = filters(m->P_hi, cells, sigma), *fl = filters(m->P_lo, nc, sigma), *fw = filters(m->wP, nw, sigma);
    float *tx = malloc(sizeof(float) * 2 * side * ncx), *ty = malloc(sizeof(float) * 2 * side * ncy);
    float *wx = malloc(sizeof(float) * 4 * W), *wy = malloc(sizeof(float) * 4 * H);
    int *ix = malloc(sizeof(int) * W), *iy = malloc(sizeof(int) * H);
    if (!fh || !fl || !fw || !tx || !ty || !wx || !wy || !ix || !iy) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (two-scale upload)");
        goto out;
    }
    /* wave phases on the crop nodes n = i - 1 (coarse coordinate n s px) */
    for (int b = 0; b < side; ++b)
        for (int i = 0; i < ncx; ++i) {
            double ph = m->wk[b] * (double)(i - 1) * s;
            tx[2 * ((size_t)b * ncx + i)] = (float)cos(ph), tx[2 * ((size_t)b * ncx + i) + 1] = (float)sin(ph);
        }
    for (int i = 0; i < ncy; ++i)
        for (int a = 0; a < side; ++a) {
            double ph = m->wk[a] * (double)(i - 1) * s;
            ty[2 * ((size_t)i * side + a)] = (float)cos(ph), ty[2 * ((size_t)i * side + a) + 1] = (float)sin(ph);
        }
    /* spline taps: pixel p at coarse coordinate p / s uses crop nodes floor(p/s) .. +3 */
    for (int p = 0; p < W; ++p) {
        double w[4];
        ix[p] = spline_weights((double)p / s, w) + 1;
        for (int t = 0; t < 4; ++t) wx[4 * p + t] = (float)w[t];
    }
    for (int p = 0; p < H; ++p) {
        double w[4];
        iy[p] = spline_weights((double)p / s, w) + 1;
        for (int t = 0; t < 4; ++t) wy[4 * p + t] = (float)w[t];
    }
    const cl_mem_flags RO = CL_MEM_READ_ONLY, RW = CL_MEM_READ_WRITE;
    if ((st = make_buffer(ctx, &pl->filt, RO, cells * 4 * sizeof(float), fh, "clCreateBuffer (high filter)")) ||
        (st = make_buffer(ctx, &pl->ex, RW, cells * 2 * sizeof(float), NULL, "clCreateBuffer (field x)")) ||
        (st = make_buffer(ctx, &pl->ey, RW, cells * 2 * sizeof(float), NULL, "clCreateBuffer (field y)")) ||
        (st = make_buffer(ctx, &pl->out, CL_MEM_WRITE_ONLY, (size_t)H * W * 2 * sizeof(float), NULL,
                          "clCreateBuffer (output)")) ||
        (st = make_buffer(ctx, &pl->ts.filt, RO, nc * 4 * sizeof(float), fl, "clCreateBuffer (coarse filter)")) ||
        (st = make_buffer(ctx, &pl->ts.lx, RW, nc * 2 * sizeof(float), NULL, "clCreateBuffer (coarse x)")) ||
        (st = make_buffer(ctx, &pl->ts.ly, RW, nc * 2 * sizeof(float), NULL, "clCreateBuffer (coarse y)")) ||
        (st = make_buffer(ctx, &pl->ts.wfilt, RO, nw * 4 * sizeof(float), fw, "clCreateBuffer (wave filter)")) ||
        (st = make_buffer(ctx, &pl->ts.coef, RW, nw * 4 * sizeof(float), NULL, "clCreateBuffer (wave coefficients)")) ||
        (st = make_buffer(ctx, &pl->ts.tx, RO, sizeof(float) * 2 * side * ncx, tx, "clCreateBuffer (wave phases)")) ||
        (st = make_buffer(ctx, &pl->ts.ty, RO, sizeof(float) * 2 * side * ncy, ty, "clCreateBuffer (wave phases)")) ||
        (st = make_buffer(ctx, &pl->ts.rc, RW, sizeof(float) * 4 * side * ncy, NULL, "clCreateBuffer (wave rows)")) ||
        (st = make_buffer(ctx, &pl->ts.nodes, RW, sizeof(float) * 4 * ncx * ncy, NULL, "clCreateBuffer (nodes)")) ||
        (st = make_buffer(ctx, &pl->ts.wx, RO, sizeof(float) * 4 * W, wx, "clCreateBuffer (spline)")) ||
        (st = make_buffer(ctx, &pl->ts.wy, RO, sizeof(float) * 4 * H, wy, "clCreateBuffer (spline)")) ||
        (st = make_buffer(ctx, &pl->ts.ix, RO, sizeof(int) * W, ix, "clCreateBuffer (spline)")) ||
        (st = make_buffer(ctx, &pl->ts.iy, RO, sizeof(int) * H, iy, "clCreateBuffer (spline)")) ||
        (st = make_buffer(ctx, &pl->ts.srows, RW, sizeof(float) * 2 * W * ncy, NULL, "clCreateBuffer (spline rows)")))
        goto out;
    /* The lattice side as a compile-time constant lets PoCL unroll the wave loops
     * (coarse_nodes: 1 ms against 4 ms per 1024^2 frame with a run-time side); it
     * is fixed per tier, so this is one program per tier. */
    char side_opt[64];
    snprintf(side_opt, sizeof side_opt, "-DTURB_WAVE_SIDE=%d", side);
    const char *src = "noise.cl+synth.cl";
    if ((st = turb__kernel_create(ctx, src, "apply_filter", NULL, &pl->ts.k_filter)) ||
        (st = turb__kernel_create(ctx, src, "wave_coefficients", NULL, &pl->ts.k_coef)) ||
        (st = turb__kernel_create(ctx, src, "wave_rows", side_opt, &pl->ts.k_rows)) ||
        (st = turb__kernel_create(ctx, src, "coarse_nodes", side_opt, &pl->ts.k_nodes)) ||
        (st = turb__kernel_create(ctx, src, "spline_rows", NULL, &pl->ts.k_srows)) ||
        (st = turb__kernel_create(ctx, src, "two_scale_field", NULL, &pl->ts.k_field)))
        goto out;
    if ((st = turb__clfft_ready()) != TURB_OK) goto out;
    if ((st = fft_plan(ctx, d->Mhx, d->Mhy, &pl->fft, &pl->have_fft, &pl->fft_tmp)) != TURB_OK) goto out;
    st = fft_plan(ctx, N, N, &pl->ts.fft, &pl->ts.have_fft, &pl->ts.fft_tmp);
out:
    free(fh), free(fl), free(fw), free(tx), free(ty), free(wx), free(wy), free(ix), free(iy);
    return st;
}

static turb_status run_filter(turb_plan *pl, cl_kernel k, cl_ulong seed, cl_ulong pair, cl_ulong first, size_t n,
                              cl_mem filt, cl_mem ex, cl_mem ey)
{
    cl_uint cells = (cl_uint)n;
    clSetKernelArg(k, 0, sizeof seed, &seed);
    clSetKernelArg(k, 1, sizeof pair, &pair);
    clSetKernelArg(k, 2, sizeof cells, &cells);
    clSetKernelArg(k, 3, sizeof filt, &filt);
    clSetKernelArg(k, 4, sizeof ex, &ex);
    clSetKernelArg(k, 5, sizeof ey, &ey);
    clSetKernelArg(k, 6, sizeof first, &first);
    size_t g = (n + 7) / 8;
    cl_int err = clEnqueueNDRangeKernel(pl->ctx->queue, k, 1, NULL, &g, NULL, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "apply_filter");
}

/* Noise blocks of a pair: high cells [0, n_hi), coarse cells [n_hi, n_hi + n_lo),
 * waves after them -- disjoint, so the three parts are independent. */
turb_status turb__ts_synthesise_pair(turb_plan *pl, uint64_t seed, int64_t pair)
{
    turb_context *ctx = pl->ctx;
    cl_int err;
    turb_status st;
    size_t n_hi = (size_t)pl->Mx * pl->My, n_lo = (size_t)pl->ts.N * pl->ts.N;
    turb__prof_start(pl);
    if ((st = run_filter(pl, pl->ts.k_filter, seed, (cl_ulong)pair, 0, n_hi, pl->filt, pl->ex, pl->ey)) ||
        (st = run_filter(pl, pl->ts.k_filter, seed, (cl_ulong)pair, n_hi, n_lo, pl->ts.filt, pl->ts.lx, pl->ts.ly)))
        return st;
    turb__prof_stage(pl, TURB_STAGE_FILTER);
    cl_mem hi[2] = {pl->ex, pl->ey}, lo[2] = {pl->ts.lx, pl->ts.ly};
    for (int c = 0; c < 2; ++c) {
        turb__clfft_lock();
        clfftStatus fs = clfftEnqueueTransform(pl->fft, CLFFT_BACKWARD, 1, &ctx->queue, 0, NULL, NULL, &hi[c], NULL,
                                               pl->fft_tmp);
        if (fs == CLFFT_SUCCESS)
            fs = clfftEnqueueTransform(pl->ts.fft, CLFFT_BACKWARD, 1, &ctx->queue, 0, NULL, NULL, &lo[c], NULL,
                                       pl->ts.fft_tmp);
        turb__clfft_unlock();
        if (fs != CLFFT_SUCCESS) return turb__fft_fail(fs, "clfftEnqueueTransform");
    }
    turb__prof_stage(pl, TURB_STAGE_FFT);
    cl_ulong s = seed, pr = (cl_ulong)pair;
    cl_uint first = (cl_uint)(n_hi + n_lo), nw = (cl_uint)(pl->ts.side * pl->ts.side);
    cl_kernel k = pl->ts.k_coef;
    clSetKernelArg(k, 0, sizeof s, &s);
    clSetKernelArg(k, 1, sizeof pr, &pr);
    clSetKernelArg(k, 2, sizeof first, &first);
    clSetKernelArg(k, 3, sizeof nw, &nw);
    clSetKernelArg(k, 4, sizeof pl->ts.wfilt, &pl->ts.wfilt);
    clSetKernelArg(k, 5, sizeof pl->ts.coef, &pl->ts.coef);
    size_t gw = nw;
    err = clEnqueueNDRangeKernel(ctx->queue, k, 1, NULL, &gw, NULL, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "wave_coefficients");
    cl_uint side = (cl_uint)pl->ts.side, ncy = (cl_uint)pl->ts.ncy, ncx = (cl_uint)pl->ts.ncx, N = (cl_uint)pl->ts.N;
    k = pl->ts.k_rows;
    clSetKernelArg(k, 0, sizeof side, &side);
    clSetKernelArg(k, 1, sizeof ncy, &ncy);
    clSetKernelArg(k, 2, sizeof pl->ts.coef, &pl->ts.coef);
    clSetKernelArg(k, 3, sizeof pl->ts.ty, &pl->ts.ty);
    clSetKernelArg(k, 4, sizeof pl->ts.rc, &pl->ts.rc);
    size_t g2[2] = {side, ncy};
    err = clEnqueueNDRangeKernel(ctx->queue, k, 2, NULL, g2, NULL, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "wave_rows");
    k = pl->ts.k_nodes;
    clSetKernelArg(k, 0, sizeof ncx, &ncx);
    clSetKernelArg(k, 1, sizeof ncy, &ncy);
    clSetKernelArg(k, 2, sizeof N, &N);
    clSetKernelArg(k, 3, sizeof pl->ts.lx, &pl->ts.lx);
    clSetKernelArg(k, 4, sizeof pl->ts.ly, &pl->ts.ly);
    clSetKernelArg(k, 5, sizeof side, &side);
    clSetKernelArg(k, 6, sizeof pl->ts.tx, &pl->ts.tx);
    clSetKernelArg(k, 7, sizeof pl->ts.rc, &pl->ts.rc);
    clSetKernelArg(k, 8, sizeof pl->ts.nodes, &pl->ts.nodes);
    size_t g3[2] = {ncx, ncy};
    err = clEnqueueNDRangeKernel(ctx->queue, k, 2, NULL, g3, NULL, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "coarse_nodes");
    turb__prof_stage(pl, TURB_STAGE_WAVES);
    return TURB_OK;
}

turb_status turb__ts_enqueue_field(turb_plan *pl, int parity)
{
    cl_uint W = (cl_uint)pl->W, H = (cl_uint)pl->H, Mx = (cl_uint)pl->Mx, par = (cl_uint)parity,
            ncx = (cl_uint)pl->ts.ncx, ncy = (cl_uint)pl->ts.ncy;
    cl_kernel k = pl->ts.k_srows;
    clSetKernelArg(k, 0, sizeof W, &W);
    clSetKernelArg(k, 1, sizeof ncy, &ncy);
    clSetKernelArg(k, 2, sizeof ncx, &ncx);
    clSetKernelArg(k, 3, sizeof par, &par);
    clSetKernelArg(k, 4, sizeof pl->ts.nodes, &pl->ts.nodes);
    clSetKernelArg(k, 5, sizeof pl->ts.wx, &pl->ts.wx);
    clSetKernelArg(k, 6, sizeof pl->ts.ix, &pl->ts.ix);
    clSetKernelArg(k, 7, sizeof pl->ts.srows, &pl->ts.srows);
    size_t g1[2] = {W, ncy};
    cl_int err = clEnqueueNDRangeKernel(pl->ctx->queue, k, 2, NULL, g1, NULL, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "spline_rows");
    k = pl->ts.k_field;
    clSetKernelArg(k, 0, sizeof W, &W);
    clSetKernelArg(k, 1, sizeof H, &H);
    clSetKernelArg(k, 2, sizeof Mx, &Mx);
    clSetKernelArg(k, 3, sizeof par, &par);
    clSetKernelArg(k, 4, sizeof pl->ex, &pl->ex);
    clSetKernelArg(k, 5, sizeof pl->ey, &pl->ey);
    clSetKernelArg(k, 6, sizeof pl->ts.srows, &pl->ts.srows);
    clSetKernelArg(k, 7, sizeof pl->ts.wy, &pl->ts.wy);
    clSetKernelArg(k, 8, sizeof pl->ts.iy, &pl->ts.iy);
    clSetKernelArg(k, 9, sizeof pl->out, &pl->out);
    size_t g[2] = {W, H};
    err = clEnqueueNDRangeKernel(pl->ctx->queue, k, 2, NULL, g, NULL, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "two_scale_field");
}

void turb__ts_release(turb_plan *pl)
{
    if (pl->ts.have_fft) {
        turb__clfft_lock();
        clfftDestroyPlan(&pl->ts.fft);
        turb__clfft_unlock();
    }
    cl_mem b[] = {pl->ts.filt, pl->ts.lx, pl->ts.ly, pl->ts.tx, pl->ts.ty, pl->ts.rc, pl->ts.coef,
                  pl->ts.wfilt, pl->ts.nodes, pl->ts.wx, pl->ts.wy, pl->ts.ix, pl->ts.iy, pl->ts.fft_tmp,
                  pl->ts.srows};
    for (size_t i = 0; i < sizeof b / sizeof *b; ++i)
        if (b[i]) clReleaseMemObject(b[i]);
    cl_kernel k[] = {pl->ts.k_filter, pl->ts.k_coef, pl->ts.k_rows, pl->ts.k_nodes, pl->ts.k_field, pl->ts.k_srows};
    for (size_t i = 0; i < sizeof k / sizeof *k; ++i)
        if (k[i]) clReleaseKernel(k[i]);
}
