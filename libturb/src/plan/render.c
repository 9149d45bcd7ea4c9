/* Rendering: a plan's field applied to an image on the device (Sec. 7), one
 * frame at a time or streamed with several frames in flight. The field never
 * leaves the device. */
#define _POSIX_C_SOURCE 200809L
#include "plan/plan_internal.h"
#include "imaging/warp_internal.h"
#include "imaging/blur.h"
#include "plan/exposure.h"
#include "imaging/sensor.h"

#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Alignment for the stream's host frames: a page, which meets any device's
 * CL_DEVICE_MEM_BASE_ADDR_ALIGN (at most 1024 bits on today's devices). */
#define HOST_FRAME_ALIGN 4096

/* A call that finds the plan being destroyed (a destroy waits for a stream and
 * released the lock meanwhile) fails instead of starting work. Lock held. */
static turb_status check_not_closing(const turb_plan *pl)
{
    if (pl->closing)
        return turb__fail(TURB_ERR_INVALID_ARG, "plan: turb_plan_destroy was called on it; no new frames");
    return TURB_OK;
}

/* The last index of start .. start+count-1 must be representable: INT64_MAX -
 * start >= count - 1 (start >= 0, count >= 1 already checked; a failure needs
 * start > 0, so the bound INT64_MAX - start + 1 in the message does not overflow). */
static turb_status check_frame_range(int64_t start, int64_t count)
{
    if (count - 1 > INT64_MAX - start)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "start = %lld, count = %lld: the last frame start + count - 1 must be <= INT64_MAX "
                          "(9223372036854775807), i.e. count <= %lld for this start",
                          (long long)start, (long long)count, (long long)(INT64_MAX - start) + 1);
    return TURB_OK;
}

/* image: a host pointer or a cl_mem handle; both must be non-NULL. */
static turb_status check_render_args(const turb_plan *pl, int channels, const void *image, turb_warp_method method)
{
    turb_status st;
    if ((st = turb__check_ptr(pl, "plan")) != TURB_OK) return st;
    if ((st = turb__check_ptr(image, "image")) != TURB_OK) return st;
    if (channels < 1 || channels > 16)
        return turb__fail(TURB_ERR_INVALID_ARG, "channels = %d: must be in 1..16", channels);
    if (pl->opts.n_wavelengths && channels != pl->opts.n_wavelengths)
        return turb__fail(TURB_ERR_INVALID_ARG, "channels = %d: the plan's opts.wavelengths give %d channels (one each)",
                          channels, pl->opts.n_wavelengths);
    if (method != TURB_WARP_SCATTER && method != TURB_WARP_GATHER)
        return turb__fail(TURB_ERR_INVALID_ARG, "method = %d: must be TURB_WARP_SCATTER (0) or TURB_WARP_GATHER (1)",
                          (int)method);
    return TURB_OK;
}

/* Enqueue the stages of frame `index` (field + warp, blur, sensor) into `frame`
 * (dev_out[slot] or a zero-copy buffer); no wait. Without the warp the frame starts as the
 * image. */
static turb_status enqueue_stages(turb_plan *pl, uint64_t seed, int64_t index, turb_warp_method method, cl_mem frame,
                                  int stages)
{
    turb_status st = TURB_OK;
    if ((stages & TURB_RENDER_WARP) && !turb__exposure_instant(pl->exposure)) {
        /* an exposure's sub-frames, summed into the frame; the blur and sensor once */
        st = turb__exposure_enqueue(pl, seed, index, pl->render.dev_image, method, pl->render.channels, frame);
    } else if (stages & TURB_RENDER_WARP) {
        if ((st = turb__plan_enqueue_field(pl, seed, index)) != TURB_OK) return st;
        turb__profile_start(&pl->prof);
        st = turb__warp_enqueue(pl->render.warp, pl->render.dev_image, pl->out, method, frame);
        turb__profile_stage(&pl->prof, TURB_STAGE_WARP);
    } else {
        size_t bytes = (size_t)pl->H * pl->W * pl->render.channels * sizeof(float);
        cl_int err = clEnqueueCopyBuffer(pl->ctx->queue, pl->render.dev_image, frame, 0, 0, bytes, 0, NULL, NULL);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueCopyBuffer (image into the frame)");
    }
    turb__profile_start(&pl->prof);
    if (st == TURB_OK && (stages & TURB_RENDER_BLUR))
        st = turb__blur_enqueue(pl->blur, seed, index, frame, pl->render.channels);
    turb__profile_stage(&pl->prof, TURB_STAGE_BLUR);
    if (st == TURB_OK && pl->sensor && (stages & TURB_RENDER_SENSOR)) {
        st = turb__sensor_enqueue(pl->sensor, seed, index, frame, (size_t)pl->H * pl->W * pl->render.channels);
        turb__profile_stage(&pl->prof, TURB_STAGE_SENSOR);
    }
    return st;
}

