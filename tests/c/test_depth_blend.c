/* turb_depth_blend through the public API: bad input is named and leaves *out NULL;
 * the blend of two flat plans built apart equals the host sum of their own fields
 * (turb_plan_field) in float32 in plane order, and its render the warp of that field
 * (turb_plan_render of a plan with the blended field is not available, so the frame is
 * checked against turb_warp of the host-blended field), bit for bit; frame 2m + 1 after
 * 2m and frames out of order; destroying the blend after its planes is fine. */
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

int main(void)
{
    turb_context *ctx = NULL;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no device: %s\n", turb_last_error());
        return 77;
    }
    turb_params p, q;
    CHECK(turb_params_preset("fig10", &p) == TURB_OK, "preset");
    q = p;
    q.distance = 0.95 * p.distance;
    CHECK(turb_params_derive(&q) == TURB_OK, "derive");
    const int H = 24, W = 32;
    size_t n = (size_t)H * W;
    turb_opts o;
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_SPHERICAL;
    o.blur = TURB_BLUR_NONE;
    o.measure_error = 0;
    turb_plan *pl[2] = {NULL, NULL}, *paper = NULL, *wide = NULL;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &pl[0]) == TURB_OK, "plan 0: %s", turb_last_error());
    CHECK(turb_plan_create(ctx, &q, H, W, &o, &pl[1]) == TURB_OK, "plan 1: %s", turb_last_error());
    turb_opts po = o;
    po.method = TURB_METHOD_PAPER;
    po.geometry = TURB_GEOMETRY_PAPER;
    CHECK(turb_plan_create(ctx, &p, H, W, &po, &paper) == TURB_OK, "paper plan: %s", turb_last_error());
    CHECK(turb_plan_create(ctx, &p, H, W + 8, &o, &wide) == TURB_OK, "wide plan: %s", turb_last_error());

    /* bad input */
    turb_depth_blend *b = (turb_depth_blend *)&p;
    CHECK_INVALID(turb_depth_blend_create(2, pl, NULL), "out");
    CHECK_INVALID(turb_depth_blend_create(0, pl, &b), "n_planes");
    CHECK(b == NULL, "out not cleared on error");
    CHECK_INVALID(turb_depth_blend_create(TURB_DEPTH_MAX_PLANES + 1, pl, &b), "n_planes");
    CHECK_INVALID(turb_depth_blend_create(2, NULL, &b), "planes");
    turb_plan *with_null[2] = {pl[0], NULL}, *twice[2] = {pl[0], pl[0]}, *with_paper[2] = {pl[0], paper},
              *with_wide[2] = {pl[0], wide};
    CHECK_INVALID(turb_depth_blend_create(2, with_null, &b), "planes[1] is NULL");
    CHECK_INVALID(turb_depth_blend_create(2, twice, &b), "planes[1] is planes[0]");
    CHECK_INVALID(turb_depth_blend_create(2, with_paper, &b), "two-scale");
    CHECK_INVALID(turb_depth_blend_create(2, with_wide, &b), "planes[1] is 24 x 40");
    turb_depth_blend_destroy(NULL);
    CHECK(turb_depth_blend_n_planes(NULL) == 0, "n_planes(NULL)");

    CHECK(turb_depth_blend_create(2, pl, &b) == TURB_OK, "create: %s", turb_last_error());
    CHECK(turb_depth_blend_n_planes(b) == 2, "n_planes");
    float *w = malloc(sizeof(float) * 2 * n), *f = malloc(sizeof(float) * 2 * n * 2), *ref = malloc(sizeof(float) * 2 * n),
          *got = malloc(sizeof(float) * 2 * n), *img = malloc(sizeof(float) * n), *frame = malloc(sizeof(float) * n),
          *wref = malloc(sizeof(float) * n);
    CHECK(w && f && ref && got && img && frame && wref, "malloc");
    for (size_t i = 0; i < n; ++i) {
        w[i] = (float)(0.25 + 0.5 * (double)(i % 7) / 7), w[n + i] = (i % 5) ? (float)(1.0 - (double)(i % 3) / 4) : 0.0f;
        img[i] = (float)((i * 37) % 101) / 101.0f;
    }
    CHECK_INVALID(turb_depth_blend_field(b, 1, 0, got), "set_weights");
    CHECK_INVALID(turb_depth_blend_render(b, 1, 0, 1, img, TURB_WARP_SCATTER, frame), "set_weights");
    CHECK_INVALID(turb_depth_blend_set_weights(NULL, w), "blend");
    CHECK_INVALID(turb_depth_blend_set_weights(b, NULL), "weights");
    w[5] = NAN;
    CHECK_INVALID(turb_depth_blend_set_weights(b, w), "weights[0][5]");
    CHECK_INVALID(turb_depth_blend_field(b, 1, 0, got), "set_weights"); /* nothing half set */
    w[5] = 0.5f;
    CHECK(turb_depth_blend_set_weights(b, w) == TURB_OK, "set_weights: %s", turb_last_error());
    CHECK_INVALID(turb_depth_blend_field(NULL, 1, 0, got), "blend");
    CHECK_INVALID(turb_depth_blend_field(b, 1, -1, got), "index");
    CHECK_INVALID(turb_depth_blend_field(b, 1, 0, NULL), "out");
    CHECK_INVALID(turb_depth_blend_render(NULL, 1, 0, 1, img, TURB_WARP_SCATTER, frame), "blend");
    CHECK_INVALID(turb_depth_blend_render(b, 1, 0, 0, img, TURB_WARP_SCATTER, frame), "channels");
    CHECK_INVALID(turb_depth_blend_render(b, 1, 0, 1, img, (turb_warp_method)7, frame), "method");
    CHECK_INVALID(turb_depth_blend_render(b, 1, 0, 1, NULL, TURB_WARP_SCATTER, frame), "image");

    /* against the host blend of the planes' own fields */
    const int64_t frames[] = {0, 1, 6, 3, 2};
    for (size_t k = 0; k < sizeof frames / sizeof *frames; ++k) {
        int64_t t = frames[k];
        for (int pl_i = 0; pl_i < 2; ++pl_i)
            CHECK(turb_plan_field(pl[pl_i], 9, t, f + (size_t)pl_i * 2 * n) == TURB_OK, "field");
        for (size_t i = 0; i < 2 * n; ++i) {
            float acc = 0.0f;
            for (int pl_i = 0; pl_i < 2; ++pl_i) {
                volatile float prod = w[(size_t)pl_i * n + i / 2] * f[(size_t)pl_i * 2 * n + i]; /* rounded */
                acc = acc + prod;
            }
            ref[i] = acc;
        }
        CHECK(turb_depth_blend_field(b, 9, t, got) == TURB_OK, "blend field: %s", turb_last_error());
        CHECK(memcmp(got, ref, sizeof(float) * 2 * n) == 0, "frame %lld: the host blend bit for bit", (long long)t);
        CHECK(turb_depth_blend_render(b, 9, t, 1, img, TURB_WARP_GATHER, frame) == TURB_OK, "render: %s",
              turb_last_error());
        CHECK(turb_warp(ctx, H, W, 1, img, ref, TURB_WARP_GATHER, wref) == TURB_OK, "warp: %s", turb_last_error());
        CHECK(memcmp(frame, wref, sizeof(float) * n) == 0, "frame %lld: the warp of the host blend", (long long)t);
    }
    /* the blend outlives its planes: destroy after them */
    for (int i = 0; i < 2; ++i) turb_plan_destroy(pl[i]);
    turb_depth_blend_destroy(b);
    turb_plan_destroy(paper);
    turb_plan_destroy(wide);
    free(w), free(f), free(ref), free(got), free(img), free(frame), free(wref);
    turb_context_destroy(ctx);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
