/* Plans: everything a scene's frames need, computed once, then cheap frames
 * (FINUFFT-style create / execute / destroy).
 *
 * This file validates the inputs, checks the memory a method needs, dispatches
 * to the method's ops table (method.h: two_scale*.c for `exact`, paper.c,
 * single_grid.c), steps to a finer calibrated tier when the exact error misses
 * the tolerance, and serves the public plan API. */
#define _POSIX_C_SOURCE 200809L
#include "plan/plan_internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "imaging/blur.h"
#include "imaging/blur_field.h"
#include "imaging/blur_random.h"
#include "imaging/sensor.h"
#include "fft/fft.h"
#include "synthesis/flow.h"
#include "plan/exposure.h"
#include "plan/scene_cache.h"
#include "core/prefetch.h"
#include "plan/plan_memory.h"


static const turb__method_ops *method_ops(turb_method m)
{
    switch (m) {
    case TURB_METHOD_EXACT: return &turb__method_two_scale;
    case TURB_METHOD_PAPER: return &turb__method_paper;
    case TURB_METHOD_SINGLE_GRID: return &turb__method_single_grid;
    }
    return NULL;
}

static turb_status check_opts(const turb_opts *o)
{
    if (o->geometry != TURB_GEOMETRY_SPHERICAL && o->geometry != TURB_GEOMETRY_PAPER)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.geometry = %d: must be TURB_GEOMETRY_SPHERICAL (0) or TURB_GEOMETRY_PAPER (1)",
                          o->geometry);
    if (o->near_object != TURB_NEAR_OBJECT_GEOMETRIC && o->near_object != TURB_NEAR_OBJECT_RYTOV)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.near_object = %d: must be TURB_NEAR_OBJECT_GEOMETRIC (0) or TURB_NEAR_OBJECT_RYTOV (1)",
                          (int)o->near_object);
    if (o->near_object == TURB_NEAR_OBJECT_RYTOV && o->geometry != TURB_GEOMETRY_SPHERICAL)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.near_object = TURB_NEAR_OBJECT_RYTOV: needs opts.geometry = TURB_GEOMETRY_SPHERICAL "
                          "(the filter is read on each layer's footprint)");
    if (o->near_object == TURB_NEAR_OBJECT_RYTOV && o->wind)
        return turb__fail(TURB_ERR_UNSUPPORTED,
                          "opts.near_object = TURB_NEAR_OBJECT_RYTOV: frozen flow (opts.wind) has geometric layers only");
    if (!(o->blur_basis_tolerance >= 0 && o->blur_basis_tolerance <= 0.5))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.blur_basis_tolerance = %g: must be 0 (default: the direct sum) or in (0, 0.5]",
                          o->blur_basis_tolerance);
    if (o->blur_convolution != TURB_BLUR_CONVOLUTION_AUTO && o->blur_convolution != TURB_BLUR_CONVOLUTION_BASIS &&
        o->blur_convolution != TURB_BLUR_CONVOLUTION_DIRECT && o->blur_convolution != TURB_BLUR_CONVOLUTION_TILES)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.blur_convolution = %d: must be TURB_BLUR_CONVOLUTION_AUTO (0), "
                          "TURB_BLUR_CONVOLUTION_BASIS (1), TURB_BLUR_CONVOLUTION_DIRECT (2) or "
                          "TURB_BLUR_CONVOLUTION_TILES (3)",
                          (int)o->blur_convolution);
    if (o->blur_model != TURB_BLUR_MODEL_PHYSICAL && o->blur_model != TURB_BLUR_MODEL_FIELD &&
        o->blur_model != TURB_BLUR_MODEL_AUTO)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.blur_model = %d: must be TURB_BLUR_MODEL_PHYSICAL (0), TURB_BLUR_MODEL_FIELD (1) or "
                          "TURB_BLUR_MODEL_AUTO (2)",
                          (int)o->blur_model);
    if (o->blur_phases != TURB_BLUR_PHASES_AUTO && o->blur_phases != TURB_BLUR_PHASES_HOST &&
        o->blur_phases != TURB_BLUR_PHASES_DEVICE)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.blur_phases = %d: must be TURB_BLUR_PHASES_AUTO (0), TURB_BLUR_PHASES_HOST (1) or "
                          "TURB_BLUR_PHASES_DEVICE (2)",
                          (int)o->blur_phases);
    if (!method_ops(o->method))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.method = %d: must be TURB_METHOD_EXACT (0), TURB_METHOD_PAPER (1) or "
                          "TURB_METHOD_SINGLE_GRID (2)",
                          (int)o->method);
    if (!(o->tolerance > 0) || !(o->tolerance < 1))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.tolerance = %g: must be in (0, 1)", o->tolerance);
    if (o->grid_factor < 0 || o->grid_factor > 8)
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.grid_factor = %d: must be 0 (default) or 1..8", o->grid_factor);
    if (o->refine_cells < -1 || o->refine_cells > 8)
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.refine_cells = %d: must be in -1..8", o->refine_cells);
    if (o->refine_sub < 0 || o->refine_sub > 9)
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.refine_sub = %d: must be in 0..9", o->refine_sub);
    if (o->method == TURB_METHOD_EXACT && o->grid_factor)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.grid_factor = %d: must be 0 for TURB_METHOD_EXACT (the two-scale method sizes its "
                          "grids from opts.tolerance); it applies to TURB_METHOD_SINGLE_GRID and TURB_METHOD_PAPER",
                          o->grid_factor);
    if (o->method == TURB_METHOD_PAPER && o->grid_factor && o->grid_factor != 2)
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.grid_factor = %d: the paper method uses the 2U lag grid (0 or 2)",
                          o->grid_factor);
    if (o->profile != 0 && o->profile != 1)
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.profile = %d: must be 0 or 1", o->profile);
    if (o->wind) {
        turb_status st;
        if (o->method != TURB_METHOD_EXACT)
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "opts.wind: frozen flow needs opts.method = TURB_METHOD_EXACT (0), not %d", (int)o->method);
        if ((st = turb__check_wind(o->wind, o->n_wind)) != TURB_OK) return st;
        if (!isfinite(o->frame_rate) || !(o->frame_rate > 0 && o->frame_rate <= 1e9))
            return turb__fail(TURB_ERR_INVALID_ARG, "opts.frame_rate = %g Hz: must be in (0, 1e9]", o->frame_rate);
        if (o->n_layers < 0 || o->n_layers > TURB_FLOW_MAX_LAYERS)
            return turb__fail(TURB_ERR_INVALID_ARG, "opts.n_layers = %d: must be 0 (default 4) or 1..%d", o->n_layers,
                              TURB_FLOW_MAX_LAYERS);
        if (!isfinite(o->boiling) || !(o->boiling >= 0) || o->boiling > 1e12)
            return turb__fail(TURB_ERR_INVALID_ARG, "opts.boiling = %g 1/s: must be finite, in [0, 1e12]", o->boiling);
        if (o->flow_layers && o->n_layers < 1)
            return turb__fail(TURB_ERR_INVALID_ARG, "opts.n_layers = %d: with opts.flow_layers it must give the rows' "
                              "count, 1..%d", o->n_layers, TURB_FLOW_MAX_LAYERS);
        if (o->flow_layers && (st = turb__check_flow_layers(o->flow_layers, o->n_layers)) != TURB_OK) return st;
        if (o->flow_layers && o->blur == TURB_BLUR_RANDOM)
            return turb__fail(TURB_ERR_UNSUPPORTED, "opts.flow_layers with opts.blur = TURB_BLUR_RANDOM: the random "
                              "blur derives its own layers from the wind; not built");
        if (o->flow_layers && o->exposure != 0)
            return turb__fail(TURB_ERR_UNSUPPORTED, "opts.flow_layers with opts.exposure: not built");
    } else if (o->flow_layers)
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.flow_layers: prescribed layers need frozen flow (opts.wind)");
    turb_status st = turb__sensor_check(&o->sensor);
    if (st != TURB_OK) return st;
    if ((st = turb__exposure_check_opts(o)) != TURB_OK) return st;
    return turb__blur_check_opts(o);
}