static turb_status turb_plan_render_locked(turb_plan *pl, uint64_t seed, int64_t index, int channels, const float *image,
                             turb_warp_method method, int stages, float *out)
{
    turb_status st;
    if ((st = check_render_args(pl, channels, image, method)) != TURB_OK) return st;
    if (stages < 1 || stages > TURB_RENDER_ALL)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "stages = %d: must be a non-zero OR of TURB_RENDER_WARP (1), TURB_RENDER_BLUR (2) and "
                          "TURB_RENDER_SENSOR (4)",
                          stages);
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "index = %lld: must be >= 0", (long long)index);
    if ((st = turb__render_state_prepare(&pl->render, pl->ctx, pl->H, pl->W, channels, image)) != TURB_OK) return st;
    size_t n = (size_t)pl->H * pl->W * channels;
    cl_int err;
    if (turb__zero_copy_ok(pl->ctx, out)) {
        /* the frame is rendered into `out` itself (the image was copied to the
         * device above, so `out` may alias it) */
        cl_mem frame = turb__create_buffer(pl->ctx->context, CL_MEM_READ_WRITE | CL_MEM_USE_HOST_PTR, n * sizeof(float),
                                           out, &err);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (frame over the output)");
        st = enqueue_stages(pl, seed, index, method, frame, stages);
        turb__profile_start(&pl->prof);
        if (st == TURB_OK) {
            void *m = clEnqueueMapBuffer(pl->ctx->queue, frame, CL_TRUE, CL_MAP_READ, 0, n * sizeof(float), 0, NULL,
                                         NULL, &err);
            if (err == CL_SUCCESS) err = clEnqueueUnmapMemObject(pl->ctx->queue, frame, m, 0, NULL, NULL);
            if (err == CL_SUCCESS) err = clFinish(pl->ctx->queue);
            if (err != CL_SUCCESS) st = turb__cl_fail(err, "mapping the frame");
        } else {
            clFinish(pl->ctx->queue);
        }
        turb__profile_stage(&pl->prof, TURB_STAGE_READ);
        clReleaseMemObject(frame);
        return st;
    }
    if ((st = enqueue_stages(pl, seed, index, method, pl->render.dev_out[0], stages)) != TURB_OK) return st;
    turb__profile_start(&pl->prof);
    err = clEnqueueReadBuffer(pl->ctx->queue, pl->render.dev_out[0], CL_TRUE, 0, n * sizeof(float), out, 0, NULL, NULL);
    turb__profile_stage(&pl->prof, TURB_STAGE_READ);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueReadBuffer (frame)");
    return TURB_OK;
}

/* Frames start .. start+count-1 to `sink`, two in flight: while the sink
 * consumes frame i (e.g. writes a file), the device computes frame i+1. Frame
 * i is bit-identical to turb_plan_render(.., i, ..). A non-zero return from the
 * sink stops the stream (TURB_ERR_IO unless the sink set another status).
 * The sink runs without the plan's lock, so it may call the plan itself (or let
 * another thread do so): the frames in flight are safe on the in-order queue,
 * and when such a call changed the render state (another image or channel
 * count) the stream prepares its own again before the next frame. */
