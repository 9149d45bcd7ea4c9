/* The exact realised space-time covariance of a frozen-flow plan, and its theory
 * (docs/frozen_flow.md). The field is linear in the noise: layer j's screens are its
 * spectra moved by e^{-i k.d_j t} and crossfaded, so between frames t and t + tau
 *   C(v, tau) = sum_j E_j(tau) [C_hi,j(v - d_j tau) + spline(C_node,j)(v, d_j tau)],
 * C_hi,j(l) = sum_cells P_hi,j cos(k.l) on the pixel grid, and for the interpolated
 * part the node covariance C_node,j(m) = sum P cos(k.(m s - d_j tau)) over the coarse
 * cells and the waves, summed against the B-spline taps of the lag v averaged over the
 * pixel's phase in its coarse cell (the part is cyclostationary with period s).
 * E_j(tau) is the crossfade's weight overlap averaged over t (flow.c), one per part:
 * the fine part (pixel grid) and the coarse part (coarse grid and waves) live apart.
 *
 * The theory is the layers' continuous b moved by their shifts, with each part's
 * envelope: share_j [E_c C_j + (E_f - E_c) C_f,j], where C_f,j is the continuous
 * covariance of the layer's fine part, the Hankel transforms of S_j (1 - w_hi):
 *   C_par = (4 pi)^-1 int S (1 - w) (J0 - J2)(k l) k dk, C_perp with J0 + J2. */
#define _DEFAULT_SOURCE 1 /* j0, jn */
#include <stdlib.h>
#include <string.h>

#include "synthesis/flow_alias.h"
#include "synthesis/two_scale.h"

#define WIN 12 /* coarse lags per axis around v / s that the averaged taps reach */

/* sum_cells P[c] cos(kx lx + ky ly) for the 3 components, k = 2 pi wrap(i) / M
 * (grid, kscale = 1 / M or 1 / (N s)) or (i - J) / M2 (lattice, J >= 0). */
static void cos_sum(const double *P, int ny, int nx, double k0y, double k0x, int J, double ly, double lx, double out[3],
                    double *ex_re, double *ex_im)
{
    for (int ix = 0; ix < nx; ++ix) {
        double m = J >= 0 ? ix - J : turb__wrap(ix, nx), ph = TURB_TWO_PI * m * k0x * lx;
        ex_re[ix] = cos(ph), ex_im[ix] = sin(ph);
    }
    double acc[3] = {0, 0, 0};
    for (int iy = 0; iy < ny; ++iy) {
        double m = J >= 0 ? iy - J : turb__wrap(iy, ny), ph = TURB_TWO_PI * m * k0y * ly, cy = cos(ph), sy = sin(ph);
        const double *row = P + 3 * (size_t)iy * nx;
        double r[3] = {0, 0, 0}, i[3] = {0, 0, 0};
        for (int ix = 0; ix < nx; ++ix)
            for (int a = 0; a < 3; ++a) r[a] += row[3 * ix + a] * ex_re[ix], i[a] += row[3 * ix + a] * ex_im[ix];
        for (int a = 0; a < 3; ++a) acc[a] += cy * r[a] - sy * i[a]; /* Re(e^{i ky ly} (r + i i)) */
    }
    for (int a = 0; a < 3; ++a) out[a] += acc[a];
}

/* sum_a sum_b wy[a] wx[b] (cos_sum at the lags ly_a = (my_lo + a) s - dy, lx_b likewise)
 * in one pass over the cells: the weights are real, so the double sum is
 * Re sum_cells P Ey(ky) Ex(kx) with Ex(kx) = sum_b wx[b] e^{i kx lx_b} (and Ey): O(cells)
 * per lag instead of O(cells) per tap pair. sc holds 2 (nx + ny) doubles. */
