/* Exposure time through the C API: the options' defaults and validation before device
 * work, the planner's info, a still atmosphere's frame bit for bit the instantaneous
 * one, turb_plan_field_at at an integral time against turb_plan_field, and its errors.
 * (Accuracy: tests/python/test_exposure.py.) */
#define CL_TARGET_OPENCL_VERSION 120
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { H = 32, W = 40 };

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) return 1;
    turb_params p;
    turb_params_preset("fig10", &p);
    turb_opts o;
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    CHECK(o.exposure == 0.0 && o.exposure_step == 0.0, "exposure defaults");
    double wind[3] = {0.0, 0.5, 0.0}, calm[3] = {0.0, 0.0, 0.0};
    turb_plan *plan = NULL;
    turb_plan_info info;

    /* validation */
    o.exposure = 0.01;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.wind");
    CHECK(plan == NULL, "no plan on a failure");
    o.wind = wind, o.n_wind = 1;
    const double bad_exposure[] = {-1e-3, NAN, INFINITY, 2e6};
    for (int i = 0; i < 4; ++i) {
        o.exposure = bad_exposure[i];
        CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.exposure");
    }
    o.exposure = 1e6, o.frame_rate = 1e9; /* 1e15 frame intervals */
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.exposure");
    o.frame_rate = 30, o.exposure = 0.02;
    const double bad_step[] = {-1, 1e-3, 1e4, NAN};
    for (int i = 0; i < 4; ++i) {
        o.exposure_step = bad_step[i];
        CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.exposure_step");
    }
    o.exposure_step = 0;

    float *a = malloc(sizeof(float) * H * W * 3), *b = malloc(sizeof(float) * H * W * 3);
    float *img = malloc(sizeof(float) * H * W * 3);
    for (int i = 0; i < H * W * 3; ++i) img[i] = (float)((i * 7919) % 101) / 100.0f;

    /* a moving atmosphere: sub-frames, info, field_at */
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "plan: %s", turb_last_error());
    turb_plan_info_get(plan, &info);
    CHECK(info.exposure_subframes >= 1 && info.exposure_frames == 0.02 * 30, "subframes %d, frames %g",
          info.exposure_subframes, info.exposure_frames);
    CHECK(info.exposure_change_px <= 0.5 || info.exposure_subframes == 512, "change %g", info.exposure_change_px);
    CHECK(turb_plan_render(plan, 1, 3, 3, img, TURB_WARP_SCATTER, a) == TURB_OK, "render: %s", turb_last_error());
    int finite = 1;
    for (int i = 0; i < H * W * 3; ++i) finite &= isfinite(a[i]) != 0;
    CHECK(finite, "exposed frame not finite");
    CHECK(turb_plan_field(plan, 1, 5, a) == TURB_OK, "field");
    CHECK(turb_plan_field_at(plan, 1, 5.0, b) == TURB_OK, "field_at: %s", turb_last_error());
    double dmax = 0;
    for (int i = 0; i < H * W * 2; ++i) dmax = fmax(dmax, fabs(a[i] - b[i]));
    CHECK(dmax < 1e-5 * info.sigma_px, "field_at(5) - field(5) = %g", dmax);
    CHECK_INVALID(turb_plan_field_at(plan, 1, -1.0, b), "time");
    CHECK_INVALID(turb_plan_field_at(plan, 1, NAN, b), "time");
    CHECK_INVALID(turb_plan_field_at(plan, 1, 0x1p52, b), "time");
    CHECK_INVALID(turb_plan_field_at(plan, 1, 1.0, NULL), "out");
    CHECK_INVALID(turb_plan_field_at(NULL, 1, 1.0, b), "plan");
    CHECK_INVALID(turb_plan_render(plan, 1, (int64_t)1 << 40, 3, img, TURB_WARP_SCATTER, a), "2^40");
    CHECK(turb_plan_render(plan, 1, 4, 3, img, TURB_WARP_SCATTER, a) == TURB_OK, "render after errors");
    char rep[2048];
    turb_plan_report(plan, rep, sizeof rep);
    CHECK(strstr(rep, "exposure 0.02 s") != NULL, "report: %s", rep);
    turb_plan_destroy(plan);

    /* a still atmosphere: the instantaneous frame, bit for bit */
    o.wind = calm;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "calm plan");
    turb_plan_info_get(plan, &info);
    CHECK(info.exposure_subframes == 1, "calm subframes %d", info.exposure_subframes);
    turb_plan_render(plan, 2, 3, 3, img, TURB_WARP_SCATTER, a);
    turb_plan_destroy(plan);
    o.exposure = 0;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "calm plan without exposure");
    turb_plan_info_get(plan, &info);
    CHECK(info.exposure_subframes == 0, "no exposure: %d", info.exposure_subframes);
    turb_plan_render(plan, 2, 3, 3, img, TURB_WARP_SCATTER, b);
    CHECK(memcmp(a, b, sizeof(float) * H * W * 3) == 0, "still atmosphere: the exposure changed the frame");
    turb_plan_destroy(plan);

    /* field_at needs wind */
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "plain");
    CHECK_INVALID(turb_plan_field_at(plan, 1, 1.0, b), "wind");
    turb_plan_destroy(plan);

    free(a), free(b), free(img);
    turb_context_destroy(ctx);
    printf("test_exposure: %d checks, %d failures\n", checks, failures);
    return failures != 0;
}
