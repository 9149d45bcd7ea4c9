/* The sensor through the C API: its defaults are off and keep frames bit for bit, every
 * field is validated (by turb_sensor_check and by turb_plan_create, naming the field), a
 * disabled sensor's other fields are ignored, render, stream and render_cl agree bit for bit
 * with the sensor on, a write-only output buffer is refused when the plan has a sensor, and
 * turb_plan_render_stages gives the frame's stages from one realisation.
 * (Statistics against theory: tests/python/test_sensor.py.) */
#define CL_TARGET_OPENCL_VERSION 120
#include "turb.h"
#include "check.h"

#include <CL/cl.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { H = 24, W = 20, C = 3 };

static float streamed[2][H * W * C];

static int sink(void *user, int64_t index, const float *frame, int h, int w, int c)
{
    memcpy(streamed[index - 4], frame, sizeof(float) * h * w * c);
    return 0;
}

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) return 1;
    turb_params p;
    turb_params_preset("fig10", &p);

    turb_sensor s;
    turb_sensor_default(&s);
    CHECK(s.enabled == 0 && s.adc_bits == 10 && s.tone == TURB_TONE_LINEAR, "sensor defaults");
    turb_opts o;
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    CHECK(o.sensor.enabled == 0 && o.sensor.full_well == s.full_well && o.sensor.gain == s.gain &&
              o.sensor.electrons_per_unit == s.electrons_per_unit && o.sensor.read_noise == s.read_noise &&
              o.sensor.adc_bits == s.adc_bits && o.sensor.black_level == s.black_level && o.sensor.tone == s.tone,
          "turb_opts_default: the sensor's defaults");
    CHECK(turb_sensor_check(&s) == TURB_OK, "defaults valid: %s", turb_last_error());
    CHECK_INVALID(turb_sensor_check(NULL), "sensor");

    /* each field out of range, named, before any device work */
