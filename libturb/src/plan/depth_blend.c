/* The per-pixel blend of range planes' fields on the device (turb.h,
 * turb_depth_blend_*; docs/depth.md, "Cost"): alpha(x) = sum_p w_p(x) alpha_p(x)
 * over two-scale plans of one grid design, the joint planes of a depth plan
 * (depth_plan.c) or the flow plans of frozen flow with depth.
 *
 * Per frame pair: each used plane's synthesis up to its transformed grids
 * (its own pair cache), its spline rows for both parities, then one pass
 * (kernels/depth_blend.cl, up to eight planes per launch, eight pixels per
 * work-item) that reads every plane's pixel grid and rows where the synthesis
 * left them and writes the blended fields of both frames. No plane's field is
 * cropped into a buffer of its own, and frame 2m + 1 costs only its warp. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/errors.h"
#include "core/launch.h"
#include "fft/fft.h"
#include "imaging/warp_internal.h"
#include "plan/plan_internal.h"
#include "synthesis/flow.h"
#include "synthesis/two_scale.h"

enum { PER_LAUNCH = 8, BLOCK = 8 }; /* depth_blend_pair: planes per launch (its argument sets), pixels per work-item */

struct turb_depth_blend {
    int P, H, W;
    turb_plan **planes; /* borrowed */
    turb_context *ctx;
    pthread_mutex_t lock;
    int lock_ok;
    cl_uint ncx, ncy, grid_width;
    cl_mem weights; /* the used planes' weights, in plane order: (number used) x H x W of P x H x W */
    cl_mem rows[TURB_DEPTH_MAX_PLANES]; /* ncy x 2 x W float2: plane p's spline rows, both parities */
    cl_mem out[2];  /* the blended fields of frames 2m and 2m + 1 */
    int used[TURB_DEPTH_MAX_PLANES]; /* plane p has a non-zero weight somewhere */
    int valid;                       /* out holds the pair (seed, pair) */
    uint64_t seed;
    int64_t pair;
    cl_kernel k_rows, k_pair;
    turb__render_state render;
};

static const turb__two_scale *ts_of(const turb_plan *pl) { return pl->method; }

void turb_depth_blend_destroy(turb_depth_blend *b)
{
    if (!b) return;
    if (b->lock_ok) pthread_mutex_lock(&b->lock); /* a call in flight on another thread finishes first */
    if (b->ctx) clFinish(b->ctx->queue);
    turb__render_state_release(&b->render);
    if (b->k_rows) clReleaseKernel(b->k_rows);
    if (b->k_pair) clReleaseKernel(b->k_pair);
    cl_mem m[] = {b->weights, b->out[0], b->out[1]};
    for (size_t i = 0; i < sizeof m / sizeof *m; ++i)
        if (m[i]) clReleaseMemObject(m[i]);
    for (int p = 0; p < TURB_DEPTH_MAX_PLANES; ++p)
        if (b->rows[p]) clReleaseMemObject(b->rows[p]);
    free(b->planes);
    if (b->lock_ok) pthread_mutex_unlock(&b->lock), pthread_mutex_destroy(&b->lock);
    free(b);
}

