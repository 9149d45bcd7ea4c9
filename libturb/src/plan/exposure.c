/* Frames with an exposure time (docs/exposure.md). A camera integrates the image over
 * its exposure; under frozen flow the tilt moves meanwhile, so frame t is
 *
 *     I_t = (1/E) \int_t^{t+E} warp(I, u(., s)) ds   (s, E in frames),
 *
 * taken by the midpoint rule on K sub-frames s_k = t + (k + 1/2) E / K. K is the
 * planner's: the displacement changes by at most opts.exposure_step px rms between
 * sub-frames (from the layers' speeds through their space-time correlation), and
 * every screen life T is sampled at T / 8 or finer (the crossfade's weights, boiling). A still atmosphere (no shift, screens for ever) keeps K = 1 at
 * s = t: the instantaneous frame, bit for bit, at no extra cost. Sub-frames are
 * paired into one transform as frames 2m, 2m + 1 are, so K sub-frames cost
 * ceil(K / 2) syntheses and K warps (the scatter's tiles search once per batch of up to
 * turb__warp_batch_max sub-frames); the blur's shift-invariant part is applied once to
 * the frame (by the caller). */
#define _POSIX_C_SOURCE 200809L
#include "plan/exposure.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/launch.h"
#include "plan/plan_internal.h"
#include "imaging/warp_internal.h"

struct turb__exposure {
    int K;       /* sub-frames per frame */
    int still;   /* the atmosphere does not change: frame t itself */
    double E;    /* exposure [frames] */
    double step; /* the fastest layer's motion between sub-frames reached [px] */
    cl_kernel k_acc;
    cl_mem scratch;
    size_t scratch_floats;
    cl_mem fields[TURB_WARP_BATCH]; /* a batch's sub-frame fields (slot 0: the plan's) */
    int n_fields;
    char report[384];
};

turb_status turb__exposure_check_opts(const turb_opts *o)
{
    if (!isfinite(o->exposure) || !(o->exposure >= 0) || o->exposure > 1e6)
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.exposure = %g s: must be finite, in [0, 1e6]", o->exposure);
    if (!isfinite(o->exposure_step) || (o->exposure_step != 0 && !(o->exposure_step >= 0.01 && o->exposure_step <= 1000)))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.exposure_step = %g px: must be 0 (default %.2g) or in [0.01, 1000]",
                          o->exposure_step, TURB_EXPOSURE_STEP_DEFAULT);
    if (o->wind && !(o->exposure * o->frame_rate < 0.5 * (double)TURB_EXPOSURE_MAX_FRAME))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.exposure = %g s at %g Hz: must be below 2^39 frame intervals",
                          o->exposure, o->frame_rate);
    if (o->exposure > 0 && !o->wind)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.exposure = %g s: needs opts.wind (independent frames have no time between them)",
                          o->exposure);
    return TURB_OK;
}

