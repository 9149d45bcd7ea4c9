/* The planner's memory estimate and its check (plan_memory.c). */
#ifndef TURB_PLAN_MEMORY_H
#define TURB_PLAN_MEMORY_H

#include "core/context.h"

/* Channels the per-frame buffers are counted for (RGBA; a plan learns the
 * channel count only at its first frame). */
#define TURB_MEMORY_CHANNELS 4

/* A program build overlapping plan creation: the rise of peak resident memory over the
 * same builds run before the host's work, measured with PoCL 3.1's CPU device at fig10,
 * 8.0-9.0 MB at 256^2, 512^2 and 1024^2 (it does not grow with the image). */
#define TURB_MEMORY_BUILD ((size_t)9 << 20)

typedef struct {
    size_t host, device; /* bytes */
} turb__memory;

/* 1 when the device's memory is the host's (a CPU device with unified memory). */
int turb__device_is_host(const turb_context *ctx);
void turb__plan_memory_estimate(const turb_context *ctx, const turb_opts *o, int H, int W, size_t method_device,
                                size_t method_host, size_t blur_device, size_t blur_host, turb__memory *m);
/* TURB_ERR_TOO_LARGE with the estimate and the limit when the host or the device
 * total passes what the machine, the device or opts.max_memory allow. */
turb_status turb__plan_memory_check(const turb_context *ctx, const turb_opts *o, int H, int W, const turb__memory *m);

#endif