static turb_status check_planes(int n, turb_plan *const *planes)
{
    const char *fn = "turb_depth_blend_create";
    if (n < 1 || n > TURB_DEPTH_MAX_PLANES)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: n_planes = %d, must be in 1..%d", fn, n, TURB_DEPTH_MAX_PLANES);
    if (!planes) return turb__fail(TURB_ERR_INVALID_ARG, "%s: planes is NULL", fn);
    for (int p = 0; p < n; ++p) {
        const turb_plan *pl = planes[p];
        if (!pl) return turb__fail(TURB_ERR_INVALID_ARG, "%s: planes[%d] is NULL", fn, p);
        if (pl->ops != &turb__method_two_scale)
            return turb__fail(TURB_ERR_INVALID_ARG, "%s: planes[%d] is not a two-scale plan (method must be "
                              "TURB_METHOD_EXACT)", fn, p);
        if (pl->exposure)
            return turb__fail(TURB_ERR_INVALID_ARG, "%s: planes[%d] has an exposure (its frames are not its "
                              "fields; give plans with exposure 0)", fn, p);
        if (!p) continue;
        const turb_plan *q = planes[0];
        const turb__ts_design *a = &ts_of(q)->d, *d = &ts_of(pl)->d;
        if (pl->ctx != q->ctx)
            return turb__fail(TURB_ERR_INVALID_ARG, "%s: planes[%d] has another context than planes[0]", fn, p);
        if (pl->H != q->H || pl->W != q->W)
            return turb__fail(TURB_ERR_INVALID_ARG, "%s: planes[%d] is %d x %d, planes[0] %d x %d", fn, p, pl->H,
                              pl->W, q->H, q->W);
        if (d->Mhx != a->Mhx || d->Mhy != a->Mhy || d->s != a->s || d->ncx != a->ncx || d->ncy != a->ncy)
            return turb__fail(TURB_ERR_INVALID_ARG, "%s: planes[%d] has another grid design than planes[0] (grid "
                              "%d x %d, coarse spacing %d against %d x %d, %d)", fn, p, d->Mhy, d->Mhx, d->s, a->Mhy,
                              a->Mhx, a->s);
        for (int r = 0; r < p; ++r)
            if (planes[r] == pl) return turb__fail(TURB_ERR_INVALID_ARG, "%s: planes[%d] is planes[%d]", fn, p, r);
    }
    return TURB_OK;
}

turb_status turb_depth_blend_create(int n_planes, turb_plan *const *planes, turb_depth_blend **out)
{
    if (!out) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_blend_create: out is NULL");
    *out = NULL;
    turb_status st = check_planes(n_planes, planes);
    if (st != TURB_OK) return st;
    turb_depth_blend *b = calloc(1, sizeof *b);
    if (b) b->planes = malloc(sizeof *b->planes * (size_t)n_planes);
    if (!b || !b->planes) {
        free(b);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth blend)");
    }
    memcpy(b->planes, planes, sizeof *b->planes * (size_t)n_planes);
    const turb__two_scale *ts = ts_of(planes[0]);
    b->P = n_planes, b->H = planes[0]->H, b->W = planes[0]->W, b->ctx = planes[0]->ctx;
    b->ncx = (cl_uint)ts->d.ncx, b->ncy = (cl_uint)ts->d.ncy, b->grid_width = (cl_uint)ts->d.Mhx;
    size_t n = (size_t)b->H * b->W;
    cl_int err = CL_SUCCESS;
    for (int p = 0; p < n_planes && err == CL_SUCCESS; ++p)
        b->rows[p] = turb__create_buffer(b->ctx->context, CL_MEM_READ_WRITE, sizeof(float) * 4 * b->ncy * b->W, NULL,
                                         &err);
    for (int f = 0; f < 2 && err == CL_SUCCESS; ++f)
        b->out[f] = turb__create_buffer(b->ctx->context, CL_MEM_READ_WRITE, sizeof(float) * 2 * n, NULL, &err);
    if (err != CL_SUCCESS) {
        st = turb__cl_fail(err, "clCreateBuffer (depth blend)");
        goto fail;
    }
    if ((st = turb__kernel_create(b->ctx, "depth_blend.cl", "depth_blend_rows", NULL, &b->k_rows)) != TURB_OK ||
        (st = turb__kernel_create(b->ctx, "depth_blend.cl", "depth_blend_pair", NULL, &b->k_pair)) != TURB_OK)
        goto fail;
    if (pthread_mutex_init(&b->lock, NULL) != 0) {
        st = turb__fail(TURB_ERR_INTERNAL, "turb_depth_blend_create: pthread_mutex_init failed");
        goto fail;
    }
    b->lock_ok = 1;
    /* the blend and the planes' crops read columns [0, W) of their pixel grids only */
    for (int p = 0; p < n_planes; ++p) ((turb__two_scale *)planes[p]->method)->hi_columns = b->W;
    *out = b;
    return TURB_OK;
