/* Test hooks: explicit wrappers around the OpenCL calls that the error-path and
 * reproducibility tests steer through environment variables. Every call site
 * that allocates a device buffer or launches a kernel names the wrapper, so the
 * hook is visible where it acts. Read once per process (hooks.c). */
#ifndef TURB_HOOKS_H
#define TURB_HOOKS_H

#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>

/* TURB_FAIL_INJECT="<site>:<n>": the n-th call (counted from process start) at
 * <site> fails as the real call would. Sites: "buffer" (turb__create_buffer:
 * CL_MEM_OBJECT_ALLOCATION_FAILURE), "fft" (an FFT plan bake: CLFFT_NOTIMPLEMENTED
 * or the host backend's planning failure). Returns 1 when this call must fail. */
int turb__inject(const char *site);

/* clCreateBuffer with the "buffer" failure site. */
cl_mem turb__create_buffer(cl_context context, cl_mem_flags flags, size_t size, void *host, cl_int *err);

/* clEnqueueNDRangeKernel with TURB_WORK_GROUP="<x>[x<y>]": launches that leave
 * the work-group size to the driver get that size instead (global sizes rounded
 * up; every kernel bounds-checks its ids). Frames must not depend on it. */
cl_int turb__enqueue_kernel(cl_command_queue q, cl_kernel k, cl_uint dim, const size_t *offset, const size_t *global,
                            const size_t *local, cl_uint n_wait, const cl_event *wait, cl_event *event);

/* 1 when TURB_WORK_GROUP is set (the launch helper then leaves the size to the hook). */
int turb__work_group_forced(void);

#endif