turb_status turb__exposure_create(turb_plan *pl, turb__exposure **out)
{
    *out = NULL;
    const turb_opts *o = &pl->opts;
    if (!(o->exposure > 0)) return TURB_OK;
    int n = pl->info.n_layers;
    turb_flow_layer L[16];
    if (!pl->ops->flow_layers || !pl->ops->synthesise_times || n < 1 || n > 16)
        return turb__fail(TURB_ERR_INTERNAL, "exposure: the plan's method has no frozen-flow layers");
    turb_status st = pl->ops->flow_layers(pl->method, n, L);
    if (st != TURB_OK) return st;
    turb__exposure *x = calloc(1, sizeof *x);
    if (!x) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (exposure)");
    x->E = o->exposure * o->frame_rate;
    double step = o->exposure_step > 0 ? o->exposure_step : TURB_EXPOSURE_STEP_DEFAULT;
    double speed = 0, k_life = 0; /* fastest layer [px/frame]; sub-frames the shortest life asks */
    for (int j = 0; j < n; ++j) {
        speed = fmax(speed, hypot(L[j].layer.shift_x, L[j].layer.shift_y));
        int64_t T[2] = {L[j].epoch_frames, L[j].epoch_frames_coarse};
        for (int p = 0; p < 2; ++p)
            if (T[p] > 0 && !(p == 0 && L[j].rigid)) /* a rigid fine part is never crossfaded */
                k_life = fmax(k_life, TURB_EXPOSURE_PER_LIFE * x->E / (double)T[p]);
    }
    x->still = speed == 0 && k_life == 0;
    /* The rms change of the displacement between sub-frames h frames apart,
     * sigma (2 (2 - Bxx(0, h) - Byy(0, h)))^(1/2), from the layers' space-time
     * correlation (turb_space_time_correlation), at h = E / K for K = 1 .. max: the
     * smallest K whose change is <= step. It grows with the layers' speeds: a sub-frame
     * sum then samples each image point's path over the exposure at <= step px. */
    int kmax = TURB_EXPOSURE_MAX_SUBFRAMES, k_move = 1;
    double *du = calloc((size_t)kmax, sizeof(double));
    if (!du) {
        turb__exposure_destroy(x);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (exposure)");
    }
    if (!x->still) {
        double *buf = calloc((size_t)kmax * 8, sizeof(double));
        if (!buf) {
            free(du);
            turb__exposure_destroy(x);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (exposure)");
        }
        double *zero = buf, *tau = buf + kmax, *B = buf + 2 * (size_t)kmax;
        for (int k = 0; k < kmax; ++k) tau[k] = x->E / (k + 1);
        st = turb_space_time_correlation(&pl->params, (turb_geometry)o->geometry, n, o->wind, o->n_wind, o->frame_rate,
                                         o->boiling, (size_t)kmax, zero, zero, tau, B);
        if (st != TURB_OK) {
            free(buf), free(du);
            turb__exposure_destroy(x);
            return st;
        }
        k_move = kmax + 1;
        for (int k = kmax - 1; k >= 0; --k) {
            du[k] = pl->params.sigma_px * sqrt(fmax(0.0, 2 * (2 - B[4 * k] - B[4 * k + 3])));
            if (du[k] <= step) k_move = k + 1;
        }
        free(buf);
    }
    double k = fmax(fmax((double)k_move, ceil(k_life)), 1);
    int capped = k > kmax;
    x->K = capped ? kmax : (int)k;
    x->step = speed * x->E / x->K;
    double change = du[x->K - 1];
    free(du);
    if (!x->still && (st = turb__kernel_create(pl->ctx, "exposure.cl", "exposure_accumulate", NULL, &x->k_acc))) {
        turb__exposure_destroy(x);
        return st;
    }
    pl->info.exposure_subframes = x->K;
    pl->info.exposure_frames = x->E;
    pl->info.exposure_step_px = x->step;
    pl->info.exposure_change_px = change;
    if (x->still)
        snprintf(x->report, sizeof x->report,
                 "; exposure %.4g s (%.4g frames): still atmosphere, the instantaneous frame", o->exposure, x->E);
    else
        snprintf(x->report, sizeof x->report,
                 "; exposure %.4g s (%.4g frames): %d sub-frames over [t, t + %.4g] (%s), fastest layer %.3g "
                 "px/frame, %.3g px between sub-frames, the displacement %.3g px rms",
                 o->exposure, x->E, x->K, x->E,
                 capped ? "capped at the sub-frame limit"
                        : (ceil(k_life) > k_move ? "set by the screen lives" : "set by the displacement step"),
                 speed, x->step, change);
    *out = x;
    return TURB_OK;
}

void turb__exposure_destroy(turb__exposure *x)
{
    if (!x) return;
    if (x->k_acc) clReleaseKernel(x->k_acc);
    if (x->scratch) clReleaseMemObject(x->scratch);
    for (int k = 1; k < x->n_fields; ++k)
        if (x->fields[k]) clReleaseMemObject(x->fields[k]);
    free(x);
}

int turb__exposure_instant(const turb__exposure *x) { return !x || x->still; }

void turb__exposure_subframes(const turb__exposure *x, int *K, double *E)
{
    *K = x ? x->K : 1, *E = x ? x->E : 0;
}

const char *turb__exposure_report(const turb__exposure *x) { return x ? x->report : ""; }

/* Field of one synthesised sub-frame (parity of the pair) warped into dst. */
/* The transform of sub-frames k and k + 1 of frame index (midpoint times
 * s_k = index + (k + 1/2) E / K), or of k alone where it is the last; *two: both. */
static turb_status synthesise_pair(turb_plan *pl, const turb__exposure *x, uint64_t seed, int64_t index, int k,
                                   int *two)
{
    double t[2];
    t[0] = (double)index + (k + 0.5) * x->E / x->K;
    t[1] = k + 1 < x->K ? (double)index + (k + 1.5) * x->E / x->K : t[0];
    *two = k + 1 < x->K;
    return pl->ops->synthesise_times(pl->method, seed, t, two);
}