/* Build the method's spectra, measure the exact error and step to a finer
 * tier while it misses the tolerance (the tiers are calibrated, not bounds). */
static turb_status build_method(turb_plan *pl, const turb__method_env *env, const turb__corr_model *model,
                                const turb_correlation_table *tab)
{
    const turb_opts *o = &pl->opts;
    double design_tol = o->tolerance, t1 = turb__now_seconds(), t2 = t1;
    char stepped[320] = "";
    turb_status st;
    for (int attempt = 0;; ++attempt) {
        if ((st = pl->ops->create(env, model, tab, design_tol, &pl->method)) != TURB_OK) return st;
        pl->ops->describe(pl->method, &pl->info);
        t2 = turb__now_seconds();
        if (!o->measure_error) break;
        if ((st = pl->ops->measure(pl->method, tab, &pl->info, &pl->cov)) != TURB_OK) return st;
        double finer = pl->ops->finer(pl->method);
        if (pl->info.covariance_error <= o->tolerance || finer == 0 || attempt >= 2) break;
        size_t len = strlen(stepped);
        snprintf(stepped + len, sizeof stepped - len, "tier %.0e reached %.3g > tolerance %.3g, stepped to %.0e; ",
                 pl->info.tier, pl->info.covariance_error, o->tolerance, finer);
        pl->ops->release(pl->method);
        pl->method = NULL;
        free(pl->cov);
        pl->cov = NULL;
        design_tol = finer;
    }
    char text[sizeof pl->report - 320];
    pl->ops->report(pl->method, text, sizeof text);
    snprintf(pl->report, sizeof pl->report, "%s%s", stepped, text);
    double t3 = turb__now_seconds();
    st = pl->ops->upload(pl->method);
    if (pl->prof.on)
        fprintf(stderr, "libturb plan %dx%d (%s): spectra %.3f s, exact error %.3f s, device upload %.3f s\n", pl->H,
                pl->W, pl->ops->name, t2 - t1, t3 - t2, turb__now_seconds() - t3);
    return st;
}

