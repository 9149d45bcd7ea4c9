/* The blur through the C API: option validation, the optics of fig10 against the
 * closed forms with Fried's rounded constants (0.423, 2.91), constant images stay
 * constant through render, stream and render_cl, blur none renders the warp of the
 * field bit for bit, a write-only output buffer is refused when the plan blurs, and blur
 * random with wind is reproducible in any order.
 * (Accuracy of the OTFs and of the blur itself: tests/python/test_optics.py, test_blur.py.) */
#define CL_TARGET_OPENCL_VERSION 120
#include "turb.h"
#include "check.h"

#include <CL/cl.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { H = 30, W = 40, C = 3 };

static int sink(void *user, int64_t index, const float *frame, int h, int w, int c)
{
    float *maxdev = user;
    for (int i = 0; i < h * w * c; ++i) *maxdev = fmaxf(*maxdev, fabsf(frame[i] - 0.25f));
    return 0;
}

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) return 1;
    turb_params p;
    turb_params_preset("fig10", &p);

    /* optics against the closed forms with the literature's rounded constants */
    turb_optics o;
    CHECK(turb_optics_derive(&p, &o) == TURB_OK, "optics: %s", turb_last_error());
    double k = 2 * 3.14159265358979 / p.wavelength, L = p.distance;
    double r0 = pow(0.423 * k * k * p.cn2 * L * 3.0 / 8.0, -0.6);
    double th = pow(2.91 * k * k * p.cn2 * pow(L, 8.0 / 3.0) * 3.0 / 8.0, -0.6);
    CHECK(fabs(o.r0 / r0 - 1) < 1e-3, "r0 %g vs %g", o.r0, r0);
    CHECK(fabs(o.theta0 / th - 1) < 1e-3, "theta0 %g vs %g", o.theta0, th);
    CHECK(fabs(o.d_over_r0 - p.aperture_m / o.r0) < 1e-12, "D/r0");

    /* option and argument validation, before any device work */
    turb_opts opts;
    turb_opts_default(&opts);
    opts.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    CHECK(opts.blur == TURB_BLUR_AUTO, "default blur %d", (int)opts.blur);
    turb_plan *plan = NULL;
    opts.blur = (turb_blur)7;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &opts, &plan), "opts.blur");
    opts.blur = TURB_BLUR_RANDOM; /* built: blur_random.c (tests/python/test_blur_random.py) */
    CHECK(opts.blur_phases == TURB_BLUR_PHASES_AUTO, "default blur_phases %d", (int)opts.blur_phases);
    opts.blur_phases = (turb_blur_phases)7;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &opts, &plan), "opts.blur_phases");
    opts.blur_phases = TURB_BLUR_PHASES_AUTO;
    CHECK(opts.blur_model == TURB_BLUR_MODEL_AUTO, "default blur_model %d", (int)opts.blur_model);
    /* auto: the breathing field where the planner's pixel decorrelation length is <= 2 px, else physical */
    CHECK(turb_plan_create(ctx, &p, H, W, &opts, &plan) == TURB_OK && plan, "auto model: %s", turb_last_error());
    {
        turb_blur_info ba, bc;
        CHECK(turb_plan_blur_info_get(plan, &ba) == TURB_OK, "auto model info");
        CHECK(ba.model == (ba.scales.pixel_decorrelation_px <= 2 ? TURB_BLUR_MODEL_FIELD : TURB_BLUR_MODEL_PHYSICAL),
              "auto model %d at %g px", (int)ba.model, ba.scales.pixel_decorrelation_px);
        CHECK(turb_blur_choose(&p, &opts, &bc) == TURB_OK && bc.model == ba.model, "turb_blur_choose's model");
        /* options of the physical model alone ask for it */
        for (int k = 0; k < 3; ++k) {
            turb_opts oc = opts;
            if (k == 0) oc.blur_convolution = TURB_BLUR_CONVOLUTION_DIRECT;
            if (k == 1) oc.blur_phases = TURB_BLUR_PHASES_HOST;
            if (k == 2) oc.blur_basis_tolerance = 0.1;
            CHECK(turb_blur_choose(&p, &oc, &bc) == TURB_OK && bc.model == TURB_BLUR_MODEL_PHYSICAL,
                  "a physical-only option %d: model %d", k, (int)bc.model);
        }
        turb_plan_destroy(plan);
        plan = NULL;
    }
    opts.blur_model = (turb_blur_model)7;
    CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &opts, &plan), "opts.blur_model");
    opts.blur_model = TURB_BLUR_MODEL_FIELD; /* the breathing field (blur_field.c, tests/python/test_blur_field.py) */
    CHECK(turb_plan_create(ctx, &p, H, W, &opts, &plan) == TURB_OK && plan, "field: %s", turb_last_error());
    {
        turb_blur_info bf;
        float *c = malloc(sizeof(float) * H * W);
        CHECK(turb_plan_blur_info_get(plan, &bf) == TURB_OK && bf.model == TURB_BLUR_MODEL_FIELD && bf.field.sigma > 0,
              "field info");
        CHECK(c && turb_plan_blur_field(plan, 1, 0, c) == TURB_OK && isfinite(c[0]), "field: %s", turb_last_error());
        CHECK_INVALID(turb_plan_blur_field(plan, 1, -1, c), "index");
        CHECK_INVALID(turb_plan_blur_field(plan, 1, 0, NULL), "out");
        free(c);
        turb_plan_destroy(plan);
        plan = NULL;
    }
    opts.blur_model = TURB_BLUR_MODEL_PHYSICAL;
    CHECK(turb_plan_create(ctx, &p, H, W, &opts, &plan) == TURB_OK && plan, "random: %s", turb_last_error());
    {
        turb_blur_random_info ri;
        turb_blur_info bi0;
        CHECK(turb_plan_blur_info_get(plan, &bi0) == TURB_OK && bi0.blur == TURB_BLUR_RANDOM, "random info");
        CHECK(turb_plan_blur_random_info_get(plan, &ri) == TURB_OK && ri.support >= 8 && ri.patches_x >= 1,
              "random info: %s", turb_last_error());
        size_t np = (size_t)ri.patches_x * ri.patches_y, mm = (size_t)ri.support * ri.support;
        float *psf = malloc(sizeof(float) * np * mm);
        CHECK(psf && turb_plan_blur_random_sample(plan, 1, 0, 0, psf, NULL, NULL) == TURB_OK, "sample: %s",
              turb_last_error());
        for (size_t k = 0; psf && k < np; ++k) {
            double sum = 0;
            for (size_t i = 0; i < mm; ++i) sum += psf[k * mm + i];
            CHECK(fabs(sum - 1) < 1e-5, "random PSF %zu sums to %g", k, sum);
        }
        CHECK_INVALID(turb_plan_blur_random_sample(plan, 1, -1, 0, psf, NULL, NULL), "index");
        CHECK_INVALID(turb_plan_blur_random_sample(plan, 1, 0, 2, psf, NULL, NULL), "raw");
        /* the render's PSFs (float32, on the device) against the host's double path from the same
         * phases: a few 1e-6 of each patch's peak (tests/python/test_blur_psf_device.py) */
        float *ref = malloc(sizeof(float) * np * mm);
        CHECK(ref && turb_plan_blur_random_reference_psfs(plan, 1, 0, ref) == TURB_OK, "reference: %s",
              turb_last_error());
        for (size_t k = 0; psf && ref && k < np; ++k) {
            double peak = 0, diff = 0;
            for (size_t i = 0; i < mm; ++i)
                peak = fmax(peak, ref[k * mm + i]), diff = fmax(diff, fabs(psf[k * mm + i] - ref[k * mm + i]));
            CHECK(diff < 2e-5 * peak, "random PSF %zu: device against host %g of the peak", k, diff / peak);
        }
        CHECK_INVALID(turb_plan_blur_random_reference_psfs(plan, 1, -1, ref), "index");
        CHECK_INVALID(turb_plan_blur_random_reference_psfs(plan, 1, 0, NULL), "psfs");
        /* the host's phases (the reference of the device's, tests/python/test_blur_phase_device.py) */
        size_t bb = (size_t)ri.pupil_grid * ri.pupil_grid;
        float *rph = malloc(sizeof(float) * np * bb);
        CHECK(rph && turb_plan_blur_random_reference_phases(plan, 1, 0, 1, rph) == TURB_OK, "reference phases: %s",
              turb_last_error());
        CHECK_INVALID(turb_plan_blur_random_reference_phases(plan, 1, -1, 0, rph), "index");
        CHECK_INVALID(turb_plan_blur_random_reference_phases(plan, 1, 0, 2, rph), "raw");
        CHECK_INVALID(turb_plan_blur_random_reference_phases(plan, 1, 0, 0, NULL), "phases");
        CHECK_INVALID(turb_plan_blur_random_reference_phases(NULL, 1, 0, 0, rph), "plan");
        free(rph);
        free(ref);
        free(psf);
        /* render_cl = render (in place on a READ_WRITE buffer); a constant image stays constant */
        size_t n = (size_t)H * W * C, bytes = n * sizeof(float);
        float *im = malloc(bytes), *f1 = malloc(bytes), *f2 = malloc(bytes);
        for (size_t i = 0; im && i < n; ++i) im[i] = (float)((i * 7919) % 101) / 100.0f;
        void *clc, *cld, *clq;
        turb_context_get_cl(ctx, &clc, &cld, &clq);
        cl_int e;
        cl_mem din = clCreateBuffer((cl_context)clc, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bytes, im, &e);
        cl_mem drw = clCreateBuffer((cl_context)clc, CL_MEM_READ_WRITE, bytes, NULL, &e);
        CHECK(turb_plan_render_cl(plan, 1, 2, C, din, TURB_WARP_SCATTER, drw) == TURB_OK, "random render_cl: %s",
              turb_last_error());
        clEnqueueReadBuffer((cl_command_queue)clq, drw, CL_TRUE, 0, bytes, f1, 0, NULL, NULL);
        CHECK(turb_plan_render(plan, 1, 2, C, im, TURB_WARP_SCATTER, f2) == TURB_OK, "random render");
        CHECK(memcmp(f1, f2, bytes) == 0, "random: render_cl differs from render");
        for (size_t i = 0; i < n; ++i) im[i] = 0.25f;
        CHECK(turb_plan_render(plan, 1, 5, C, im, TURB_WARP_SCATTER, f2) == TURB_OK, "random render");
        double dev = 0;
        for (size_t i = 0; i < n; ++i) dev = fmax(dev, fabs(f2[i] - 0.25));
        CHECK(dev < 2e-6, "random: constant image deviates by %g", dev);
        clReleaseMemObject(din), clReleaseMemObject(drw);
        free(im), free(f1), free(f2);
        turb_plan_destroy(plan);
        plan = NULL;
    }
    /* blur random with wind (blur_random_flow.c): frame t is a pure function of (seed, t) in any
     * order; an atmosphere at rest keeps one screen for ever (tests/python/test_blur_random_wind.py) */
    for (int rest = 0; rest < 2; ++rest) {
        double wind[3] = {0, rest ? 0.0 : 0.5, rest ? 0.0 : -0.2};
        turb_opts ow = opts;
        ow.blur = TURB_BLUR_RANDOM, ow.wind = wind, ow.n_wind = 1;
        CHECK(turb_plan_create(ctx, &p, H, W, &ow, &plan) == TURB_OK && plan, "random, wind: %s", turb_last_error());
        turb_blur_random_info ri;
        CHECK(turb_plan_blur_random_info_get(plan, &ri) == TURB_OK, "random info (wind)");
        size_t m = (size_t)ri.patches_x * ri.patches_y * ri.support * ri.support, bytes = m * sizeof(float);
        float *a = malloc(bytes), *b = malloc(bytes), *c = malloc(bytes);
        CHECK(a && b && c, "host memory");
        CHECK(turb_plan_blur_random_sample(plan, 3, 4, 0, a, NULL, NULL) == TURB_OK &&
                  turb_plan_blur_random_sample(plan, 3, rest ? 9 : 2, 0, b, NULL, NULL) == TURB_OK &&
                  turb_plan_blur_random_sample(plan, 3, 4, 0, c, NULL, NULL) == TURB_OK,
              "sample (wind): %s", turb_last_error());
        CHECK(memcmp(a, c, bytes) == 0, "wind: frame 4 depends on what was drawn before");
        CHECK((memcmp(a, b, bytes) == 0) == rest, rest ? "at rest the blur changed" : "frames 2 and 4 are equal");
        char rep[4096];
        turb_plan_report(plan, rep, sizeof rep);
        CHECK(strstr(rep, "with wind: the screens move with the flow's 4 layers") != NULL, "report: %s", rep);
        free(a), free(b), free(c);
        turb_plan_destroy(plan);
        plan = NULL;
    }
    double nu[2] = {0.1, NAN}, out[2];
    CHECK_INVALID(turb_mtf(&p, (turb_mtf_kind)9, TURB_ATM_KOLMOGOROV, 1, nu, NULL, out), "kind");
    CHECK_INVALID(turb_mtf(&p, TURB_MTF_LONG, (turb_atmosphere)3, 1, nu, NULL, out), "model");
    CHECK_INVALID(turb_mtf(&p, TURB_MTF_LONG, TURB_ATM_KOLMOGOROV, 2, nu, NULL, out), "nu[1]");
    CHECK_INVALID(turb_mtf(&p, TURB_MTF_SHORT, TURB_ATM_VON_KARMAN, 1, nu, NULL, out), "von Karman");
    turb_blur_info bi;
    CHECK(turb_blur_choose(&p, NULL, &bi) == TURB_OK && bi.blur == TURB_BLUR_MEAN, "choose: %s", turb_last_error());

    /* blur mean: constant images stay constant */
    float *img = malloc(sizeof(float) * H * W * C), *frame = malloc(sizeof(float) * H * W * C);
    float *field = malloc(sizeof(float) * H * W * 2), *warped = malloc(sizeof(float) * H * W * C);
    for (int i = 0; i < H * W * C; ++i) img[i] = 0.25f;
    opts.blur = TURB_BLUR_MEAN;
    CHECK(turb_plan_create(ctx, &p, H, W, &opts, &plan) == TURB_OK, "plan: %s", turb_last_error());
    CHECK(turb_plan_blur_info_get(plan, &bi) == TURB_OK && bi.blur == TURB_BLUR_MEAN && bi.grid_width >= W,
          "blur info");
    char rep[4096];
    turb_plan_report(plan, rep, sizeof rep);
    CHECK(strstr(rep, "blur mean short-exposure PSF (requested)") != NULL, "report: %s", rep);
    /* the band limit (blur.c): what it leaves out is below the cut of 1e-7, and the report says
     * so exactly when something is left out (at fig10 the OTF is below 1e-7 beyond 0.33
     * cycles/px: on the DCT path the top third of the 40 columns goes) */
    CHECK(bi.dropped_otf >= 0 && bi.dropped_otf < 1e-7, "dropped_otf %g", bi.dropped_otf);
    CHECK((bi.dropped_otf > 0) == (strstr(rep, "left out") != NULL), "dropped_otf %g, report: %s", bi.dropped_otf,
          rep);
    float dev = 0;
    for (int64_t f = 0; f < 3; ++f) {
        CHECK(turb_plan_render(plan, 1, f, C, img, TURB_WARP_SCATTER, frame) == TURB_OK, "render");
        for (int i = 0; i < H * W * C; ++i) dev = fmaxf(dev, fabsf(frame[i] - 0.25f));
    }
    CHECK(dev < 1e-6f, "constant image: max deviation %g", dev);
    dev = 0;
    CHECK(turb_plan_stream(plan, 1, 0, 4, C, img, TURB_WARP_GATHER, sink, &dev) == TURB_OK, "stream");
    CHECK(dev < 1e-6f, "constant image (stream): max deviation %g", dev);

    /* render_cl: the blur works in place, so out must be READ_WRITE */
    void *clc, *cld, *clq;
    turb_context_get_cl(ctx, &clc, &cld, &clq);
    cl_int err;
    size_t bytes = sizeof(float) * H * W * C;
    cl_mem din = clCreateBuffer((cl_context)clc, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bytes, img, &err);
    cl_mem dwo = clCreateBuffer((cl_context)clc, CL_MEM_WRITE_ONLY, bytes, NULL, &err);
    cl_mem drw = clCreateBuffer((cl_context)clc, CL_MEM_READ_WRITE, bytes, NULL, &err);
    CHECK_INVALID(turb_plan_render_cl(plan, 1, 2, C, din, TURB_WARP_SCATTER, dwo), "READ_WRITE");
    CHECK(turb_plan_render_cl(plan, 1, 2, C, din, TURB_WARP_SCATTER, drw) == TURB_OK, "render_cl: %s",
          turb_last_error());
    clEnqueueReadBuffer((cl_command_queue)clq, drw, CL_TRUE, 0, bytes, frame, 0, NULL, NULL);
    CHECK(turb_plan_render(plan, 1, 2, C, img, TURB_WARP_SCATTER, warped) == TURB_OK, "render");
    CHECK(memcmp(frame, warped, bytes) == 0, "render_cl differs from render");
    turb_plan_destroy(plan);

    /* blur none: the warp of the field, bit for bit (today's tilt-only frame) */
    for (int i = 0; i < H * W * C; ++i) img[i] = (float)((i * 7919) % 101) / 100.0f;
    opts.blur = TURB_BLUR_NONE;
    CHECK(turb_plan_create(ctx, &p, H, W, &opts, &plan) == TURB_OK, "plan none: %s", turb_last_error());
    turb_plan_report(plan, rep, sizeof rep);
    CHECK(strstr(rep, "blur none (requested)") != NULL, "report: %s", rep);
    for (int m = 0; m < 2; ++m) {
        CHECK(turb_plan_render(plan, 5, 3, C, img, (turb_warp_method)m, frame) == TURB_OK, "render none");
        CHECK(turb_plan_field(plan, 5, 3, field) == TURB_OK, "field");
        CHECK(turb_warp(ctx, H, W, C, img, field, (turb_warp_method)m, warped) == TURB_OK, "warp");
        CHECK(memcmp(frame, warped, bytes) == 0, "blur none frame differs from the warp of its field (method %d)", m);
    }
    CHECK(turb_plan_render_cl(plan, 1, 2, C, din, TURB_WARP_SCATTER, dwo) == TURB_OK,
          "blur none: a write-only out buffer is fine: %s", turb_last_error());
    turb_plan_destroy(plan);
    clReleaseMemObject(din), clReleaseMemObject(dwo), clReleaseMemObject(drw);
    free(img), free(frame), free(field), free(warped);

    /* long focal without wind (f = 1 m, f/8, 1 km, D/r0 3.07) at 64 x 96: the physical patch grid
     * (half the 9.85 px pixel decorrelation, 14 x 21 patches) with position-keyed layer screens
     * shared by the patches (blur_random_keyed.c; statistics: tests/python/test_blur_layer_keyed.py) */
    turb_params lfp;
    turb_params_default(&lfp);
    lfp.cn2 = 1e-14, lfp.distance = 1000, lfp.focal_length = 1, lfp.f_number = 8, lfp.pixel_pitch = 5e-6;
    lfp.height = 4;
    CHECK(turb_params_derive(&lfp) == TURB_OK, "long focal params: %s", turb_last_error());
    opts.blur = TURB_BLUR_RANDOM, opts.blur_model = TURB_BLUR_MODEL_PHYSICAL;
    CHECK(turb_plan_create(ctx, &lfp, 64, 96, &opts, &plan) == TURB_OK, "long focal plan: %s", turb_last_error());
    if (plan) {
        turb_blur_random_info ri;
        CHECK(turb_plan_blur_random_info_get(plan, &ri) == TURB_OK && ri.layers == 4 && ri.patches_y == 14 &&
                  ri.patches_x == 21 && ri.layout == TURB_BLUR_LAYOUT_PATCHES,
              "long focal: %d layers, %dx%d patches, layout %d", ri.layers, ri.patches_y, ri.patches_x, (int)ri.layout);
        turb_plan_report(plan, rep, sizeof rep);
        CHECK(strstr(rep, "position-keyed layer screens shared by the patches") != NULL, "report: %s", rep);
        size_t np = (size_t)ri.patches_x * ri.patches_y, bb = (size_t)ri.pupil_grid * ri.pupil_grid;
        float *a = malloc(sizeof(float) * np * bb), *b = malloc(sizeof(float) * np * bb);
        CHECK(a && b && turb_plan_blur_random_reference_phases(plan, 4, 3, 1, a) == TURB_OK &&
                  turb_plan_blur_random_reference_phases(plan, 4, 1, 1, b) == TURB_OK && memcmp(a, b, 4 * bb) != 0 &&
                  turb_plan_blur_random_reference_phases(plan, 4, 3, 1, b) == TURB_OK,
              "long focal phases: %s", turb_last_error());
        CHECK(a && b && memcmp(a, b, sizeof(float) * np * bb) == 0, "long focal: frame 3 not a function of (seed, 3)");
        CHECK_INVALID(turb_plan_blur_random_reference_phases(plan, 4, -1, 1, a), "index");
        free(a), free(b);
        turb_plan_destroy(plan);
    }
    turb_context_destroy(ctx);
    printf("test_blur: %d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
