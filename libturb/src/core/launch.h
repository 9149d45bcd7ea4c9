/* One checked way to set a kernel's arguments and launch it (CLBlast-style):
 *
 *   st = TURB_LAUNCH(ctx->queue, kernel, 2, global, TURB_ARG(w), TURB_ARG(buf), ...);
 *
 * sets argument i to the i-th TURB_ARG and enqueues the kernel with the driver's
 * work-group size (through the TURB_WORK_GROUP hook). A failure returns
 * TURB_ERR_OPENCL (TURB_ERR_TOO_LARGE for resource failures) with a message
 * naming the kernel and, for an argument, its index. */
#ifndef TURB_LAUNCH_H
#define TURB_LAUNCH_H

#include "core/context.h"

typedef struct {
    size_t size;
    const void *value;
} turb__arg;

#define TURB_ARG(x) ((turb__arg){sizeof(x), &(x)})

turb_status turb__set_args(cl_kernel k, int n, const turb__arg *args);
/* local: the work-group size, or NULL for the driver's choice. */
turb_status turb__launch(cl_command_queue q, cl_kernel k, cl_uint dim, const size_t *global, const size_t *local, int n,
                         const turb__arg *args);

#define TURB_N_ARGS(...) ((int)(sizeof((turb__arg[]){__VA_ARGS__}) / sizeof(turb__arg)))
#define TURB_LAUNCH(q, k, dim, global, ...) \
    turb__launch((q), (k), (dim), (global), NULL, TURB_N_ARGS(__VA_ARGS__), (turb__arg[]){__VA_ARGS__})
#define TURB_LAUNCH_LOCAL(q, k, dim, global, local, ...) \
    turb__launch((q), (k), (dim), (global), (local), TURB_N_ARGS(__VA_ARGS__), (turb__arg[]){__VA_ARGS__})
#define TURB_SET_ARGS(k, ...) turb__set_args((k), TURB_N_ARGS(__VA_ARGS__), (turb__arg[]){__VA_ARGS__})

#endif
