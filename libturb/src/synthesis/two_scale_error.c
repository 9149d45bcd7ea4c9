/* The exact realised covariance of the two-scale method: the field is linear
 * in Gaussian noise, so its covariance is a sum over the spectra it uses --
 * computed at every lag inside the image and every sub-cell position (the
 * interpolated part is cyclostationary with period s; docs/two_scale.md, 4). */
#define _POSIX_C_SOURCE 200809L
#include "synthesis/two_scale.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>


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
int turb__ts_lag_kernel(int a, int v, int s, double K[7])
{
    double w1[4], w2[4];
    int i1 = turb__bspline3_weights((double)a / s, w1), i2 = turb__bspline3_weights((double)(a + v) / s, w2);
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
                for (int vx = 0; vx < W; ++vx) m0x[vx] = turb__ts_lag_kernel(ax, vx, s, Kx + 7 * vx);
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
                int m0y = turb__ts_lag_kernel(ay, vy, s, Ky) + Ly;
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

turb_status turb__ts_measure(void *state, const turb_correlation_table *tab, turb_plan_info *info, float **cov)
{
    turb__two_scale *ts = state;
    const turb__ts_model *m = ts->m;
    const turb__ts_design *d = &m->d;
    int H = ts->env.H, W = ts->env.W, s = d->s, N = d->N, side = m->side;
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
    float *cv = malloc((size_t)(2 * W - 1) * H * 3 * sizeof(float));
    turb_status st = TURB_OK;
    if (!g || !gl || !Chi || !Gam || !bp || !bq || !u2 || !uxy2 || !eta || !R || !M.mean || !M.T || !M.Tmean ||
        !cv) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (realised covariance)");
        goto out;
    }
    struct timespec tp[6];
    clock_gettime(CLOCK_MONOTONIC, &tp[0]);
    /* high part: C_hi(v) = sum_j P_hi(j) cos(k_j . v), one inverse DFT */
    for (size_t c = 0; c < cells; ++c)
        for (int a = 0; a < 3; ++a) g[(a * cells + c) * 2] = m->P_hi[3 * c + a];
    if ((st = turb__fft2_double(ts->env.ctx, d->Mhy, d->Mhx, 3, g, TURB_FFT_BACKWARD)) != TURB_OK) goto out;
    for (int a = 0; a < 3; ++a)
        for (int vy = 0; vy < H; ++vy)
            for (int vx = 0; vx < W; ++vx)
                Chi[a * HW + (size_t)vy * W + vx] = g[(a * cells + (size_t)(vy % d->Mhy) * d->Mhx + vx % d->Mhx) * 2];
    /* coarse coefficients: Gamma(m) = IDFT of P_lo + sum_waves P_w cos(k_w . m s) */
    for (size_t c = 0; c < nc; ++c)
        for (int a = 0; a < 3; ++a) gl[(a * nc + c) * 2] = m->P_lo[3 * c + a];
    if ((st = turb__fft2_double(ts->env.ctx, N, N, 3, gl, TURB_FFT_BACKWARD)) != TURB_OK) goto out;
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
    double fthd = ts->env.params->f_theta_d_px;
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
    if (ts->env.prof->on) {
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
            float *o = cv + 3 * ((size_t)vy * (2 * W - 1) + vx + W - 1);
            o[0] = (float)(M.mean[i] * inv);
            o[1] = (float)((vx < 0 ? -1 : 1) * M.mean[HW + i] * inv);
            o[2] = (float)(M.mean[2 * HW + i] * inv);
        }
    info->covariance_error = fmax(M.max_err, M.var_err);
    info->variance_error = M.var_err;
    info->cross_error = M.cross_max;
    size_t len = strlen(ts->report);
    snprintf(ts->report + len, sizeof ts->report - len,
             "; measured exactly over all %d sub-cell positions and %d x %d lags: covariance error %.3g "
             "(lag (%d, %d), position (%d, %d)), variance error %.3g",
             s * s, H, W, M.max_err, M.worst_vx, M.worst_vy, M.worst_ax, M.worst_ay, M.var_err);
    *cov = cv;
    cv = NULL;
out:
    free(cv);
    free(g), free(gl), free(Chi), free(Gam), free(bp), free(bq), free(u2), free(uxy2), free(eta), free(R), free(M.mean);
    free(M.T), free(M.Tmean);
    return st;
}

