/* Status codes, the thread-local last-error message and argument checks. */
#include "internal.h"

#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static _Thread_local char last_error[2048];

const char *turb_strerror(turb_status status)
{
    switch (status) {
    case TURB_OK: return "success";
    case TURB_ERR_INVALID_ARG: return "invalid argument";
    case TURB_ERR_NO_MEMORY: return "out of host memory";
    case TURB_ERR_NO_DEVICE: return "no matching OpenCL device";
    case TURB_ERR_OPENCL: return "OpenCL error";
    case TURB_ERR_BUILD: return "OpenCL program build failed";
    case TURB_ERR_FFT: return "clFFT error";
    case TURB_ERR_NUMERIC: return "numerical method did not converge";
    case TURB_ERR_IO: return "file input/output error";
    case TURB_ERR_TOO_LARGE: return "request exceeds device or host limits";
    case TURB_ERR_UNSUPPORTED: return "unsupported request";
    case TURB_ERR_INTERNAL: return "internal error";
    }
    return "unknown status code";
}

const char *turb_last_error(void) { return last_error; }

void turb__clear_error(void) { last_error[0] = '\0'; }

turb_status turb__fail(turb_status status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(last_error, sizeof last_error, fmt, ap);
    va_end(ap);
    return status;
}

turb_status turb__check_ptr(const void *p, const char *name)
{
    if (!p) return turb__fail(TURB_ERR_INVALID_ARG, "%s: must not be NULL", name);
    return TURB_OK;
}

turb_status turb__check_finite(double x, const char *name)
{
    if (!isfinite(x)) return turb__fail(TURB_ERR_INVALID_ARG, "%s = %g: must be finite", name, x);
    return TURB_OK;
}

turb_status turb__check_positive(double x, const char *name)
{
    if (!isfinite(x) || !(x > 0))
        return turb__fail(TURB_ERR_INVALID_ARG, "%s = %g: must be finite and > 0", name, x);
    return TURB_OK;
}

turb_status turb__check_nonnegative(double x, const char *name)
{
    if (!isfinite(x) || !(x >= 0))
        return turb__fail(TURB_ERR_INVALID_ARG, "%s = %g: must be finite and >= 0", name, x);
    return TURB_OK;
}

const char *turb_version_string(void) { return TURB_VERSION_STRING; }
int turb_version_number(void) { return TURB_VERSION_NUMBER; }

/* ---------------------------------------------------- failure injection */

#undef clCreateBuffer
#undef clEnqueueNDRangeKernel
static _Atomic long inject_calls[2];

/* Both test hooks are read once per process: the checks sit on per-frame paths. */
static pthread_once_t hooks_once = PTHREAD_ONCE_INIT;
static const char *fail_inject_spec, *work_group_spec;
static void read_hooks(void)
{
    const char *a = getenv("TURB_FAIL_INJECT"), *b = getenv("TURB_WORK_GROUP");
    fail_inject_spec = a && *a ? a : NULL;
    work_group_spec = b && *b ? b : NULL;
}

int turb__inject(const char *site)
{
    pthread_once(&hooks_once, read_hooks);
    const char *spec = fail_inject_spec;
    if (!spec) return 0;
    static const char *const SITES[2] = {"buffer", "fft"};
    for (int i = 0; i < 2; ++i) {
        size_t n = strlen(SITES[i]);
        if (strcmp(site, SITES[i]) != 0) continue;
        long count = ++inject_calls[i];
        return strncmp(spec, SITES[i], n) == 0 && spec[n] == ':' && atol(spec + n + 1) == count;
    }
    return 0;
}

cl_mem turb__create_buffer(cl_context context, cl_mem_flags flags, size_t size, void *host, cl_int *err)
{
    if (turb__inject("buffer")) {
        if (err) *err = CL_MEM_OBJECT_ALLOCATION_FAILURE;
        return NULL;
    }
    return clCreateBuffer(context, flags, size, host, err);
}

cl_int turb__enqueue_kernel(cl_command_queue q, cl_kernel k, cl_uint dim, const size_t *offset, const size_t *global,
                            const size_t *local, cl_uint n_wait, const cl_event *wait, cl_event *event)
{
    pthread_once(&hooks_once, read_hooks);
    const char *spec = local ? NULL : work_group_spec;
    size_t want[3] = {1, 1, 1}, g[3], product = 1;
    if (spec && dim <= 3) {
        char *end;
        want[0] = strtoul(spec, &end, 10);
        if (*end == 'x') want[1] = strtoul(end + 1, NULL, 10);
        cl_device_id dev;
        size_t max_wg = 0;
        clGetCommandQueueInfo(q, CL_QUEUE_DEVICE, sizeof dev, &dev, NULL);
        clGetKernelWorkGroupInfo(k, dev, CL_KERNEL_WORK_GROUP_SIZE, sizeof max_wg, &max_wg, NULL);
        for (cl_uint d = 0; d < dim; ++d) {
            if (want[d] < 1) want[d] = 1;
            product *= want[d];
            g[d] = (global[d] + want[d] - 1) / want[d] * want[d];
        }
        if (want[0] >= 1 && product <= max_wg)
            return clEnqueueNDRangeKernel(q, k, dim, offset, g, want, n_wait, wait, event);
    }
    return clEnqueueNDRangeKernel(q, k, dim, offset, global, local, n_wait, wait, event);
}