turb_status turb_plan_create(turb_context *ctx, const turb_params *params, int height, int width,
                             const turb_opts *opts, turb_plan **out)
{
    double t0 = turb__now_seconds();
    turb_status st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    *out = NULL;
    if ((st = turb__check_ptr(ctx, "ctx")) != TURB_OK) return st;
    if ((st = turb__check_ptr(params, "params")) != TURB_OK) return st;
    if (height < 1 || height > 16384)
        return turb__fail(TURB_ERR_INVALID_ARG, "height = %d: must be in 1..16384", height);
    if (width < 1 || width > 16384)
        return turb__fail(TURB_ERR_INVALID_ARG, "width = %d: must be in 1..16384", width);
    turb_opts o;
    turb_opts_default(&o);
    if (opts) o = *opts;
    if ((st = check_opts(&o)) != TURB_OK) return st;
    /* Re-derive from the inputs: the derived fields are not trusted. */
    turb_params p = *params;
    if ((st = turb_params_derive(&p)) != TURB_OK) return st;
    /* What a float32 field can carry, and what the spectra resolve (fuzzing found
     * sigma_px = 1e56 giving NaN fields). */
    if (!(p.sigma_px <= 1e20))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "params give sigma_px = %g px: must be <= 1e20 px (fields are float32); lower cn2 or "
                          "distance, or raise pixel_pitch",
                          p.sigma_px);
    if (!(p.f_theta_d_px >= 0.01 && p.f_theta_d_px <= 1e12))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "params give f_theta_d_px = %g px (focal_length aperture / (distance pixel_pitch)): must be "
                          "in [0.01, 1e12] px for a plan",
                          p.f_theta_d_px);

    turb_plan *pl = calloc(1, sizeof *pl);
    if (!pl) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (plan)");
    pl->ctx = ctx;
    pthread_mutex_init(&pl->lock, NULL);
    pthread_cond_init(&pl->streams_idle, NULL);
    pl->opts = o;
    pl->H = height, pl->W = width;
    pl->cached_pair = -1;
    pl->ops = method_ops(o.method);
    turb__profile_init(&pl->prof, o.profile, ctx->queue);
    if (p.cn2_profile) {
        pl->profile = malloc(sizeof(double) * p.cn2_profile_len);
        if (!pl->profile) {
            turb_plan_destroy(pl);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (profile)");
        }
        memcpy(pl->profile, p.cn2_profile, sizeof(double) * p.cn2_profile_len);
        p.cn2_profile = pl->profile;
    }
    if (o.wind) { /* owned copy */
        pl->wind = malloc(sizeof(double) * 3 * (size_t)o.n_wind);
        if (!pl->wind) {
            turb_plan_destroy(pl);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (wind)");
        }
        memcpy(pl->wind, o.wind, sizeof(double) * 3 * (size_t)o.n_wind);
        pl->opts.wind = pl->wind;
    }
    if (o.flow_layers) { /* owned copy (checked: n_layers rows, 1..16) */
        memcpy(pl->flow_layers, o.flow_layers, sizeof(double) * 4 * (size_t)o.n_layers);
        pl->opts.flow_layers = pl->flow_layers;
    }
    if (o.wavelengths) { /* owned copy (checked: 1..16) */
        memcpy(pl->wavelengths, o.wavelengths, sizeof(double) * (size_t)o.n_wavelengths);
        pl->opts.wavelengths = pl->wavelengths;
    }
    pl->params = p;
    turb__method_env env = {ctx, &pl->params, &pl->opts, height, width, &pl->prof};

    int My, Mx;
    size_t need, need_plan;
    pl->ops->footprint(&env, &My, &Mx, &need, &need_plan);
    /* The whole plan against the device, the machine and opts.max_memory, before
     * the large allocations (the blur at its floor of 12 bytes a pixel; again
     * exactly once it and the exposure are sized, below). A 12000 x 12000 plan
     * was OOM-killed. */
    turb__memory mem;
    turb__plan_memory_estimate(ctx, &o, height, width, need, need_plan, (size_t)height * width * 12, 0, &mem);
    if ((st = turb__plan_memory_check(ctx, &o, height, width, &mem)) != TURB_OK) {
        turb_plan_destroy(pl);
        return st;
    }
    if (need_plan > ctx->max_alloc || need + need_plan > ctx->global_mem) {
        turb_plan_destroy(pl);
        return turb__fail(TURB_ERR_TOO_LARGE,
                          "height x width = %d x %d: the %d x %d grid needs %zu MB of device memory "
                          "(single buffer %zu MB); the device has %llu MB (max allocation %llu MB)",
                          height, width, My, Mx, (need + need_plan) >> 20, need_plan >> 20,
                          (unsigned long long)(ctx->global_mem >> 20), (unsigned long long)(ctx->max_alloc >> 20));
    }

    /* Tables over exactly the eta range this scene needs. */
    double rmax = fmax(sqrt((double)Mx * Mx + (double)My * My) / 2, sqrt((double)width * width + (double)height * height)) + 2;
    turb_correlation_table *tab = NULL;
    turb__corr_model *model = NULL;
    /* The table is the target the measured error is judged against (tolerances >= 5e-5).
     * The spherical kernel's long tail makes each node ~4x dearer; 1e-6 there halves the
     * nodes and moves the measured error by < 1e-6. The paper geometry keeps 1e-7 (its
     * recorded errors are compared to 1e-12). */
    double tab_tol = o.geometry == TURB_GEOMETRY_SPHERICAL ? 1e-6 : 1e-7;
    double q_rytov = o.near_object == TURB_NEAR_OBJECT_RYTOV ? p.fresnel_number : INFINITY;
    /* The exact method's main program compiles on another core while the host builds
     * the scene's tables and spectra (a cold plan's largest single cost). */
    turb__prefetch *pf = o.method == TURB_METHOD_EXACT ? turb__prefetch_start(ctx, "noise.cl+synth.cl", NULL) : NULL;
    st = turb__scene_get_q(ctx, o.geometry, p.rho, q_rytov, p.cn2_profile, p.cn2_profile_len, rmax / p.f_theta_d_px,
                           tab_tol, o.method != TURB_METHOD_PAPER, &tab, &model);
    if (st == TURB_OK) st = build_method(pl, &env, model, tab);
    turb__prefetch_join(pf);
    if (st == TURB_OK && pl->ops->extra_bytes) {
        size_t more_device, more_plan;
        pl->ops->extra_bytes(pl->method, &more_device, &more_plan);
        need += more_device, need_plan += more_plan;
    }
    if (st == TURB_OK) {
        cl_int err;
        pl->out = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, (size_t)height * width * 2 * sizeof(float), NULL,
                                      &err);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (output)");
    }
    turb__scene_release(ctx, tab, model);
    if (st == TURB_OK) st = turb__blur_create(ctx, &p, height, width, &o, &pl->blur);
    if (st == TURB_OK) st = turb__sensor_create(ctx, &o.sensor, &pl->sensor);
    if (st == TURB_OK) st = turb__exposure_create(pl, &pl->exposure);
    if (st == TURB_OK && !turb__exposure_instant(pl->exposure)) {
        int K;
        double E;
        turb__exposure_subframes(pl->exposure, &K, &E);
        /* the PSF of an exposed frame is the mean of the PSFs over its exposure: the breathing field's c
         * over the sub-frames, the patch PSFs over times of their own (a pupil sample of motion apart) */
        st = turb__blur_field_set_exposure(turb__blur_field_of(pl->blur), K, E);
        if (st == TURB_OK)
            st = turb__blur_random_set_exposure(turb__blur_random_of(pl->blur), E, TURB_EXPOSURE_PER_LIFE);
    }
    if (st == TURB_OK) { /* exactly, now that the blur (and its exposure's buffers) are sized */
        const turb_blur_info *bi = turb__blur_info(pl->blur);
        size_t blur_device, blur_host;
        turb__blur_bytes(pl->blur, TURB_MEMORY_CHANNELS, &blur_device, &blur_host);
        turb_opts chosen = o;
        chosen.blur = bi ? bi->blur : o.blur;
        turb__plan_memory_estimate(ctx, &chosen, height, width, need, need_plan, blur_device, blur_host, &mem);
        st = turb__plan_memory_check(ctx, &o, height, width, &mem);
    }
    if (st != TURB_OK) {
        turb_plan_destroy(pl);
        return st;
    }
    turb_plan_info *in = &pl->info;
    in->height = height, in->width = width;
    in->method = o.method;
    in->sigma_px = p.sigma_px;
    in->f_theta_d_px = p.f_theta_d_px;
    in->rho = p.rho;
    snprintf(in->fft_backend, sizeof in->fft_backend, "%s", turb__fft_backend_of(ctx)->name);
    if (!o.measure_error) in->covariance_error = in->variance_error = NAN;
    in->memory_host = mem.host;
    in->memory_device = mem.device;
    in->create_seconds = turb__now_seconds() - t0;
    *out = pl;
    return TURB_OK;
}

