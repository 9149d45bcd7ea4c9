/* Host-only double-precision physics (physics/): quadrature, the AA variance,
 * the correlation model and its spectrum, optics, frozen-flow layers. No
 * OpenCL header may be included here (scripts/check_layers.py). */
#ifndef TURB_PHYSICS_H
#define TURB_PHYSICS_H

#include "core/errors.h"

/* Kolmogorov's phase constants (optics.c has their derivation): D_phi(r) = C_688 (r / r0)^(5/3) and
 * r0^(-5/3) = (K_PHI / C_688) k^2 \int Cn^2 w dz ("6.88", "2.91" and "0.423"). */
#define TURB_K_PHI 2.9143807774650979
#define TURB_C_688 6.8838771822938116

/* n-point Gauss-Legendre nodes x and weights w on [-1, 1], to rounding (quadrature.c). */
void turb__gauss_legendre(int n, double *x, double *w);

/* ---- Angle-of-arrival variance (aa_variance.c) ---- */
/* gamma(q) of Eq. (3), corrected reading; q >= 0 finite (caller validates). */
double turb__gamma_q(double q);
/* X(q) = zeta^(1/6) 2F1(1/6,17/6;23/6;1-zeta), zeta = j pi (beta q)^2/2 (Eq. 3). */
void turb__gamma_X(double q, double *re, double *im);

/* ---- Correlation functions and spectrum (correlation.c) ----
 * The weight w(xi) of Eq. (13) is Cn^2(L xi) Q(xi), Q = (1-xi)^(5/3) (Eq. 12).
 * G(s) = \int_0^1 w(xi) H(s/m) / m dxi, m(xi) = 2 xi (1-xi), is the xi-integrated
 * H of Eq. (14): swapping the order of the integrals of Eq. (13) and
 * substituting s = m kappa gives
 *   numerator of b_par,perp(eta) = \int_0^inf G(s) [J0(eta s) -/+ J2(eta s)] ds. */
typedef struct turb__corr_model turb__corr_model;

/* profile == NULL: constant Cn^2. Otherwise n_profile samples, linear interpolation. */
turb_status turb__corr_model_create(double rho, const double *profile, int n_profile,
                                    turb__corr_model **out);
/* The same for a path geometry (TURB_GEOMETRY_*, docs/geometry.md), restricted to the
 * path interval [xi_a, xi_b] (a layer, layers.c; [0, 1] = the whole path). A layer's
 * N0 is its part of the whole path's, so the b of its model is normalised to 1 at 0
 * and its variance share is N0(layer) / N0(path). */
turb_status turb__corr_model_create_ex(double rho, const double *profile, int n_profile, int geometry,
                                       double xi_a, double xi_b, turb__corr_model **out);
/* The spherical geometry, whole path, with each layer's first-order wave-optics (Rytov)
 * phase filter at Fresnel number q (docs/geometry.md, "Limit of the model near the
 * object"); q in [RYTOV_Q_MIN, RYTOV_Q_MAX], or +inf: the geometric form bit for bit.
 * Its layer functions (turb__corr_IH_xi) stay geometric: not for frozen-flow layers. */
turb_status turb__corr_model_create_rytov(double rho, double q, const double *profile, int n_profile,
                                          turb__corr_model **out);
/* turb_correlation_table_create_geom with the Rytov filter at q (+inf: none). */
turb_status turb__correlation_table_create_q(turb_geometry geometry, double rho, double q, const double *profile,
                                             int n_profile, double eta_max, double tolerance,
                                             turb_correlation_table **out);
/* The table of an existing model m (its rho given), as turb_correlation_table_create_geom
 * makes it from the same model: the same nodes, the same bits. */
turb_status turb__correlation_table_of_model(const turb__corr_model *m, double rho, double eta_max, double tolerance,
                                             turb_correlation_table **out);
/* The wind of a profile of n samples (xi, vx, vy) at xi: linear between the samples, constant
 * beyond the ends (layers.c). */
