/* turb_depth_plan through the public API: bad input is named and leaves *out NULL;
 * plane 0 is bit for bit the flat plan of the scene at R_0 with the same seed (its
 * coherence row is (1)); every plane is a plan of its own range (sigma_px of the scene
 * moved there, params.c); frames are pure functions of (seed, index); the realised
 * coherence is 1 on the diagonal and within [-1, 1] (Cauchy-Schwarz); the blend on the
 * device equals the host sum of the planes' fields and its render the warp of that
 * field, bit for bit. The Monte Carlo
 * against the two-range physics is in tests/python/test_depth_joint.py. */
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
    turb_params p;
    CHECK(turb_params_preset("fig10", &p) == TURB_OK, "preset");
    double L = p.distance, R[3] = {0.1 * L, 0.3 * L, L};
    const int H = 24, W = 32;
    turb_opts o;
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_SPHERICAL;
    o.blur = TURB_BLUR_NONE;
    turb_depth_plan *dp = (turb_depth_plan *)&p;

    /* bad input */
    double bad_order[2] = {0.5 * L, 0.2 * L}, beyond[2] = {0.5 * L, 2 * L}, nan_r[1] = {NAN};
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, H, W, &o, 3, R, NULL), "out");
    CHECK_INVALID(turb_depth_plan_create(NULL, &p, H, W, &o, 3, R, &dp), "ctx");
    CHECK(dp == NULL, "out not cleared on error");
    CHECK_INVALID(turb_depth_plan_create(ctx, NULL, H, W, &o, 3, R, &dp), "params");
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, H, W, &o, 3, NULL, &dp), "ranges");
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, H, W, &o, 0, R, &dp), "n_planes");
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, H, W, &o, TURB_DEPTH_MAX_PLANES + 1, R, &dp), "n_planes");
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, 0, W, &o, 3, R, &dp), "height");
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, H, W, &o, 2, bad_order, &dp), "ranges[1]");
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, H, W, &o, 2, beyond, &dp), "ranges[1]");
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, H, W, &o, 1, nan_r, &dp), "ranges[0]");
    turb_opts paper = o;
    paper.geometry = TURB_GEOMETRY_PAPER;
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, H, W, &paper, 3, R, &dp), "opts.geometry");
    turb_opts pm = o;
    pm.method = TURB_METHOD_PAPER;
    CHECK_INVALID(turb_depth_plan_create(ctx, &p, H, W, &pm, 3, R, &dp), "opts.method");
    double prof[3] = {1e-14, 1e-14, 1e-14};
    turb_params pp = p;
    pp.cn2 = 0, pp.cn2_profile = prof, pp.cn2_profile_len = 3;
    CHECK(turb_depth_plan_create(ctx, &pp, H, W, &o, 3, R, &dp) == TURB_ERR_UNSUPPORTED, "profile refused");
    CHECK(dp == NULL, "out not cleared on error");
    turb_depth_plan_destroy(NULL);
    CHECK(turb_depth_plan_n_planes(NULL) == 0, "n_planes(NULL)");

    CHECK(turb_depth_plan_create(ctx, &p, H, W, &o, 3, R, &dp) == TURB_OK, "create: %s", turb_last_error());
    if (!dp) return 1;
    CHECK(turb_depth_plan_n_planes(dp) == 3, "n_planes");
    const turb_plan *pl = NULL;
    CHECK_INVALID(turb_depth_plan_plane(dp, 3, &pl), "p");
    CHECK_INVALID(turb_depth_plan_fields(dp, 1, 0, NULL), "out");
    double kk[3] = {0.0, 0.3, 10.0}, c[3], badk[1] = {-1};
    CHECK_INVALID(turb_depth_plan_coherence(dp, 0, 3, 3, kk, c), "p, q");
    CHECK_INVALID(turb_depth_plan_coherence(dp, 0, 1, 1, badk, c), "k[0]");

    size_t n = (size_t)H * W * 2;
    float *f = malloc(sizeof(float) * 3 * n), *g = malloc(sizeof(float) * 3 * n), *flat = malloc(sizeof(float) * n);
    CHECK(turb_depth_plan_fields(dp, 42, 3, f) == TURB_OK, "fields: %s", turb_last_error());
    CHECK(turb_depth_plan_fields(dp, 42, 0, g) == TURB_OK, "fields 0");
    CHECK(turb_depth_plan_fields(dp, 42, 3, g) == TURB_OK, "fields 3 again");
    CHECK(memcmp(f, g, sizeof(float) * 3 * n) == 0, "frame 3 is a pure function of (seed, index)");
    /* plane 0: the flat plan at R_0 */
    turb_params p0 = p;
    p0.distance = R[0];
    CHECK(turb_params_derive(&p0) == TURB_OK, "derive");
    turb_plan *fp = NULL;
    CHECK(turb_plan_create(ctx, &p0, H, W, &o, &fp) == TURB_OK, "flat plan: %s", turb_last_error());
    CHECK(turb_plan_field(fp, 42, 3, flat) == TURB_OK, "flat field");
    CHECK(memcmp(f, flat, sizeof(float) * n) == 0, "plane 0 is the flat field at R_0 bit for bit");
    turb_plan_destroy(fp);
    for (int q = 0; q < 3; ++q) {
        turb_plan_info info;
        CHECK(turb_depth_plan_plane(dp, q, &pl) == TURB_OK && turb_plan_info_get(pl, &info) == TURB_OK, "info");
        turb_params pq = p;
        pq.distance = R[q];
        turb_params_derive(&pq);
        CHECK(fabs(info.sigma_px / pq.sigma_px - 1) < 1e-12, "plane %d: sigma %g against %g", q, info.sigma_px,
              pq.sigma_px);
        for (int r = 0; r < 3; ++r) {
            CHECK(turb_depth_plan_coherence(dp, q, r, 3, kk, c) == TURB_OK, "coherence");
            for (int i = 0; i < 3; ++i)
                CHECK(q == r ? fabs(c[i] - 1) < 1e-12 : fabs(c[i]) <= 1 + 1e-12, "coherence %d %d at %g: %g", q, r,
                      kk[i], c[i]);
        }
    }
    /* another plane differs from plane 0's field (independent of it in part) */
    int differs = 0;
    for (size_t i = 0; i < n; ++i) differs |= f[n + i] != f[i];
    CHECK(differs, "plane 1 differs from plane 0");
    /* the blend on the device against the host sum of the planes' fields (f, frame 3) */
    float *w = malloc(sizeof(float) * 3 * H * W), *b = malloc(sizeof(float) * n), img[H * W];
    float *frame = malloc(sizeof(float) * H * W), *ref = malloc(sizeof(float) * H * W);
    CHECK_INVALID(turb_depth_plan_field(dp, 42, 3, b), "set_weights"); /* before any weights */
    CHECK_INVALID(turb_depth_plan_render(dp, 42, 3, 1, img, TURB_WARP_SCATTER, frame), "set_weights");
    CHECK_INVALID(turb_depth_plan_set_weights(NULL, w), "plan");
    CHECK_INVALID(turb_depth_plan_set_weights(dp, NULL), "weights");
    CHECK_INVALID(turb_depth_plan_field(NULL, 42, 3, b), "plan");
    CHECK_INVALID(turb_depth_plan_render(NULL, 42, 3, 1, img, TURB_WARP_SCATTER, frame), "plan");
    for (int i = 0; i < H * W; ++i) {
        /* pixel i: planes a = i % 3 and a + 1 (if any) with weights 0.7, 0.45 */
        int a = i % 3;
        img[i] = (float)((i * 37) % 101) / 101.0f;
        for (int q = 0; q < 3; ++q) w[(size_t)q * H * W + i] = q == a ? 0.7f : q == a + 1 ? 0.45f : 0.0f;
    }
    w[5] = NAN;
    CHECK_INVALID(turb_depth_plan_set_weights(dp, w), "weights[0][5]");
    w[5] = 0.0f;
    CHECK(turb_depth_plan_set_weights(dp, w) == TURB_OK, "set_weights: %s", turb_last_error());
    CHECK_INVALID(turb_depth_plan_field(dp, 42, -1, b), "index");
    CHECK_INVALID(turb_depth_plan_field(dp, 42, 3, NULL), "out");
    CHECK_INVALID(turb_depth_plan_render(dp, 42, 3, 0, img, TURB_WARP_SCATTER, frame), "channels");
    CHECK_INVALID(turb_depth_plan_render(dp, 42, 3, 1, img, (turb_warp_method)7, frame), "method");
    CHECK_INVALID(turb_depth_plan_render(dp, 42, 3, 1, NULL, TURB_WARP_SCATTER, frame), "image");
    CHECK(turb_depth_plan_field(dp, 42, 3, b) == TURB_OK, "field: %s", turb_last_error());
    int same = 1;
    for (size_t i = 0; i < n; ++i) {
        float acc = 0.0f; /* plane order, each product rounded to float */
        for (int q = 0; q < 3; ++q) {
            volatile float term = w[(size_t)q * H * W + i / 2] * f[(size_t)q * n + i];
            acc = acc + term;
        }
        same &= acc == b[i];
    }
    CHECK(same, "the device blend equals the host sum bit for bit");
    CHECK(turb_depth_plan_render(dp, 42, 3, 1, img, TURB_WARP_SCATTER, frame) == TURB_OK, "render: %s",
          turb_last_error());
    CHECK(turb_warp(ctx, H, W, 1, img, b, TURB_WARP_SCATTER, ref) == TURB_OK, "warp");
    CHECK(memcmp(frame, ref, sizeof(float) * H * W) == 0, "render = the warp of the blended field");
    free(w), free(b), free(frame), free(ref);
    free(f), free(g), free(flat);
    turb_depth_plan_destroy(dp);
    turb_context_destroy(ctx);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