/* Destroying a plan while turb_plan_stream runs on it (turb.h): the stream
 * stops after the frame its sink is consuming and the destroy waits for it
 * (cond_wait releases the lock, so the stream can finish); from inside a sink
 * the stream itself frees the plan once it has unwound. */
static _Thread_local const turb_plan *tl_sink_plan; /* the plan whose sink runs on this thread */

const turb_plan *turb__plan_enter_sink(const turb_plan *pl)
{
    const turb_plan *outer = tl_sink_plan;
    tl_sink_plan = pl;
    return outer;
}

void turb__plan_leave_sink(const turb_plan *outer) { tl_sink_plan = outer; }

void turb_plan_destroy(turb_plan *pl)
{
    if (!pl) return;
    pthread_mutex_lock(&pl->lock);
    pl->closing = 1;
    if (tl_sink_plan == pl) {
        pl->free_on_return = 1;
        pthread_mutex_unlock(&pl->lock);
        return;
    }
    while (pl->streams > 0) pthread_cond_wait(&pl->streams_idle, &pl->lock);
    pthread_mutex_unlock(&pl->lock);
    turb__plan_free(pl);
}

void turb__plan_free(turb_plan *pl)
{
    turb__profile_print(&pl->prof, pl->H, pl->W, pl->info.grid_height, pl->info.grid_width);
    turb__render_state_release(&pl->render);
    turb__blur_destroy(pl->blur);
    turb__sensor_destroy(pl->sensor);
    turb__exposure_destroy(pl->exposure);
    if (pl->ops) pl->ops->release(pl->method);
    if (pl->out) clReleaseMemObject(pl->out);
    pthread_cond_destroy(&pl->streams_idle);
    pthread_mutex_destroy(&pl->lock);
    free(pl->cov);
    free(pl->profile);
    free(pl->wind);
    free(pl);
}