static turb_status warp_sub(turb_plan *pl, int parity, cl_mem image, turb_warp_method method, cl_mem dst)
{
    turb__profile_start(&pl->prof);
    turb_status st = pl->ops->enqueue_field(pl->method, parity, pl->out);
    turb__profile_stage(&pl->prof, TURB_STAGE_CROP);
    if (st != TURB_OK) return st;
    st = turb__warp_enqueue(pl->render.warp, image, pl->out, method, dst);
    turb__profile_stage(&pl->prof, TURB_STAGE_WARP);
    return st;
}

/* One batch's n fields scattered into the frame; one scatter per field when the frame
 * is too large for batches (B = 1). */
static turb_status flush(turb_plan *pl, cl_mem image, int n, const float *scale, int first, cl_mem frame)
{
    turb__exposure *x = pl->exposure;
    turb__profile_start(&pl->prof);
    turb_status st;
    if (n > 1)
        st = turb__warp_enqueue_batch(pl->render.warp, image, n, x->fields, frame, first, scale);
    else
        st = first ? turb__warp_enqueue(pl->render.warp, image, x->fields[0], TURB_WARP_SCATTER, frame)
                   : turb__warp_enqueue_add(pl->render.warp, image, x->fields[0], frame, scale[0]);
    turb__profile_stage(&pl->prof, TURB_STAGE_WARP);
    return st;
}

/* The scatter's sub-frames in batches of at most turb__warp_batch_max (K split evenly): each
 * batch's fields are cropped into their own buffers and scattered with one search per tile
 * (turb__warp_enqueue_batch), the frame bit for bit that of one scatter per sub-frame
 * added into it: frame = (frame + warp) * scale, scale 1/K with the last sub-frame. */
static turb_status scatter_batches(turb_plan *pl, uint64_t seed, int64_t index, cl_mem image, cl_mem frame)
{
    turb__exposure *x = pl->exposure;
    turb_status st;
    int most = turb__warp_batch_max(pl->H, pl->W);
    int batches = (x->K + most - 1) / most, B = (x->K + batches - 1) / batches;
    if (x->n_fields < B) {
        x->fields[0] = pl->out;
        if (!x->n_fields) x->n_fields = 1;
        for (; x->n_fields < B; ++x->n_fields) {
            cl_int err;
            x->fields[x->n_fields] = turb__create_buffer(pl->ctx->context, CL_MEM_READ_WRITE,
                                                         (size_t)pl->W * pl->H * 2 * sizeof(float), NULL, &err);
            if (err != CL_SUCCESS) {
                x->fields[x->n_fields] = NULL;
                return turb__cl_fail(err, "clCreateBuffer (exposure sub-frame fields)");
            }
        }
    }
    /* the pairs of K in a row, whatever the batches: a pair's second field may open the
     * next batch (its crop reads the pair's transform, untouched until the next synthesis) */
    float scale[TURB_WARP_BATCH];
    int b = 0, first = 1;
    for (int k = 0; k < x->K;) {
        int two;
        if ((st = synthesise_pair(pl, x, seed, index, k, &two)) != TURB_OK) return st;
        for (int p = 0; p < 1 + two; ++p, ++k) {
            turb__profile_start(&pl->prof);
            st = pl->ops->enqueue_field(pl->method, p, x->fields[b]);
            turb__profile_stage(&pl->prof, TURB_STAGE_CROP);
            if (st != TURB_OK) return st;
            scale[b++] = k == x->K - 1 ? (float)(1.0 / x->K) : 1.0f;
            if (b == B || k == x->K - 1) {
                if ((st = flush(pl, image, b, scale, first, frame)) != TURB_OK) return st;
                b = 0, first = 0;
            }
        }
    }
    pl->prof.frames++;
    return TURB_OK;
}

