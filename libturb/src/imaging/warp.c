/* Image warp (paper Sec. 7, Eq. 40): scatter and gather on the OpenCL device.
 * The scheme is described in kernels/warp.cl and docs/warp.md. */
#include "imaging/warp_internal.h"
#include "core/launch.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define WARP_MAX_SIDE 16384
#define WARP_MAX_CHANNELS 16
#define WARP_CELL 4        /* CELL in kernels/warp.cl */
#define WARP_MAX_LEVELS 16 /* MAX_LEVELS in kernels/warp.cl */

struct turb__warp {
    turb_context *ctx;
    int height, width, channels;
    int tile;                      /* rows of an output tile (TILE in kernels/warp.cl) */
    int seg;                       /* output pixels per work-item (SEG in kernels/warp.cl): 16 or 8 */
    int ncx, ncy, nlevels;         /* source cells per axis, quadtree levels */
    int lvl_nx[WARP_MAX_LEVELS], lvl_ny[WARP_MAX_LEVELS], lvl_off[WARP_MAX_LEVELS];
    cl_kernel k_cells, k_reduce, k_reduce2, k_scatter, k_gather;
    cl_kernel k_scatter_acc;       /* warp_scatter_acc: out = (out + warp) * scale */
    cl_mem pos;                    /* uint per source, cell-major: its packed splat position */
    cl_mem tree;                   /* float4 per quadtree node, all levels */
    cl_mem overflow;               /* int[2]: tiles whose search hit a bound, wild cells */
    /* a batch of fields (turb__warp_enqueue_batch): per field its positions and tree (slot 0:
     * pos and tree above), the union tree and the tiles' leaf lists */
    cl_kernel k_union, k_tile_cells, k_scatter_listed;
    int slots;
    cl_mem bpos[TURB_WARP_BATCH], btree[TURB_WARP_BATCH], utree, lists;
};

#define WARP_LIST_STRIDE 128 /* LIST_STRIDE in kernels/warp.cl */

/* Zero-copy frames. A CPU device with host-unified memory (PoCL's) runs its
 * kernels on host memory: a CL_MEM_USE_HOST_PTR buffer over the destination
 * lets the warp write the frame where the caller wants it, and the map that
 * makes it visible to the host (OpenCL 1.2, 5.4.2) copies nothing, where a
 * clEnqueueReadBuffer copies the whole frame (12 MB at 1024^2 RGB). GPUs keep
 * the plain read (a kernel writing host memory over the bus is slower than one
 * bulk copy). The pointer must meet CL_DEVICE_MEM_BASE_ADDR_ALIGN so that the
 * device may assume its usual buffer alignment. turb_context_opts.zero_copy = 0
 * (or TURB_ZERO_COPY=0) turns it off (to compare). The frames are the same bytes either way: the same kernels
 * write them, only into another buffer. */
int turb__zero_copy_ok(const turb_context *ctx, const void *ptr)
{
    if (!ctx->opts.zero_copy) return 0;
    cl_device_type t = 0;
    cl_bool unified = CL_FALSE;
    cl_uint align_bits = 0;
    if (clGetDeviceInfo(ctx->device, CL_DEVICE_TYPE, sizeof t, &t, NULL) != CL_SUCCESS ||
        clGetDeviceInfo(ctx->device, CL_DEVICE_HOST_UNIFIED_MEMORY, sizeof unified, &unified, NULL) != CL_SUCCESS ||
        clGetDeviceInfo(ctx->device, CL_DEVICE_MEM_BASE_ADDR_ALIGN, sizeof align_bits, &align_bits, NULL) != CL_SUCCESS)
        return 0;
    size_t align = align_bits >= 8 ? align_bits / 8 : 1;
    return (t & CL_DEVICE_TYPE_CPU) && unified && (uintptr_t)ptr % align == 0;
}

static turb_status check_dims(int height, int width, int channels)
{
    if (height < 1 || height > WARP_MAX_SIDE)
        return turb__fail(TURB_ERR_INVALID_ARG, "height = %d: must be in 1..%d", height, WARP_MAX_SIDE);
    if (width < 1 || width > WARP_MAX_SIDE)
        return turb__fail(TURB_ERR_INVALID_ARG, "width = %d: must be in 1..%d", width, WARP_MAX_SIDE);
    if (channels < 1 || channels > WARP_MAX_CHANNELS)
        return turb__fail(TURB_ERR_INVALID_ARG, "channels = %d: must be in 1..%d", channels,
                          WARP_MAX_CHANNELS);
    return TURB_OK;
}