static turb_status turb_plan_stream_locked(turb_plan *pl, uint64_t seed, int64_t start, int64_t count, int channels,
                             const float *image, turb_warp_method method, turb_frame_sink sink, void *user)
{
    turb_status st;
    if ((st = check_render_args(pl, channels, image, method)) != TURB_OK) return st;
    if ((st = turb__check_ptr((const void *)sink, "sink")) != TURB_OK) return st;
    if (start < 0) return turb__fail(TURB_ERR_INVALID_ARG, "start = %lld: must be >= 0", (long long)start);
    if (count < 1) return turb__fail(TURB_ERR_INVALID_ARG, "count = %lld: must be >= 1", (long long)count);
    if ((st = check_frame_range(start, count)) != TURB_OK) return st;
    if ((st = turb__render_state_prepare(&pl->render, pl->ctx, pl->H, pl->W, channels, image)) != TURB_OK) return st;
    size_t n = (size_t)pl->H * pl->W * channels, bytes = (n * sizeof(float) + HOST_FRAME_ALIGN - 1) / HOST_FRAME_ALIGN * HOST_FRAME_ALIGN;
    float *host[2] = {NULL, NULL};
    cl_event ready[2] = {NULL, NULL};
    cl_mem zc[2] = {NULL, NULL}; /* zero-copy frame buffers over host[] (CPU devices), else NULL */
    void *mapped[2] = {NULL, NULL};
    if (posix_memalign((void **)&host[0], HOST_FRAME_ALIGN, bytes) != 0) host[0] = NULL;
    if (posix_memalign((void **)&host[1], HOST_FRAME_ALIGN, bytes) != 0) host[1] = NULL;
    if (!host[0] || !host[1]) {
        free(host[0]), free(host[1]);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (stream buffers)");
    }
    if (turb__zero_copy_ok(pl->ctx, host[0])) {
        cl_int err = CL_SUCCESS;
        for (int s = 0; s < 2 && err == CL_SUCCESS; ++s)
            zc[s] = turb__create_buffer(pl->ctx->context, CL_MEM_READ_WRITE | CL_MEM_USE_HOST_PTR, n * sizeof(float),
                                        host[s], &err);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (stream frames over host memory)");
    }
    for (int64_t i = 0; i <= count && st == TURB_OK; ++i) {
        int slot = (int)(i & 1);
        if (i < count) {
            st = enqueue_stages(pl, seed, start + i, method, zc[slot] ? zc[slot] : pl->render.dev_out[slot], TURB_RENDER_ALL);
            if (st != TURB_OK) break;
            cl_int err;
            if (zc[slot]) {
                /* the frame is already in host[slot]; the map makes it visible */
                mapped[slot] = clEnqueueMapBuffer(pl->ctx->queue, zc[slot], CL_FALSE, CL_MAP_READ, 0, n * sizeof(float),
                                                  0, NULL, &ready[slot], &err);
            } else {
                err = clEnqueueReadBuffer(pl->ctx->queue, pl->render.dev_out[slot], CL_FALSE, 0, n * sizeof(float),
                                          host[slot], 0, NULL, &ready[slot]);
            }
            if (err != CL_SUCCESS) {
                mapped[slot] = NULL;
                st = turb__cl_fail(err, zc[slot] ? "clEnqueueMapBuffer (stream)" : "clEnqueueReadBuffer (stream)");
                break;
            }
            clFlush(pl->ctx->queue);
        }
        if (i > 0) {
            int prev = slot ^ 1;
            cl_int err = clWaitForEvents(1, &ready[prev]);
            clReleaseEvent(ready[prev]);
            ready[prev] = NULL;
            if (err != CL_SUCCESS) {
                st = turb__cl_fail(err, "waiting for a frame");
                break;
            }
            turb__clear_error();
            unsigned long gen = pl->render.generation;
            const float *frame = mapped[prev] ? (const float *)mapped[prev] : host[prev];
            pthread_mutex_unlock(&pl->lock);
            const turb_plan *outer = turb__plan_enter_sink(pl);
            int rc = sink(user, start + i - 1, frame, pl->H, pl->W, channels);
            turb__plan_leave_sink(outer);
            pthread_mutex_lock(&pl->lock);
            if (mapped[prev]) {
                /* before the frame after next is rendered into the same buffer (in-order queue) */
                err = clEnqueueUnmapMemObject(pl->ctx->queue, zc[prev], mapped[prev], 0, NULL, NULL);
                mapped[prev] = NULL;
                if (err != CL_SUCCESS) {
                    st = turb__cl_fail(err, "clEnqueueUnmapMemObject (stream)");
                    break;
                }
            }
            if (rc == 0 && pl->render.generation != gen &&
                (st = turb__render_state_prepare(&pl->render, pl->ctx, pl->H, pl->W, channels, image)) != TURB_OK)
                break;
            if (rc == 0 && pl->closing) {
                st = turb__fail(TURB_ERR_INVALID_ARG,
                                "plan: turb_plan_destroy was called during the stream; stopped after frame %lld",
                                (long long)(start + i - 1));
                break;
            }
            if (rc != 0) {
                st = turb_last_error()[0] ? TURB_ERR_IO : turb__fail(TURB_ERR_IO, "sink stopped the stream at frame %lld (returned %d)",
                                                                    (long long)(start + i - 1), rc);
                if (rc > 0 && rc <= TURB_STATUS_MAX) st = (turb_status)rc;
            }
        }
    }
    clFinish(pl->ctx->queue);
    for (int s = 0; s < 2; ++s) {
        if (ready[s]) clReleaseEvent(ready[s]);
        if (mapped[s]) clEnqueueUnmapMemObject(pl->ctx->queue, zc[s], mapped[s], 0, NULL, NULL);
    }
    clFinish(pl->ctx->queue);
    for (int s = 0; s < 2; ++s)
        if (zc[s]) clReleaseMemObject(zc[s]);
    free(host[0]), free(host[1]);
    return st;
}

