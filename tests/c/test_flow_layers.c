/* turb_opts.flow_layers through the C API (frozen flow with depth, docs/depth.md): the default
 * NULL, each bad row named before device work, a plan whose rows are turb_layers' own giving
 * the derived plan's frames bit for bit, and prescribed rows taken as given (the layers in the
 * path built, their shifts the rows'). (Accuracy: tests/python/test_depth_flow.py.) */
#define CL_TARGET_OPENCL_VERSION 120
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { H = 24, W = 32 };

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) return 1;
    turb_params p;
    turb_params_preset("fig10", &p);
    turb_opts o;
    turb_opts_default(&o);
    CHECK(o.flow_layers == NULL, "flow_layers defaults to NULL");
    o.measure_error = 0, o.blur = TURB_BLUR_NONE;
    double wind[3] = {0.0, 0.15, 0.0};
    double rows[12] = {0.0, 0.5, 1.0, 0.0, 0.5, 1.0, 0.25, 0.0, 1.5, 3.0, -2.0, 0.5};
    turb_plan *plan = NULL;

    o.flow_layers = rows, o.n_layers = 3;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.flow_layers"); /* no wind */
    o.wind = wind, o.n_wind = 1;
    struct { int i; double v; const char *name; } bad[] = {
        {0, 0.1, "flow_layers[0].xi_a"}, {1, 0.4, "flow_layers[1].xi_a"}, {5, 0.9, "flow_layers[2].xi_a"},
        {5, 1.2, "flow_layers[1].xi_b"}, {2, NAN, "flow_layers[0] shift"}, {7, 2e6, "flow_layers[1] shift"},
        {8, 0.9, "flow_layers[2].xi_a"}, {1, 0.0, "flow_layers[0]"},
    };
    for (size_t b = 0; b < sizeof bad / sizeof *bad; ++b) {
        double keep = rows[bad[b].i];
        rows[bad[b].i] = bad[b].v;
        CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), bad[b].name);
        rows[bad[b].i] = keep;
    }
    o.n_layers = 0;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &o, &plan), "opts.n_layers");
    o.n_layers = 3, o.blur = TURB_BLUR_RANDOM;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_ERR_UNSUPPORTED, "flow_layers with blur random");
    o.blur = TURB_BLUR_NONE;
    CHECK(plan == NULL, "no plan after bad input");

    /* prescribed rows as given: two layers in the path, the third beyond it */
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "create: %s", turb_last_error());
    turb_plan_info info;
    turb_plan_info_get(plan, &info);
    turb_flow_layer L[16];
    CHECK(info.n_layers == 2 && turb_plan_flow_layers(plan, 16, L) == TURB_OK, "layers %d", info.n_layers);
    CHECK(L[0].layer.xi_a == 0.0 && L[0].layer.xi_b == 0.5 && L[1].layer.xi_b == 1.0, "intervals as given");
    CHECK(L[0].layer.shift_x == 1.0 && L[1].layer.shift_x == 0.25 && L[1].layer.shift_y == 0.0, "shifts as given");
    CHECK(fabs(L[0].layer.share + L[1].layer.share - 1) < 1e-9, "shares sum to 1: %g",
          L[0].layer.share + L[1].layer.share);
    turb_plan_destroy(plan), plan = NULL;

    /* turb_layers' own rows: the derived plan's frames bit for bit */
    turb_layer d[3];
    CHECK(turb_layers(&p, TURB_GEOMETRY_SPHERICAL, 3, wind, 1, 30.0, d) == TURB_OK, "turb_layers");
    for (int j = 0; j < 3; ++j)
        rows[4 * j] = d[j].xi_a, rows[4 * j + 1] = d[j].xi_b, rows[4 * j + 2] = d[j].shift_x,
        rows[4 * j + 3] = d[j].shift_y;
    turb_plan *a = NULL, *b = NULL;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &a) == TURB_OK, "prescribed: %s", turb_last_error());
    o.flow_layers = NULL;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &b) == TURB_OK, "derived: %s", turb_last_error());
    float *fa = malloc(sizeof(float) * 2 * H * W), *fb = malloc(sizeof(float) * 2 * H * W);
    for (int t = 0; t < 3 && a && b; ++t) {
        CHECK(turb_plan_field(a, 5, 7 * t, fa) == TURB_OK && turb_plan_field(b, 5, 7 * t, fb) == TURB_OK, "fields");
        CHECK(memcmp(fa, fb, sizeof(float) * 2 * H * W) == 0, "frame %d: prescribed = derived bit for bit", 7 * t);
    }
    free(fa), free(fb);
    turb_plan_destroy(a), turb_plan_destroy(b);
    turb_context_destroy(ctx);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