static turb_status check_method(turb_warp_method method)
{
    if (method != TURB_WARP_SCATTER && method != TURB_WARP_GATHER)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "method = %d: must be TURB_WARP_SCATTER (0) or TURB_WARP_GATHER (1)", (int)method);
    return TURB_OK;
}

void turb__warp_destroy(turb__warp *w)
{
    if (!w) return;
    if (w->k_cells) clReleaseKernel(w->k_cells);
    if (w->k_reduce) clReleaseKernel(w->k_reduce);
    if (w->k_reduce2) clReleaseKernel(w->k_reduce2);
    if (w->k_scatter) clReleaseKernel(w->k_scatter);
    if (w->k_gather) clReleaseKernel(w->k_gather);
    if (w->k_scatter_acc) clReleaseKernel(w->k_scatter_acc);
    if (w->k_union) clReleaseKernel(w->k_union);
    if (w->k_tile_cells) clReleaseKernel(w->k_tile_cells);
    if (w->k_scatter_listed) clReleaseKernel(w->k_scatter_listed);
    for (int k = 1; k < w->slots; ++k) {
        if (w->bpos[k]) clReleaseMemObject(w->bpos[k]);
        if (w->btree[k]) clReleaseMemObject(w->btree[k]);
    }
    if (w->utree) clReleaseMemObject(w->utree);
    if (w->lists) clReleaseMemObject(w->lists);
    if (w->pos) clReleaseMemObject(w->pos);
    if (w->tree) clReleaseMemObject(w->tree);
    if (w->overflow) clReleaseMemObject(w->overflow);
    free(w);
}

/* The kernels for this channel count and tile side. */
static turb_status build_kernels(turb__warp *w, int tile)
{
    char opts[96];
    snprintf(opts, sizeof opts, "-DTURB_WARP_C=%d -DTURB_WARP_TILE=%d -DTURB_WARP_SEG=%d", w->channels, tile, w->seg);
    turb_status st;
    if ((st = turb__kernel_create(w->ctx, "warp.cl", "warp_scatter", opts, &w->k_scatter)) != TURB_OK) return st;
    if ((st = turb__kernel_create(w->ctx, "warp.cl", "warp_cells", opts, &w->k_cells)) != TURB_OK) return st;
    if ((st = turb__kernel_create(w->ctx, "warp.cl", "warp_reduce", opts, &w->k_reduce)) != TURB_OK) return st;
    if ((st = turb__kernel_create(w->ctx, "warp.cl", "warp_reduce2", opts, &w->k_reduce2)) != TURB_OK) return st;
    if ((st = turb__kernel_create(w->ctx, "warp.cl", "warp_gather", opts, &w->k_gather)) != TURB_OK) return st;
    if ((st = turb__kernel_create(w->ctx, "warp.cl", "warp_scatter_acc", opts, &w->k_scatter_acc)) != TURB_OK)
        return st;
    if ((st = turb__kernel_create(w->ctx, "warp.cl", "warp_box_union", opts, &w->k_union)) != TURB_OK) return st;
    if ((st = turb__kernel_create(w->ctx, "warp.cl", "warp_tile_cells", opts, &w->k_tile_cells)) != TURB_OK) return st;
    if ((st = turb__kernel_create(w->ctx, "warp.cl", "warp_scatter_listed", opts, &w->k_scatter_listed)) != TURB_OK)
        return st;
    return TURB_OK;
}

static void release_kernels(turb__warp *w)
{
    cl_kernel *ks[] = {&w->k_cells,         &w->k_reduce, &w->k_reduce2,     &w->k_scatter, &w->k_gather,
                       &w->k_scatter_acc, &w->k_union,  &w->k_tile_cells, &w->k_scatter_listed};
    for (size_t i = 0; i < sizeof ks / sizeof ks[0]; ++i)
        if (*ks[i]) clReleaseKernel(*ks[i]), *ks[i] = NULL;
}