turb_status turb_plan_info_get(const turb_plan *plan, turb_plan_info *info)
{
    turb_status st;
    if ((st = turb__check_ptr(plan, "plan")) != TURB_OK) return st;
    if ((st = turb__check_ptr(info, "info")) != TURB_OK) return st;
    *info = plan->info;
    return TURB_OK;
}

turb_status turb_plan_report(const turb_plan *plan, char *buf, size_t size)
{
    turb_status st;
    if ((st = turb__check_ptr(plan, "plan")) != TURB_OK) return st;
    if ((st = turb__check_ptr(buf, "buf")) != TURB_OK) return st;
    if (size < 1) return turb__fail(TURB_ERR_INVALID_ARG, "size = 0: must be >= 1");
    snprintf(buf, size, "%s%s%s%s%s", plan->report, turb__exposure_report(plan->exposure), turb__blur_report(plan->blur),
             turb__blur_random_exposure_report(turb__blur_random_of(plan->blur)), turb__sensor_report(plan->sensor));
    return TURB_OK;
}

turb_status turb_plan_blur_info_get(const turb_plan *plan, turb_blur_info *info)
{
    turb_status st;
    if ((st = turb__check_ptr(plan, "plan")) != TURB_OK) return st;
    if ((st = turb__check_ptr(info, "info")) != TURB_OK) return st;
    const turb_blur_info *bi = turb__blur_info(plan->blur);
    if (!bi) return turb__fail(TURB_ERR_INTERNAL, "plan has no blur state");
    *info = *bi;
    return TURB_OK;
}

