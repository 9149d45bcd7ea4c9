/* Camera sensor after the blur (docs/sensor.md).
 *
 * The model of turb.h's turb_sensor (the photon-transfer model of EMVA 1288, release 4.0,
 * Sec. 2: Poisson photo- and dark electrons, a saturating well, Gaussian read noise, a
 * uniform quantiser with offset), on the device in kernels/sensor.cl:
 *   e  = min(full_well, Poisson(max(v, 0) electrons_per_unit + dark_current exposure_time))
 *   DN = clamp(round(black_level + (e + read_noise z) / gain), 0, 2^adc_bits - 1)
 *   y  = tone((DN - black_level) gain / electrons_per_unit)
 * Shot noise is drawn exactly: by inversion of the cdf below a mean of 10, by Hoermann's
 * transformed rejection (PTRS, exact) above, both from counter-based Philox uniforms. */
#define _POSIX_C_SOURCE 200809L
#include "imaging/sensor.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/launch.h"

/* The largest well: Poisson draws near it (up to 2 full_well + 100) stay exact integers in
 * float32 (< 2^24). */
#define SENSOR_MAX_FULL_WELL 4e6
#define SENSOR_MAX_ELECTRONS_PER_UNIT 1e9

/* The tone curve is read from a table of every DN up to this many levels (16-bit ADCs). */
#define SENSOR_MAX_TONE_LEVELS 65536

struct turb__sensor {
    turb_context *ctx;
    turb_sensor s;
    cl_kernel k, k_retry;
    /* the elements whose first Poisson attempt was rejected (kernels/sensor.cl): indices, room
     * for retry_cap, and their count */
    cl_mem retry_list, retry_count;
    size_t retry_cap;
    cl_mem tone_lut;       /* the tone curve at every DN (tone_levels > 0), else 1 float unused */
    cl_uint tone_levels;
    char report[320];
};

static int finite_in(double x, double lo, double hi) { return isfinite(x) && x >= lo && x <= hi; }

turb_status turb_sensor_check(const turb_sensor *s)
{
    turb_status st = turb__check_ptr(s, "sensor");
    return st != TURB_OK ? st : turb__sensor_check(s);
}

turb_status turb__sensor_check(const turb_sensor *s)
{
    if (s->enabled != 0 && s->enabled != 1)
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.enabled = %d: must be 0 or 1", s->enabled);
    if (!s->enabled) return TURB_OK;
    if (!finite_in(s->electrons_per_unit, 0, SENSOR_MAX_ELECTRONS_PER_UNIT) || !(s->electrons_per_unit > 0))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.electrons_per_unit = %g e-: must be in (0, %g]",
                          s->electrons_per_unit, SENSOR_MAX_ELECTRONS_PER_UNIT);
    if (!finite_in(s->full_well, 1, SENSOR_MAX_FULL_WELL))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.full_well = %g e-: must be in [1, %g]", s->full_well,
                          SENSOR_MAX_FULL_WELL);
    if (!finite_in(s->gain, 0, 1e9) || !(s->gain > 0))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.gain = %g e-/DN: must be in (0, 1e9]", s->gain);
    if (!finite_in(s->read_noise, 0, 1e9))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.read_noise = %g e-: must be finite, in [0, 1e9]",
                          s->read_noise);
    if (!finite_in(s->dark_current, 0, 1e9))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.dark_current = %g e-/s: must be finite, in [0, 1e9]",
                          s->dark_current);
    if (!finite_in(s->exposure_time, 0, 1e6))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.exposure_time = %g s: must be finite, in [0, 1e6]",
                          s->exposure_time);
    if (!(s->dark_current * s->exposure_time <= SENSOR_MAX_FULL_WELL))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.sensor: dark_current x exposure_time = %g e-: must be <= %g (the largest well)",
                          s->dark_current * s->exposure_time, SENSOR_MAX_FULL_WELL);
    if (s->adc_bits < 1 || s->adc_bits > 24)
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.adc_bits = %d: must be in 1..24", s->adc_bits);
    double dn_max = ldexp(1.0, s->adc_bits) - 1;
    if (!isfinite(s->black_level) || !(s->black_level >= 0) || !(s->black_level < dn_max))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.black_level = %g DN: must be in [0, %g) (2^adc_bits - 1)",
                          s->black_level, dn_max);
    if (s->tone != TURB_TONE_LINEAR && s->tone != TURB_TONE_SRGB && s->tone != TURB_TONE_GAMMA)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.sensor.tone = %d: must be TURB_TONE_LINEAR (0), TURB_TONE_SRGB (1) or TURB_TONE_GAMMA (2)",
                          (int)s->tone);
    if (s->tone == TURB_TONE_GAMMA && !finite_in(s->gamma, 0.01, 100))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.sensor.gamma = %g: must be in [0.01, 100]", s->gamma);
    return TURB_OK;
}

