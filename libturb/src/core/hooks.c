/* Test hooks (hooks.h): failure injection and forced work-group sizes. */
#include "core/hooks.h"
#include "core/env.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

static _Atomic long inject_calls[2];

/* Both test hooks are read once per process: the checks sit on per-frame paths. */
static pthread_once_t hooks_once = PTHREAD_ONCE_INIT;
static const char *fail_inject_spec, *work_group_spec;
static void read_hooks(void)
{
    fail_inject_spec = turb__env_get()->fail_inject;
    work_group_spec = turb__env_get()->work_group;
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

int turb__work_group_forced(void)
{
    pthread_once(&hooks_once, read_hooks);
    return work_group_spec != NULL;
}