/* ---------------------------------------------------------------- frames */

turb_status turb__plan_enqueue_field(turb_plan *pl, uint64_t seed, int64_t index)
{
    turb_status st;
    if (pl->opts.wind && index >= TURB_FLOW_MAX_FRAME)
        return turb__fail(TURB_ERR_INVALID_ARG, "index = %lld: frozen-flow frames must be < 2^52", (long long)index);
    int64_t pair = index / 2;
    if (pair != pl->cached_pair || seed != pl->cached_seed) {
        pl->cached_pair = -1;
        if ((st = pl->ops->synthesise_pair(pl->method, seed, pair)) != TURB_OK) return st;
        pl->cached_pair = pair;
        pl->cached_seed = seed;
    }
    turb__profile_start(&pl->prof);
    if ((st = pl->ops->enqueue_field(pl->method, (int)(index & 1), pl->out)) != TURB_OK) {
        pl->cached_pair = -1;
        return st;
    }
    turb__profile_stage(&pl->prof, TURB_STAGE_CROP);
    pl->prof.frames++;
    return TURB_OK;
}

static turb_status turb_plan_field_locked(turb_plan *pl, uint64_t seed, int64_t index, float *out)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "index = %lld: must be >= 0", (long long)index);
    if ((st = turb__plan_enqueue_field(pl, seed, index)) != TURB_OK) return st;
    turb__profile_start(&pl->prof);
    cl_int err = clEnqueueReadBuffer(pl->ctx->queue, pl->out, CL_TRUE, 0, (size_t)pl->W * pl->H * 2 * sizeof(float),
                                     out, 0, NULL, NULL);
    turb__profile_stage(&pl->prof, TURB_STAGE_READ);
    if (err != CL_SUCCESS) {
        pl->cached_pair = -1;
        return turb__cl_fail(err, "reading the field");
    }
    return TURB_OK;
}

