/* Spectral numerics shared by the synthesis methods (spectral.h). */
#include "synthesis/spectral.h"

#include <stdlib.h>

/* The grid needs S at millions of |k| values and S is smooth in log k (power
 * laws at both ends, NOTES.md: S ~ 2 pi c f theta_D / k at k -> 0). */
turb_status turb__s_table_build(turb__s_table *t, const turb__corr_model *m, double fthd, double k_lo, double k_hi)
{
    t->n = 2048;
    t->lk0 = log(k_lo) - 0.01;
    t->dlk = (log(k_hi) + 0.01 - t->lk0) / (t->n - 3);
    t->lk0 -= t->dlk;
    t->ls = malloc(sizeof(double) * t->n);
    if (!t->ls) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (spectrum table)");
    t->model = m;
    t->fthd = fthd;
    for (int i = 0; i < t->n; ++i) {
        double s = turb__corr_spectrum(m, fthd, exp(t->lk0 + i * t->dlk));
        t->ls[i] = log(s > 1e-300 ? s : 1e-300);
    }
    return TURB_OK;
}

void turb__s_table_free(turb__s_table *t)
{
    free(t->ls);
    t->ls = NULL;
}

double turb__s_table_eval(const turb__s_table *t, double k)
{
    double u = (log(k) - t->lk0) / t->dlk;
    int i = (int)floor(u);
    if (i < 1 || i > t->n - 3) return turb__corr_spectrum(t->model, t->fthd, k);
    double f = u - i;
    const double *y = t->ls + i - 1;
    /* Where S underflowed to 0 the log table has a cliff; a cubic through it
     * would overshoot, so interpolate linearly there (S is negligible). */
    if (y[0] < -600 || y[3] < -600) return exp(y[1] + f * (y[2] - y[1]));
    double v = y[1] + 0.5 * f * (y[2] - y[0] + f * (2 * y[0] - 5 * y[1] + 4 * y[2] - y[3] +
                                                   f * (3 * (y[1] - y[2]) + y[3] - y[0])));
    return exp(v);
}

void turb__cell_power(const turb__s_table *t, double cx, double cy, double hx, double hy, int split, double P[3])
{
    double gx[4], gw[4];
    turb__gauss_legendre(4, gx, gw);
    P[0] = P[1] = P[2] = 0;
    for (int a = 0; a < split; ++a)
        for (int b = 0; b < split; ++b) {
            double ox = cx - hx + (2 * a + 1) * hx / split, oy = cy - hy + (2 * b + 1) * hy / split;
            double sx = hx / split, sy = hy / split;
            for (int i = 0; i < 4; ++i)
                for (int j = 0; j < 4; ++j) {
                    double kx = ox + sx * gx[i], ky = oy + sy * gx[j];
                    double k2 = kx * kx + ky * ky;
                    double w = gw[i] * gw[j] * sx * sy * turb__s_table_eval(t, sqrt(k2)) / k2;
                    P[0] += w * kx * kx;
                    P[1] += w * kx * ky;
                    P[2] += w * ky * ky;
                }
        }
    for (int c = 0; c < 3; ++c) P[c] /= TURB_TWO_PI * TURB_TWO_PI;
}

double turb__origin_power(const turb__s_table *t, double h)
{
    /* 8 symmetric triangles: phi in [0, pi/4], k in [0, h / cos phi]; 16-point
     * Gauss-Legendre in each variable (S(k) k is finite at 0). */
    double x[16], w[16];
    turb__gauss_legendre(16, x, w);
    double total = 0;
    for (int i = 0; i < 16; ++i) {
        double phi = (x[i] + 1) * (TURB_PI / 8), kmax = h / cos(phi);
        double inner = 0;
        for (int j = 0; j < 16; ++j) {
            double k = (x[j] + 1) * kmax / 2;
            inner += w[j] * turb__s_table_eval(t, k) * k;
        }
        total += w[i] * (TURB_PI / 8) * inner * kmax / 2;
    }
    /* 8 triangles; trace split equally between xx and yy. */
    return 8 * total / (TURB_TWO_PI * TURB_TWO_PI) / 2;
}

