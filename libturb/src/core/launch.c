/* Checked kernel arguments and launches (launch.h). */
#include "core/launch.h"

#include <stdio.h>

static void kernel_name(cl_kernel k, char *buf, size_t size)
{
    buf[0] = '\0';
    if (clGetKernelInfo(k, CL_KERNEL_FUNCTION_NAME, size, buf, NULL) != CL_SUCCESS) snprintf(buf, size, "(unknown)");
    buf[size - 1] = '\0';
}

turb_status turb__set_args(cl_kernel k, int n, const turb__arg *args)
{
    for (int i = 0; i < n; ++i) {
        cl_int err = clSetKernelArg(k, (cl_uint)i, args[i].size, args[i].value);
        if (err != CL_SUCCESS) {
            char name[128], what[200];
            kernel_name(k, name, sizeof name);
            snprintf(what, sizeof what, "kernel %s: clSetKernelArg(argument %d, %zu bytes)", name, i, args[i].size);
            return turb__cl_fail(err, what);
        }
    }
    return TURB_OK;
}

/* On CPU devices PoCL compiles a kernel anew for every work-group size it is
 * launched with, and it picks the size from the global range when left to it,
 * so every new image size paid seconds of compilation at its first frame. A
 * fixed size (16 x 4, or 16 in 1D; every kernel bounds-checks its ids, global
 * ranges are rounded up) compiles once per kernel and measured as fast (1024^2
 * RGB frame 45-47 ms against 54 ms with PoCL's choice). Frames do not depend on
 * the size (tests/python/test_reproducibility.py). GPUs keep the driver's
 * choice; TURB_WORK_GROUP (tests) overrides both. */
static const size_t *cpu_local(cl_command_queue q, cl_kernel k, cl_uint dim, const size_t *global, size_t g[3],
                               size_t l[3])
{
    cl_device_id dev;
    cl_device_type type = 0;
    size_t max_wg = 0;
    if (dim < 1 || dim > 2 || clGetCommandQueueInfo(q, CL_QUEUE_DEVICE, sizeof dev, &dev, NULL) != CL_SUCCESS ||
        clGetDeviceInfo(dev, CL_DEVICE_TYPE, sizeof type, &type, NULL) != CL_SUCCESS || !(type & CL_DEVICE_TYPE_CPU) ||
        clGetKernelWorkGroupInfo(k, dev, CL_KERNEL_WORK_GROUP_SIZE, sizeof max_wg, &max_wg, NULL) != CL_SUCCESS)
        return NULL;
    l[0] = 16, l[1] = dim == 2 ? 4 : 1;
    if (l[0] * l[1] > max_wg) return NULL;
    for (cl_uint d = 0; d < dim; ++d) g[d] = (global[d] + l[d] - 1) / l[d] * l[d];
    return l;
}

turb_status turb__launch(cl_command_queue q, cl_kernel k, cl_uint dim, const size_t *global, const size_t *local, int n,
                         const turb__arg *args)
{
    turb_status st = turb__set_args(k, n, args);
    if (st != TURB_OK) return st;
    for (cl_uint d = 0; d < dim; ++d)
        if (global[d] == 0) return TURB_OK; /* nothing to do (an empty range is an error in OpenCL) */
    size_t g[3], l[3];
    if (!local && !turb__work_group_forced() && (local = cpu_local(q, k, dim, global, g, l))) global = g;
    cl_int err = turb__enqueue_kernel(q, k, dim, NULL, global, local, 0, NULL, NULL);
    if (err != CL_SUCCESS) {
        char name[128], what[200];
        kernel_name(k, name, sizeof name);
        snprintf(what, sizeof what, "kernel %s: clEnqueueNDRangeKernel", name);
        return turb__cl_fail(err, what);
    }
    return TURB_OK;
}
