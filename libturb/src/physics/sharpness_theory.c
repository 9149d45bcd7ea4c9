/* The sharpness correlation to second order in the tilt-removed pupil phase (docs/blur.md, "The
 * breathing field"; the numpy form of the same derivation is tests/reference/sharpness_theory.py,
 * and both are checked against the layered Monte Carlo of tests/reference/layered_pupil.py).
 *
 * Sharpness s = sum_u PSF(u) g(u - c), g = exp(-|u|^2 / 2R^2), R = lambda / (2 r0), c the
 * centroid. By Parseval, in pupil lags rho = lambda f nu,
 *   s = (pi / (2 r0^2)) int d^2rho exp(-(pi^2 / 2) (rho / r0)^2) OTF_c(rho),
 * and to second order in phi (the pupil phase less piston and tilt) the real part of the OTF is
 * OTF_0(rho) - (1/2A) int P(x) P(x + rho) (phi(x) - phi(x + rho))^2 dx; the odd first-order part
 * integrates to 0 against the even weight. So s = s_0 - phi^T M phi over the pupil samples, and for
 * a Gaussian phase Cov(s_1, s_2) = 2 tr(M C_12 M C_21), C_12 the cross-covariance of the two
 * directions' residual phases. The path is cut into equal-length segments, each a thin screen of
 * pupil-plane Fried parameter r0_j (r0_j^{-5/3} = 0.423 k^2 int_j Cn^2 (1 - z/L)^{5/3} dz, the
 * spherical-wave weight) read at x + t_j L theta in pupil units, t_j^{5/3} = int_j Cn^2 z^{5/3} dz
 * / int_j Cn^2 (1 - z/L)^{5/3} dz (the layered model then has the scene's r0 and theta0); the
 * layer moves by v dt in its own plane, v dt (1 + t_j) in pupil units, with the wind at its own
 * distance. Then C_12 = Pi (-1/2 sum_j D_j(x - y + s_j)) Pi with D_j = 6.88 (r / r0_j)^{5/3} and
 * Pi the projector removing piston and tilt, and tr(M Pi C0 Pi M Pi C0^T Pi) = tr(Mp C0 Mp C0^T),
 * Mp = Pi M Pi. A pixel-wide source averages 2 x 2 sub-directions, so its covariance is the mean
 * over the 16 pairs of sub-directions.
 *
 * Only the correlation is used: the second order overstates the variance itself where D/r0 is a
 * few (long focal: CV 0.14 against the Monte Carlo's 0.078), while its shape holds. */
#include "physics/sharpness_theory.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "physics/psf_scales.h"

#define SEGMENTS 12 /* equal-length screens: the layered reference's default cut */
#define SUB 2       /* sub-directions per axis of a pixel-wide source */

/* C = A B for n x n row-major matrices. */
static void matmul(int n, const double *A, const double *B, double *C)
{
    memset(C, 0, sizeof(double) * (size_t)n * n);
    for (int i = 0; i < n; ++i)
        for (int k = 0; k < n; ++k) {
            double a = A[(size_t)i * n + k];
            if (a == 0) continue;
            const double *b = B + (size_t)k * n;
            double *c = C + (size_t)i * n;
            for (int j = 0; j < n; ++j) c[j] += a * b[j];
        }
}

typedef struct {
    int np;                    /* pupil samples */
    double *x, *y;             /* their positions [m] */
    int *ix, *iy, ns;          /* their lattice indices, ns across, dx apart */
    double dx, *tab;           /* work: the phase covariance per lattice difference */
    double *Mp;                /* Pi M Pi */
    int nl;                    /* screens with Cn^2 > 0 */
    double t[SEGMENTS], r0[SEGMENTS], vx[SEGMENTS], vy[SEGMENTS];
    double L, px;              /* path [m], pixel angle [rad] */
    double *C0, *A, *B;        /* work */
} theory;

static void theory_free(theory *T)
{
    free(T->x), free(T->y), free(T->ix), free(T->iy), free(T->tab), free(T->Mp), free(T->C0), free(T->A), free(T->B);
}

/* 2 tr(Mp C0 Mp C0^T) for the image offset (ox, oy) px between the two sub-directions and the
 * screens moved by (vx, vy) dt. */
