/* The OpenCL context and its program cache (context.c), OpenCL failures
 * (errors.c). */
#ifndef TURB_CORE_CONTEXT_H
#define TURB_CORE_CONTEXT_H

#include "core/errors.h"

/* ---- OpenCL context (context.c) ---- */
#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>

#include "core/hooks.h"

struct turb_context {
    cl_platform_id platform;
    cl_device_id device;
    cl_context context;
    cl_command_queue queue;
    char name[512];
    cl_ulong max_alloc;     /* CL_DEVICE_MAX_MEM_ALLOC_SIZE */
    cl_ulong global_mem;    /* CL_DEVICE_GLOBAL_MEM_SIZE */
    struct turb__program_cache *cache;  /* guarded by its own mutex */
    /* Caches of higher layers kept with the context (turb__context_attachment). */
    struct turb__attachments *attached;
    /* The FFT backend serving this context's device (fft.c), chosen on first use. */
    const struct turb__fft_backend *_Atomic fft_backend;
    /* The options, resolved against the environment (env.c) at creation:
     * device and fft NULL, kernel_dir owned (or NULL), every count >= 1. */
    turb_context_opts opts;
    int fftw_map; /* FFTW through map/unmap instead of native kernels (TURB_FFTW_MODE=map; tests) */
};

/* A context for opts (NULL: defaults) with every option resolved, but the FFT
 * backend (opts->fft), which fft.c's turb_context_create_opts sets after. */
turb_status turb__context_create(const turb_context_opts *opts, turb_context **out);

/* The slots of turb__context_attachment, in the order turb_context_destroy frees them. */
enum { TURB__ATTACH_SCENE, TURB__ATTACH_FOLD, TURB__ATTACH_COUNT };
/* The context's attachment in `slot`: a cache that a higher layer keeps with the context
 * (the scene tables of plan/scene_cache.c, the alias folds of synthesis/alias_fold.c).
 * make() builds it on first use, under a lock of the context's own, so concurrent plan
 * creations share one; destroy() frees it with the context. NULL where make() fails. */
void *turb__context_attachment(turb_context *ctx, int slot, void *(*make)(void), void (*destroy)(void *));

/* Record an OpenCL failure ("what: CL error name (code)"), return TURB_ERR_OPENCL
 * (TURB_ERR_TOO_LARGE for allocation failures). errors.c. */
turb_status turb__cl_fail(cl_int err, const char *what);
/* The CL_* name of an OpenCL error code. */
const char *turb__cl_error_name(cl_int err);
/* Build (or fetch from the cache) the program made from the embedded source
 * kernels/<source_name> with the given extra options (may be NULL). The build
 * options always include -cl-denorms-are-zero, and on CPU devices
 * -DTURB_PHILOX_EVEN_ODD=1 unless options set it. The cache owns the program. */
turb_status turb__program_get(turb_context *ctx, const char *source_name, const char *options,
                              cl_program *out);
/* A new kernel object from a cached program; the caller releases it. */
turb_status turb__kernel_create(turb_context *ctx, const char *source_name, const char *kernel_name,
                                const char *options, cl_kernel *out);

#endif
