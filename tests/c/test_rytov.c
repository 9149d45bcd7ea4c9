/* The Rytov near-object filter of the spherical geometry (docs/geometry.md, "Limit of the
 * model near the object"): bad input, the q = +inf identity with the geometric form, and
 * b against the independent printed-order quadrature (tests/reference/geometry_rytov.py). */
#include "turb.h"

#include <math.h>
#include <string.h>

#include "check.h"

int main(void)
{
    double eta[3] = {0.0, 0.5, 3.0}, bp[3], bq[3], gp[3], gq[3], S[2], k[2] = {0.5, 2.0};
    turb_correlation_table *tab = (turb_correlation_table *)&tab;

    /* ---- bad input: status, message naming the parameter, nothing written ---- */
    CHECK_INVALID(turb_correlation_rytov(4.0, NAN, NULL, 0, 3, eta, bp, bq), "q");
    CHECK_INVALID(turb_correlation_rytov(4.0, 0.01, NULL, 0, 3, eta, bp, bq), "q");
    CHECK_INVALID(turb_correlation_rytov(4.0, -1.0, NULL, 0, 3, eta, bp, bq), "q");
    CHECK_INVALID(turb_correlation_rytov(4.0, 2e6, NULL, 0, 3, eta, bp, bq), "q");
    CHECK_INVALID(turb_correlation_rytov(4.0, -INFINITY, NULL, 0, 3, eta, bp, bq), "q");
    CHECK_INVALID(turb_correlation_rytov(0.01, 1.6, NULL, 0, 3, eta, bp, bq), "rho");
    CHECK_INVALID(turb_correlation_rytov(4.0, 1.6, NULL, 0, 3, NULL, bp, bq), "eta");
    CHECK_INVALID(turb_correlation_rytov(4.0, 1.6, NULL, 0, 3, eta, NULL, bq), "b_par");
    double bad_eta[1] = {-1.0};
    CHECK_INVALID(turb_correlation_rytov(4.0, 1.6, NULL, 0, 1, bad_eta, bp, bq), "eta");
    double bad_prof[2] = {1.0, -1.0};
    CHECK_INVALID(turb_correlation_rytov(4.0, 1.6, bad_prof, 2, 3, eta, bp, bq), "profile");
    CHECK_INVALID(turb_spectrum_rytov(4.0, NAN, 2.0, 2, k, S), "q");
    CHECK_INVALID(turb_spectrum_rytov(4.0, 1.6, -2.0, 2, k, S), "f_theta_d_px");
    double bad_k[1] = {-1.0};
    CHECK_INVALID(turb_spectrum_rytov(4.0, 1.6, 2.0, 1, bad_k, S), "k[0]");
    CHECK_INVALID(turb_correlation_table_create_rytov(4.0, 0.0, NULL, 0, 10.0, 1e-6, &tab), "q");
    CHECK(tab == NULL, "a failed table create leaves *out NULL");
    CHECK_INVALID(turb_correlation_table_create_rytov(4.0, 1.6, NULL, 0, -1.0, 1e-6, &tab), "eta_max");
    CHECK(turb_correlation_table_create_rytov(4.0, 1.6, NULL, 0, 10.0, 1e-6, NULL) == TURB_ERR_INVALID_ARG,
          "NULL out");

    /* ---- q = +inf is the geometric form, bit for bit ---- */
    CHECK(turb_correlation_rytov(4.0, INFINITY, NULL, 0, 3, eta, bp, bq) == TURB_OK, "q = inf: %s", turb_last_error());
    CHECK(turb_correlation_geom(TURB_GEOMETRY_SPHERICAL, 4.0, NULL, 0, 3, eta, gp, gq) == TURB_OK, "geometric");
    for (int i = 0; i < 3; i++) CHECK(bp[i] == gp[i] && bq[i] == gq[i], "q = inf differs at eta = %g", eta[i]);

    /* ---- against tests/reference/geometry_rytov.py (printed order, its own rule; refined
     * its own error < 1e-7), rho = 4, q = 1.62 ---- */
    const double ref_par[3] = {1.0, 0.8642478863, 0.3896662685}, ref_perp[3] = {1.0, 0.9445354604, 0.6345279570};
    CHECK(turb_correlation_rytov(4.0, 1.62, NULL, 0, 3, eta, bp, bq) == TURB_OK, "rytov: %s", turb_last_error());
    for (int i = 0; i < 3; i++) {
        CHECK(fabs(bp[i] - ref_par[i]) < 1e-6, "b_par(%g) = %.10f, reference %.10f", eta[i], bp[i], ref_par[i]);
        CHECK(fabs(bq[i] - ref_perp[i]) < 1e-6, "b_perp(%g) = %.10f, reference %.10f", eta[i], bq[i], ref_perp[i]);
    }
    /* and the filter matters there (the geometric form is > 0.01 away) */
    CHECK(fabs(bp[1] - gp[1]) > 0.01, "rytov and geometric b_par at eta = 0.5 too close: %g %g", bp[1], gp[1]);

    /* ---- plan options ---- */
    turb_context *ctx = NULL;
    if (turb_context_create(NULL, &ctx) == TURB_OK) {
        turb_params p;
        turb_opts o;
        turb_plan *plan = NULL;
        CHECK(turb_params_preset("fig10", &p) == TURB_OK, "preset");
        turb_opts_default(&o);
        CHECK(o.near_object == TURB_NEAR_OBJECT_GEOMETRIC, "default near_object");
        o.near_object = TURB_NEAR_OBJECT_RYTOV; /* with the paper geometry */
        o.geometry = TURB_GEOMETRY_PAPER;
        CHECK_INVALID(turb_plan_create(ctx, &p, 16, 16, &o, &plan), "near_object");
        CHECK(plan == NULL, "no plan on bad options");
        o.near_object = (turb_near_object)7;
        o.geometry = TURB_GEOMETRY_SPHERICAL;
        CHECK_INVALID(turb_plan_create(ctx, &p, 16, 16, &o, &plan), "near_object");
        double wind[3] = {0.5, 1.0, 0.0};
        o.near_object = TURB_NEAR_OBJECT_RYTOV;
        o.wind = wind, o.n_wind = 1;
        CHECK(turb_plan_create(ctx, &p, 16, 16, &o, &plan) == TURB_ERR_UNSUPPORTED && !plan, "rytov with wind");
        turb_context_destroy(ctx);
    }
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
