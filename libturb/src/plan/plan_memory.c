/* The planner's memory estimate for a whole plan, and the check against what the
 * device, the machine and opts.max_memory allow (turb.h, turb_opts.max_memory).
 *
 * The sizes counted (bytes, H x W image, C = TURB_MEMORY_CHANNELS channels):
 *   method  the synthesis method's own count (its ops footprint, then what it chose while
 *           creating: the alias phase groups of frozen flow): device grids and
 *           filters, and the host spectra (double) kept for the exact error;
 *   field   the plan's H x W float2 output;
 *   cov     the realised covariance, H (2W - 1) x 3 floats, when measured;
 *   frames  per-frame render state: the device image, two device frames and the
 *           host copy of the image (render_state.c), and the stream's two host
 *           frames (render.c): 6 H W C floats;
 *   blur    what the blur holds (turb__blur_bytes, blur.c): the mean blur's complex grid and
 *           OTF, 12 bytes per grid cell, the breathing field's grids, the random blur's
 *           buffers (blur_random_memory.c), with its first frame's scratch and padded input
 *           for C channels; counted at the floor of 12 bytes a pixel before the blur is
 *           sized and exactly after;
 *   expo    with opts.exposure > 0, the device sub-frame scratch of exposure.c,
 *           H W C floats (allocated at the first frame with more than one sub-frame), and
 *           the scatter's batch of sub-frames: up to turb__warp_batch_max - 1 more fields,
 *           splat positions and quadtrees (the bound, at most 96 MiB: K is planned later);
 *   build   with the exact method, its programs compile on a thread beside the host's
 *           tables and spectra (core/prefetch.c), so the OpenCL compiler's working memory
 *           is resident at the same time as the plan's: TURB_MEMORY_BUILD. Counted for
 *           every exact plan, also where the context has built the programs already and
 *           nothing compiles (an overestimate of 9 MB there, never an underestimate).
 * On a CPU device (host-unified memory) the device's buffers are host memory, so
 * the host total includes them. The estimate is compared with peak resident
 * memory in tests/python/test_memory.py. */
#define _POSIX_C_SOURCE 200809L
#include "plan/plan_memory.h"

#include "imaging/warp_internal.h"

#include <stdio.h>
#include <sys/resource.h>
#include <unistd.h>

int turb__device_is_host(const turb_context *ctx)
{
    cl_device_type t = 0;
    cl_bool unified = CL_FALSE;
    if (clGetDeviceInfo(ctx->device, CL_DEVICE_TYPE, sizeof t, &t, NULL) != CL_SUCCESS ||
        clGetDeviceInfo(ctx->device, CL_DEVICE_HOST_UNIFIED_MEMORY, sizeof unified, &unified, NULL) != CL_SUCCESS)
        return 0;
    return (t & CL_DEVICE_TYPE_CPU) && unified;
}

void turb__plan_memory_estimate(const turb_context *ctx, const turb_opts *o, int H, int W, size_t method_device,
                                size_t method_host, size_t blur_device, size_t blur_host, turb__memory *m)
{
    size_t px = (size_t)H * W;
    size_t field = px * 2 * sizeof(float);
    size_t cov = o->measure_error ? (size_t)H * (2 * (size_t)W - 1) * 3 * sizeof(float) : 0;
    size_t frames_dev = 3 * px * TURB_MEMORY_CHANNELS * sizeof(float);
    size_t frames_host = 3 * px * TURB_MEMORY_CHANNELS * sizeof(float);
    int blurs = o->blur != TURB_BLUR_NONE;
    int batch = turb__warp_batch_max(H, W);
    size_t expo = o->exposure > 0 ? px * TURB_MEMORY_CHANNELS * sizeof(float) + (size_t)(batch - 1) * field +
                                        turb__warp_batch_bytes(H, W, batch)
                                  : 0;
    m->device = method_device + field + frames_dev + (blurs ? blur_device : 0) + expo;
    m->host = method_host + cov + frames_host + (blurs ? blur_host : 0) +
              (o->method == TURB_METHOD_EXACT ? TURB_MEMORY_BUILD : 0);
    if (turb__device_is_host(ctx)) m->host += m->device;
}

/* What this process may use: the physical memory, lowered by RLIMIT_AS and
 * RLIMIT_DATA when they are set (ulimit -v). */
static size_t machine_limit(void)
{
    long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
    size_t lim = pages > 0 && page > 0 ? (size_t)pages * (size_t)page : SIZE_MAX;
    struct rlimit r;
    if (getrlimit(RLIMIT_AS, &r) == 0 && r.rlim_cur != RLIM_INFINITY && r.rlim_cur < lim) lim = r.rlim_cur;
    if (getrlimit(RLIMIT_DATA, &r) == 0 && r.rlim_cur != RLIM_INFINITY && r.rlim_cur < lim) lim = r.rlim_cur;
    return lim;
}

turb_status turb__plan_memory_check(const turb_context *ctx, const turb_opts *o, int H, int W, const turb__memory *m)
{
    size_t host_lim = machine_limit();
    const char *host_what = "the machine's memory (physical, or ulimit -v)";
    if (o->max_memory && o->max_memory < host_lim) host_lim = o->max_memory, host_what = "opts.max_memory";
    if (m->host > host_lim)
        return turb__fail(TURB_ERR_TOO_LARGE,
                          "height x width = %d x %d: the plan needs an estimated %.1f MB of host memory (device "
                          "%.1f MB); %s allows %.1f MB",
                          H, W, m->host / 1048576.0, m->device / 1048576.0, host_what, host_lim / 1048576.0);
    size_t dev_lim = (size_t)ctx->global_mem;
    const char *dev_what = "the device's global memory";
    if (o->max_memory && o->max_memory < dev_lim) dev_lim = o->max_memory, dev_what = "opts.max_memory";
    if (m->device > dev_lim)
        return turb__fail(TURB_ERR_TOO_LARGE,
                          "height x width = %d x %d: the plan needs an estimated %.1f MB of device memory; %s "
                          "allows %.1f MB",
                          H, W, m->device / 1048576.0, dev_what, dev_lim / 1048576.0);
    return TURB_OK;
}
