/* The FFTW backend's batched transform (fft.h, create_many): `batch` consecutive ny x nx
 * single-precision complex grids of a CPU device's buffer, in place, either direction.
 *
 * As the frame transform in fft_fftw.c: the buffer's own host storage, as a native kernel on
 * the in-order queue (or map/unmap where the device lacks native kernels). One FFTW_ESTIMATE
 * 2D plan per direction for a single grid, run on every grid with fftwf_execute_dft; the
 * grids are split over turb_context_opts.fftw_threads threads, each grid through the same
 * single-threaded plan, so the bits do not depend on the thread count. The grids here are
 * small (the pupil fields, up to 2048^2 and typically 128^2-256^2), where FFTW's own 2D plan
 * keeps a grid in cache. */
#define _POSIX_C_SOURCE 200809L
#include "fft/fft.h"

#include <fftw3.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>

void turb__fftw_planner_enter(const turb_context *ctx); /* fft_fftw.c */
void turb__fftw_planner_leave(const turb_context *ctx);
int turb__fftw_native(turb_context *ctx);

enum { MANY_MAX_THREADS = 64 };

typedef struct {
    int ny, nx, batch, nthreads, align;
    fftwf_plan plan[2][2]; /* [direction: forward, backward][aligned as planned, unaligned] */
    int native;
    turb_context *ctx;
    cl_command_queue queue; /* retained; destroy waits for queued transforms */
} many_state;

static int dir_index(turb__fft_direction dir) { return dir == TURB_FFT_FORWARD ? 0 : 1; }

void turb__fftw_destroy_many(void *state)
{
    many_state *s = state;
    if (!s) return;
    if (s->queue) {
        clFinish(s->queue); /* a queued native kernel still refers to s */
        clReleaseCommandQueue(s->queue);
    }
    turb__fftw_planner_enter(s->ctx);
    for (int d = 0; d < 2; ++d)
        for (int a = 0; a < 2; ++a)
            if (s->plan[d][a]) fftwf_destroy_plan(s->plan[d][a]);
    turb__fftw_planner_leave(s->ctx);
    free(s);
}

turb_status turb__fftw_create_many(turb_context *ctx, int ny, int nx, int batch, void **state)
{
    *state = NULL;
    many_state *s = calloc(1, sizeof *s);
    fftwf_complex *a = fftwf_malloc(sizeof(fftwf_complex) * (size_t)ny * nx);
    if (!s || !a) {
        free(s), fftwf_free(a);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (FFTW batched plan %dx%d)", ny, nx);
    }
    s->ny = ny, s->nx = nx, s->batch = batch, s->ctx = ctx;
    s->nthreads = ctx->opts.fftw_threads < 1                  ? 1
                  : ctx->opts.fftw_threads > MANY_MAX_THREADS ? MANY_MAX_THREADS
                                                               : ctx->opts.fftw_threads;
    s->align = fftwf_alignment_of((float *)a);
    int ok = !turb__inject("fft"); /* one failure-injection site per batched plan (hooks.h) */
    turb__fftw_planner_enter(ctx);
    for (int d = 0; d < 2 && ok; ++d)
        for (int u = 0; u < 2 && ok; ++u)
            ok = (s->plan[d][u] = fftwf_plan_dft_2d(ny, nx, a, a, d == 0 ? FFTW_FORWARD : FFTW_BACKWARD,
                                                    FFTW_ESTIMATE | (u ? FFTW_UNALIGNED : 0))) != NULL;
    turb__fftw_planner_leave(ctx);
    fftwf_free(a);
    if (!ok) {
        turb__fftw_destroy_many(s);
        return turb__fail(TURB_ERR_FFT, "FFTW planning failed for %d single-precision %dx%d transforms", batch, ny,
                          nx);
    }
    s->native = turb__fftw_native(ctx);
    clRetainCommandQueue(ctx->queue);
    s->queue = ctx->queue;
    *state = s;
    return TURB_OK;
}

typedef struct {
    many_state *s;
    fftwf_complex *data;
    int part, dir;
} many_work;

static void *run_grids(void *arg)
{
    many_work *w = arg;
    many_state *s = w->s;
    size_t g = (size_t)s->ny * s->nx;
    for (int b = (int)((long)s->batch * w->part / s->nthreads); b < (int)((long)s->batch * (w->part + 1) / s->nthreads);
         ++b) {
        fftwf_complex *p = w->data + g * b;
        fftwf_execute_dft(s->plan[w->dir][fftwf_alignment_of((float *)p) != s->align], p, p);
    }
    return NULL;
}

static void execute(many_state *s, void *p, int dir)
{
    many_work w[MANY_MAX_THREADS];
    pthread_t th[MANY_MAX_THREADS];
    int started[MANY_MAX_THREADS] = {0};
    for (int i = 0; i < s->nthreads; ++i) w[i] = (many_work){s, p, i, dir};
    for (int i = 1; i < s->nthreads; ++i) started[i] = pthread_create(&th[i], NULL, run_grids, &w[i]) == 0;
    run_grids(&w[0]);
    for (int i = 1; i < s->nthreads; ++i) {
        if (started[i]) pthread_join(th[i], NULL);
        else run_grids(&w[i]); /* no thread: do its share here */
    }
}

typedef struct {
    many_state *s;
    void *data; /* the cl_mem, replaced by the host address before the call */
    int dir;
} many_args;

static void CL_CALLBACK native_many(void *args)
{
    many_args *a = args;
    execute(a->s, a->data, a->dir);
}

turb_status turb__fftw_enqueue_many(void *state, turb_context *ctx, cl_mem buf, turb__fft_direction dir)
{
    many_state *s = state;
    int d = dir_index(dir);
    if (s->native) {
        many_args a = {s, (void *)buf, d};
        const void *loc[1] = {&a.data};
        cl_int err = clEnqueueNativeKernel(ctx->queue, native_many, &a, sizeof a, 1, &buf, loc, 0, NULL, NULL);
        if (err == CL_SUCCESS) return TURB_OK;
        fprintf(stderr, "libturb: clEnqueueNativeKernel refused (%s); batched FFTW transforms go through map/unmap\n",
                turb__cl_error_name(err));
        s->native = 0;
    }
    size_t bytes = sizeof(fftwf_complex) * (size_t)s->ny * s->nx * s->batch;
    cl_int err;
    void *p = clEnqueueMapBuffer(ctx->queue, buf, CL_TRUE, CL_MAP_READ | CL_MAP_WRITE, 0, bytes, 0, NULL, NULL, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueMapBuffer (FFTW batched transform)");
    execute(s, p, d);
    err = clEnqueueUnmapMemObject(ctx->queue, buf, p, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clEnqueueUnmapMemObject (FFTW batched transform)");
}