void turb__wind_at(const double *wind, int n, double xi, double *vx, double *vy);
/* Separation at the layer per unit angle, / L, for the geometry (layer image speeds). */
double turb__geom_layer_scale(int geometry, double xi);
/* \int_a^b w dxi (exact), and \int H_xi dkappa at xi (the geometry's H, Eq. 13 at eta = 0). */
double turb__corr_w_integral(const turb__corr_model *m, double a, double b);
double turb__corr_w(const turb__corr_model *m, double xi);
double turb__corr_IH_xi(const turb__corr_model *m, double xi);
void turb__corr_model_destroy(turb__corr_model *m);
/* N0 = \int_0^inf G(s) ds (the denominator of Eq. 13). */
double turb__corr_norm(const turb__corr_model *m);
/* G(s) for s >= 0. */
double turb__corr_G(const turb__corr_model *m, double s);
/* c_inf: b_perp(eta) -> c_inf/eta as eta -> inf; c_inf = 2 G(0) / N0. */
double turb__corr_c_inf(const turb__corr_model *m);
/* b_par, b_perp at one eta >= 0, absolute error <= 1e-8. */
turb_status turb__corr_eval(const turb__corr_model *m, double eta, double *b_par, double *b_perp);
/* b_par, b_par', b_perp, b_perp' at eta > 0 through a plan that shares the
 * Bessel values of the transform between all eta <= eta_max (tables). */
typedef struct turb__corr_plan turb__corr_plan;
turb_status turb__corr_plan_create(const turb__corr_model *m, double eta_max, turb__corr_plan **out);
void turb__corr_plan_destroy(turb__corr_plan *pl);
void turb__corr_eval4_plan(const turb__corr_model *m, const turb__corr_plan *pl, double eta, double out[4]);
/* Scalar spectrum S(k) (k in rad/px) for this model, see turb_spectrum(). */
double turb__corr_spectrum(const turb__corr_model *m, double f_theta_d_px, double k);
/* Checks the arguments of turb_spectrum* (spectrum.c): f theta_D > 0, n wavenumbers k >= 0. */
turb_status turb__spectrum_args(double f_theta_d_px, size_t n, const double *k, const double *S);

/* ---- Optics of blur (optics.c) ---- */
/* One value of turb_mtf for derived params p and their optics o (no validation of nu). */
turb_status turb__mtf_eval(const turb_params *p, const turb_optics *o, turb_mtf_kind kind, turb_atmosphere model,
                           double nx, double ny, double *out);

/* Frozen-flow layers (layers.c): the path cut into n intervals of equal weight,
 * each with its turb_layer description and, if keep_models, its correlation model
 * restricted to the interval (the spectra of the layers sum to the path's). p: the
 * derived params. */
typedef struct {
    int n;
    turb_layer *L;
    turb__corr_model **m;
    turb_params p;
    /* prescribed rows (turb__layer_set_build_rows): the largest |shift| [px/frame] over every row,
     * built or beyond the path, so that plans sharing one row table share the grids' margins;
     * 0 for the derived layers */
    double shift_max_x, shift_max_y;
} turb__layer_set;
turb_status turb__layer_set_build(const turb_params *params, turb_geometry geometry, int n_layers, const double *wind,
                                  int n_wind, double frame_rate, int keep_models, turb__layer_set *s);
/* The layers of opts.flow_layers (turb.h): the rows in the path, with their intervals and
 * shifts as given (frozen flow with depth, docs/depth.md, "Frozen flow with depth"). */
turb_status turb__layer_set_build_rows(const turb_params *params, turb_geometry geometry, int n_rows,
                                       const double *rows, const double *wind, int n_wind, double frame_rate,
                                       int keep_models, turb__layer_set *s);
/* The rows' checks, each bad value named. */
turb_status turb__check_flow_layers(const double *rows, int n_rows);
void turb__layer_set_free(turb__layer_set *s);
/* wind samples (xi, vx, vy) as turb_layers takes them. */
turb_status turb__check_wind(const double *wind, int n_wind);

#endif