fail:
    turb_depth_blend_destroy(b);
    return st;
}

int turb_depth_blend_n_planes(const turb_depth_blend *b)
{
    return b ? b->P : 0;
}

turb_status turb_depth_blend_set_weights(turb_depth_blend *b, const float *weights)
{
    if (!b) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_blend_set_weights: blend is NULL");
    if (!weights) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_blend_set_weights: weights is NULL");
    size_t n = (size_t)b->H * b->W;
    int used[TURB_DEPTH_MAX_PLANES] = {0};
    for (int p = 0; p < b->P; ++p)
        for (size_t i = 0; i < n; ++i) {
            float c = weights[(size_t)p * n + i];
            if (!(fabsf(c) <= 1e6f)) /* also NaN */
                return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_blend_set_weights: weights[%d][%zu] = %g, must "
                                  "be finite with |w| <= 1e6", p, i, (double)c);
            used[p] |= c != 0.0f;
        }
    pthread_mutex_lock(&b->lock);
    cl_int err = CL_SUCCESS;
    if (!b->weights)
        b->weights = turb__create_buffer(b->ctx->context, CL_MEM_READ_ONLY, sizeof(float) * n * b->P, NULL, &err);
    /* the used planes only, packed in plane order (the blend reads them so) */
    for (int p = 0, k = 0; p < b->P && err == CL_SUCCESS; ++p)
        if (used[p])
            err = clEnqueueWriteBuffer(b->ctx->queue, b->weights, CL_FALSE, sizeof(float) * n * k++, sizeof(float) * n,
                                       weights + (size_t)p * n, 0, NULL, NULL);
    if (err == CL_SUCCESS) err = clFinish(b->ctx->queue);
    turb_status st = TURB_OK;
    b->valid = 0;
    if (err != CL_SUCCESS) {
        st = turb__cl_fail(err, "turb_depth_blend_set_weights: uploading the weights");
        if (b->weights) clReleaseMemObject(b->weights);
        b->weights = NULL; /* nothing half set: the next frame asks for weights again */
    } else {
        memcpy(b->used, used, sizeof used);
    }
    pthread_mutex_unlock(&b->lock);
    return st;
}

/* Plane pl's frame pair synthesised up to its transformed grids and coarse
 * nodes, through its own pair cache (as turb__plan_enqueue_field, without the
 * crop). Plane lock held. */
static turb_status ensure_pair(turb_plan *pl, uint64_t seed, int64_t pair)
{
    if (pair == pl->cached_pair && seed == pl->cached_seed) return TURB_OK;
    pl->cached_pair = -1;
    turb_status st = pl->ops->synthesise_pair(pl->method, seed, pair);
    if (st != TURB_OK) return st;
    pl->cached_pair = pair;
    pl->cached_seed = seed;
    return TURB_OK;
}

