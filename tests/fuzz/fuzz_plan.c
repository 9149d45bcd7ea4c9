/* libFuzzer target: random physical parameters (NaN, Inf, denormal, zero, huge
 * and ordinary values), scene sizes 1..4096, tolerances, methods and channel
 * counts, driving turb_params_derive, turb_plan_create, one field, one render
 * and turb_warp with a random field. The contract checked on every input:
 *   - no crash, no sanitizer report (the target is built with ASan + UBSan);
 *   - every failure returns a documented status with a non-empty message;
 *   - every success gives finite output.
 * Large scenes are rare (a byte selects them) so that the run explores the
 * parameter space rather than waiting on big FFTs.
 *
 *   build: scripts/fuzz.sh (clang, -fsanitize=fuzzer,address,undefined) */
#include "turb.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static turb_context *ctx;

typedef struct {
    const uint8_t *p;
    size_t n;
} input;

static uint8_t byte(input *in)
{
    if (!in->n) return 0;
    --in->n;
    return *in->p++;
}

/* A value near `typical` or a special one, chosen by the input. */
static double value(input *in, double typical)
{
    uint8_t k = byte(in);
    switch (k % 16) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -INFINITY;
    case 3: return 0.0;
    case 4: return 4.9e-324; /* denormal */
    case 5: return 1e308;
    case 6: return -typical;
    case 7: return typical * 1e-6;
    case 8: return typical * 1e6;
    default: return typical * pow(2.0, ((int)byte(in) - 128) / 16.0); /* within a factor 256 */
    }
}

/* The input being run, written to fuzz-violation-input by die() so that a
 * contract violation can be replayed (libFuzzer's own crash file is not written
 * for every abort path). */
static const uint8_t *current_data;
static size_t current_size;

static void die(const char *what, turb_status st)
{
    fprintf(stderr, "contract violated: %s (status %d: %s)\n", what, (int)st, turb_last_error());
    FILE *f = fopen("fuzz-violation-input", "wb");
    if (f) {
        fwrite(current_data, 1, current_size, f);
        fclose(f);
        fprintf(stderr, "input written to fuzz-violation-input (%zu bytes)\n", current_size);
    }
    abort();
}

static void expect_error(turb_status st, const char *what)
{
    if (st < 0 || st > 11) die(what, st);
    if (st != TURB_OK && turb_last_error()[0] == '\0') die("empty error message", st);
}

