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
    /* Scene cache of the plan layer (plan/scene_cache.c), made on first use; core only frees it. */
    struct turb__scene_cache *scene_cache;
    void (*scene_cache_free)(struct turb__scene_cache *);
    /* Alias far-sum tables of the synthesis layer (synthesis/alias_fold.c), made on first use. */
    struct turb__fold_cache *fold_cache;
    void (*fold_cache_free)(struct turb__fold_cache *);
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