turb_status turb__warp_create(turb_context *ctx, int height, int width, int channels, turb__warp **out)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    *out = NULL;
    if ((st = turb__check_ptr(ctx, "ctx")) != TURB_OK) return st;
    if ((st = check_dims(height, width, channels)) != TURB_OK) return st;

    turb__warp *w = calloc(1, sizeof *w);
    if (!w) return turb__fail(TURB_ERR_NO_MEMORY, "turb__warp_create: out of host memory");
    w->ctx = ctx;
    w->height = height, w->width = width, w->channels = channels;
    w->ncx = (width + WARP_CELL - 1) / WARP_CELL;
    w->ncy = (height + WARP_CELL - 1) / WARP_CELL;
    int nx = w->ncx, ny = w->ncy, off = 0;
    for (w->nlevels = 0;; ++w->nlevels) {
        w->lvl_nx[w->nlevels] = nx, w->lvl_ny[w->nlevels] = ny, w->lvl_off[w->nlevels] = off;
        off += nx * ny;
        if (nx == 1 && ny == 1) break;
        nx = (nx + 1) / 2, ny = (ny + 1) / 2;
    }
    ++w->nlevels; /* <= 13 for 16384 px */

    /* A row segment of 16 pixels where the device's native float vectors have
     * 16 lanes (AVX-512), else 8: kernels/warp.cl explains why the frames are
     * the same. */
    cl_uint vec = 0;
    clGetDeviceInfo(ctx->device, CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT, sizeof vec, &vec, NULL);
    w->seg = vec >= 16 ? 16 : 8;

    /* Output tiles of SEG x 16 px (one work-item each, a 16-wide one rendered as two 8 x 16
     * halves where the search hits a bound); fewer rows if the device lacks the
     * local memory (about 58 KB at 16 rows, 35 KB at 8). */
    cl_ulong local_mem = 0;
    clGetDeviceInfo(ctx->device, CL_DEVICE_LOCAL_MEM_SIZE, sizeof local_mem, &local_mem, NULL);
    for (int tile = 16; tile >= 1; tile /= 2) {
        if ((st = build_kernels(w, tile)) != TURB_OK) {
            turb__warp_destroy(w);
            return st;
        }
        size_t wg = 0;
        cl_ulong lm = 0;
        clGetKernelWorkGroupInfo(w->k_scatter, ctx->device, CL_KERNEL_WORK_GROUP_SIZE, sizeof wg, &wg, NULL);
        clGetKernelWorkGroupInfo(w->k_scatter, ctx->device, CL_KERNEL_LOCAL_MEM_SIZE, sizeof lm, &lm, NULL);
        if (wg >= 1 && lm <= local_mem) {
            w->tile = tile;
            break;
        }
        release_kernels(w);
    }
    if (!w->tile) {
        turb__warp_destroy(w);
        return turb__fail(TURB_ERR_UNSUPPORTED, "warp_scatter: the device cannot run a 1 x 1 work-group");
    }

    cl_int err;
    size_t ncells = (size_t)w->ncx * w->ncy;
    w->pos = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, ncells * WARP_CELL * WARP_CELL * sizeof(cl_uint), NULL,
                            &err);
    if (err == CL_SUCCESS)
        w->tree = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, (size_t)off * 4 * sizeof(float), NULL, &err);
    if (err == CL_SUCCESS)
        w->overflow = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, 2 * sizeof(cl_int), NULL, &err);
    if (err != CL_SUCCESS) {
        st = turb__cl_fail(err, "clCreateBuffer (warp scratch)");
        turb__warp_destroy(w);
        return st;
    }
    *out = w;
    return TURB_OK;
}

