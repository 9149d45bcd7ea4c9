/* Spectral numerics shared by the synthesis methods (spectral.c): the
 * tabulated spectrum S(k), Gauss-Legendre quadrature, cell-integrated power,
 * the alias-ring search and 2x2 matrix roots. Depends on the correlation model
 * only. */
#ifndef TURB_SPECTRAL_H
#define TURB_SPECTRAL_H

#include "core/context.h"
#include "physics/physics.h"

/* S(k) tabulated in log-log on [k_lo, k_hi] with cubic (Catmull-Rom)
 * interpolation; outside the range the model is evaluated directly. */
typedef struct {
    double lk0, dlk;
    int n;
    double *ls;
    const turb__corr_model *model;
    double fthd;
} turb__s_table;
turb_status turb__s_table_build(turb__s_table *t, const turb__corr_model *m, double fthd, double k_lo, double k_hi);
double turb__s_table_eval(const turb__s_table *t, double k);
void turb__s_table_free(turb__s_table *t);

/* \int S(k) khat khat^T d^2k / (2 pi)^2 over the rectangle centred at (cx, cy)
 * with half-sides hx, hy (not containing the origin): 4x4 Gauss-Legendre per
 * axis on split x split sub-rectangles. */
void turb__cell_power(const turb__s_table *t, double cx, double cy, double hx, double hy, int split, double P[3]);
/* The same for the square [-h, h]^2 around the origin, per diagonal component
 * (the integral is isotropic): S ~ 1/k there, so integrated in polar form. */
double turb__origin_power(const turb__s_table *t, double h);

/* Alias rings the pixel grid must fold: the smallest n such that the variance
 * outside |k| > (2n + 1) pi, (1 / 4 pi) \int S k dk, is below tol / 100. */
int turb__alias_rings(const turb__s_table *t, double fthd, double tol);

/* Symmetric square root of a 2x2 PSD matrix (xx, xy, yy) (Eq. 39, Levinger);
 * det < 0 is clipped and counted in *clipped (may be NULL). */
void turb__sqrt2x2(const double P[3], double F[3], int *clipped);
/* f with f f^T = P for a rank-one (PSD, det ~ 0) 2x2 P. */
void turb__rank_one_factor(const double P[3], double f[2]);
/* Eq. 32-33 at lag v: C = b_perp I - (b_perp - b_par) vhat vhat^T. */
void turb__target_cov(double bpar, double bperp, double vx, double vy, double C[3]);
/* Signed frequency index of FFT index j on an axis of M points. */
int turb__wrap(int j, int M);

/* Cubic B-spline weights of nodes floor(t) - 1 .. floor(t) + 2 at coordinate t;
 * returns floor(t) - 1. */
int turb__bspline3_weights(double t, double w[4]);

/* The 2x2 filters sigma P^(1/2) of n cells (P: xx, xy, yy) as float4 (Fxx, Fxy, Fyy, 0),
 * values below 1e-12 of the largest zeroed; malloc'd, NULL without memory. */
float *turb__filters_2x2(const double *P, size_t n, double sigma);
/* w(k): 1 below beta kc, a smooth step to 0 at kc (alpha > 0: the rescaled erf step,
 * 0: the raised cosine). The two-scale method's split between its grids. */
double turb__lowpass(double k, double kc, double beta, double alpha);

#endif