turb_status turb__exposure_enqueue(turb_plan *pl, uint64_t seed, int64_t index, cl_mem image, turb_warp_method method,
                                   int channels, cl_mem frame)
{
    turb__exposure *x = pl->exposure;
    size_t n = (size_t)pl->H * pl->W * channels;
    turb_status st;
    double last = (double)index + x->E;
    if (!(last < (double)TURB_EXPOSURE_MAX_FRAME))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "index = %lld: with an exposure of %g frames, frames must end before 2^40 (the sub-frame "
                          "times keep 2^-12 frame)",
                          (long long)index, x->E);
    /* The scatter adds each sub-frame into the frame as it warps it (no scratch frame, no
     * accumulate pass: the same float operations), a batch of sub-frames with one search per
     * tile; the gather warps into a scratch frame. */
    int fused = method == TURB_WARP_SCATTER;
    if (x->K > 1 && !fused && x->scratch_floats < n) {
        cl_int err;
        if (x->scratch) clReleaseMemObject(x->scratch);
        x->scratch_floats = 0;
        x->scratch = turb__create_buffer(pl->ctx->context, CL_MEM_READ_WRITE, n * sizeof(float), NULL, &err);
        if (err != CL_SUCCESS) {
            x->scratch = NULL;
            return turb__cl_fail(err, "clCreateBuffer (exposure sub-frame)");
        }
        x->scratch_floats = n;
    }
    if (x->K == 1) {
        /* One sub-frame, at t + E/2: frames 2m and 2m + 1 share a transform as
         * instantaneous frames do, so a frame costs what an instantaneous one does.
         * The pair cache tags it -2 - m (instantaneous pairs are >= 0, nothing is -1). */
        int64_t m = index / 2;
        double t[2] = {(double)(2 * m) + 0.5 * x->E, (double)(2 * m + 1) + 0.5 * x->E};
        int two = 1;
        if (pl->cached_pair != -2 - m || pl->cached_seed != seed) {
            pl->cached_pair = -1;
            if ((st = pl->ops->synthesise_times(pl->method, seed, t, &two)) != TURB_OK) return st;
            if (two) pl->cached_pair = -2 - m, pl->cached_seed = seed;
        }
        if (!two) { /* the two times need more screens than a pair holds: this frame alone */
            double one[2] = {(double)index + 0.5 * x->E, (double)index + 0.5 * x->E};
            if ((st = pl->ops->synthesise_times(pl->method, seed, one, &two)) != TURB_OK) return st;
        }
        if ((st = warp_sub(pl, two ? (int)(index & 1) : 0, image, method, frame)) != TURB_OK) {
            pl->cached_pair = -1;
            return st;
        }
        pl->prof.frames++;
        return TURB_OK;
    }
    /* the pair cache holds integral frames only */
    pl->cached_pair = -1;
    if (fused) return scatter_batches(pl, seed, index, image, frame);
    cl_uint nn = (cl_uint)n;
    for (int k = 0; k < x->K;) {
        int two;
        if ((st = synthesise_pair(pl, x, seed, index, k, &two)) != TURB_OK) return st;
        for (int p = 0; p < 1 + two; ++p, ++k) {
            /* the sum is scaled by 1/K with the last sub-frame: (acc + sub) * scale */
            cl_float scale = k == x->K - 1 ? (cl_float)(1.0 / x->K) : 1.0f;
            if ((st = warp_sub(pl, p, image, method, k == 0 ? frame : x->scratch)) != TURB_OK) return st;
            if (k > 0) {
                size_t g = n;
                if ((st = TURB_LAUNCH(pl->ctx->queue, x->k_acc, 1, &g, TURB_ARG(frame), TURB_ARG(x->scratch),
                                      TURB_ARG(nn), TURB_ARG(scale))) != TURB_OK)
                    return st;
            }
        }
    }
    pl->prof.frames++;
    return TURB_OK;
}

static turb_status field_at_locked(turb_plan *pl, uint64_t seed, double time, float *out)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    if (!pl->opts.wind || !pl->ops->synthesise_times)
        return turb__fail(TURB_ERR_INVALID_ARG, "plan: created without opts.wind, its frames have no time");
    if (!isfinite(time) || !(time >= 0) || !(time < ldexp(1.0, 52)))
        return turb__fail(TURB_ERR_INVALID_ARG, "time = %g frames: must be finite, in [0, 2^52)", time);
    const double t[2] = {time, time};
    int paired = 0;
    pl->cached_pair = -1;
    if ((st = pl->ops->synthesise_times(pl->method, seed, t, &paired)) != TURB_OK) return st;
    if ((st = pl->ops->enqueue_field(pl->method, 0, pl->out)) != TURB_OK) return st;
    cl_int err = clEnqueueReadBuffer(pl->ctx->queue, pl->out, CL_TRUE, 0, (size_t)pl->W * pl->H * 2 * sizeof(float),
                                     out, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "reading the field");
}

turb_status turb_plan_field_at(turb_plan *pl, uint64_t seed, double time, float *out)
{
    if (!pl) return turb__fail(TURB_ERR_INVALID_ARG, "plan: must not be NULL");
    pthread_mutex_lock(&pl->lock);
    turb_status st = field_at_locked(pl, seed, time, out);
    pthread_mutex_unlock(&pl->lock);
    return st;
}