/* The quadtree's upper levels over its level 0. */
static turb_status reduce_tree(turb__warp *w, cl_mem tree)
{
    cl_command_queue q = w->ctx->queue;
    turb_status st;
    /* the upper levels, two per launch (warp_reduce2) while two remain */
    for (int l = 1; l < w->nlevels;) {
        cl_int nxs = w->lvl_nx[l - 1], nys = w->lvl_ny[l - 1], nxd = w->lvl_nx[l], nyd = w->lvl_ny[l];
        cl_int so = w->lvl_off[l - 1], dof = w->lvl_off[l];
        if (l + 1 < w->nlevels) {
            cl_int nx2 = w->lvl_nx[l + 1], ny2 = w->lvl_ny[l + 1], do2 = w->lvl_off[l + 1];
            size_t g[2] = {(size_t)nx2, (size_t)ny2};
            st = TURB_LAUNCH(q, w->k_reduce2, 2, g, TURB_ARG(nxs), TURB_ARG(nys), TURB_ARG(nxd), TURB_ARG(nyd),
                             TURB_ARG(nx2), TURB_ARG(ny2), TURB_ARG(so), TURB_ARG(dof), TURB_ARG(do2), TURB_ARG(tree));
            l += 2;
        } else {
            size_t g[2] = {(size_t)nxd, (size_t)nyd};
            st = TURB_LAUNCH(q, w->k_reduce, 2, g, TURB_ARG(nxs), TURB_ARG(nys), TURB_ARG(nxd), TURB_ARG(nyd),
                             TURB_ARG(so), TURB_ARG(dof), TURB_ARG(tree));
            l += 1;
        }
        if (st != TURB_OK) return st;
    }
    return TURB_OK;
}

/* Cells, splat positions and the quadtree of one field (steps 1 of kernels/warp.cl). */
static turb_status build_tree(turb__warp *w, cl_mem field, cl_mem pos, cl_mem tree)
{
    cl_command_queue q = w->ctx->queue;
    cl_int W = w->width, H = w->height, ncx = w->ncx, ncy = w->ncy;
    size_t gcells[2] = {(size_t)ncx, (size_t)ncy};
    turb_status st = TURB_LAUNCH(q, w->k_cells, 2, gcells, TURB_ARG(W), TURB_ARG(H), TURB_ARG(ncx), TURB_ARG(ncy),
                                 TURB_ARG(field), TURB_ARG(tree), TURB_ARG(w->overflow), TURB_ARG(pos));
    if (st != TURB_OK) return st;
    return reduce_tree(w, tree);
}

