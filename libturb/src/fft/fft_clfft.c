/* The clFFT backend of the FFT layer (fft.h): every device.
 *
 * clFFT keeps process-wide state and its plan repository is not safe for
 * concurrent use (two threads baking plans trip an assertion in
 * FFTRepo::setclProgram; tests/c/test_threads.c), so every clFFT call holds one
 * process-wide lock. clFFT implements only 2-3-5-7-smooth lengths. */
#define _POSIX_C_SOURCE 200809L
#include "fft/fft.h"
#include "core/env.h"

#include <clFFT.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

double turb__clfft_cost(int n); /* fft_clfft_cost.c */

static pthread_mutex_t clfft_mutex = PTHREAD_MUTEX_INITIALIZER;
static pthread_once_t clfft_once = PTHREAD_ONCE_INIT;
static clfftStatus clfft_setup_status;

static void clfft_teardown(void) { clfftTeardown(); }
static void clfft_setup(void)
{
    /* What clfftInitSetupData does; that header function is a C99 inline
     * definition with no external copy, so unoptimised builds cannot link it. */
    clfftSetupData d;
    memset(&d, 0, sizeof d);
    d.major = clfftVersionMajor;
    d.minor = clfftVersionMinor;
    d.patch = clfftVersionPatch;
    clfft_setup_status = clfftSetup(&d);
    /* clFFT keeps global state; release it at exit (it warns otherwise). */
    if (clfft_setup_status == CLFFT_SUCCESS) atexit(clfft_teardown);
}

static turb_status fft_fail(clfftStatus st, const char *what)
{
    if (st == CLFFT_NOTIMPLEMENTED)
        return turb__fail(TURB_ERR_FFT, "%s: clFFT does not implement this size (%d)", what, (int)st);
    if (st == CL_MEM_OBJECT_ALLOCATION_FAILURE || st == CL_OUT_OF_RESOURCES)
        return turb__fail(TURB_ERR_TOO_LARGE, "%s: out of device memory (%d)", what, (int)st);
    return turb__fail(TURB_ERR_FFT, "%s: clFFT error %d", what, (int)st);
}

static turb_status clfft_ready(void)
{
    pthread_once(&clfft_once, clfft_setup);
    return clfft_setup_status == CLFFT_SUCCESS ? TURB_OK : fft_fail(clfft_setup_status, "clfftSetup");
}

/* clfftBakePlan behind the "fft" failure-injection site (hooks.h). */
static clfftStatus bake(clfftPlanHandle h, cl_command_queue *q)
{
    if (turb__inject("fft")) return CLFFT_NOTIMPLEMENTED;
    return clfftBakePlan(h, 1, q, NULL, NULL);
}

/* An in-place 2D complex plan with both scales 1; the caller holds the lock. */
static clfftStatus make_plan(turb_context *ctx, int ny, int nx, clfftPrecision precision, size_t batch,
                             clfftPlanHandle *h, int *created)
{
    size_t len[2] = {(size_t)nx, (size_t)ny};
    clfftStatus fs = clfftCreateDefaultPlan(h, ctx->context, CLFFT_2D, len);
    *created = fs == CLFFT_SUCCESS;
    if (fs != CLFFT_SUCCESS) return fs;
    clfftSetPlanPrecision(*h, precision);
    clfftSetLayout(*h, CLFFT_COMPLEX_INTERLEAVED, CLFFT_COMPLEX_INTERLEAVED);
    clfftSetResultLocation(*h, CLFFT_INPLACE);
    if (batch > 1) {
        clfftSetPlanBatchSize(*h, batch);
        clfftSetPlanDistance(*h, (size_t)nx * ny, (size_t)nx * ny);
    }
    /* the filters carry sigma and the grid normalisation */
    clfftSetPlanScale(*h, CLFFT_BACKWARD, 1.0f);
    clfftSetPlanScale(*h, CLFFT_FORWARD, 1.0f);
    return bake(*h, &ctx->queue);
}

typedef struct {
    clfftPlanHandle h;
    cl_mem tmp;
} clfft_state;

static void destroy(void *state)
{
    clfft_state *s = state;
    if (!s) return;
    pthread_mutex_lock(&clfft_mutex);
    clfftDestroyPlan(&s->h);
    pthread_mutex_unlock(&clfft_mutex);
    if (s->tmp) clReleaseMemObject(s->tmp);
    free(s);
}

/* clFFT generates its kernels at bake time, and PoCL compiles them with clang,
 * which prints "N warnings generated." on stderr for clFFT's own sources (4 per
 * program with PoCL 3.1; ours build clean, which tests/python/test_house.py
 * checks). Build options are clFFT's to choose, so the one way left is PoCL's
 * POCL_EXTRA_BUILD_FLAGS, appended to every build: -w drops warnings, not
 * errors. It is set around the first bake of the process only and then
 * removed again, so the caller's environment is as it was: PoCL 3.1 keeps the
 * first value it sees for the rest of the process (measured: a later build
 * with the variable unset stays silent), and each setenv is a write to the
 * environment that must not race with other threads, which this keeps to one.
 * Left alone when the caller set the variable or TURB_VERBOSE=1. Called with
 * clfft_mutex held. */
static int clfft_quiet_once(void)
{
    static int done;
    if (done) return 0;
    done = 1;
    const turb__env *env = turb__env_get();
    if (env->verbose || env->pocl_build_flags) return 0;
    return setenv("POCL_EXTRA_BUILD_FLAGS", "-w", 0) == 0;
}