static int finite_all(const float *a, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!ctx && turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no OpenCL device: %s\n", turb_last_error());
        abort();
    }
    current_data = data, current_size = size;
    input in = {data, size};
    turb_params p;
    turb_params_preset("fig10", &p);
    p.cn2 = value(&in, p.cn2);
    p.distance = value(&in, p.distance);
    p.focal_length = value(&in, p.focal_length);
    if (byte(&in) & 1) {
        p.aperture = 0;
        p.f_number = value(&in, 5.6);
    } else {
        p.aperture = value(&in, p.aperture > 0 ? p.aperture : 0.05);
    }
    p.wavelength = value(&in, p.wavelength);
    p.pixel_pitch = value(&in, p.pixel_pitch);
    p.height = value(&in, p.height);
    if (byte(&in) & 1) p.outer_scale = value(&in, 1.0);
    turb_status st = turb_params_derive(&p);
    expect_error(st, "turb_params_derive");

    /* sizes: mostly small, sometimes up to 4096 */
    uint8_t big = byte(&in);
    int lim = big > 250 ? 4096 : big > 230 ? 512 : 64;
    int H = 1 + (int)(((unsigned)byte(&in) << 8 | byte(&in)) % lim);
    int W = 1 + (int)(((unsigned)byte(&in) << 8 | byte(&in)) % lim);
    if (byte(&in) == 255) H = -H; /* invalid */
    int channels = (int)(byte(&in) % 18); /* 0 and 17 are invalid */
    turb_opts o;
    turb_opts_default(&o);
    uint8_t m = byte(&in);
    o.method = (turb_method)(m % 4); /* 3 is invalid */
    static const double TOLS[] = {1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 5e-5, 1e-6, 0.0, -1.0, 1.0, NAN};
    o.tolerance = TOLS[byte(&in) % (sizeof TOLS / sizeof *TOLS)];
    o.measure_error = (size_t)(H > 0 ? H : 1) * (size_t)W <= 4096;
    /* frozen flow: one or two wind samples of any size, any frame rate, 0..17 layers
     * (17 invalid), boiling of any sign */
    double wind[6];
    uint8_t fl = byte(&in);
    if (fl & 1) {
        int nw = 1 + ((fl >> 1) & 1);
        for (int i = 0; i < nw; ++i) {
            wind[3 * i] = nw == 1 ? 0.0 : (i ? value(&in, 1.0) : 0.0);
            wind[3 * i + 1] = value(&in, 0.1) * (byte(&in) & 1 ? -1 : 1);
            wind[3 * i + 2] = value(&in, 0.05) * (byte(&in) & 1 ? -1 : 1);
        }
        o.wind = wind, o.n_wind = nw;
        o.frame_rate = value(&in, 30.0);
        o.n_layers = byte(&in) % 18;
        o.boiling = (fl & 4) ? value(&in, 1.0) * (byte(&in) & 1 ? -1 : 1) : 0.0;
    }

    turb_plan *plan = NULL;
    if (st == TURB_OK) {
        st = turb_plan_create(ctx, &p, H, W, &o, &plan);
        expect_error(st, "turb_plan_create");
        if (st == TURB_OK && o.measure_error) {
            turb_plan_info info;
            turb_plan_info_get(plan, &info);
            if (!(info.covariance_error >= 0) || !isfinite(info.covariance_error))
                die("covariance_error not finite", TURB_OK);
        }
    }
    if (plan) {
        size_t npx = (size_t)H * W;
        float *field = malloc(npx * 2 * sizeof(float));
        int64_t frame = byte(&in);
        if (o.wind && (frame & 1)) frame = (int64_t)byte(&in) << 44; /* far frames (and > 2^52: refused) */
        st = turb_plan_field(plan, byte(&in), frame, field);
        expect_error(st, "turb_plan_field");
        if (st == TURB_OK && !finite_all(field, npx * 2)) die("non-finite field", st);
        if (channels >= 1 && channels <= 16 && npx * channels <= (size_t)1 << 22) {
            float *img = malloc(npx * channels * sizeof(float)), *out = malloc(npx * channels * sizeof(float));
            for (size_t i = 0; i < npx * channels; ++i) img[i] = (float)(i % 7);
            st = turb_plan_render(plan, 1, 2, channels, img, (turb_warp_method)(byte(&in) % 2), out);
            expect_error(st, "turb_plan_render");
            if (st == TURB_OK && !finite_all(out, npx * channels)) {
                fprintf(stderr, "frame %dx%dx%d, method %d, tolerance %g: cn2 %g L %g f %g D %g N %g lambda %g pitch %g "
                        "h %g L0 %g: sigma_px %g f_theta_d_px %g rho %g\n", H, W, channels, (int)o.method, o.tolerance,
                        p.cn2, p.distance, p.focal_length, p.aperture, p.f_number, p.wavelength, p.pixel_pitch,
                        p.height, p.outer_scale, p.sigma_px, p.f_theta_d_px, p.rho);
                die("non-finite frame", st);
            }
            free(img), free(out);
        }
        free(field);
        turb_plan_destroy(plan);
    }

    /* turb_warp with a random field: huge, NaN, sub-pixel, larger than the image */
    int h = 1 + byte(&in) % 40, w = 1 + byte(&in) % 40, c = 1 + byte(&in) % 4;
    float *img = malloc(sizeof(float) * h * w * c), *out = malloc(sizeof(float) * h * w * c);
    float *fld = malloc(sizeof(float) * h * w * 2);
    for (int i = 0; i < h * w * c; ++i) img[i] = (float)((i * 37) % 11);
    double scale = value(&in, 3.0);
    for (int i = 0; i < h * w * 2; ++i) fld[i] = (float)(scale * (((int)byte(&in)) - 128) / 128.0);
    st = turb_warp(ctx, h, w, c, img, fld, (turb_warp_method)(byte(&in) % 3), out);
    expect_error(st, "turb_warp");
    if (st == TURB_OK && !finite_all(out, (size_t)h * w * c)) die("non-finite warp", st);
    free(img), free(out), free(fld);
    return 0;
}