turb_status turb__sensor_create(turb_context *ctx, const turb_sensor *s, turb__sensor **out)
{
    *out = NULL;
    turb_status st;
    if ((st = turb__sensor_check(s)) != TURB_OK) return st;
    if (!s->enabled) return TURB_OK;
    turb__sensor *r = calloc(1, sizeof *r);
    if (!r) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (sensor)");
    r->ctx = ctx, r->s = *s;
    if ((st = turb__kernel_create(ctx, "noise.cl+sensor.cl", "sensor_apply", NULL, &r->k)) != TURB_OK) {
        free(r);
        return st;
    }
    if ((st = turb__kernel_create(ctx, "noise.cl+sensor.cl", "sensor_retry_list", NULL, &r->k_retry)) != TURB_OK) {
        turb__sensor_destroy(r);
        return st;
    }
    /* sRGB and gamma: the curve depends on the DN alone, so it is made once per plan by the
     * same expressions (sensor_tone_table) instead of a pow per element (bit for bit). */
    double levels = ldexp(1.0, s->adc_bits);
    r->tone_levels = s->tone != TURB_TONE_LINEAR && levels <= SENSOR_MAX_TONE_LEVELS ? (cl_uint)levels : 0;
    cl_int err;
    r->tone_lut = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, sizeof(float) * (r->tone_levels ? r->tone_levels : 1),
                                      NULL, &err);
    if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (sensor tone table)");
    if (st == TURB_OK) {
        r->retry_count = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, sizeof(cl_uint), NULL, &err);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (sensor retry count)");
    }
    if (st == TURB_OK && r->tone_levels) {
        cl_kernel kt = NULL;
        st = turb__kernel_create(ctx, "noise.cl+sensor.cl", "sensor_tone_table", NULL, &kt);
        cl_float black = (cl_float)s->black_level, scale = (cl_float)(s->gain / s->electrons_per_unit);
        cl_float inv_gamma = (cl_float)(1.0 / s->gamma);
        cl_int tone = (cl_int)s->tone;
        size_t g = (r->tone_levels + 7) / 8;
        if (st == TURB_OK)
            st = TURB_LAUNCH(ctx->queue, kt, 1, &g, TURB_ARG(r->tone_levels), TURB_ARG(black), TURB_ARG(scale),
                             TURB_ARG(tone), TURB_ARG(inv_gamma), TURB_ARG(r->tone_lut));
        if (kt) clReleaseKernel(kt); /* the enqueued launch keeps what it needs */
    }
    if (st != TURB_OK) {
        turb__sensor_destroy(r);
        return st;
    }
    static const char *const tones[] = {"linear", "sRGB", "gamma"};
    char tone[48];
    if (s->tone == TURB_TONE_GAMMA)
        snprintf(tone, sizeof tone, "gamma 1/%.3g", s->gamma);
    else
        snprintf(tone, sizeof tone, "%s", tones[s->tone]);
    snprintf(r->report, sizeof r->report,
             "; sensor: %.4g e- at 1.0, full well %.4g e-, gain %.4g e-/DN, read noise %.3g e-, dark %.3g e- "
             "(%.3g e-/s x %.3g s), %d-bit ADC, black %.4g DN, tone %s; shot noise exact Poisson",
             s->electrons_per_unit, s->full_well, s->gain, s->read_noise, s->dark_current * s->exposure_time,
             s->dark_current, s->exposure_time, s->adc_bits, s->black_level, tone);
    *out = r;
    return TURB_OK;
}