static turb_status warp_enqueue(turb__warp *w, cl_mem image, cl_mem field, turb_warp_method method, cl_mem out,
                                int accum, float scale)
{
    turb_status st;
    if ((st = turb__check_ptr(w, "w")) != TURB_OK) return st;
    if ((st = turb__check_ptr(image, "image")) != TURB_OK) return st;
    if ((st = turb__check_ptr(field, "field")) != TURB_OK) return st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    if ((st = check_method(method)) != TURB_OK) return st;
    cl_command_queue q = w->ctx->queue;
    cl_int W = w->width, H = w->height;

    if (method == TURB_WARP_GATHER) {
        size_t global[2] = {(size_t)W, (size_t)H};
        return TURB_LAUNCH(q, w->k_gather, 2, global, TURB_ARG(W), TURB_ARG(H), TURB_ARG(image), TURB_ARG(field),
                           TURB_ARG(out));
    }

    cl_int zero = 0;
    cl_int err = clEnqueueFillBuffer(q, w->overflow, &zero, sizeof zero, 0, 2 * sizeof zero, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueFillBuffer (warp)");

    cl_int ncx = w->ncx, ncy = w->ncy, nlevels = w->nlevels;
    if ((st = build_tree(w, field, w->pos, w->tree)) != TURB_OK) return st;

    /* one work-item per tile: its rows' sources are collected and swept in order */
    size_t t = (size_t)w->tile;
    size_t seg = (size_t)w->seg;
    size_t global[2] = {(W + seg - 1) / seg, (H + t - 1) / t}, local[2] = {1, 1};
    if (accum) {
        cl_float sc = scale;
        return TURB_LAUNCH_LOCAL(q, w->k_scatter_acc, 2, global, local, TURB_ARG(W), TURB_ARG(H), TURB_ARG(ncx),
                                 TURB_ARG(ncy), TURB_ARG(nlevels), TURB_ARG(image), TURB_ARG(field), TURB_ARG(w->tree),
                                 TURB_ARG(w->pos), TURB_ARG(out), TURB_ARG(w->overflow), TURB_ARG(sc));
    }
    return TURB_LAUNCH_LOCAL(q, w->k_scatter, 2, global, local, TURB_ARG(W), TURB_ARG(H), TURB_ARG(ncx), TURB_ARG(ncy),
                             TURB_ARG(nlevels), TURB_ARG(image), TURB_ARG(field), TURB_ARG(w->tree), TURB_ARG(w->pos),
                             TURB_ARG(out), TURB_ARG(w->overflow));
}

turb_status turb__warp_enqueue(turb__warp *w, cl_mem image, cl_mem field, turb_warp_method method, cl_mem out)
{
    return warp_enqueue(w, image, field, method, out, 0, 1.0f);
}

turb_status turb__warp_enqueue_add(turb__warp *w, cl_mem image, cl_mem field, cl_mem out, float scale)
{
    return warp_enqueue(w, image, field, TURB_WARP_SCATTER, out, 1, scale);
}

/* Per field of a batch its splat positions and quadtree (slot 0: the single warp's),
 * the union tree and the tiles' leaf lists, for n fields. */
static turb_status ensure_slots(turb__warp *w, int n)
{
    if (n <= w->slots) return TURB_OK;
    cl_int err = CL_SUCCESS;
    size_t ncells = (size_t)w->ncx * w->ncy, nodes = (size_t)w->lvl_off[w->nlevels - 1] + 1;
    size_t tiles = (size_t)((w->width + w->seg - 1) / w->seg) * (size_t)((w->height + w->tile - 1) / w->tile);
    if (!w->slots) {
        w->bpos[0] = w->pos, w->btree[0] = w->tree;
        w->utree = turb__create_buffer(w->ctx->context, CL_MEM_READ_WRITE, nodes * 4 * sizeof(float), NULL, &err);
        if (err == CL_SUCCESS)
            w->lists = turb__create_buffer(w->ctx->context, CL_MEM_READ_WRITE,
                                           tiles * WARP_LIST_STRIDE * sizeof(cl_int), NULL, &err);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (warp batch)");
        w->slots = 1;
    }
    for (; w->slots < n; ++w->slots) {
        int k = w->slots;
        w->bpos[k] = turb__create_buffer(w->ctx->context, CL_MEM_READ_WRITE,
                                         ncells * WARP_CELL * WARP_CELL * sizeof(cl_uint), NULL, &err);
        if (err == CL_SUCCESS)
            w->btree[k] =
                turb__create_buffer(w->ctx->context, CL_MEM_READ_WRITE, nodes * 4 * sizeof(float), NULL, &err);
        if (err != CL_SUCCESS) {
            if (w->bpos[k]) clReleaseMemObject(w->bpos[k]), w->bpos[k] = NULL;
            return turb__cl_fail(err, "clCreateBuffer (warp batch)");
        }
    }
    return TURB_OK;
}

size_t turb__warp_batch_bytes(int height, int width, int n)
{
    size_t ncx = ((size_t)width + WARP_CELL - 1) / WARP_CELL, ncy = ((size_t)height + WARP_CELL - 1) / WARP_CELL;
    size_t nodes = 0;
    for (size_t nx = ncx, ny = ncy;; nx = (nx + 1) / 2, ny = (ny + 1) / 2) {
        nodes += nx * ny;
        if (nx == 1 && ny == 1) break;
    }
    /* tiles of 8 x 16 px at most (SEG, TILE) */
    size_t tiles = (((size_t)width + 7) / 8) * (((size_t)height + 15) / 16);
    size_t slot = ncx * ncy * WARP_CELL * WARP_CELL * sizeof(cl_uint) + nodes * 4 * sizeof(float);
    return n > 1 ? (size_t)(n - 1) * slot + nodes * 4 * sizeof(float) + tiles * WARP_LIST_STRIDE * sizeof(cl_int) : 0;
}

int turb__warp_batch_max(int height, int width)
{
    size_t field = (size_t)height * width * 2 * sizeof(float);
    int n = TURB_WARP_BATCH;
    while (n > 1 && (size_t)(n - 1) * field + turb__warp_batch_bytes(height, width, n) > TURB_WARP_BATCH_BYTES) --n;
    return n;
}

turb_status turb__warp_enqueue_batch(turb__warp *w, cl_mem image, int n, const cl_mem *fields, cl_mem out,
                                     int overwrite_first, const float *scale)
{
    turb_status st;
    if ((st = turb__check_ptr(w, "w")) != TURB_OK) return st;
    if ((st = turb__check_ptr(image, "image")) != TURB_OK) return st;
    if ((st = turb__check_ptr(fields, "fields")) != TURB_OK) return st;
    if ((st = turb__check_ptr(scale, "scale")) != TURB_OK) return st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    if (n < 1 || n > TURB_WARP_BATCH)
        return turb__fail(TURB_ERR_INVALID_ARG, "n = %d: must be in 1..%d", n, TURB_WARP_BATCH);
    for (int k = 0; k < n; ++k)
        if ((st = turb__check_ptr(fields[k], "fields[k]")) != TURB_OK) return st;
    if ((st = ensure_slots(w, n)) != TURB_OK) return st;
    cl_command_queue q = w->ctx->queue;
    cl_int zero = 0;
    cl_int err = clEnqueueFillBuffer(q, w->overflow, &zero, sizeof zero, 0, 2 * sizeof zero, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueFillBuffer (warp)");
    for (int k = 0; k < n; ++k)
        if ((st = build_tree(w, fields[k], w->bpos[k], w->btree[k])) != TURB_OK) return st;
    /* the union of the fields' cell boxes, then its upper levels (fmin and fmax select
     * one argument: every node is the union of the fields' nodes) */
    cl_int ncells = w->ncx * w->ncy;
    err = clEnqueueCopyBuffer(q, w->btree[0], w->utree, 0, 0, (size_t)ncells * 4 * sizeof(float), 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueCopyBuffer (warp batch)");
    size_t gc = (size_t)ncells;
    for (int k = 1; k < n; ++k)
        if ((st = TURB_LAUNCH(q, w->k_union, 1, &gc, TURB_ARG(ncells), TURB_ARG(w->utree), TURB_ARG(w->btree[k]))))
            return st;
    if ((st = reduce_tree(w, w->utree)) != TURB_OK) return st;
    cl_int W = w->width, H = w->height, ncx = w->ncx, ncy = w->ncy, nlevels = w->nlevels;
    size_t t = (size_t)w->tile, seg = (size_t)w->seg;
    size_t global[2] = {(W + seg - 1) / seg, (H + t - 1) / t}, local[2] = {1, 1};
    if ((st = TURB_LAUNCH(q, w->k_tile_cells, 2, global, TURB_ARG(W), TURB_ARG(H), TURB_ARG(ncx), TURB_ARG(ncy),
                          TURB_ARG(nlevels), TURB_ARG(w->utree), TURB_ARG(w->lists))))
        return st;
    for (int k = 0; k < n; ++k) {
        cl_int accum = !(k == 0 && overwrite_first);
        cl_float sc = accum ? scale[k] : 1.0f;
        if ((st = TURB_LAUNCH_LOCAL(q, w->k_scatter_listed, 2, global, local, TURB_ARG(W), TURB_ARG(H), TURB_ARG(ncx),
                                    TURB_ARG(ncy), TURB_ARG(nlevels), TURB_ARG(image), TURB_ARG(fields[k]),
                                    TURB_ARG(w->btree[k]), TURB_ARG(w->bpos[k]), TURB_ARG(out), TURB_ARG(w->overflow),
                                    TURB_ARG(w->lists), TURB_ARG(accum), TURB_ARG(sc))))
            return st;
    }
    return TURB_OK;
}

turb_status turb__warp_incomplete(turb__warp *w, int *tiles, int *wild_cells)
{
    turb_status st;
    if ((st = turb__check_ptr(w, "w")) != TURB_OK) return st;
    cl_int c[2] = {0, 0};
    cl_int err = clEnqueueReadBuffer(w->ctx->queue, w->overflow, CL_TRUE, 0, sizeof c, c, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "reading the warp overflow counts");
    if (tiles) *tiles = c[0];
    if (wild_cells) *wild_cells = c[1];
    return TURB_OK;
}

/* Index of the first non-finite float in a[0..n), or n. */
static size_t first_nonfinite(const float *a, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        uint32_t u;
        memcpy(&u, &a[i], sizeof u);
        if ((u & 0x7f800000u) == 0x7f800000u) return i;
    }
    return n;
}

turb_status turb_warp(turb_context *ctx, int height, int width, int channels, const float *image,
                      const float *field, turb_warp_method method, float *out)
{
    turb_status st;
    if ((st = turb__check_ptr(ctx, "ctx")) != TURB_OK) return st;
    if ((st = check_dims(height, width, channels)) != TURB_OK) return st;
    if ((st = check_method(method)) != TURB_OK) return st;
    if ((st = turb__check_ptr(image, "image")) != TURB_OK) return st;
    if ((st = turb__check_ptr(field, "field")) != TURB_OK) return st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;

    size_t npix = (size_t)height * (size_t)width, nimg = npix * (size_t)channels;
    if (nimg * sizeof(float) > ctx->max_alloc || 2 * npix * sizeof(float) > ctx->max_alloc)
        return turb__fail(TURB_ERR_TOO_LARGE,
                          "height x width x channels = %d x %d x %d: needs %zu bytes per buffer, the device's "
                          "max allocation is %llu",
                          height, width, channels, nimg * sizeof(float), (unsigned long long)ctx->max_alloc);
    size_t i = 0;
    while (i < nimg && fabsf(image[i]) <= TURB_IMAGE_MAX) ++i; /* NaN fails the test too */
    if (i < nimg)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "image[y=%zu, x=%zu, c=%zu] = %g: must be finite, |value| <= %g (TURB_IMAGE_MAX)",
                          i / channels / width, i / channels % width, i % channels, (double)image[i],
                          (double)TURB_IMAGE_MAX);
    i = first_nonfinite(field, 2 * npix);
    if (i < 2 * npix)
        return turb__fail(TURB_ERR_INVALID_ARG, "field[y=%zu, x=%zu, %zu] = %g: must be finite", i / 2 / width,
                          i / 2 % width, i % 2, (double)field[i]);

    turb__warp *w = NULL;
    if ((st = turb__warp_create(ctx, height, width, channels, &w)) != TURB_OK) return st;
    cl_int err;
    cl_mem bimg = NULL, bfield = NULL, bout = NULL;
    bimg = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, nimg * sizeof(float),
                          (void *)image, &err);
    if (err == CL_SUCCESS)
        bfield = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, 2 * npix * sizeof(float),
                                (void *)field, &err);
    /* Zero copy (turb__zero_copy_ok): the kernels write `out` itself, unless it
     * overlaps an input; then (out may alias image) the frame is read back after
     * the kernels, as on GPUs. */
    const char *o0 = (const char *)out, *o1 = o0 + nimg * sizeof(float);
    const char *i0 = (const char *)image, *i1 = i0 + nimg * sizeof(float);
    const char *f0 = (const char *)field, *f1 = f0 + 2 * npix * sizeof(float);
    int direct = turb__zero_copy_ok(ctx, out) && (o1 <= i0 || i1 <= o0) && (o1 <= f0 || f1 <= o0);
    if (err == CL_SUCCESS)
        bout = turb__create_buffer(ctx->context, direct ? CL_MEM_WRITE_ONLY | CL_MEM_USE_HOST_PTR : CL_MEM_WRITE_ONLY,
                                   nimg * sizeof(float), direct ? out : NULL, &err);
    if (err != CL_SUCCESS) {
        st = turb__cl_fail(err, "clCreateBuffer (turb_warp)");
    } else if ((st = turb__warp_enqueue(w, bimg, bfield, method, bout)) == TURB_OK) {
        if (direct) {
            void *m = clEnqueueMapBuffer(ctx->queue, bout, CL_TRUE, CL_MAP_READ, 0, nimg * sizeof(float), 0, NULL, NULL,
                                         &err);
            if (err == CL_SUCCESS) err = clEnqueueUnmapMemObject(ctx->queue, bout, m, 0, NULL, NULL);
            if (err == CL_SUCCESS) err = clFinish(ctx->queue);
        } else {
            /* out may alias image: the read happens after the kernels have run. */
            err = clEnqueueReadBuffer(ctx->queue, bout, CL_TRUE, 0, nimg * sizeof(float), out, 0, NULL, NULL);
        }
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "reading the warped image");
    }
    if (st != TURB_OK) clFinish(ctx->queue);
    if (bimg) clReleaseMemObject(bimg);
    if (bfield) clReleaseMemObject(bfield);
    if (bout) clReleaseMemObject(bout);
    turb__warp_destroy(w);
    return st;
}
