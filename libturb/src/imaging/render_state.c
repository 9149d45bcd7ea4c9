/* A plan's render state (render_state.h). */
#define _POSIX_C_SOURCE 200809L
#include "imaging/render_state.h"

#include <stdlib.h>
#include <string.h>

#include "imaging/warp_internal.h"

void turb__render_state_release(turb__render_state *r)
{
    turb__warp_destroy(r->warp);
    for (int i = 0; i < 2; ++i)
        if (r->dev_out[i]) clReleaseMemObject(r->dev_out[i]);
    if (r->dev_image) clReleaseMemObject(r->dev_image);
    free(r->host_image);
    unsigned long gen = r->generation;
    memset(r, 0, sizeof *r);
    r->generation = gen + 1;
}

turb_status turb__render_state_ensure(turb__render_state *r, turb_context *ctx, int H, int W, int channels)
{
    if (r->warp && r->channels == channels) return TURB_OK;
    size_t n = (size_t)H * W * channels;
    cl_int err;
    turb__render_state_release(r);
    turb_status st = turb__warp_create(ctx, H, W, channels, &r->warp);
    if (st == TURB_OK) {
        r->dev_image = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY, n * sizeof(float), NULL, &err);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (image)");
    }
    for (int i = 0; i < 2 && st == TURB_OK; ++i) {
        r->dev_out[i] = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, n * sizeof(float), NULL, &err);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (frame)");
    }
    if (st == TURB_OK && !(r->host_image = malloc(n * sizeof(float))))
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (image copy)");
    if (st != TURB_OK) {
        turb__render_state_release(r);
        return st;
    }
    r->channels = channels;
    r->have_image = 0;
    return TURB_OK;
}

turb_status turb__render_state_prepare(turb__render_state *r, turb_context *ctx, int H, int W, int channels,
                                       const float *image)
{
    size_t n = (size_t)H * W * channels;
    cl_int err;
    turb_status st = turb__render_state_ensure(r, ctx, H, W, channels);
    if (st != TURB_OK) return st;
    if (!r->have_image || memcmp(r->host_image, image, n * sizeof(float)) != 0) {
        for (size_t i = 0; i < n; ++i)
            if (!isfinite(image[i]))
                return turb__fail(TURB_ERR_INVALID_ARG, "image[%zu] = %g: must be finite", i, image[i]);
        err = clEnqueueWriteBuffer(ctx->queue, r->dev_image, CL_TRUE, 0, n * sizeof(float), image, 0, NULL, NULL);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueWriteBuffer (image)");
        memcpy(r->host_image, image, n * sizeof(float));
        r->have_image = 1;
        r->generation++;
    }
    return TURB_OK;
}