static double cov_of(theory *T, double ox, double oy, double dt)
{
    int n = T->np;
    double sx[SEGMENTS], sy[SEGMENTS], c[SEGMENTS], h = -0.5 * TURB_C_688;
    for (int j = 0; j < T->nl; ++j) {
        sx[j] = T->t[j] * T->L * ox * T->px + T->vx[j] * dt * (1 + T->t[j]);
        sy[j] = T->t[j] * T->L * oy * T->px + T->vy[j] * dt * (1 + T->t[j]);
        c[j] = h * pow(T->r0[j], -5.0 / 3);
    }
    /* x_a - x_b lies on the pupil lattice: one value per lattice difference (m, l), |m|, |l| < ns */
    int ns = T->ns, w = 2 * ns - 1;
    for (int l = -(ns - 1); l < ns; ++l)
        for (int m = -(ns - 1); m < ns; ++m) {
            double v = 0, ddx = m * T->dx, ddy = l * T->dx;
            for (int j = 0; j < T->nl; ++j) {
                double r2 = (ddx + sx[j]) * (ddx + sx[j]) + (ddy + sy[j]) * (ddy + sy[j]);
                v += r2 > 0 ? c[j] * pow(r2, 5.0 / 6) : 0;
            }
            T->tab[(size_t)(l + ns - 1) * w + m + ns - 1] = v;
        }
    for (int a = 0; a < n; ++a)
        for (int b = 0; b < n; ++b)
            T->C0[(size_t)a * n + b] = T->tab[(size_t)(T->iy[a] - T->iy[b] + ns - 1) * w + T->ix[a] - T->ix[b] + ns - 1];
    matmul(n, T->Mp, T->C0, T->A); /* Mp C0 */
    matmul(n, T->C0, T->Mp, T->B); /* C0 Mp = (Mp C0^T)^T */
    double tr = 0;
    for (size_t i = 0; i < (size_t)n * n; ++i) tr += T->A[i] * T->B[i];
    return 2 * tr;
}

/* The mean over the pairs of sub-directions (o1, o2): the offsets o2 - o1 per axis are -1/2, 0,
 * 1/2 px with multiplicities 1, 2, 1. */
static double cov_pixel(theory *T, double dx_px, double dy_px, double dt)
{
    static const double off[3] = {-0.5, 0.0, 0.5}, mult[3] = {1, 2, 1};
    double v = 0;
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) v += mult[a] * mult[b] * cov_of(T, dx_px + off[a], dy_px + off[b], dt);
    return v / (SUB * SUB * SUB * SUB);
}

