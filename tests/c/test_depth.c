/* turb_depth_covariance and turb_depth_spectrum through the public API: bad input is
 * named and writes nothing; equal ranges at the scene distance give the spherical
 * model (turb_correlation_geom, turb_spectrum_geom: independent code, checked against
 * a first-principles reference in tests/python/test_geometry.py); and the variance at a
 * range R < L with constant Cn^2 is Eq. (1) of the scene moved to R (params.c). */
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

int main(void)
{
    turb_params p;
    CHECK(turb_params_preset("fig10", &p) == TURB_OK, "preset");
    double L = p.distance, s2 = p.sigma_px * p.sigma_px;
    double r[3] = {0.0, 3.0, 40.0}, R[3] = {L, L, L}, bp[3], bq[3], eta[3], cp[3], cq[3];
    for (int i = 0; i < 3; i++) eta[i] = r[i] / p.f_theta_d_px;
    CHECK(turb_depth_covariance(&p, 3, r, R, R, bp, bq) == TURB_OK, "covariance: %s", turb_last_error());
    CHECK(turb_correlation_geom(TURB_GEOMETRY_SPHERICAL, p.rho, NULL, 0, 3, eta, cp, cq) == TURB_OK, "geom");
    for (int i = 0; i < 3; i++)
        CHECK(fabs(bp[i] / s2 - cp[i]) < 1e-6 && fabs(bq[i] / s2 - cq[i]) < 1e-6,
              "r = %g: %.9f %.9f against %.9f %.9f", r[i], bp[i] / s2, bq[i] / s2, cp[i], cq[i]);

    double k[2] = {0.05, 1.0}, S[2], Sw[2], RL[2] = {L, L};
    CHECK(turb_depth_spectrum(&p, 2, k, RL, RL, S) == TURB_OK, "spectrum: %s", turb_last_error());
    CHECK(turb_spectrum_geom(TURB_GEOMETRY_SPHERICAL, p.rho, p.f_theta_d_px, 2, k, Sw) == TURB_OK, "spectrum_geom");
    for (int i = 0; i < 2; i++) CHECK(fabs(S[i] / (s2 * Sw[i]) - 1) < 1e-6, "S(%g) = %g against %g", k[i], S[i], s2 * Sw[i]);

    /* constant Cn^2: the variance at R = L/2 is the scene at distance L/2 */
    turb_params q = p;
    q.distance = 0.5 * L;
    CHECK(turb_params_derive(&q) == TURB_OK, "derive");
    double z = 0, h = 0.5 * L, v, w;
    CHECK(turb_depth_covariance(&p, 1, &z, &h, &h, &v, &w) == TURB_OK, "half range");
    CHECK(fabs(v / (q.sigma_px * q.sigma_px) - 1) < 1e-6, "variance at L/2: %.9g against %.9g", v,
          q.sigma_px * q.sigma_px);

    /* bad input: named, outputs untouched */
    double out1 = 7, out2 = 7, bad = NAN, neg = -1, far = 1e7 * L, one = 1, inf = INFINITY;
    CHECK_INVALID(turb_depth_covariance(NULL, 1, &z, &h, &h, &out1, &out2), "params");
    CHECK_INVALID(turb_depth_covariance(&p, 1, NULL, &h, &h, &out1, &out2), "r_px");
    CHECK_INVALID(turb_depth_covariance(&p, 1, &z, NULL, &h, &out1, &out2), "range1");
    CHECK_INVALID(turb_depth_covariance(&p, 1, &z, &h, NULL, &out1, &out2), "range2");
    CHECK_INVALID(turb_depth_covariance(&p, 1, &z, &h, &h, NULL, &out2), "b_par");
    CHECK_INVALID(turb_depth_covariance(&p, 1, &z, &h, &h, &out1, NULL), "b_perp");
    CHECK_INVALID(turb_depth_covariance(&p, 1, &bad, &h, &h, &out1, &out2), "r_px");
    CHECK_INVALID(turb_depth_covariance(&p, 1, &neg, &h, &h, &out1, &out2), "r_px");
    CHECK_INVALID(turb_depth_covariance(&p, 1, &z, &neg, &h, &out1, &out2), "range1");
    CHECK_INVALID(turb_depth_covariance(&p, 1, &z, &h, &far, &out1, &out2), "range2");
    CHECK_INVALID(turb_depth_covariance(&p, 1, &z, &h, &inf, &out1, &out2), "range2");
    CHECK_INVALID(turb_depth_spectrum(&p, 1, &neg, &h, &h, &out1), "k");
    CHECK_INVALID(turb_depth_spectrum(&p, 1, &inf, &h, &h, &out1), "k");
    CHECK_INVALID(turb_depth_spectrum(&p, 1, &one, &bad, &h, &out1), "range1");
    CHECK_INVALID(turb_depth_spectrum(&p, 1, &one, &h, &h, NULL), "S");
    CHECK(out1 == 7 && out2 == 7, "a failed call wrote its outputs");
    turb_params broken = p;
    broken.distance = -1;
    CHECK(turb_depth_covariance(&broken, 1, &z, &h, &h, &out1, &out2) == TURB_ERR_INVALID_ARG, "bad params");
    CHECK(turb_depth_covariance(&p, 0, NULL, NULL, NULL, NULL, NULL) == TURB_OK, "n = 0");

    printf("test_depth: %d checks, %d failures\n", checks, failures);
    return failures != 0;
}