static void tap_sum(const double *P, int ny, int nx, double k0y, double k0x, int J, int my_lo, int mx_lo,
                    const double wy[WIN], const double wx[WIN], int s, double dy, double dx, double out[3], double *sc)
{
    double *xr = sc, *xi = sc + nx, *yr = sc + 2 * nx, *yi = sc + 2 * nx + ny;
    for (int axis = 0; axis < 2; ++axis) {
        int n = axis ? ny : nx, lo = axis ? my_lo : mx_lo;
        double k0 = axis ? k0y : k0x, d = axis ? dy : dx, *re = axis ? yr : xr, *im = axis ? yi : xi;
        const double *w = axis ? wy : wx;
        for (int i = 0; i < n; ++i) {
            double m = J >= 0 ? i - J : turb__wrap(i, n), a = 0, b = 0;
            for (int t = 0; t < WIN; ++t) {
                if (w[t] == 0) continue;
                double ph = TURB_TWO_PI * m * k0 * ((double)(lo + t) * s - d);
                a += w[t] * cos(ph), b += w[t] * sin(ph);
            }
            re[i] = a, im[i] = b;
        }
    }
    double acc[3] = {0, 0, 0};
    for (int iy = 0; iy < ny; ++iy) {
        const double *row = P + 3 * (size_t)iy * nx;
        double r[3] = {0, 0, 0}, i[3] = {0, 0, 0};
        for (int ix = 0; ix < nx; ++ix)
            for (int a = 0; a < 3; ++a) r[a] += row[3 * ix + a] * xr[ix], i[a] += row[3 * ix + a] * xi[ix];
        for (int a = 0; a < 3; ++a) acc[a] += yr[iy] * r[a] - yi[iy] * i[a];
    }
    for (int a = 0; a < 3; ++a) out[a] += acc[a];
}

/* Taps of lag v averaged over the s phases: kbar[m - m_lo] for coarse lags m. */
static int mean_taps(int v, int s, double kbar[WIN])
{
    int m_lo = (int)floor((double)v / s) - 5;
    memset(kbar, 0, sizeof(double) * WIN);
    for (int a = 0; a < s; ++a) {
        double K[7];
        int m0 = turb__ts_lag_kernel(a, v, s, K);
        for (int t = 0; t < 7; ++t) {
            int idx = m0 + t - m_lo;
            if (idx >= 0 && idx < WIN) kbar[idx] += K[t] / s;
        }
    }
    return m_lo;
}

turb_status turb__flow_fine_theory(turb__flow *f, const void *design)
{
    const turb__ts_design *d = design;
    double fthd = f->layers.p.f_theta_d_px;
    f->fine_k_lo = d->tier.beta * d->kc; /* 1 - w_hi = 0 below */
    /* the spectrum's reach: k^2 S below 1e-14 of its value at the split */
    double ref = f->fine_k_lo * f->fine_k_lo * turb__corr_spectrum(f->layers.m[0], fthd, f->fine_k_lo), k = f->fine_k_lo;
    while (k < 1e4 && k * k * turb__corr_spectrum(f->layers.m[0], fthd, k) > 1e-14 * ref) k *= 1.1;
    for (int j = 1; j < f->n; ++j)
        while (k < 1e4 && k * k * turb__corr_spectrum(f->layers.m[j], fthd, k) > 1e-14 * ref) k *= 1.1;
    f->fine_k_hi = k;
    /* the design's wrap margin is where the fine part's covariance is below the
     * tolerance; beyond 4 margins it is taken as 0 */
    f->fine_lag_max = 4.0 * d->margin;
    for (int j = 0; j < f->n; ++j) {
        turb_status st = turb__s_table_build(&f->fine_S[j], f->layers.m[j], fthd, f->fine_k_lo, f->fine_k_hi);
        if (st != TURB_OK) return st;
    }
    return TURB_OK;
}

/* (C_par, C_perp) of layer j's fine part at lag l >= 0 [px], unit variance of the layer:
 * Gauss-Legendre on panels no wider than pi / l (the Bessel functions' half period). */