static turb_status create_plan(turb_context *ctx, int ny, int nx, int batch, void **state)
{
    *state = NULL;
    turb_status st = clfft_ready();
    if (st != TURB_OK) return st;
    clfft_state *s = calloc(1, sizeof *s);
    if (!s) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (clFFT plan)");
    int created = 0;
    size_t tmp = 0;
    pthread_mutex_lock(&clfft_mutex);
    int quiet = clfft_quiet_once();
    clfftStatus fs = make_plan(ctx, ny, nx, CLFFT_SINGLE, (size_t)batch, &s->h, &created);
    if (quiet) unsetenv("POCL_EXTRA_BUILD_FLAGS");
    if (fs == CLFFT_SUCCESS) clfftGetTmpBufSize(s->h, &tmp);
    pthread_mutex_unlock(&clfft_mutex);
    if (fs != CLFFT_SUCCESS) {
        st = fft_fail(fs, created ? "clfftBakePlan" : "clfftCreateDefaultPlan");
        if (!created) {
            free(s);
            return st;
        }
        destroy(s);
        return st;
    }
    if (tmp) {
        cl_int err;
        s->tmp = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, tmp, NULL, &err);
        if (err != CL_SUCCESS) {
            destroy(s);
            return turb__cl_fail(err, "clCreateBuffer (FFT scratch)");
        }
    }
    *state = s;
    return TURB_OK;
}

static turb_status create(turb_context *ctx, int ny, int nx, void **state)
{
    return create_plan(ctx, ny, nx, 1, state);
}

static turb_status enqueue_dir(clfft_state *s, turb_context *ctx, cl_mem buf, clfftDirection dir)
{
    pthread_mutex_lock(&clfft_mutex);
    clfftStatus fs = clfftEnqueueTransform(s->h, dir, 1, &ctx->queue, 0, NULL, NULL, &buf, NULL, s->tmp);
    pthread_mutex_unlock(&clfft_mutex);
    return fs == CLFFT_SUCCESS ? TURB_OK : fft_fail(fs, "clfftEnqueueTransform");
}

static turb_status enqueue_backward(void *state, turb_context *ctx, cl_mem buf)
{
    return enqueue_dir(state, ctx, buf, CLFFT_BACKWARD);
}

/* Batched: one plan of `batch` grids (clfftSetPlanBatchSize); both directions share it. */
static turb_status create_many(turb_context *ctx, int ny, int nx, int batch, void **state)
{
    return create_plan(ctx, ny, nx, batch, state);
}

static turb_status enqueue_many(void *state, turb_context *ctx, cl_mem buf, turb__fft_direction dir)
{
    return enqueue_dir(state, ctx, buf, dir == TURB_FFT_FORWARD ? CLFFT_FORWARD : CLFFT_BACKWARD);
}

/* Plan-time transforms on the device in double precision (float32 would limit
 * the error the plan can measure). */
static turb_status fft2_double(turb_context *ctx, int ny, int nx, int batch, double *data, turb__fft_direction dir)
{
    turb_status st = clfft_ready();
    if (st != TURB_OK) return st;
    cl_int err;
    size_t bytes = (size_t)ny * nx * batch * 2 * sizeof(double);
    if (bytes > ctx->max_alloc)
        return turb__fail(TURB_ERR_TOO_LARGE, "grid %dx%d x%d needs %zu bytes, device max allocation %llu", ny,
                          nx, batch, bytes, (unsigned long long)ctx->max_alloc);
    cl_mem buf = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, bytes, data, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (plan FFT)");
    clfftPlanHandle h;
    int created = 0;
    pthread_mutex_lock(&clfft_mutex);
    int quiet = clfft_quiet_once();
    clfftStatus fs = make_plan(ctx, ny, nx, CLFFT_DOUBLE, (size_t)batch, &h, &created);
    if (quiet) unsetenv("POCL_EXTRA_BUILD_FLAGS");
    if (fs == CLFFT_SUCCESS)
        fs = clfftEnqueueTransform(h, dir == TURB_FFT_FORWARD ? CLFFT_FORWARD : CLFFT_BACKWARD, 1, &ctx->queue, 0,
                                   NULL, NULL, &buf, NULL, NULL);
    if (fs == CLFFT_SUCCESS) fs = clFinish(ctx->queue);
    if (fs != CLFFT_SUCCESS)
        st = fft_fail(fs, created ? "plan-time double FFT" : "clfftCreateDefaultPlan (double)");
    if (created) clfftDestroyPlan(&h);
    pthread_mutex_unlock(&clfft_mutex);
    if (st == TURB_OK) {
        err = clEnqueueReadBuffer(ctx->queue, buf, CL_TRUE, 0, bytes, data, 0, NULL, NULL);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clEnqueueReadBuffer (plan FFT)");
    }
    clReleaseMemObject(buf);
    return st;
}

const turb__fft_backend turb__fft_backend_clfft = {
    .name = "clFFT",
    .create = create,
    .enqueue_backward = enqueue_backward,
    .destroy = destroy,
    .fft2_double = fft2_double,
    .cost = turb__clfft_cost,
    .create_many = create_many,
    .enqueue_many = enqueue_many,
    .destroy_many = destroy,
};
