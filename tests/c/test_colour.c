/* Colour through the C API (docs/colour.md): opts.wavelengths validated at plan creation
 * (count, range, NULL pointer, blur random unsupported), the plan keeps its own copy, frames
 * must have one channel per wavelength, and one wavelength for all equal to params.wavelength
 * renders the default frame bit for bit. (The per-channel blur against numpy and the
 * frame-averaged MTF per channel: tests/python/test_colour.py.) */
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { H = 26, W = 22, C = 3 };

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) return 1;
    turb_params p;
    turb_params_preset("fig10", &p);
    turb_opts o;
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    CHECK(o.wavelengths == NULL && o.n_wavelengths == 0, "default: no wavelengths");
    turb_plan *pl = NULL;
    double rgb[3] = {610e-9, 550e-9, 465e-9};

    turb_opts q = o;
    q.n_wavelengths = 3; /* NULL pointer */
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &q, &pl), "opts.n_wavelengths");
    q.wavelengths = rgb, q.n_wavelengths = 0;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &q, &pl), "opts.n_wavelengths");
    q.n_wavelengths = 17;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &q, &pl), "opts.n_wavelengths");
    double bad[3] = {610e-9, -1e-9, 465e-9};
    q.wavelengths = bad, q.n_wavelengths = 3;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &q, &pl), "opts.wavelengths[1]");
    bad[1] = NAN;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &q, &pl), "opts.wavelengths[1]");
    q.wavelengths = rgb, q.blur = TURB_BLUR_RANDOM;
    CHECK(turb_plan_create(ctx, &p, H, W, &q, &pl) == TURB_ERR_UNSUPPORTED && pl == NULL,
          "blur random with wavelengths: unsupported");
    CHECK(strstr(turb_last_error(), "opts.wavelengths") != NULL, "message names opts.wavelengths: %s",
          turb_last_error());

    float *img = malloc(sizeof(float) * H * W * C), *a = malloc(sizeof(float) * H * W * C),
          *b = malloc(sizeof(float) * H * W * C);
    for (int i = 0; i < H * W * C; ++i) img[i] = (float)((i * 53) % 97) / 96.0f;

    /* the plan copies the wavelengths: the caller's array may change after creation */
    double lam[3] = {610e-9, 550e-9, 465e-9};
    q = o;
    q.blur = TURB_BLUR_MEAN, q.wavelengths = lam, q.n_wavelengths = 3;
    turb_plan *p1 = NULL, *p2 = NULL;
    CHECK(turb_plan_create(ctx, &p, H, W, &q, &p1) == TURB_OK, "colour plan: %s", turb_last_error());
    CHECK(turb_plan_render(p1, 3, 1, C, img, TURB_WARP_SCATTER, a) == TURB_OK, "render: %s", turb_last_error());
    lam[0] = lam[1] = lam[2] = 1e-6;
    CHECK(turb_plan_render(p1, 3, 1, C, img, TURB_WARP_SCATTER, b) == TURB_OK, "render again");
    CHECK(memcmp(a, b, sizeof(float) * H * W * C) == 0, "the plan's own copy of the wavelengths");
    CHECK_INVALID(turb_plan_render(p1, 3, 1, 1, img, TURB_WARP_SCATTER, b), "channels");
    CHECK_INVALID(turb_plan_render(p1, 3, 1, 4, img, TURB_WARP_SCATTER, b), "channels");
    char rep[4096];
    turb_plan_report(p1, rep, sizeof rep);
    CHECK(strstr(rep, "colour, tilt shared") != NULL, "report: %s", rep);

    /* one wavelength for all at params.wavelength = the default frame */
    double same[3] = {p.wavelength, p.wavelength, p.wavelength};
    q.wavelengths = same;
    CHECK(turb_plan_create(ctx, &p, H, W, &q, &p2) == TURB_OK, "same-wavelength plan: %s", turb_last_error());
    turb_plan *p0 = NULL;
    turb_opts m = o;
    m.blur = TURB_BLUR_MEAN;
    CHECK(turb_plan_create(ctx, &p, H, W, &m, &p0) == TURB_OK, "plan");
    CHECK(turb_plan_render(p0, 3, 1, C, img, TURB_WARP_GATHER, a) == TURB_OK, "render default");
    CHECK(turb_plan_render(p2, 3, 1, C, img, TURB_WARP_GATHER, b) == TURB_OK, "render same");
    CHECK(memcmp(a, b, sizeof(float) * H * W * C) == 0, "one wavelength for all: bit for bit");
    turb_plan_destroy(p0), turb_plan_destroy(p1), turb_plan_destroy(p2);
    free(img), free(a), free(b);
    turb_context_destroy(ctx);
    printf("test_colour: %d checks, %d failures\n", checks, failures);
    return failures != 0;
}