#define BAD(field, value)                                                              \
    do {                                                                               \
        turb_sensor t = s;                                                             \
        t.enabled = 1;                                                                 \
        t.field = value;                                                               \
        CHECK_INVALID(turb_sensor_check(&t), "sensor." #field);                       \
        turb_opts q = o;                                                               \
        q.sensor = t;                                                                  \
        turb_plan *pl = NULL;                                                          \
        CHECK_INVALID(turb_plan_create(ctx, &p, H, W, &q, &pl), "opts.sensor." #field); \
        CHECK(pl == NULL, "no plan on a bad sensor");                                  \
    } while (0)
    BAD(electrons_per_unit, 0);
    BAD(electrons_per_unit, NAN);
    BAD(full_well, 0.5);
    BAD(full_well, 1e7);
    BAD(gain, 0);
    BAD(gain, -1);
    BAD(read_noise, -1);
    BAD(read_noise, INFINITY);
    BAD(dark_current, -1);
    BAD(exposure_time, -1);
    BAD(adc_bits, 0);
    BAD(adc_bits, 25);
    BAD(black_level, -1);
    BAD(black_level, 1023);
    BAD(tone, (turb_tone)3);
    {
        turb_sensor t = s;
        t.enabled = 1, t.tone = TURB_TONE_GAMMA, t.gamma = 0;
        CHECK_INVALID(turb_sensor_check(&t), "sensor.gamma");
        t.enabled = 2;
        CHECK_INVALID(turb_sensor_check(&t), "sensor.enabled");
        t.enabled = 0; /* disabled: the other fields are not used, nor checked */
        CHECK(turb_sensor_check(&t) == TURB_OK, "disabled sensor with bad fields: %s", turb_last_error());
    }

    float *img = malloc(sizeof(float) * H * W * C), *a = malloc(sizeof(float) * H * W * C),
          *b = malloc(sizeof(float) * H * W * C);
    for (int i = 0; i < H * W * C; ++i) img[i] = (float)((i * 37) % 101) / 100.0f;

    /* a disabled sensor with garbage fields renders the same options' frame bit for bit */
    turb_plan *p0 = NULL, *p1 = NULL;
    CHECK(turb_plan_create(ctx, &p, H, W, &o, &p0) == TURB_OK, "plan: %s", turb_last_error());
    turb_opts q = o;
    q.sensor.gain = -5, q.sensor.adc_bits = 0;
    CHECK(turb_plan_create(ctx, &p, H, W, &q, &p1) == TURB_OK, "plan, sensor off: %s", turb_last_error());
    CHECK(turb_plan_render(p0, 7, 3, C, img, TURB_WARP_SCATTER, a) == TURB_OK, "render");
    CHECK(turb_plan_render(p1, 7, 3, C, img, TURB_WARP_SCATTER, b) == TURB_OK, "render off");
    CHECK(memcmp(a, b, sizeof(float) * H * W * C) == 0, "sensor off: bit for bit");
    turb_plan_destroy(p1);

    /* on: render = stream = render_cl, and a different frame differs */
    q = o;
    q.sensor.enabled = 1, q.sensor.read_noise = 4, q.sensor.tone = TURB_TONE_SRGB;
    CHECK(turb_plan_create(ctx, &p, H, W, &q, &p1) == TURB_OK, "plan, sensor on: %s", turb_last_error());
    char rep[4096];
    turb_plan_report(p1, rep, sizeof rep);
    CHECK(strstr(rep, "; sensor: ") != NULL, "report names the sensor: %s", rep);
    CHECK(turb_plan_render(p1, 7, 4, C, img, TURB_WARP_SCATTER, a) == TURB_OK, "render on");
    CHECK(turb_plan_render(p1, 7, 5, C, img, TURB_WARP_SCATTER, b) == TURB_OK, "render on");
    CHECK(memcmp(a, b, sizeof(float) * H * W * C) != 0, "frames 4 and 5 differ");
    CHECK(turb_plan_stream(p1, 7, 4, 2, C, img, TURB_WARP_SCATTER, sink, NULL) == TURB_OK, "stream");
    CHECK(memcmp(a, streamed[0], sizeof(float) * H * W * C) == 0, "stream frame 4 = render");
    CHECK(memcmp(b, streamed[1], sizeof(float) * H * W * C) == 0, "stream frame 5 = render");
    int finite = 1;
    for (int i = 0; i < H * W * C; ++i) finite &= isfinite(a[i]) && a[i] >= 0 && a[i] <= 1;
    CHECK(finite, "sRGB frame in [0, 1]");
    {
        void *clc, *cld, *clq;
        turb_context_get_cl(ctx, &clc, &cld, &clq);
        size_t bytes = sizeof(float) * H * W * C;
        cl_int e;
        cl_mem din = clCreateBuffer((cl_context)clc, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bytes, img, &e);
        cl_mem drw = clCreateBuffer((cl_context)clc, CL_MEM_READ_WRITE, bytes, NULL, &e);
        cl_mem dwo = clCreateBuffer((cl_context)clc, CL_MEM_WRITE_ONLY, bytes, NULL, &e);
        CHECK(turb_plan_render_cl(p1, 7, 4, C, din, TURB_WARP_SCATTER, drw) == TURB_OK, "render_cl: %s",
              turb_last_error());
        float *c = malloc(bytes);
        clEnqueueReadBuffer((cl_command_queue)clq, drw, CL_TRUE, 0, bytes, c, 0, NULL, NULL);
        CHECK(memcmp(a, c, bytes) == 0, "render_cl = render with the sensor");
        free(c);
        CHECK_INVALID(turb_plan_render_cl(p1, 7, 4, C, din, TURB_WARP_SCATTER, dwo), "out");
        clReleaseMemObject(din), clReleaseMemObject(drw), clReleaseMemObject(dwo);
    }
    /* stages: ALL = render; WARP | BLUR = the same frame without the sensor; WARP alone = the
     * frame of a blur-none plan (the field does not depend on the blur) */
    {
        float *c = malloc(sizeof(float) * H * W * C), *d = malloc(sizeof(float) * H * W * C);
        size_t bytes = sizeof(float) * H * W * C;
        CHECK(turb_plan_render_stages(p1, 7, 4, C, img, TURB_WARP_SCATTER, TURB_RENDER_ALL, c) == TURB_OK, "all");
        CHECK(memcmp(a, c, bytes) == 0, "stages ALL = render");
        CHECK_INVALID(turb_plan_render_stages(p1, 7, 4, C, img, TURB_WARP_SCATTER, 0, c), "stages");
        CHECK_INVALID(turb_plan_render_stages(p1, 7, 4, C, img, TURB_WARP_SCATTER, 8, c), "stages");
        CHECK_INVALID(turb_plan_render_stages(NULL, 7, 4, C, img, TURB_WARP_SCATTER, 1, c), "plan");
        turb_opts qs = q, qn = o;
        qs.sensor.enabled = 0;
        qn.blur = TURB_BLUR_NONE;
        turb_plan *ps = NULL, *pn = NULL;
        CHECK(turb_plan_create(ctx, &p, H, W, &qs, &ps) == TURB_OK, "plan without sensor");
        CHECK(turb_plan_create(ctx, &p, H, W, &qn, &pn) == TURB_OK, "plan blur none");
        CHECK(turb_plan_render_stages(p1, 7, 4, C, img, TURB_WARP_SCATTER, TURB_RENDER_WARP | TURB_RENDER_BLUR, c) ==
                  TURB_OK, "warp | blur");
        CHECK(turb_plan_render(ps, 7, 4, C, img, TURB_WARP_SCATTER, d) == TURB_OK, "render without sensor");
        CHECK(memcmp(c, d, bytes) == 0, "stages WARP | BLUR = the plan without the sensor");
        CHECK(turb_plan_render_stages(p1, 7, 4, C, img, TURB_WARP_GATHER, TURB_RENDER_WARP, c) == TURB_OK, "warp");
        CHECK(turb_plan_render(pn, 7, 4, C, img, TURB_WARP_GATHER, d) == TURB_OK, "render blur none");
        CHECK(memcmp(c, d, bytes) == 0, "stages WARP = the blur-none plan's frame");
        CHECK(turb_plan_render_stages(pn, 7, 4, C, img, TURB_WARP_GATHER, TURB_RENDER_BLUR, c) == TURB_OK, "blur");
        CHECK(memcmp(c, img, bytes) == 0, "stages BLUR of a blur-none plan = the image");
        turb_plan_destroy(ps), turb_plan_destroy(pn);
        free(c), free(d);
    }
    turb_plan_destroy(p0);
    turb_plan_destroy(p1);
    free(img), free(a), free(b);
    turb_context_destroy(ctx);
    printf("test_sensor: %d checks, %d failures\n", checks, failures);
    return failures != 0;
}
