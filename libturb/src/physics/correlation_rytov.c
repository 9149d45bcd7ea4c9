/* The spherical geometry with first-order wave optics near the object (docs/geometry.md,
 * "Limit of the model near the object"): public entry points of the Rytov-filtered
 * model. The filter itself lives in G_direct_sph (correlation.c):
 *   G(s) = \int_0^inf w(xi) H_xi(kappa) cos^2(kappa s / (2 pi q^2)) 2 kappa / (s + 2 kappa)^2 dkappa,
 * xi = s / (s + 2 kappa), the layer's Rytov phase filter cos^2(K^2 r_F^2 / (4 pi)),
 * r_F^2 = lambda L xi (1 - xi), K = kappa / R', R' = (1 - xi) D / 2, q = D / sqrt(lambda L).
 *
 * Normalisation: b is divided by N0 = \int G of the filtered kernel, so b(0) = 1 and the
 * variance stays sigma^2 of Eq. (1)/(3), whose gamma(q) already carries the same factor
 * (tests/python/reference_gamma.py). N0(q) / N0(inf) is the share of the geometric Z-tilt
 * variance the filter keeps (docs/geometry.md compares it with gamma(q) / gamma(inf)).
 *
 * Tail bound of the oscillating half (RYTOV_OMEGA_CUT, RYTOV_OMEGA_S_CUT): with cos^2 = (1 + cos omega kappa)/2
 * and omega = s / (pi q^2), G_osc(s) = \int f_s(kappa) cos(omega kappa) dkappa where
 * f_s ~ a2 kappa^2 + a3 kappa^3 + ... at kappa = 0 and f_s is smooth on the scale of J2^2
 * and of s beyond. The kappa^2 term has no endpoint contribution (Gamma(3) cos(3 pi / 2) =
 * 0), so G_osc = O(6 a3 / omega^4) + the jump of the truncated H at kappa_max (< 3e-10 G).
 * Measured (rho = 4, q = 1.62, dense Gauss-Legendre): |G_osc / G| = 4.6e-6 at omega = 12,
 * 1.7e-8 at 36, 2.5e-10 at 121; the cut at 64 drops < 2e-9 of G where G < 1e-7 G(0.3).
 * At small q the cut falls at small s, where f_s varies on the scale kappa ~ s: there
 * omega s >= 800 is needed as well (q = 0.1, rho = 4: 2e-8 of G at the cut; 7e-6 at
 * omega = 64 alone). The cut is a breakpoint of G's pieces. */
#include "physics/correlation_internal.h"

static turb_status check_q(double q)
{
    if (isnan(q) || !((q >= RYTOV_Q_MIN && q <= RYTOV_Q_MAX) || q == INFINITY))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "q = %g: the Fresnel number D / sqrt(lambda L) (Eq. 2) must be in [%g, %g] or +inf "
                          "(geometric optics)",
                          q, RYTOV_Q_MIN, RYTOV_Q_MAX);
    return TURB_OK;
}

turb_status turb_correlation_rytov(double rho, double q, const double *profile, int n_profile, size_t n,
                                   const double *eta, double *b_par, double *b_perp)
{
    turb_status st;
    if ((st = check_q(q))) return st;
    if (q == INFINITY)
        return turb_correlation_geom(TURB_GEOMETRY_SPHERICAL, rho, profile, n_profile, n, eta, b_par, b_perp);
    if (n == 0) return TURB_OK;
    if ((st = turb__check_ptr(eta, "eta")) || (st = turb__check_ptr(b_par, "b_par")) ||
        (st = turb__check_ptr(b_perp, "b_perp")))
        return st;
    for (size_t i = 0; i < n; i++)
        if (!isfinite(eta[i]) || !(eta[i] >= 0))
            return turb__fail(TURB_ERR_INVALID_ARG, "eta[%zu] = %g: must be finite and >= 0", i, eta[i]);
    turb__corr_model *m;
    if ((st = turb__corr_model_create_rytov(rho, q, profile, profile ? n_profile : 0, &m))) return st;
    for (size_t i = 0; i < n && st == TURB_OK; i++) st = turb__corr_eval(m, eta[i], b_par + i, b_perp + i);
    turb__corr_model_destroy(m);
    return st;
}

turb_status turb_correlation_table_create_rytov(double rho, double q, const double *profile, int n_profile,
                                                double eta_max, double tolerance, turb_correlation_table **out)
{
    turb_status st;
    if (out) *out = NULL;
    if ((st = check_q(q))) return st;
    return turb__correlation_table_create_q(TURB_GEOMETRY_SPHERICAL, rho, q, profile, n_profile, eta_max,
                                            tolerance, out);
}

turb_status turb_spectrum_rytov(double rho, double q, double f_theta_d_px, size_t n, const double *k, double *S)
{
    turb_status st;
    if ((st = check_q(q))) return st;
    if (q == INFINITY) return turb_spectrum_geom(TURB_GEOMETRY_SPHERICAL, rho, f_theta_d_px, n, k, S);
    if ((st = turb__spectrum_args(f_theta_d_px, n, k, S))) return st;
    turb__corr_model *m;
    if ((st = turb__corr_model_create_rytov(rho, q, NULL, 0, &m))) return st;
    for (size_t i = 0; i < n; i++) S[i] = turb__corr_spectrum(m, f_theta_d_px, k[i]);
    turb__corr_model_destroy(m);
    return TURB_OK;
}