/* The blended fields of (seed, pair) into b->out; no wait. Blend lock held. */
static turb_status enqueue_pair(turb_depth_blend *b, uint64_t seed, int64_t pair)
{
    int idx[TURB_DEPTH_MAX_PLANES], nu = 0;
    for (int p = 0; p < b->P; ++p)
        if (b->used[p]) idx[nu++] = p;
    for (int k = 0; k < nu; ++k) pthread_mutex_lock(&b->planes[idx[k]]->lock); /* in order: no deadlock */
    turb_status st = TURB_OK;
    b->valid = 0;
    /* Planes may share their synthesis (the joint draw: one plane's pass writes every
     * plane's spectra and resets the caches of those it overwrites), so the grids are
     * read only once every used plane holds the pair; a pass runs once per pair, so
     * this settles in two rounds. */
    int settled = 0;
    for (int round = 0; round <= nu && !settled && st == TURB_OK; ++round) {
        for (int k = 0; k < nu && st == TURB_OK; ++k) st = ensure_pair(b->planes[idx[k]], seed, pair);
        settled = 1;
        for (int k = 0; k < nu; ++k) {
            const turb_plan *pl = b->planes[idx[k]];
            settled &= pl->cached_pair == pair && pl->cached_seed == seed;
        }
    }
    if (st == TURB_OK && !settled)
        st = turb__fail(TURB_ERR_INTERNAL, "depth blend: the planes' syntheses of one pair did not settle");
    turb__profile *prof = nu ? &b->planes[idx[0]]->prof : NULL;
    if (prof) turb__profile_start(prof);
    cl_command_queue q = b->ctx->queue;
    cl_uint W = (cl_uint)b->W, H = (cl_uint)b->H, ncx = b->ncx, ncy = b->ncy;
    size_t g_rows[2] = {W, ncy};
    const turb__two_scale *ts0 = ts_of(b->planes[0]);
    for (int k = 0; k < nu && st == TURB_OK; ++k) {
        const turb__two_scale *ts = ts_of(b->planes[idx[k]]);
        st = TURB_LAUNCH(q, b->k_rows, 2, g_rows, TURB_ARG(W), TURB_ARG(ncy), TURB_ARG(ncx), TURB_ARG(ts->nodes),
                         TURB_ARG(ts->wx), TURB_ARG(ts->ix), TURB_ARG(b->rows[idx[k]]));
    }
    /* up to PER_LAUNCH planes per pass; the first pass starts the sums at 0 (also with no
     * used plane: a zero field) */
    size_t g[2] = {(W + BLOCK - 1) / BLOCK, H};
    for (int k0 = 0; st == TURB_OK && (k0 < nu || k0 == 0); k0 += PER_LAUNCH) {
        cl_uint n = (cl_uint)(nu - k0 < PER_LAUNCH ? nu - k0 : PER_LAUNCH), first = k0 == 0, base = (cl_uint)k0;
        turb__arg a[9 + 3 * PER_LAUNCH + 2];
        int m = 0;
        a[m++] = TURB_ARG(W), a[m++] = TURB_ARG(H), a[m++] = TURB_ARG(b->grid_width), a[m++] = TURB_ARG(n);
        a[m++] = TURB_ARG(base), a[m++] = TURB_ARG(first), a[m++] = TURB_ARG(ts0->wy), a[m++] = TURB_ARG(ts0->iy);
        a[m++] = TURB_ARG(b->weights);
        for (int j = 0; j < PER_LAUNCH; ++j) {
            int p = nu ? idx[k0 + (j < (int)n ? j : 0)] : 0; /* unused argument sets repeat the first plane */
            const turb__two_scale *ts = ts_of(b->planes[p]);
            a[m++] = TURB_ARG(ts->ex), a[m++] = TURB_ARG(ts->ey), a[m++] = TURB_ARG(b->rows[p]);
        }
        a[m++] = TURB_ARG(b->out[0]), a[m++] = TURB_ARG(b->out[1]);
        st = turb__launch(q, b->k_pair, 2, g, NULL, m, a);
    }
    for (int k = 0; k < nu; ++k) pthread_mutex_unlock(&b->planes[idx[k]]->lock);
    if (prof) turb__profile_stage(prof, TURB_STAGE_CROP);
    if (st == TURB_OK) b->valid = 1, b->seed = seed, b->pair = pair;
    return st;
}

/* The blended field of frame `index` on the device (b->out[index & 1]). Blend lock held. */
static turb_status blended(turb_depth_blend *b, const char *fn, uint64_t seed, int64_t index, cl_mem *field)
{
    if (!b->weights)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: no weights (call turb_depth_blend_set_weights first)", fn);
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "%s: index = %lld, must be >= 0", fn, (long long)index);
    for (int p = 0; p < b->P; ++p)
        if (b->planes[p]->opts.wind && index >= TURB_FLOW_MAX_FRAME)
            return turb__fail(TURB_ERR_INVALID_ARG, "%s: index = %lld: frozen-flow frames must be < 2^52", fn,
                              (long long)index);
    int64_t pair = index / 2;
    turb_status st = TURB_OK;
    if (!(b->valid && b->seed == seed && b->pair == pair)) st = enqueue_pair(b, seed, pair);
    if (st != TURB_OK) return st;
    for (int p = 0; p < b->P; ++p)
        if (b->used[p]) b->planes[p]->prof.frames++;
    *field = b->out[index & 1];
    return TURB_OK;
}