static turb_status theory_make(const turb_params *p, const double *wind, int n_wind, theory *T)
{
    memset(T, 0, sizeof *T);
    double L = p->distance, D = p->aperture_m, k = 2 * TURB_PI / p->wavelength;
    T->L = L, T->px = p->pixel_pitch / p->focal_length;
    /* the segments: w and m53 by Gauss-Legendre on 8 panels of 8 nodes each */
    double gx[8], gw[8], wsum = 0;
    turb__gauss_legendre(8, gx, gw);
    for (int j = 0; j < SEGMENTS; ++j) {
        double w = 0, m53 = 0;
        for (int q = 0; q < 8; ++q) {
            double a = L * (j + q / 8.0) / SEGMENTS, b = L * (j + (q + 1) / 8.0) / SEGMENTS, hh = 0.5 * (b - a);
            for (int i = 0; i < 8; ++i) {
                double z = a + hh + hh * gx[i], cn2 = turb__cn2_at(p, z / L);
                w += gw[i] * hh * cn2 * pow(1 - z / L, 5.0 / 3);
                m53 += gw[i] * hh * cn2 * pow(z, 5.0 / 3);
            }
        }
        wsum += w;
        if (!(w > 0)) continue;
        double t = pow(m53 / w, 0.6) / L, xi = t / (1 + t), vx = 0, vy = 0;
        if (wind) turb__wind_at(wind, n_wind, xi, &vx, &vy);
        T->t[T->nl] = t, T->r0[T->nl] = pow(TURB_K_PHI / TURB_C_688 * k * k * w, -0.6), T->vx[T->nl] = vx, T->vy[T->nl] = vy;
        T->nl++;
    }
    if (!(wsum > 0)) return turb__fail(TURB_ERR_UNSUPPORTED, "sharpness theory: Cn^2 = 0 (no turbulence)");
    double r0 = pow(TURB_K_PHI / TURB_C_688 * k * k * wsum, -0.6);
    if (!(D / r0 <= SHARPNESS_THEORY_MAX_D_OVER_R0))
        return turb__fail(TURB_ERR_UNSUPPORTED, "sharpness theory: D/r0 = %.3g > %g (the pupil samples would not "
                          "resolve r0)", D / r0, SHARPNESS_THEORY_MAX_D_OVER_R0);
    /* pupil samples across (header) */
    int ns = (int)fmin(SHARPNESS_THEORY_PUPIL_MAX, fmax(SHARPNESS_THEORY_PUPIL_MIN, ceil(D / r0)));
    double dx = D / ns;
    int *idx = malloc(sizeof(int) * ns * ns);
    T->x = malloc(sizeof(double) * ns * ns), T->y = malloc(sizeof(double) * ns * ns);
    T->ix = malloc(sizeof(int) * ns * ns), T->iy = malloc(sizeof(int) * ns * ns);
    T->tab = malloc(sizeof(double) * (2 * ns - 1) * (2 * ns - 1)), T->ns = ns, T->dx = dx;
    if (!idx || !T->x || !T->y || !T->ix || !T->iy || !T->tab) {
        free(idx);
        return turb__fail(TURB_ERR_NO_MEMORY, "sharpness theory: out of host memory");
    }
    int n = 0;
    for (int iy = 0; iy < ns; ++iy)
        for (int ix = 0; ix < ns; ++ix) {
            double X = (ix - 0.5 * (ns - 1)) * dx, Y = (iy - 0.5 * (ns - 1)) * dx;
            idx[iy * ns + ix] = X * X + Y * Y <= 0.25 * D * D ? n : -1;
            if (idx[iy * ns + ix] >= 0) T->x[n] = X, T->y[n] = Y, T->ix[n] = ix, T->iy[n] = iy, n++;
        }
    T->np = n;
    size_t nn = (size_t)n * n;
    double *M = calloc(nn, sizeof(double)), *Pi = malloc(sizeof(double) * nn);
    T->Mp = malloc(sizeof(double) * nn), T->C0 = malloc(sizeof(double) * nn);
    T->A = malloc(sizeof(double) * nn), T->B = malloc(sizeof(double) * nn);
    if (!M || !Pi || !T->Mp || !T->C0 || !T->A || !T->B) {
        free(idx), free(M), free(Pi);
        return turb__fail(TURB_ERR_NO_MEMORY, "sharpness theory: out of host memory");
    }
    /* M: w(rho) (e_p - e_q)(e_p - e_q)^T for every pupil pair (x, x + rho) inside the pupil, w the
     * Gaussian weight of the sharpness in pupil lags (1.5e-5 at 1.5 r0: the lags beyond are left out) */
    int K = (int)fmin(ns - 1, ceil(1.5 * r0 / dx)); /* no pupil pair lies farther apart (weak turbulence) */
    for (int a = -K; a <= K; ++a)
        for (int b = -K; b <= K; ++b) {
            double w = exp(-(TURB_PI * TURB_PI / 2) * pow(hypot(a, b) * dx / r0, 2));
            if (w < 1e-5 || (a == 0 && b == 0)) continue;
            for (int iy = 0; iy < ns; ++iy)
                for (int ix = 0; ix < ns; ++ix) {
                    int pp = idx[iy * ns + ix], jy = iy + a, jx = ix + b;
                    if (pp < 0 || jy < 0 || jy >= ns || jx < 0 || jx >= ns || idx[jy * ns + jx] < 0) continue;
                    int q = idx[jy * ns + jx];
                    M[(size_t)pp * n + pp] += w, M[(size_t)q * n + q] += w;
                    M[(size_t)pp * n + q] -= w, M[(size_t)q * n + pp] -= w;
                }
        }
    free(idx);
    /* Pi = I - A (A^T A)^{-1} A^T, A = [1, x, y]: the least-squares piston and tilt */
    double G[3][3] = {{0}}, Gi[3][3];
    for (int i = 0; i < n; ++i) {
        double v[3] = {1, T->x[i], T->y[i]};
        for (int r = 0; r < 3; ++r)
            for (int s = 0; s < 3; ++s) G[r][s] += v[r] * v[s];
    }
    double det = G[0][0] * (G[1][1] * G[2][2] - G[1][2] * G[2][1]) - G[0][1] * (G[1][0] * G[2][2] - G[1][2] * G[2][0]) +
                 G[0][2] * (G[1][0] * G[2][1] - G[1][1] * G[2][0]);
    for (int r = 0; r < 3; ++r)
        for (int s = 0; s < 3; ++s) {
            int r1 = (s + 1) % 3, r2 = (s + 2) % 3, s1 = (r + 1) % 3, s2 = (r + 2) % 3;
            Gi[r][s] = (G[r1][s1] * G[r2][s2] - G[r1][s2] * G[r2][s1]) / det; /* adjugate: cofactor of (s, r) */
        }
    for (int i = 0; i < n; ++i) {
        double vi[3] = {1, T->x[i], T->y[i]};
        for (int j = 0; j < n; ++j) {
            double vj[3] = {1, T->x[j], T->y[j]}, v = 0;
            for (int r = 0; r < 3; ++r)
                for (int s = 0; s < 3; ++s) v += vi[r] * Gi[r][s] * vj[s];
            Pi[(size_t)i * n + j] = (i == j) - v;
        }
    }
    matmul(n, Pi, M, T->A);
    matmul(n, T->A, Pi, T->Mp);
    free(M), free(Pi);
    return TURB_OK;
}

turb_status turb__sharpness_theory_corr_lags(const turb_params *p, double dx_px, double dy_px, const double *wind,
                                             int n_wind, double dt_s, int nlags, double *corr)
{
    theory T;
    turb_status st = theory_make(p, wind, n_wind, &T);
    double v0 = st == TURB_OK ? cov_pixel(&T, 0, 0, 0) : 0;
    if (st == TURB_OK && !(v0 > 0))
        st = turb__fail(TURB_ERR_UNSUPPORTED, "sharpness theory: the sharpness variance is %g (no residual phase "
                        "within the sharpness radius at these pupil samples)", v0);
    for (int k = 0; k < nlags && st == TURB_OK; ++k) {
        double v = cov_pixel(&T, dx_px, dy_px, (k + 1) * dt_s);
        if (!isfinite(v))
            st = turb__fail(TURB_ERR_UNSUPPORTED, "sharpness theory: the covariance %d lags on is %g", k + 1, v);
        else
            corr[k] = v / v0;
    }
    theory_free(&T);
    return st;
}