turb_status turb_plan_field(turb_plan *pl, uint64_t seed, int64_t index, float *out)
{
    if (!pl) return turb__fail(TURB_ERR_INVALID_ARG, "plan: must not be NULL");
    pthread_mutex_lock(&pl->lock);
    turb_status st = pl->closing ? turb__fail(TURB_ERR_INVALID_ARG, "plan: turb_plan_destroy was called on it; no new frames")
                                 : turb_plan_field_locked(pl, seed, index, out);
    pthread_mutex_unlock(&pl->lock);
    return st;
}

turb_status turb_plan_realised_correlation(const turb_plan *pl, size_t n, const int *lag_x, const int *lag_y,
                                           double *c_par, double *c_perp)
{
    turb_status st;
    if ((st = turb__check_ptr(pl, "plan")) != TURB_OK) return st;
    if (n == 0) return TURB_OK;
    if ((st = turb__check_ptr(lag_x, "lag_x")) != TURB_OK) return st;
    if ((st = turb__check_ptr(lag_y, "lag_y")) != TURB_OK) return st;
    if ((st = turb__check_ptr(c_par, "c_par")) != TURB_OK) return st;
    if ((st = turb__check_ptr(c_perp, "c_perp")) != TURB_OK) return st;
    if (!pl->cov)
        return turb__fail(TURB_ERR_INVALID_ARG, "plan: created with opts.measure_error = 0, no realised covariance");
    int W = pl->W, H = pl->H;
    for (size_t i = 0; i < n; ++i) {
        int vx = lag_x[i], vy = lag_y[i];
        if (vx <= -W || vx >= W || vy <= -H || vy >= H)
            return turb__fail(TURB_ERR_INVALID_ARG, "lag (%d, %d): must satisfy |lag_x| < width = %d, |lag_y| < height = %d",
                              vx, vy, W, H);
        if (vy < 0) vx = -vx, vy = -vy; /* C(-v) = C(v) */
        const float *C = pl->cov + 3 * ((size_t)vy * (2 * W - 1) + (vx + W - 1));
        if (vx == 0 && vy == 0) {
            c_par[i] = c_perp[i] = 0.5 * (C[0] + C[2]);
            continue;
        }
        double r = sqrt((double)vx * vx + (double)vy * vy), ux = vx / r, uy = vy / r;
        c_par[i] = ux * ux * C[0] + 2 * ux * uy * C[1] + uy * uy * C[2];
        c_perp[i] = uy * uy * C[0] - 2 * ux * uy * C[1] + ux * ux * C[2];
    }
    return TURB_OK;
}

turb_status turb_plan_realized_correlation(const turb_plan *pl, size_t n, const int *lag_x, const int *lag_y,
                                           double *c_par, double *c_perp)
{
    return turb_plan_realised_correlation(pl, n, lag_x, lag_y, c_par, c_perp);
}

turb_status turb_plan_flow_layers(const turb_plan *pl, int n, turb_flow_layer *out)
{
    turb_status st;
    if ((st = turb__check_ptr(pl, "plan")) != TURB_OK) return st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    if (!pl->opts.wind || !pl->ops->flow_layers)
        return turb__fail(TURB_ERR_INVALID_ARG, "plan: created without opts.wind, it has no frozen-flow layers");
    return pl->ops->flow_layers(pl->method, n, out);
}