turb_status turb_depth_blend_field(turb_depth_blend *b, uint64_t seed, int64_t index, float *out)
{
    if (!b) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_blend_field: blend is NULL");
    if (!out) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_blend_field: out is NULL");
    pthread_mutex_lock(&b->lock);
    cl_mem f = NULL;
    turb_status st = blended(b, "turb_depth_blend_field", seed, index, &f);
    if (st == TURB_OK) {
        cl_int err = clEnqueueReadBuffer(b->ctx->queue, f, CL_TRUE, 0, (size_t)b->H * b->W * 2 * sizeof(float), out,
                                         0, NULL, NULL);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "turb_depth_blend_field: reading the field"), b->valid = 0;
    }
    pthread_mutex_unlock(&b->lock);
    return st;
}

/* As turb_plan_render's warp stage (render.c), with the blended field. Blend lock held. */
static turb_status render_locked(turb_depth_blend *b, uint64_t seed, int64_t index, int channels, const float *image,
                                 turb_warp_method method, float *out)
{
    const char *fn = "turb_depth_blend_render";
    if (!image || !out) return turb__fail(TURB_ERR_INVALID_ARG, "%s: image or out is NULL", fn);
    if (channels < 1 || channels > 16)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: channels = %d, must be in 1..16", fn, channels);
    if (method != TURB_WARP_SCATTER && method != TURB_WARP_GATHER)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: method = %d, must be TURB_WARP_SCATTER (0) or TURB_WARP_GATHER "
                          "(1)", fn, (int)method);
    if (!b->weights)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: no weights (call turb_depth_blend_set_weights first)", fn);
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "%s: index = %lld, must be >= 0", fn, (long long)index);
    turb_context *ctx = b->ctx;
    turb_status st = turb__render_state_prepare(&b->render, ctx, b->H, b->W, channels, image);
    if (st != TURB_OK) return st;
    size_t n = (size_t)b->H * b->W * channels;
    cl_int err;
    cl_mem frame = b->render.dev_out[0], field = NULL;
    int zero_copy = turb__zero_copy_ok(ctx, out);
    if (zero_copy) {
        /* rendered into `out` itself, as turb_plan_render does on CPU devices */
        frame = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_USE_HOST_PTR, n * sizeof(float), out, &err);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (depth: frame over the output)");
    }
    if ((st = blended(b, fn, seed, index, &field)) == TURB_OK)
        st = turb__warp_enqueue(b->render.warp, b->render.dev_image, field, method, frame);
    if (st == TURB_OK && zero_copy) {
        void *m = clEnqueueMapBuffer(ctx->queue, frame, CL_TRUE, CL_MAP_READ, 0, n * sizeof(float), 0, NULL, NULL, &err);
        if (err == CL_SUCCESS) err = clEnqueueUnmapMemObject(ctx->queue, frame, m, 0, NULL, NULL);
        if (err == CL_SUCCESS) err = clFinish(ctx->queue);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "mapping the depth frame");
    } else if (st == TURB_OK) {
        err = clEnqueueReadBuffer(ctx->queue, frame, CL_TRUE, 0, n * sizeof(float), out, 0, NULL, NULL);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clEnqueueReadBuffer (depth frame)");
    } else {
        clFinish(ctx->queue);
    }
    if (st != TURB_OK) b->valid = 0;
    if (zero_copy) clReleaseMemObject(frame);
    return st;
}

turb_status turb_depth_blend_render(turb_depth_blend *b, uint64_t seed, int64_t index, int channels,
                                    const float *image, turb_warp_method method, float *out)
{
    if (!b) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_blend_render: blend is NULL");
    pthread_mutex_lock(&b->lock);
    turb_status st = render_locked(b, seed, index, channels, image, method, out);
    pthread_mutex_unlock(&b->lock);
    return st;
}
