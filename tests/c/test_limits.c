/* Limits a plan enforces before work: the planner's memory estimate against
 * opts.max_memory (refused with TURB_ERR_TOO_LARGE naming the estimate and the
 * limit; admitted at exactly the estimate), and image values beyond
 * TURB_IMAGE_MAX (refused by turb_plan_render, turb_plan_stream and turb_warp;
 * at the limit the frames are finite: the float32 sums of the warp and the mean
 * blur stay in range, where 1e37 gave NaN and 1e38 Inf). */
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { H = 24, W = 36, C = 3 };

static int sink(void *user, int64_t index, const float *frame, int h, int w, int c)
{
    (void)user, (void)index, (void)frame, (void)h, (void)w, (void)c;
    return 0;
}

static int all_finite(const float *a, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) return 1;
    turb_params p;
    turb_params_preset("fig10", &p);
    turb_opts o;
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    CHECK(o.max_memory == 0, "default max_memory %zu, expected 0 (no limit)", o.max_memory);
    o.measure_error = 0;

    /* max_memory: the estimate is reported, admitted at exactly its value, refused below */
    for (int b = 0; b < 2; ++b) {
        o.blur = b ? TURB_BLUR_MEAN : TURB_BLUR_NONE;
        o.max_memory = 0;
        turb_plan *plan = NULL;
        CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "plan: %s", turb_last_error());
        turb_plan_info info;
        turb_plan_info_get(plan, &info);
        CHECK(info.memory_host > 0 && info.memory_device > 0, "estimate host %zu device %zu", info.memory_host,
              info.memory_device);
        /* a floor from first principles: the field (8 B/px) and the per-frame buffers (3 device
         * frames of 4 channels, 48 B/px) are on the device whatever the method */
        CHECK(info.memory_device >= (size_t)H * W * (8 + 48), "device estimate %zu below its floor",
              info.memory_device);
        turb_plan_destroy(plan);
        o.max_memory = info.memory_host > info.memory_device ? info.memory_host : info.memory_device;
        CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "plan at max_memory = estimate: %s",
              turb_last_error());
        turb_plan_destroy(plan);
        o.max_memory -= 1;
        plan = (turb_plan *)1;
        turb_status st = turb_plan_create(ctx, &p, H, W, &o, &plan);
        CHECK(st == TURB_ERR_TOO_LARGE, "max_memory below the estimate: status %d", (int)st);
        CHECK(plan == NULL, "a refused plan was returned");
        CHECK(strstr(turb_last_error(), "opts.max_memory allows") && strstr(turb_last_error(), "estimated"),
              "message \"%s\" lacks the estimate or the limit", turb_last_error());
    }
    /* the largest plan the API accepts is refused on its estimate, before allocating */
    o.blur = TURB_BLUR_NONE;
    o.max_memory = (size_t)1 << 30;
    turb_plan *huge = NULL;
    CHECK(turb_plan_create(ctx, &p, 16384, 16384, &o, &huge) == TURB_ERR_TOO_LARGE, "16384^2 under 1 GiB: %s",
          turb_last_error());

    /* image values */
    o.max_memory = 0;
    float *img = malloc(sizeof(float) * H * W * C), *out = malloc(sizeof(float) * H * W * C),
          *field = calloc((size_t)H * W * 2, sizeof(float));
    for (int b = 0; b < 2; ++b) {
        o.blur = b ? TURB_BLUR_MEAN : TURB_BLUR_NONE;
        turb_plan *plan;
        CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "plan: %s", turb_last_error());
        const float bad[] = {1e37f, 1e38f, -3e38f, nextafterf(TURB_IMAGE_MAX, INFINITY), NAN, INFINITY};
        for (size_t k = 0; k < sizeof bad / sizeof bad[0]; ++k) {
            for (int i = 0; i < H * W * C; ++i) img[i] = (float)(i % 7);
            img[(H / 2 * W + W / 3) * C + 1] = bad[k];
            CHECK_INVALID(turb_plan_render(plan, 1, 0, C, img, TURB_WARP_SCATTER, out), "image[");
            CHECK_INVALID(turb_plan_stream(plan, 1, 0, 2, C, img, TURB_WARP_GATHER, sink, NULL), "image[");
            if (b == 0) CHECK_INVALID(turb_warp(ctx, H, W, C, img, field, TURB_WARP_SCATTER, out), "image[");
        }
        /* at the limit: finite frames; a checkerboard of +-limit stays within the limit's range */
        for (int i = 0; i < H * W * C; ++i) img[i] = ((i / C + i / C / W) % 2 ? 1 : -1) * TURB_IMAGE_MAX;
        for (int m = 0; m < 2; ++m) {
            CHECK(turb_plan_render(plan, 1, 3, C, img, (turb_warp_method)m, out) == TURB_OK, "render at the limit: %s",
                  turb_last_error());
            CHECK(all_finite(out, (size_t)H * W * C), "blur %d warp %d: non-finite frame at TURB_IMAGE_MAX", b, m);
        }
        turb_plan_destroy(plan);
    }
    free(img), free(out), free(field);
    turb_context_destroy(ctx);
    printf("test_limits: %d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