turb_status turb_plan_space_time_correlation(const turb_plan *pl, size_t n, const int *lag_x, const int *lag_y,
                                             const int64_t *dt, double *realised, double *theory)
{
    turb_status st;
    if ((st = turb__check_ptr(pl, "plan")) != TURB_OK) return st;
    if (!pl->opts.wind || !pl->ops->space_time)
        return turb__fail(TURB_ERR_INVALID_ARG, "plan: created without opts.wind, it has no space-time covariance");
    if (n == 0) return TURB_OK;
    if ((st = turb__check_ptr(lag_x, "lag_x")) || (st = turb__check_ptr(lag_y, "lag_y")) ||
        (st = turb__check_ptr(dt, "dt")))
        return st;
    for (size_t i = 0; i < n; ++i) {
        if (lag_x[i] <= -pl->W || lag_x[i] >= pl->W || lag_y[i] <= -pl->H || lag_y[i] >= pl->H)
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "lag (%d, %d): must satisfy |lag_x| < width = %d, |lag_y| < height = %d", lag_x[i],
                              lag_y[i], pl->W, pl->H);
        if (dt[i] < -1000000000LL || dt[i] > 1000000000LL)
            return turb__fail(TURB_ERR_INVALID_ARG, "dt[%zu] = %lld frames: must satisfy |dt| <= 1e9", i,
                              (long long)dt[i]);
    }
    return pl->ops->space_time(pl->method, n, lag_x, lag_y, dt, realised, theory);
}

/* ---------------------------------------------------- blur = random (blur_random.c) */

static turb_status random_of_plan(const turb_plan *plan, turb__blur_random **r)
{
    turb_status st;
    if ((st = turb__check_ptr(plan, "plan")) != TURB_OK) return st;
    *r = turb__blur_random_of(plan->blur);
    if (!*r)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "plan: its blur is not TURB_BLUR_RANDOM (2); random PSFs exist only for opts.blur = "
                          "TURB_BLUR_RANDOM");
    return TURB_OK;
}

turb_status turb_plan_blur_random_info_get(const turb_plan *plan, turb_blur_random_info *info)
{
    turb_status st;
    turb__blur_random *r;
    if ((st = turb__check_ptr(info, "info")) != TURB_OK) return st;
    if ((st = random_of_plan(plan, &r)) != TURB_OK) return st;
    *info = *turb__blur_random_info(r);
    return TURB_OK;
}

turb_status turb_plan_blur_random_sample(turb_plan *plan, uint64_t seed, int64_t index, int raw, float *psfs,
                                         float *phases, float *pupil)
{
    turb_status st;
    turb__blur_random *r;
    if ((st = random_of_plan(plan, &r)) != TURB_OK) return st;
    pthread_mutex_lock(&plan->lock);
    st = turb__blur_random_sample(r, seed, index, raw, psfs, phases, pupil);
    pthread_mutex_unlock(&plan->lock);
    return st;
}

turb_status turb_plan_blur_field(turb_plan *plan, uint64_t seed, int64_t index, float *out)
{
    turb_status st;
    if ((st = turb__check_ptr(plan, "plan")) != TURB_OK || (st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "index = %lld: must be >= 0", (long long)index);
    pthread_mutex_lock(&plan->lock);
    turb__blur_field *f = turb__blur_field_of(plan->blur);
    st = f ? turb__blur_field_sample(f, seed, index, out)
           : turb__fail(TURB_ERR_INVALID_ARG, "plan: its blur is not TURB_BLUR_RANDOM with opts.blur_model = "
                        "TURB_BLUR_MODEL_FIELD; the breathing field exists only there");
    pthread_mutex_unlock(&plan->lock);
    return st;
}

turb_status turb_plan_blur_random_reference_psfs(turb_plan *plan, uint64_t seed, int64_t index, float *psfs)
{
    turb_status st;
    turb__blur_random *r;
    if ((st = turb__check_ptr(psfs, "psfs")) != TURB_OK) return st;
    if ((st = random_of_plan(plan, &r)) != TURB_OK) return st;
    pthread_mutex_lock(&plan->lock);
    st = turb__blur_random_reference_psfs(r, seed, index, psfs);
    pthread_mutex_unlock(&plan->lock);
    return st;
}

turb_status turb_plan_blur_random_reference_phases(turb_plan *plan, uint64_t seed, int64_t index, int raw,
                                                   float *phases)
{
    turb_status st;
    turb__blur_random *r;
    if ((st = turb__check_ptr(phases, "phases")) != TURB_OK) return st;
    if ((st = random_of_plan(plan, &r)) != TURB_OK) return st;
    pthread_mutex_lock(&plan->lock);
    st = turb__blur_random_reference_phases(r, seed, index, raw, phases);
    pthread_mutex_unlock(&plan->lock);
    return st;
}
