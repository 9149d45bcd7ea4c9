/* The FFT layer (fft.h): backend choice, fallback and dispatch.
 *
 * Choice, fixed per context at its first use (turb.h, turb_context_set_fft):
 * an explicit turb_context_set_fft, else $TURB_FFT (auto|clfft|fftw), else
 * auto: FFTW on a CPU device when built with it (PoCL's CPU device shares host
 * memory, bench/NOTES.md "FFT backends"), clFFT everywhere else (GPUs always
 * clFFT, as DESIGN.md's card says). A host backend that fails at planning time
 * hands the context to clFFT with a one-line notice on stderr. */
#define _POSIX_C_SOURCE 200809L
#include "fft/fft.h"
#include "core/env.h"

#include <ctype.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct turb__fft {
    const turb__fft_backend *be;
    turb_context *ctx;
    void *state;
};

#ifdef TURB_WITH_FFTW
extern const turb__fft_backend turb__fft_backend_fftw;
extern const turb__fft_dct_ops turb__fftw_dct_ops; /* fft_fftw_dct.c */
#endif

static int same_nocase(const char *a, const char *b)
{
    for (; *a && *b; ++a, ++b)
        if (tolower((unsigned char)*a) != tolower((unsigned char)*b)) return 0;
    return *a == *b;
}

#ifdef TURB_WITH_FFTW
static int is_cpu(const turb_context *ctx)
{
    cl_device_type t = 0;
    clGetDeviceInfo(ctx->device, CL_DEVICE_TYPE, sizeof t, &t, NULL);
    return (t & CL_DEVICE_TYPE_CPU) != 0;
}
#endif

/* The host backend for ctx's device, or NULL with *why set. */
static const turb__fft_backend *host_backend(const turb_context *ctx, const char **why)
{
#ifndef TURB_WITH_FFTW
    (void)ctx;
    *why = "this libturb was built without FFTW (configure with -DTURB_WITH_FFTW=ON)";
    return NULL;
#else
    if (!is_cpu(ctx)) {
        *why = "the host FFT needs a CPU device (host memory), and this context's device is not one";
        return NULL;
    }
    return &turb__fft_backend_fftw;
#endif
}

static const turb__fft_backend *auto_choice(const turb_context *ctx)
{
    const char *why;
    const turb__fft_backend *h = host_backend(ctx, &why);
    return h ? h : &turb__fft_backend_clfft;
}

/* $TURB_FFT read once; its notices printed once per process. */
static const turb__fft_backend *env_choice(const turb_context *ctx)
{
    static _Atomic int warned;
    const char *e = turb__env_get()->fft;
    if (!e || !*e || same_nocase(e, "auto")) return auto_choice(ctx);
    if (same_nocase(e, "clfft")) return &turb__fft_backend_clfft;
    if (same_nocase(e, "fftw")) {
        const char *why;
        const turb__fft_backend *h = host_backend(ctx, &why);
        if (h) return h;
        if (!warned++) fprintf(stderr, "libturb: TURB_FFT=fftw: %s; using clFFT\n", why);
        return &turb__fft_backend_clfft;
    }
    if (!warned++) fprintf(stderr, "libturb: TURB_FFT=%s: unknown (valid: auto, clfft, fftw); using auto\n", e);
    return auto_choice(ctx);
}

const turb__fft_backend *turb__fft_backend_of(turb_context *ctx)
{
    const turb__fft_backend *be = ctx->fft_backend;
    if (!be) {
        const turb__fft_backend *want = env_choice(ctx), *none = NULL;
        /* first use from two threads: both compute the same choice; one stores it */
        atomic_compare_exchange_strong(&ctx->fft_backend, &none, want);
        be = ctx->fft_backend;
    }
    return be;
}

/* A host backend failed on ctx: clFFT serves it from now on (one notice). */
static const turb__fft_backend *fall_back(turb_context *ctx, const turb__fft_backend *failed)
{
    const turb__fft_backend *expect = failed;
    if (atomic_compare_exchange_strong(&ctx->fft_backend, &expect, &turb__fft_backend_clfft))
        fprintf(stderr, "libturb: the %s FFT backend failed (%s); this context uses clFFT from now on\n",
                failed->name, turb_last_error());
    return &turb__fft_backend_clfft;
}

turb_status turb__fft_create(turb_context *ctx, int ny, int nx, turb__fft **out)
{
    *out = NULL;
    turb__fft *f = calloc(1, sizeof *f);
    if (!f) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (FFT plan)");
    f->be = turb__fft_backend_of(ctx);
    f->ctx = ctx;
    turb_status st = f->be->create(ctx, ny, nx, &f->state);
    if (st != TURB_OK && f->be != &turb__fft_backend_clfft) {
        f->be = fall_back(ctx, f->be);
        st = f->be->create(ctx, ny, nx, &f->state);
    }
    if (st != TURB_OK) {
        free(f);
        return st;
    }
    *out = f;
    return TURB_OK;
}

struct turb__fft_many {
    const turb__fft_backend *be;
    turb_context *ctx;
    void *state;
};

turb_status turb__fft_many_create(turb_context *ctx, int ny, int nx, int batch, turb__fft_many **out)
{
    *out = NULL;
    turb__fft_many *f = calloc(1, sizeof *f);
    if (!f) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (batched FFT plan)");
    f->be = turb__fft_backend_of(ctx);
    f->ctx = ctx;
    turb_status st = f->be->create_many(ctx, ny, nx, batch, &f->state);
    if (st != TURB_OK && f->be != &turb__fft_backend_clfft) {
        f->be = fall_back(ctx, f->be);
        st = f->be->create_many(ctx, ny, nx, batch, &f->state);
    }
    if (st != TURB_OK) {
        free(f);
        return st;
    }
    *out = f;
    return TURB_OK;
}

