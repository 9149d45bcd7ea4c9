/* Scalar spectrum S(k) of the curl-free distortion field.
 *
 * The field has the rank-one spectral matrix S(|k|) khat khat^T. In the
 * convention C(v) = (2 pi)^-2 \int S(k) khat khat^T e^{i k.v} d^2k, the angular
 * integrals \int cos^2(phi) e^{i x cos phi} dphi = pi [J0(x) - J2(x)] (sin^2: +)
 * give C_par,perp(r) = (1/(4 pi)) \int_0^inf S(k) k [J0(kr) -/+ J2(kr)] dk.
 * Matching Eq. (13) with eta = r / (f theta_D) (Eq. 17) and s = k f theta_D:
 *   S(k) = (4 pi / N0) (f theta_D / k) G(k f theta_D),
 * so C_par,perp(r) = b_par,perp(r / f theta_D) and C(0) = I (unit variance per
 * component, since \int G = N0). As k -> 0, S ~ 2 pi c_inf f theta_D / k: the
 * 1/eta tail of b_perp makes S singular at k = 0, where we return +inf.
 */
#include "physics/physics.h"

turb_status turb_spectrum(double rho, double f_theta_d_px, size_t n, const double *k, double *S)
{
    return turb_spectrum_geom(TURB_GEOMETRY_PAPER, rho, f_theta_d_px, n, k, S);
}

/* The arguments of the spectrum's entry points: f theta_D > 0, and n wavenumbers k >= 0. */
turb_status turb__spectrum_args(double f_theta_d_px, size_t n, const double *k, const double *S)
{
    turb_status st;
    if ((st = turb__check_positive(f_theta_d_px, "f_theta_d_px"))) return st;
    if (n > 0 && ((st = turb__check_ptr(k, "k")) || (st = turb__check_ptr(S, "S")))) return st;
    for (size_t i = 0; i < n; i++)
        if (!isfinite(k[i]) || !(k[i] >= 0))
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "k[%zu] = %g: the wavenumber [rad/px] must be finite and >= 0", i, k[i]);
    return TURB_OK;
}

turb_status turb_spectrum_geom(turb_geometry geometry, double rho, double f_theta_d_px, size_t n,
                               const double *k, double *S)
{
    turb_status st;
    if ((st = turb__spectrum_args(f_theta_d_px, n, k, S))) return st;
    turb__corr_model *m;
    if ((st = turb__corr_model_create_ex(rho, NULL, 0, (int)geometry, 0.0, 1.0, &m))) return st;
    for (size_t i = 0; i < n; i++) S[i] = turb__corr_spectrum(m, f_theta_d_px, k[i]);
    turb__corr_model_destroy(m);
    return TURB_OK;
}

double turb__corr_spectrum(const turb__corr_model *m, double f_theta_d_px, double k)
{
    if (!(k >= 0) || !(f_theta_d_px > 0)) return NAN;
    if (k == 0) return INFINITY;
    double s = k * f_theta_d_px;
    return 4.0 * 3.14159265358979323846 / turb__corr_norm(m) * (f_theta_d_px / k) *
           turb__corr_G(m, s);
}