/* A caller's buffer: a cl_mem of the plan's context holding at least `need` bytes. */
static turb_status check_cl_buffer(const turb_plan *pl, void *mem, size_t need, const char *name)
{
    turb_status st;
    if ((st = turb__check_ptr(mem, name)) != TURB_OK) return st;
    size_t size = 0;
    cl_context c = NULL;
    cl_int err = clGetMemObjectInfo((cl_mem)mem, CL_MEM_SIZE, sizeof size, &size, NULL);
    if (err == CL_SUCCESS) err = clGetMemObjectInfo((cl_mem)mem, CL_MEM_CONTEXT, sizeof c, &c, NULL);
    if (err != CL_SUCCESS) return turb__fail(TURB_ERR_INVALID_ARG, "%s: not a valid OpenCL buffer (%d)", name, (int)err);
    if (c != pl->ctx->context)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: belongs to another OpenCL context than the plan's", name);
    if (size < need)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: holds %zu bytes, needs %zu (%d x %d)", name, size, need, pl->H,
                          pl->W);
    return TURB_OK;
}

static turb_status turb_plan_field_cl_locked(turb_plan *pl, uint64_t seed, int64_t index, void *cl_mem_out)
{
    turb_status st;
    if ((st = turb__check_ptr(pl, "plan")) != TURB_OK) return st;
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "index = %lld: must be >= 0", (long long)index);
    size_t bytes = (size_t)pl->H * pl->W * 2 * sizeof(float);
    if ((st = check_cl_buffer(pl, cl_mem_out, bytes, "out")) != TURB_OK) return st;
    if ((st = turb__plan_enqueue_field(pl, seed, index)) != TURB_OK) return st;
    cl_int err = clEnqueueCopyBuffer(pl->ctx->queue, pl->out, (cl_mem)cl_mem_out, 0, 0, bytes, 0, NULL, NULL);
    if (err == CL_SUCCESS) err = clFinish(pl->ctx->queue);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "copying the field to the caller's buffer");
}

static turb_status turb_plan_render_cl_locked(turb_plan *pl, uint64_t seed, int64_t index, int channels, void *cl_mem_image,
                                turb_warp_method method, void *cl_mem_out)
{
    turb_status st;
    if ((st = check_render_args(pl, channels, cl_mem_image, method)) != TURB_OK) return st;
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "index = %lld: must be >= 0", (long long)index);
    size_t bytes = (size_t)pl->H * pl->W * channels * sizeof(float);
    if ((st = check_cl_buffer(pl, cl_mem_image, bytes, "image")) != TURB_OK) return st;
    if ((st = check_cl_buffer(pl, cl_mem_out, bytes, "out")) != TURB_OK) return st;
    if (cl_mem_image == cl_mem_out) return turb__fail(TURB_ERR_INVALID_ARG, "out: must not be the image buffer");
    if ((st = turb__blur_check_buffer(pl->blur, cl_mem_out, "out")) != TURB_OK) return st;
    if (pl->sensor) {
        cl_mem_flags f = 0;
        cl_int e = clGetMemObjectInfo((cl_mem)cl_mem_out, CL_MEM_FLAGS, sizeof f, &f, NULL);
        if (e != CL_SUCCESS) return turb__cl_fail(e, "clGetMemObjectInfo (flags)");
        if (f & (CL_MEM_WRITE_ONLY | CL_MEM_READ_ONLY))
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "out: the plan's sensor works on its frames in place, so the buffer must be "
                              "CL_MEM_READ_WRITE");
    }
    if ((st = turb__render_state_ensure(&pl->render, pl->ctx, pl->H, pl->W, channels)) != TURB_OK) return st;
    if (!turb__exposure_instant(pl->exposure)) {
        st = turb__exposure_enqueue(pl, seed, index, (cl_mem)cl_mem_image, method, channels, (cl_mem)cl_mem_out);
    } else {
        if ((st = turb__plan_enqueue_field(pl, seed, index)) != TURB_OK) return st;
        st = turb__warp_enqueue(pl->render.warp, (cl_mem)cl_mem_image, pl->out, method, (cl_mem)cl_mem_out);
    }
    if (st == TURB_OK) st = turb__blur_enqueue(pl->blur, seed, index, (cl_mem)cl_mem_out, channels);
    if (st == TURB_OK) st = turb__sensor_enqueue(pl->sensor, seed, index, (cl_mem)cl_mem_out, (size_t)pl->H * pl->W * channels);
    if (st != TURB_OK) return st;
    cl_int err = clFinish(pl->ctx->queue);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "render into the caller's buffer");
}