static void fine_cov(const turb__two_scale *ts, int j, double l, double out[2])
{
    const turb__flow *f = ts->flow;
    enum { NG = 16 };
    double x[NG], w[NG];
    turb__gauss_legendre(NG, x, w);
    out[0] = out[1] = 0;
    if (l > f->fine_lag_max) return;
    /* panels: at most a Bessel half period, a fifth of k (S varies on the scale of k),
     * and an eighth of the split's step (its kink at kc) */
    double a = f->fine_k_lo, b = f->fine_k_hi, step = (1 - ts->d.tier.beta) * ts->d.kc / 8;
    for (double k0 = a, width; k0 < b; k0 += width) {
        /* The tail beyond k0, where g = S k is positive and decreasing (well above the split),
         * is bounded by Bonnet's mean value theorem: |int_k0^inf g J_n(k l) dk| <= g(k0) max_X
         * |int_k0^X J_n(k l) dk| <= g(k0) (2/l) sqrt(2/(pi k0 l)) for k0 l >= 16 (the Bessel
         * functions' asymptotic amplitude, twice for a margin). Cut where that is below 1e-9
         * of the layer's variance for both components: a spectrum with a long sub-pixel tail
         * (the spherical geometry) would otherwise need ~k_hi l / pi panels per lag. */
        if (l > 0 && k0 * l >= 16 && k0 >= 4 * ts->d.kc) {
            double g0 = turb__s_table_eval(&f->fine_S[j], k0) * k0;
            if (g0 * (8 / l) * sqrt(2 / (TURB_PI * k0 * l)) / (4 * TURB_PI) < 1e-9) break;
        }
        width = fmax(0.2 * k0, step);
        if (l > 0) width = fmin(width, TURB_PI / l);
        if (k0 < ts->d.kc && k0 + width > ts->d.kc) width = ts->d.kc - k0;
        double k1 = fmin(k0 + width, b), h = 0.5 * (k1 - k0);
        for (int i = 0; i < NG; ++i) {
            double k = k0 + h * (x[i] + 1), g = turb__s_table_eval(&f->fine_S[j], k) * (1 - turb__lowpass(k, ts->d.kc, ts->d.tier.beta, ts->d.tier.alpha)) * k;
            double J0 = l > 0 ? j0(k * l) : 1, J2 = l > 0 ? jn(2, k * l) : 0;
            out[0] += w[i] * h * g * (J0 - J2), out[1] += w[i] * h * g * (J0 + J2);
        }
    }
    out[0] /= 4 * TURB_PI, out[1] /= 4 * TURB_PI;
}

/* E[2 j + part]: each layer's two envelopes at dt, shared by the realised and the theory
 * of one lag (each is a mean over a screen's life, O(T)). */
static void envelopes(const turb__flow *f, int64_t dt, double *E)
{
    for (int j = 0; j < f->n; ++j)
        E[2 * j] = turb__flow_envelope(f, TURB_FLOW_FINE, j, dt), E[2 * j + 1] = turb__flow_envelope(f, TURB_FLOW_COARSE, j, dt);
}

static turb_status realised_one(const turb__two_scale *ts, int vx, int vy, int64_t dt, const double *E, double *scratch,
                                double C[3])
{
    const turb__flow *f = ts->flow;
    const turb__ts_design *d = &ts->d;
    int side = ts->side, J = (side - 1) / 2, s = d->s, N = d->N;
    double kx_bar[WIN], ky_bar[WIN];
    int mx_lo = mean_taps(vx, s, kx_bar), my_lo = mean_taps(vy, s, ky_bar);
    C[0] = C[1] = C[2] = 0;
    for (int j = 0; j < f->n; ++j) {
        double Ef = E[2 * j], Ec = E[2 * j + 1];
        double dx = f->layers.L[j].shift_x * (double)dt, dy = f->layers.L[j].shift_y * (double)dt, c[3] = {0, 0, 0};
        double *er = scratch, *ei = scratch + (d->Mhx > N ? d->Mhx : N) + side;
        /* rigid: the fine part's field is not periodic; beyond half its grid the kernel's
         * overlap is below its tail (flow_rigid.c), the periodic sum would recur */
        int gone = f->rigid && (fabs(vx - dx) > 0.5 * d->Mhx || fabs(vy - dy) > 0.5 * d->Mhy);
        if (Ef != 0 && !gone) {
            cos_sum(f->P_hi[j], d->Mhy, d->Mhx, 1.0 / d->Mhy, 1.0 / d->Mhx, -1, vy - dy, vx - dx, c, er, ei);
            /* the alias phase groups: sum_g P_g cos(k.(v - d tau) - 2 pi n_g.d tau) */
            turb__flow_alias_realised(f, j, vx - dx, vy - dy, dt, er, ei, c);
            for (int k = 0; k < 3; ++k) C[k] += Ef * c[k], c[k] = 0;
        }
        if (Ec == 0) continue;
        tap_sum(f->P_lo[j], N, N, 1.0 / ((double)N * s), 1.0 / ((double)N * s), -1, my_lo, mx_lo, ky_bar, kx_bar, s, dy,
                dx, c, er);
        tap_sum(f->wP[j], side, side, 1.0 / d->M2, 1.0 / d->M2, J, my_lo, mx_lo, ky_bar, kx_bar, s, dy, dx, c, er);
        for (int k = 0; k < 3; ++k) C[k] += Ec * c[k];
    }
    return TURB_OK;
}

