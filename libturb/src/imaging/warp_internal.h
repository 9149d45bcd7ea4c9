/* Device-level image warp: works on cl_mem buffers already on the device. */
#ifndef TURB_WARP_INTERNAL_H
#define TURB_WARP_INTERNAL_H

#include "core/context.h"

/* Kernels and scratch buffers for one (height, width, channels), reusable
 * across frames. Not thread-safe (kernel arguments): one per thread. */
typedef struct turb__warp turb__warp;

/* height, width in 1..16384, channels in 1..16. Builds (or fetches from the
 * context's cache) the warp program for this channel count. */
turb_status turb__warp_create(turb_context *ctx, int height, int width, int channels, turb__warp **out);

/* Enqueue the warp on ctx->queue (no wait, no host transfer). image and out:
 * height*width*channels floats; field: height*width float2 (dx, dy). out must
 * not alias image or field. The caller keeps the buffers alive until the
 * queue has executed the commands (e.g. clFinish or a blocking read). The
 * scratch buffers are reused by the next enqueue: this relies on ctx->queue
 * being in order (it is). */
turb_status turb__warp_enqueue(turb__warp *w, cl_mem image, cl_mem field, turb_warp_method method, cl_mem out);

/* The scatter warp added to what out holds: out = (out + warp(image, field)) * scale,
 * per float the operations of a scatter into a scratch frame followed by that sum
 * (the exposure's running sum of sub-frames, plan/exposure.c). */
turb_status turb__warp_enqueue_add(turb__warp *w, cl_mem image, cl_mem field, cl_mem out, float scale);

/* Fields per batch of turb__warp_enqueue_batch at most. */
#define TURB_WARP_BATCH 8
/* Device bytes a batch may add (fields beyond the first, their splat positions and
 * quadtrees, the union tree and the lists): 96 MiB, 7 fields at 1024^2, 4 at 1920 x 1080,
 * 2 at 2048^2, none beyond about 2900^2 (each sub-frame then warps alone, as before). */
#define TURB_WARP_BATCH_BYTES ((size_t)96 << 20)

/* The scatter of n fields in turn (1 <= n <= TURB_WARP_BATCH; the sub-frames of an
 * exposure): out = (out + warp(image, fields[k])) * scale[k] for k = 0 .. n - 1, except
 * out = warp(image, fields[0]) for k = 0 with overwrite_first. The tiles search the union
 * of the fields' displaced cell boxes once (kernels/warp.cl) and each field scatters
 * through that search's leaves: the frame is that of n calls of turb__warp_enqueue(_add),
 * bit for bit. The fields must stay as they are until the queue has run the commands. The
 * overflow counts of turb__warp_incomplete are those of the whole batch. */
turb_status turb__warp_enqueue_batch(turb__warp *w, cl_mem image, int n, const cl_mem *fields, cl_mem out,
                                     int overwrite_first, const float *scale);
/* Device bytes that a batch of n fields adds to the warp's own (splat positions and
 * quadtrees of fields 1 .. n - 1, the union tree, the tiles' lists); not the fields. */
size_t turb__warp_batch_bytes(int height, int width, int n);
/* The largest batch (1 .. TURB_WARP_BATCH) whose extra bytes, with its n - 1 more
 * height x width fields, stay within TURB_WARP_BATCH_BYTES. */
int turb__warp_batch_max(int height, int width);

/* Diagnostics of the last scatter enqueued (blocking read; either pointer may
 * be NULL): *tiles = output tiles whose source search hit its bound,
 * *wild_cells = 4 x 4 source cells not splatted because their displacement
 * varies by more than 128 px. Both are 0 for any physical distortion field;
 * otherwise the frame is complete but those splats are filled as holes. */
turb_status turb__warp_incomplete(turb__warp *w, int *tiles, int *wild_cells);

void turb__warp_destroy(turb__warp *w);

/* 1 if ctx's device can render straight into host memory at ptr: a CPU device
 * with host-unified memory, ptr aligned to CL_DEVICE_MEM_BASE_ADDR_ALIGN, and
 * TURB_ZERO_COPY not "0". The frame is then rendered into a
 * CL_MEM_USE_HOST_PTR buffer over ptr and mapped instead of read back. */
int turb__zero_copy_ok(const turb_context *ctx, const void *ptr);

#endif