void turb__sensor_destroy(turb__sensor *s)
{
    if (!s) return;
    if (s->k) clReleaseKernel(s->k);
    if (s->k_retry) clReleaseKernel(s->k_retry);
    cl_mem m[] = {s->tone_lut, s->retry_list, s->retry_count};
    for (int i = 0; i < 3; ++i)
        if (m[i]) clReleaseMemObject(m[i]);
    free(s);
}

turb_status turb__sensor_enqueue(turb__sensor *r, uint64_t seed, int64_t index, cl_mem frame, size_t n_values)
{
    if (!r) return TURB_OK;
    const turb_sensor *s = &r->s;
    cl_uint n = (cl_uint)n_values; /* height, width <= 16384 and channels <= 16: n <= 2^32 - 1 */
    cl_ulong sd = seed, fr = (cl_ulong)index;
    cl_float epu = (cl_float)s->electrons_per_unit, dark = (cl_float)(s->dark_current * s->exposure_time);
    cl_float fw = (cl_float)s->full_well, rn = (cl_float)s->read_noise, inv_gain = (cl_float)(1.0 / s->gain);
    cl_float black = (cl_float)s->black_level, dn_max = (cl_float)(ldexp(1.0, s->adc_bits) - 1);
    cl_float scale = (cl_float)(s->gain / s->electrons_per_unit), inv_gamma = (cl_float)(1.0 / s->gamma);
    cl_int tone = (cl_int)s->tone;
    cl_int err;
    if (r->retry_cap < n_values) {
        /* every element may need a retry (in principle); a list still in use by queued
         * kernels lives on until they finish (OpenCL's reference counting) */
        cl_mem list = turb__create_buffer(r->ctx->context, CL_MEM_READ_WRITE, n_values * sizeof(cl_uint), NULL, &err);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (sensor retry list)");
        if (r->retry_list) clReleaseMemObject(r->retry_list);
        r->retry_list = list, r->retry_cap = n_values;
    }
    const cl_uint zero = 0;
    err = clEnqueueFillBuffer(r->ctx->queue, r->retry_count, &zero, sizeof zero, 0, sizeof zero, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueFillBuffer (sensor retry count)");
    size_t g = (n_values + 7) / 8; /* eight elements per work-item */
    turb_status st = TURB_LAUNCH(r->ctx->queue, r->k, 1, &g, TURB_ARG(n), TURB_ARG(sd), TURB_ARG(fr), TURB_ARG(epu),
                                 TURB_ARG(dark), TURB_ARG(fw), TURB_ARG(rn), TURB_ARG(inv_gain), TURB_ARG(black),
                                 TURB_ARG(dn_max), TURB_ARG(scale), TURB_ARG(tone), TURB_ARG(inv_gamma),
                                 TURB_ARG(r->tone_levels), TURB_ARG(r->tone_lut), TURB_ARG(frame),
                                 TURB_ARG(r->retry_list), TURB_ARG(r->retry_count));
    if (st != TURB_OK) return st;
    /* ~12 % of the elements are listed; eight per work-item, one sweep holds 1/8 of them all */
    size_t gr = (n_values + 63) / 64;
    return TURB_LAUNCH(r->ctx->queue, r->k_retry, 1, &gr, TURB_ARG(sd), TURB_ARG(fr), TURB_ARG(epu), TURB_ARG(dark),
                       TURB_ARG(fw), TURB_ARG(rn), TURB_ARG(inv_gain), TURB_ARG(black), TURB_ARG(dn_max),
                       TURB_ARG(scale), TURB_ARG(tone), TURB_ARG(inv_gamma), TURB_ARG(r->tone_levels),
                       TURB_ARG(r->tone_lut), TURB_ARG(frame), TURB_ARG(r->retry_list), TURB_ARG(r->retry_count));
}

const char *turb__sensor_report(const turb__sensor *s) { return s ? s->report : ""; }