turb_status turb__flow_space_time(const void *state, size_t n, const int *lag_x, const int *lag_y, const int64_t *dt,
                                  double *realised, double *theory)
{
    const turb__two_scale *ts = state;
    const turb__flow *f = ts->flow;
    if (!f) return turb__fail(TURB_ERR_INVALID_ARG, "plan: created without opts.wind, it has no space-time covariance");
    if (realised && !f->P_hi[0])
        return turb__fail(TURB_ERR_INTERNAL, "frozen-flow plan: the layers' spectra are not kept");
    const turb__ts_design *d = &ts->d;
    size_t len = (size_t)(d->Mhx > d->N ? d->Mhx : d->N) + (size_t)ts->side;
    double *scratch = malloc(sizeof(double) * 4 * len); /* cos_sum: 2 len, tap_sum: 4 len */
    if (!scratch) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (space-time covariance)");
    turb_status st = TURB_OK;
    double fthd = f->layers.p.f_theta_d_px;
    for (size_t i = 0; i < n && st == TURB_OK; ++i) {
        double E[2 * TURB_FLOW_MAX_LAYERS];
        envelopes(f, dt[i], E);
        if (realised) {
            double C[3];
            st = realised_one(ts, lag_x[i], lag_y[i], dt[i], E, scratch, C);
            realised[4 * i] = C[0], realised[4 * i + 1] = realised[4 * i + 2] = C[1], realised[4 * i + 3] = C[2];
        }
        if (theory && st == TURB_OK) {
            double b[3] = {0, 0, 0};
            for (int j = 0; j < f->n && st == TURB_OK; ++j) {
                double Ef = E[2 * j], Ec = E[2 * j + 1];
                double vx = lag_x[i] - f->layers.L[j].shift_x * (double)dt[i];
                double vy = lag_y[i] - f->layers.L[j].shift_y * (double)dt[i], r = hypot(vx, vy), bp = 1, bq = 1;
                if (Ef == 0 && Ec == 0) continue;
                if (r > 0 && (st = turb__corr_eval(f->layers.m[j], r / fthd, &bp, &bq))) break;
                double cf[2] = {0, 0};
                if (Ef != Ec) fine_cov(ts, j, r, cf);
                /* Eq. (30), for the whole layer weighted E_c and its fine part E_f - E_c */
                double par = Ec * bp + (Ef - Ec) * cf[0], perp = Ec * bq + (Ef - Ec) * cf[1];
                double ux = r > 0 ? vx / r : 0, uy = r > 0 ? vy / r : 0, dd = perp - par, sh = f->layers.L[j].share;
                b[0] += sh * (perp - dd * ux * ux), b[1] += sh * (-dd * ux * uy), b[2] += sh * (perp - dd * uy * uy);
            }
            theory[4 * i] = b[0], theory[4 * i + 1] = theory[4 * i + 2] = b[1], theory[4 * i + 3] = b[2];
        }
    }
    free(scratch);
    return st;
}
