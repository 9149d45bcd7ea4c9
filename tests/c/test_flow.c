/* Frozen flow through the C API: option validation before device work, the layers
 * and their screen lives, frames as pure functions of (seed, index), wind 0, the
 * space-time covariance at dt = 0 against the plan's spatial one (two codes), and the
 * errors of plans without wind. (Accuracy: tests/python/test_frozen_flow.py.) */
#define CL_TARGET_OPENCL_VERSION 120
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { H = 36, W = 44 };

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) return 1;
    turb_params p;
    turb_params_preset("fig10", &p);
    turb_opts o;
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    CHECK(o.wind == NULL && o.frame_rate == 30.0 && o.n_layers == 0 && o.boiling == 0.0, "flow defaults");
    double wind[3] = {0.0, 0.03, -0.01}, bad[6] = {0.5, 1, 0, 0.2, 1, 0};
    turb_plan *plan = NULL;

    /* validation */
    o.wind = wind, o.n_wind = 1;
    o.method = TURB_METHOD_PAPER;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.wind");
    o.method = TURB_METHOD_EXACT;
    o.frame_rate = 0;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.frame_rate");
    o.frame_rate = 30;
    o.n_layers = 17;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.n_layers");
    o.n_layers = 0;
    o.boiling = NAN;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.boiling");
    o.boiling = 0;
    o.wind = bad, o.n_wind = 2;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "wind[1].xi");
    o.n_wind = 0;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "n_wind");
    CHECK(plan == NULL, "no plan after bad input");

    /* a plan with wind */
    o.wind = wind, o.n_wind = 1, o.n_layers = 3;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "create: %s", turb_last_error());
    turb_plan_info info;
    turb_plan_info_get(plan, &info);
    CHECK(info.n_layers == 3 && info.covariance_error <= 1e-3, "layers %d, error %g", info.n_layers,
          info.covariance_error);
    turb_flow_layer L[16];
    CHECK_INVALID(turb_plan_flow_layers(plan, 2, L), "n = 2");
    CHECK(turb_plan_flow_layers(plan, 16, L) == TURB_OK, "layers: %s", turb_last_error());
    double share = 0;
    for (int j = 0; j < 3; ++j) {
        share += L[j].layer.share;
        CHECK(L[j].epoch_frames >= 1 && L[j].wrap_limited == 1, "layer %d: T %lld", j, (long long)L[j].epoch_frames);
        CHECK(L[j].layer.shift_x > 0 && L[j].layer.shift_y < 0, "layer %d shift", j);
    }
    CHECK(fabs(share - 1) < 1e-12, "shares sum %g", share);

    /* frames: pure functions of (seed, index), in any order */
    float *a = malloc(sizeof(float) * H * W * 2), *b = malloc(sizeof(float) * H * W * 2);
    turb_plan *other;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &other) == TURB_OK, "create 2");
    turb_plan_field(plan, 5, 0, a);
    turb_plan_field(plan, 5, 1, a);
    turb_plan_field(plan, 5, 77, a);
    turb_plan_field(other, 5, 77, b);
    CHECK(memcmp(a, b, sizeof(float) * H * W * 2) == 0, "frame 77 depends on the frames before it");
    turb_plan_field(other, 5, 76, b);
    CHECK(memcmp(a, b, sizeof(float) * H * W * 2) != 0, "frames 76 and 77 equal");
    int finite = 1;
    for (int i = 0; i < H * W * 2; ++i) finite &= isfinite(a[i]);
    CHECK(finite, "finite field");
    CHECK_INVALID(turb_plan_field(plan, 5, (int64_t)1 << 53, a), "2^52");

    /* dt = 0: the space-time sum against the stored spatial covariance */
    int lx[4] = {0, 3, 0, -5}, ly[4] = {0, 0, 4, 2};
    int64_t dt0[4] = {0, 0, 0, 0};
    double real[16], theory[16], cp[4], cq[4];
    CHECK(turb_plan_space_time_correlation(plan, 4, lx, ly, dt0, real, theory) == TURB_OK, "space-time: %s",
          turb_last_error());
    CHECK(turb_plan_realised_correlation(plan, 4, lx, ly, cp, cq) == TURB_OK, "realised");
    for (int i = 1; i < 4; ++i) {
        double r = hypot(lx[i], ly[i]), ux = lx[i] / r, uy = ly[i] / r;
        const double *C = real + 4 * i;
        double par = ux * ux * C[0] + 2 * ux * uy * C[1] + uy * uy * C[3];
        CHECK(fabs(par - cp[i]) < 1e-5, "lag %d: %g vs %g", i, par, cp[i]);
        CHECK(fabs(C[0] - theory[4 * i]) < 1e-3, "lag %d: realised %g theory %g", i, C[0], theory[4 * i]);
    }
    CHECK(fabs(0.5 * (real[0] + real[3]) - cp[0]) < 1e-5, "variance %g vs %g", 0.5 * (real[0] + real[3]), cp[0]);
    int64_t big[1] = {2000000000LL};
    CHECK_INVALID(turb_plan_space_time_correlation(plan, 1, lx, ly, big, real, NULL), "dt[0]");
    int far[1] = {W};
    CHECK_INVALID(turb_plan_space_time_correlation(plan, 1, far, ly, dt0, real, NULL), "lag");
    turb_plan_destroy(other);
    turb_plan_destroy(plan);

    /* wind 0: one screen for ever, even frames identical */
    double calm[3] = {0, 0, 0};
    o.wind = calm;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "calm: %s", turb_last_error());
    turb_plan_flow_layers(plan, 16, L);
    CHECK(L[0].epoch_frames == 0 && L[0].wrap_limited == 0, "calm T %lld", (long long)L[0].epoch_frames);
    turb_plan_field(plan, 1, 0, a);
    turb_plan_field(plan, 1, 1000000, b);
    CHECK(memcmp(a, b, sizeof(float) * H * W * 2) == 0, "calm frames differ");
    turb_plan_destroy(plan);

    /* plans without wind */
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "plain");
    CHECK_INVALID(turb_plan_flow_layers(plan, 16, L), "wind");
    CHECK_INVALID(turb_plan_space_time_correlation(plan, 1, lx, ly, dt0, real, theory), "wind");
    CHECK_INVALID(turb_plan_flow_layers(NULL, 16, L), "plan");
    turb_plan_destroy(plan);
    turb_plan_destroy(NULL);

    free(a), free(b);
    turb_context_destroy(ctx);
    printf("test_flow: %d checks, %d failures\n", checks, failures);
    return failures != 0;
}
