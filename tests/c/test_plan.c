/* Plans from C: exact status codes for bad input, reproducibility, hard sizes,
 * Cn^2 = 0, and the realised covariance against b of Eq. 15. */
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


static int all_finite(const float *f, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(f[i])) return 0;
    return 1;
}

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no device: %s\n", turb_last_error());
        return 1;
    }
    turb_params p;
    CHECK(turb_params_preset("fig10", &p) == TURB_OK, "preset");
    turb_opts o;
    turb_opts_default(&o);
    CHECK(o.geometry == TURB_GEOMETRY_SPHERICAL, "default geometry %d: the derived one (docs/geometry.md)", (int)o.geometry);
    o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    turb_plan *plan = NULL;

    /* bad input: exact codes and messages naming the parameter */
    CHECK(turb_plan_create(ctx, &p, 0, 8, &o, &plan) == TURB_ERR_INVALID_ARG && !plan, "height 0");
    CHECK(strstr(turb_last_error(), "height") != NULL, "msg %s", turb_last_error());
    CHECK(turb_plan_create(ctx, &p, 8, 16385, &o, &plan) == TURB_ERR_INVALID_ARG, "width too big");
    CHECK(turb_plan_create(NULL, &p, 8, 8, &o, &plan) == TURB_ERR_INVALID_ARG, "NULL ctx");
    CHECK(turb_plan_create(ctx, NULL, 8, 8, &o, &plan) == TURB_ERR_INVALID_ARG, "NULL params");
    CHECK(turb_plan_create(ctx, &p, 8, 8, &o, NULL) == TURB_ERR_INVALID_ARG, "NULL out");
    turb_opts bad = o;
    bad.method = (turb_method)7;
    CHECK(turb_plan_create(ctx, &p, 8, 8, &bad, &plan) == TURB_ERR_INVALID_ARG, "bad method");
    CHECK(strstr(turb_last_error(), "method") != NULL, "msg %s", turb_last_error());
    bad = o;
    bad.grid_factor = 3;
    CHECK(turb_plan_create(ctx, &p, 8, 8, &bad, &plan) == TURB_ERR_INVALID_ARG, "grid_factor with exact");
    CHECK(strstr(turb_last_error(), "grid_factor") != NULL, "msg %s", turb_last_error());
    bad = o;
    bad.tolerance = NAN;
    CHECK(turb_plan_create(ctx, &p, 8, 8, &bad, &plan) == TURB_ERR_INVALID_ARG, "NaN tolerance");
    turb_params pn = p;
    pn.distance = -1;
    CHECK(turb_plan_create(ctx, &pn, 8, 8, &o, &plan) == TURB_ERR_INVALID_ARG, "negative distance");
    CHECK(strstr(turb_last_error(), "distance") != NULL, "msg %s", turb_last_error());
    CHECK(turb_plan_create(ctx, &p, 16384, 16384, &o, &plan) == TURB_ERR_TOO_LARGE, "too large: %s",
          turb_last_error());
    CHECK(strstr(turb_last_error(), "MB") != NULL, "size needed in message: %s", turb_last_error());
    turb_plan_destroy(NULL);
    /* found by fuzzing: sigma beyond float32 gave NaN fields; refused now, naming it */
    pn = p;
    pn.cn2 = 1e100;
    CHECK_INVALID(turb_plan_create(ctx, &pn, 8, 8, &o, &plan), "sigma_px");
    pn = p;
    pn.pixel_pitch = 1e3;
    CHECK_INVALID(turb_plan_create(ctx, &pn, 8, 8, &o, &plan), "f_theta_d_px");

    /* reproducibility: frame i is a pure function of (seed, i) */
    const int H = 37, W = 53;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "create: %s", turb_last_error());
    size_t n = (size_t)H * W * 2;
    float *a = malloc(n * sizeof *a), *b = malloc(n * sizeof *b), *c = malloc(n * sizeof *c);
    CHECK(turb_plan_field(plan, 9, 5, a) == TURB_OK, "field 5");
    CHECK(turb_plan_field(plan, 9, 4, b) == TURB_OK, "field 4");
    CHECK(turb_plan_field(plan, 9, 0, c) == TURB_OK, "field 0");
    CHECK(turb_plan_field(plan, 9, 5, c) == TURB_OK && memcmp(a, c, n * sizeof *a) == 0, "5 again");
    CHECK(memcmp(a, b, n * sizeof *a) != 0, "4 and 5 differ");
    CHECK(all_finite(a, n), "finite");
    CHECK(turb_plan_field(plan, 9, -1, c) == TURB_ERR_INVALID_ARG, "negative index");
    CHECK(turb_plan_field(plan, 9, 0, NULL) == TURB_ERR_INVALID_ARG, "NULL out");
    CHECK(turb_plan_field(NULL, 9, 0, c) == TURB_ERR_INVALID_ARG, "NULL plan");
    turb_plan_info info;
    CHECK(turb_plan_info_get(plan, &info) == TURB_OK, "info");
    /* two-scale: the pixel grid carries a wrap margin, the coarse grid the rest */
    CHECK(info.grid_width > W && info.grid_height > H && info.coarse_spacing >= 2 && info.coarse_grid >= 1,
          "grid %dx%d, coarse %d every %d px", info.grid_height, info.grid_width, info.coarse_grid,
          info.coarse_spacing);
    CHECK(info.tier <= o.tolerance, "tier %g for tolerance %g", info.tier, o.tolerance);
    printf("exact %dx%d: covariance error %.4g, variance error %.3g, %d waves, %.3f s\n", H, W,
           info.covariance_error, info.variance_error, info.n_waves, info.create_seconds);
    CHECK(info.covariance_error < o.tolerance, "exact error %g", info.covariance_error);
    char report[2048];
    CHECK(turb_plan_report(plan, report, sizeof report) == TURB_OK && strstr(report, "two-scale") &&
              strstr(report, "measured exactly"), "report: %s", report);
    CHECK(turb_plan_report(plan, report, 8) == TURB_OK && strlen(report) == 7, "report truncated");
    CHECK_INVALID(turb_plan_report(plan, NULL, 8), "buf");
    CHECK_INVALID(turb_plan_report(plan, report, 0), "size");
    CHECK_INVALID(turb_plan_report(NULL, report, 8), "plan");

    /* realised covariance API */
    int lx[3] = {0, 5, -3}, ly[3] = {0, 0, 7};
    double cp[3], cq[3];
    CHECK(turb_plan_realised_correlation(plan, 3, lx, ly, cp, cq) == TURB_OK, "realised");
    {
        double op[3], oq[3]; /* the 0.2 spelling still links and gives the same values */
        CHECK(turb_plan_realized_correlation(plan, 3, lx, ly, op, oq) == TURB_OK &&
                  !memcmp(op, cp, sizeof op) && !memcmp(oq, cq, sizeof oq),
              "turb_plan_realized_correlation differs");
    }
    CHECK(fabs(cp[0] - 1) <= info.variance_error + 1e-6, "variance %g", cp[0]);
    double bp, bq;
    double eta5 = 5 / p.f_theta_d_px; /* this plan uses the paper's geometry (opts.geometry) */
    turb_correlation_geom(TURB_GEOMETRY_PAPER, p.rho, NULL, 0, 1, &eta5, &bp, &bq);
    CHECK(fabs(cp[1] - bp) <= info.covariance_error + 1e-6 && fabs(cq[1] - bq) <= info.covariance_error + 1e-6,
          "lag 5: %g %g vs %g %g", cp[1], cq[1], bp, bq);
    int badx = W;
    CHECK(turb_plan_realised_correlation(plan, 1, &badx, ly, cp, cq) == TURB_ERR_INVALID_ARG, "lag outside");
    CHECK_INVALID(turb_plan_realised_correlation(NULL, 1, lx, ly, cp, cq), "plan");
    CHECK_INVALID(turb_plan_realised_correlation(plan, 1, NULL, ly, cp, cq), "lag_x");
    CHECK_INVALID(turb_plan_realised_correlation(plan, 1, lx, ly, NULL, cq), "c_par");
    CHECK_INVALID(turb_plan_info_get(NULL, &info), "plan");
    CHECK_INVALID(turb_plan_info_get(plan, NULL), "info");
    CHECK_INVALID(turb_plan_field_cl(plan, 1, 0, NULL), "out");
    CHECK_INVALID(turb_params_preset("fig99", &pn), "fig10");
    CHECK_INVALID(turb_params_derive(NULL), "params");
    turb_plan_destroy(plan);

    /* a second plan with the same seed gives the same bits */
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "create 2");
    CHECK(turb_plan_field(plan, 9, 5, c) == TURB_OK && memcmp(a, c, n * sizeof *a) == 0, "fresh plan same bits");
    turb_plan_destroy(plan);

    /* Cn^2 = 0: exactly zero, no NaN */
    turb_params p0 = p;
    p0.cn2 = 0;
    CHECK(turb_plan_create(ctx, &p0, H, W, &o, &plan) == TURB_OK, "cn2 = 0: %s", turb_last_error());
    CHECK(turb_plan_field(plan, 1, 0, c) == TURB_OK, "field cn2=0");
    int zero = 1;
    for (size_t i = 0; i < n; ++i) zero &= c[i] == 0.0f;
    CHECK(zero, "cn2 = 0 gives a zero field");
    turb_plan_destroy(plan);

    /* prime and 1 x N sizes (clFFT needs 2,3,5,7-smooth grids: padded) */
    int sizes[][2] = {{1, 97}, {97, 1}, {1, 1}, {127, 131}};
    for (int s = 0; s < 4; ++s) {
        for (int m = 0; m < 3; ++m) {
            turb_opts om = o;
            om.method = m == 0 ? TURB_METHOD_EXACT : m == 1 ? TURB_METHOD_PAPER : TURB_METHOD_SINGLE_GRID;
            int h = sizes[s][0], w = sizes[s][1];
            float *f = malloc((size_t)h * w * 2 * sizeof *f);
            turb_status st = turb_plan_create(ctx, &p, h, w, &om, &plan);
            CHECK(st == TURB_OK, "%dx%d method %d: %s", h, w, m, turb_last_error());
            if (st == TURB_OK) {
                CHECK(turb_plan_field(plan, 3, 1, f) == TURB_OK && all_finite(f, (size_t)h * w * 2), "%dx%d field", h, w);
                turb_plan_destroy(plan);
            }
            free(f);
        }
    }

    /* the single-grid method the two-scale one replaced: ~0.015 at U = 256 */
    o.method = TURB_METHOD_SINGLE_GRID;
    CHECK(turb_plan_create(ctx, &p, 256, 256, &o, &plan) == TURB_OK, "single grid 256");
    turb_plan_info_get(plan, &info);
    printf("single_grid 256^2: covariance error %.4g\n", info.covariance_error);
    CHECK(info.covariance_error > 0.005 && info.covariance_error < 0.03 && info.grid_width == 512,
          "single grid error %g, grid %d", info.covariance_error, info.grid_width);
    turb_plan_destroy(plan);

    /* the paper's recipe: the bias NOTES.md measured (0.165 at U = 256) */
    o.method = TURB_METHOD_PAPER;
    CHECK(turb_plan_create(ctx, &p, 256, 256, &o, &plan) == TURB_OK, "paper 256");
    turb_plan_info_get(plan, &info);
    printf("paper 256^2: covariance error %.4g, clipped %.3f\n", info.covariance_error, info.clipped_fraction);
    CHECK(info.covariance_error > 0.05 && info.covariance_error < 0.3, "paper error %g", info.covariance_error);
    turb_plan_destroy(plan);

    free(a), free(b), free(c);
    turb_context_destroy(ctx);
    if (failures) {
        fprintf(stderr, "%d failure(s)\n", failures);
        return 1;
    }
    printf("test_plan: all passed\n");
    return 0;
}
