/* The one place libturb reads its environment (env.h). Read once per process,
 * on first use, so no frame path calls getenv and an environment changed
 * later changes nothing under a running plan. Each variable is the default of
 * an option; the option, when set, wins:
 *
 * | variable          | default of                              | values                       |
 * |-------------------|-----------------------------------------|------------------------------|
 * | TURB_DEVICE       | turb_context_opts.device                | "P:D" or a name substring    |
 * | TURB_FFT          | turb_context_opts.fft                   | auto, clfft, fftw            |
 * | TURB_FFTW_THREADS | turb_context_opts.fftw_threads          | 1..64                        |
 * | TURB_ZERO_COPY    | turb_context_opts.zero_copy             | 0 turns it off               |
 * | TURB_BLUR_THREADS | turb_context_opts.blur_threads          | 1..64                        |
 * | TURB_KERNEL_DIR   | turb_context_opts.kernel_dir            | a folder of kernel .cl files |
 * | TURB_EXR_THREADS  | turb_write_exr*'s threads when <= 0     | 1..256                       |
 * | TURB_PROFILE      | turb_opts.profile (it overrides it)     | 0 or 1                       |
 * | TURB_VERBOSE      | clFFT's compiler warnings shown         | 1                            |
 * | TURB_FFTW_MODE    | FFTW through map/unmap (tests)          | map                          |
 * | TURB_FAIL_INJECT  | test hook: failure injection (hooks.h)  | buffer:N, fft:N              |
 * | TURB_WORK_GROUP   | test hook: work-group sizes (hooks.h)   | WxH                          |
 *
 * PoCL's own POCL_EXTRA_BUILD_FLAGS is only looked at (fft_clfft.c). */
#include "core/env.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

static turb__env env;
static pthread_once_t env_once = PTHREAD_ONCE_INIT;

static const char *text(const char *name)
{
    const char *v = getenv(name);
    return v && *v ? v : NULL;
}

/* An integer in lo..hi, else 0 (unset, not a number, or out of range). */
static int count(const char *name, long lo, long hi)
{
    const char *v = text(name);
    if (!v) return 0;
    char *end = NULL;
    long n = strtol(v, &end, 10);
    return end && *end == '\0' && n >= lo && n <= hi ? (int)n : 0;
}

static int flag(const char *name, int unset)
{
    const char *v = text(name);
    return v ? strcmp(v, "0") != 0 : unset;
}

static void read_env(void)
{
    env.device = text("TURB_DEVICE");
    env.fft = text("TURB_FFT");
    env.fftw_threads = count("TURB_FFTW_THREADS", 1, 64);
    const char *mode = text("TURB_FFTW_MODE");
    env.fftw_map = mode && !strcmp(mode, "map");
    env.zero_copy = flag("TURB_ZERO_COPY", 1);
    env.blur_threads = count("TURB_BLUR_THREADS", 1, 64);
    env.exr_threads = count("TURB_EXR_THREADS", 1, 256);
    env.profile = flag("TURB_PROFILE", -1);
    env.verbose = flag("TURB_VERBOSE", 0);
    env.pocl_build_flags = getenv("POCL_EXTRA_BUILD_FLAGS") != NULL;
    env.kernel_dir = text("TURB_KERNEL_DIR");
    env.fail_inject = text("TURB_FAIL_INJECT");
    env.work_group = text("TURB_WORK_GROUP");
}

const turb__env *turb__env_get(void)
{
    pthread_once(&env_once, read_env);
    return &env;
}