turb_status turb__fft_many_enqueue(turb__fft_many *f, cl_mem buf, turb__fft_direction dir)
{
    return f->be->enqueue_many(f->state, f->ctx, buf, dir);
}

void turb__fft_many_destroy(turb__fft_many *f)
{
    if (!f) return;
    f->be->destroy_many(f->state);
    free(f);
}

struct turb__fft_dct {
    const turb__fft_dct_ops *ops;
    turb_context *ctx;
    void *state;
};

turb_status turb__fft_dct_create(turb_context *ctx, int ny, int nx, turb__fft_dct **out)
{
    *out = NULL;
    const turb__fft_backend *be = turb__fft_backend_of(ctx);
    const turb__fft_dct_ops *ops = NULL;
#ifdef TURB_WITH_FFTW
    if (be == &turb__fft_backend_fftw) ops = &turb__fftw_dct_ops;
#endif
    if (!ops) return TURB_ERR_UNSUPPORTED;
    turb__fft_dct *d = calloc(1, sizeof *d);
    if (!d) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (DCT plan)");
    d->ops = ops, d->ctx = ctx;
    turb_status st = d->ops->create(ctx, ny, nx, &d->state);
    if (st != TURB_OK) {
        /* as for the complex transform: the host backend failed at planning, clFFT serves
         * the context from now on, and the caller takes its complex-transform path */
        free(d);
        fall_back(ctx, be);
        turb__clear_error();
        return TURB_ERR_UNSUPPORTED;
    }
    *out = d;
    return TURB_OK;
}

turb_status turb__fft_dct_enqueue(turb__fft_dct *d, cl_mem frame, int channels, const float *const *tables,
                                  int band_x)
{
    return d->ops->enqueue(d->state, d->ctx, frame, channels, tables, band_x);
}

void turb__fft_dct_destroy(turb__fft_dct *d)
{
    if (!d) return;
    d->ops->destroy(d->state);
    free(d);
}

turb_status turb__fft_enqueue_backward(turb__fft *f, cl_mem buf) { return f->be->enqueue_backward(f->state, f->ctx, buf); }

turb_status turb__fft_enqueue_backward_cols(turb__fft *f, cl_mem buf, int ncols)
{
    if (ncols <= 0 || !f->be->enqueue_backward_cols) return f->be->enqueue_backward(f->state, f->ctx, buf);
    return f->be->enqueue_backward_cols(f->state, f->ctx, buf, ncols);
}

void turb__fft_destroy(turb__fft *f)
{
    if (!f) return;
    f->be->destroy(f->state);
    free(f);
}

turb_status turb__fft2_double(turb_context *ctx, int ny, int nx, int batch, double *data, turb__fft_direction dir)
{
    const turb__fft_backend *be = turb__fft_backend_of(ctx);
    turb_status st = be->fft2_double(ctx, ny, nx, batch, data, dir);
    /* a failed planning leaves data untouched (the host backends fail before executing) */
    if (st != TURB_OK && be != &turb__fft_backend_clfft)
        st = fall_back(ctx, be)->fft2_double(ctx, ny, nx, batch, data, dir);
    return st;
}

double turb__fft_time(turb_context *ctx, int ny, int nx)
{
    const turb__fft_backend *be = turb__fft_backend_of(ctx);
    return (double)ny * nx * 0.5 * (be->cost(ny) + be->cost(nx));
}

int turb__smooth_size(int n)
{
    for (int m = n < 1 ? 1 : n;; ++m) {
        int r = m;
        for (int p = 2; p <= 7; ++p)
            while (r % p == 0) r /= p;
        if (r == 1) return m;
    }
}

/* ---------------------------------------------------------------- public */

turb_status turb_context_set_fft(turb_context *ctx, const char *backend)
{
    turb_status st;
    if ((st = turb__check_ptr(ctx, "ctx")) != TURB_OK) return st;
    if ((st = turb__check_ptr(backend, "backend")) != TURB_OK) return st;
    const turb__fft_backend *want;
    if (same_nocase(backend, "auto")) {
        want = auto_choice(ctx);
    } else if (same_nocase(backend, "clfft")) {
        want = &turb__fft_backend_clfft;
    } else if (same_nocase(backend, "fftw")) {
        const char *why;
        if (!(want = host_backend(ctx, &why)))
            return turb__fail(TURB_ERR_UNSUPPORTED, "backend = \"%s\": %s; valid here: auto, clfft", backend, why);
    } else {
        return turb__fail(TURB_ERR_INVALID_ARG, "backend = \"%s\": unknown; valid values are auto, clfft, fftw",
                          backend);
    }
    const turb__fft_backend *none = NULL;
    if (atomic_compare_exchange_strong(&ctx->fft_backend, &none, want) || none == want) return TURB_OK;
    return turb__fail(TURB_ERR_INVALID_ARG,
                      "backend = \"%s\": this context already uses %s (fixed at its first plan or first "
                      "turb_context_set_fft); set the backend right after turb_context_create",
                      backend, none->name);
}

turb_status turb_context_create_opts(const turb_context_opts *opts, turb_context **out)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    *out = NULL;
    turb_context *ctx;
    if ((st = turb__context_create(opts, &ctx)) != TURB_OK) return st;
    if (st != TURB_OK) return st;
    if (opts && opts->fft && (st = turb_context_set_fft(ctx, opts->fft)) != TURB_OK) {
        turb_context_destroy(ctx);
        return st;
    }
    *out = ctx;
    return TURB_OK;
}

const char *turb_context_fft(const turb_context *ctx)
{
    if (!ctx) return "";
    const turb__fft_backend *be = ctx->fft_backend;
    return be ? be->name : env_choice(ctx)->name;
}