int turb__alias_rings(const turb__s_table *t, double fthd, double tol)
{
    for (int n = 0; n < 64; ++n) {
        /* trapezoid rule on a geometric grid from K to well past the spectrum's
         * cut-off ~1/(f theta_D) */
        double K = TURB_PI * (2 * n + 1), kend = fmax(400.0 / fthd, 4 * K), tail = 0;
        const int np = 4000;
        double r = log(kend / K) / (np - 1), k0 = K, f0 = turb__s_table_eval(t, K) * K;
        for (int i = 1; i < np; ++i) {
            double k1 = K * exp(r * i), f1 = turb__s_table_eval(t, k1) * k1;
            tail += 0.5 * (f0 + f1) * (k1 - k0);
            k0 = k1, f0 = f1;
        }
        if (tail / (4 * TURB_PI) < tol * 1e-2) return n;
    }
    return 64;
}

void turb__sqrt2x2(const double P[3], double F[3], int *clipped)
{
    double det = P[0] * P[2] - P[1] * P[1], tr = P[0] + P[2];
    if (det < 0) {
        if (clipped) ++*clipped;
        det = 0;
    }
    double s = sqrt(det), t2 = tr + 2 * s;
    if (!(t2 > 0)) {
        F[0] = F[1] = F[2] = 0;
        return;
    }
    double t = sqrt(t2);
    F[0] = (P[0] + s) / t;
    F[1] = P[1] / t;
    F[2] = (P[2] + s) / t;
}

void turb__rank_one_factor(const double P[3], double f[2])
{
    f[0] = sqrt(fmax(P[0], 0));
    f[1] = copysign(sqrt(fmax(P[2], 0)), P[1]);
}

void turb__target_cov(double bpar, double bperp, double vx, double vy, double C[3])
{
    double r2 = vx * vx + vy * vy;
    if (r2 == 0) {
        C[0] = C[2] = 1;
        C[1] = 0;
        return;
    }
    double B = bperp - bpar;
    C[0] = bperp - B * vx * vx / r2;
    C[1] = -B * vx * vy / r2;
    C[2] = bperp - B * vy * vy / r2;
}

int turb__wrap(int j, int M) { return j < (M + 1) / 2 ? j : j - M; }

int turb__bspline3_weights(double t, double w[4])
{
    double i = floor(t), f = t - i;
    w[0] = (1 - f) * (1 - f) * (1 - f) / 6;
    w[1] = (4 - 6 * f * f + 3 * f * f * f) / 6;
    w[2] = (1 + 3 * f + 3 * f * f - 3 * f * f * f) / 6;
    w[3] = f * f * f / 6;
    return (int)i - 1;
}

/* 2x2 filter F = sigma P^(1/2) per cell as float4; values below 1e-12 of the
 * largest are zeroed (they carry < 1e-24 of the power and would only produce
 * float32 denormals in the FFT). */
float *turb__filters_2x2(const double *P, size_t n, double sigma)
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

/* Smooth step 0 -> 1 on t in [0, 1]: alpha > 0 the rescaled erf step, 0 the
 * raised cosine. */
static double step(double t, double alpha)
{
    if (t <= 0) return 0;
    if (t >= 1) return 1;
    if (alpha > 0) return 0.5 + 0.5 * erf(alpha * (2 * t - 1)) / erf(alpha);
    return 0.5 - 0.5 * cos(TURB_PI * t);
}

/* w(k): 1 below beta kc, 0 above kc. */
double turb__lowpass(double k, double kc, double beta, double alpha)
{
    return 1.0 - step((k - beta * kc) / ((1 - beta) * kc), alpha);
}
