/* The environment variables libturb reads: every one of them, read once per
 * process in env.c, and nowhere else. Each is the default of an option (the
 * table in env.c names it); an option set explicitly wins. */
#ifndef TURB_CORE_ENV_H
#define TURB_CORE_ENV_H

typedef struct turb__env {
    const char *device;      /* TURB_DEVICE: turb_context_opts.device */
    const char *fft;         /* TURB_FFT: turb_context_opts.fft (auto, clfft, fftw) */
    int fftw_threads;        /* TURB_FFTW_THREADS: turb_context_opts.fftw_threads (0: unset) */
    int fftw_map;            /* TURB_FFTW_MODE=map: FFTW on mapped buffers, not native kernels (tests) */
    int zero_copy;           /* TURB_ZERO_COPY: turb_context_opts.zero_copy (1 unless "0") */
    int blur_threads;        /* TURB_BLUR_THREADS: turb_context_opts.blur_threads (0: unset) */
    int exr_threads;         /* TURB_EXR_THREADS: the threads of turb_write_exr* given <= 0 (0: unset) */
    int profile;             /* TURB_PROFILE: overrides turb_opts.profile (-1: unset, else 0 or 1) */
    int verbose;             /* TURB_VERBOSE: 1 lets clFFT's compiler warnings through (fft_clfft.c) */
    int pocl_build_flags;    /* POCL_EXTRA_BUILD_FLAGS (PoCL's own) is set: fft_clfft.c leaves it alone */
    const char *kernel_dir;  /* TURB_KERNEL_DIR: turb_context_opts.kernel_dir */
    const char *fail_inject; /* TURB_FAIL_INJECT: test hook (hooks.h) */
    const char *work_group;  /* TURB_WORK_GROUP: test hook (hooks.h) */
} turb__env;

/* The values, read on the first call (thread-safe); never NULL. */
const turb__env *turb__env_get(void);

#endif