turb_status turb_plan_render(turb_plan *pl, uint64_t seed, int64_t index, int channels, const float *image,
                             turb_warp_method method, float *out)
{
    if (!pl) return turb__fail(TURB_ERR_INVALID_ARG, "plan: must not be NULL");
    pthread_mutex_lock(&pl->lock);
    turb_status st = check_not_closing(pl);
    if (st == TURB_OK) st = turb_plan_render_locked(pl, seed, index, channels, image, method, TURB_RENDER_ALL, out);
    pthread_mutex_unlock(&pl->lock);
    return st;
}

turb_status turb_plan_render_stages(turb_plan *pl, uint64_t seed, int64_t index, int channels, const float *image,
                                    turb_warp_method method, int stages, float *out)
{
    if (!pl) return turb__fail(TURB_ERR_INVALID_ARG, "plan: must not be NULL");
    pthread_mutex_lock(&pl->lock);
    turb_status st = check_not_closing(pl);
    if (st == TURB_OK) st = turb_plan_render_locked(pl, seed, index, channels, image, method, stages, out);
    pthread_mutex_unlock(&pl->lock);
    return st;
}

turb_status turb_plan_stream(turb_plan *pl, uint64_t seed, int64_t start, int64_t count, int channels,
                             const float *image, turb_warp_method method, turb_frame_sink sink, void *user)
{
    if (!pl) return turb__fail(TURB_ERR_INVALID_ARG, "plan: must not be NULL");
    pthread_mutex_lock(&pl->lock);
    turb_status st = check_not_closing(pl);
    if (st != TURB_OK) {
        pthread_mutex_unlock(&pl->lock);
        return st;
    }
    pl->streams++;
    st = turb_plan_stream_locked(pl, seed, start, count, channels, image, method, sink, user);
    pl->streams--;
    int free_now = pl->free_on_return && pl->streams == 0;
    pthread_cond_broadcast(&pl->streams_idle);
    pthread_mutex_unlock(&pl->lock);
    if (free_now) turb__plan_free(pl); /* destroyed from this stream's sink */
    return st;
}

turb_status turb_plan_field_cl(turb_plan *pl, uint64_t seed, int64_t index, void *cl_mem_out)
{
    if (!pl) return turb__fail(TURB_ERR_INVALID_ARG, "plan: must not be NULL");
    pthread_mutex_lock(&pl->lock);
    turb_status st = check_not_closing(pl);
    if (st == TURB_OK) st = turb_plan_field_cl_locked(pl, seed, index, cl_mem_out);
    pthread_mutex_unlock(&pl->lock);
    return st;
}

turb_status turb_plan_render_cl(turb_plan *pl, uint64_t seed, int64_t index, int channels, void *cl_mem_image,
                                turb_warp_method method, void *cl_mem_out)
{
    if (!pl) return turb__fail(TURB_ERR_INVALID_ARG, "plan: must not be NULL");
    pthread_mutex_lock(&pl->lock);
    turb_status st = check_not_closing(pl);
    if (st == TURB_OK) st = turb_plan_render_cl_locked(pl, seed, index, channels, cl_mem_image, method, cl_mem_out);
    pthread_mutex_unlock(&pl->lock);
    return st;
}
