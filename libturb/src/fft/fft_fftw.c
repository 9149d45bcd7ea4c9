/* The FFTW backend of the FFT layer (fft.h): host FFTs for CPU devices.
 *
 * Built only with -DTURB_WITH_FFTW=ON. FFTW 3 is GPL-2+, so a libturb binary
 * built with it is covered by the GPL; without it libturb is MIT (clFFT only).
 *
 * A CPU OpenCL device (PoCL) keeps buffers in host memory, so the frame
 * transform runs on the buffer itself, zero copy, in queue order:
 *   - native: clEnqueueNativeKernel on the context's in-order queue (the
 *     runtime replaces the cl_mem handle in the argument block by the host
 *     address of its storage), so the FFT waits for the kernels before it and
 *     the kernels after it wait for the FFT; nothing blocks the caller;
 *   - map: where the device lacks CL_EXEC_NATIVE_KERNEL, or the enqueue is
 *     refused, a blocking clEnqueueMapBuffer(READ|WRITE), the FFT on the host,
 *     then the unmap (the caller waits for the work queued before the FFT).
 * TURB_FFTW_MODE=map forces the second (tests; core/env.c).
 *
 * Planning: FFTW's planner is not thread-safe, so every plan creation and
 * destruction holds one lock (execution is thread-safe): the context's
 * turb_context_opts.fftw_lock if set, else one process-wide mutex; FFTW
 * keeps its wisdom process-wide. Only FFTW_ESTIMATE plans, which take
 * milliseconds and are the same in every run (why not FFTW_MEASURE: below and
 * bench/NOTES.md). */
#define _POSIX_C_SOURCE 200809L
#include "fft/fft.h"

#include <fftw3.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

_Static_assert(sizeof(fftwf_complex) == 2 * sizeof(float), "interleaved complex floats");

double turb__fftw_cost(int n); /* fft_fftw_cost.c */

static pthread_mutex_t planner_lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_once_t fftw_once = PTHREAD_ONCE_INIT;

/* The planner lock of a context: the caller's (turb_context_opts.fftw_lock)
 * or planner_lock. */
typedef struct {
    void (*lock)(void *), (*unlock)(void *);
    void *data;
} planner_guard;

static planner_guard guard_of(const turb_context *ctx)
{
    return (planner_guard){.lock = ctx->opts.fftw_lock, .unlock = ctx->opts.fftw_unlock,
                           .data = ctx->opts.fftw_lock_data};
}
static void planner_enter(const planner_guard *g)
{
    if (g->lock) g->lock(g->data);
    else pthread_mutex_lock(&planner_lock);
}
static void planner_leave(const planner_guard *g)
{
    if (g->unlock) g->unlock(g->data);
    else pthread_mutex_unlock(&planner_lock);
}

/* Threads (turb_context_opts.fftw_threads; tests: the bits must not depend on
 * it): the single-precision frame transforms split rows and column blocks over
 * their own threads (deterministic, see below); the plan-time double
 * transforms use FFTW's threads, set per plan under the planner lock. */
static int fftw_threads_ok;
static void fftw_setup(void) { fftw_threads_ok = fftw_init_threads(); }

/* The 2D transform as rows then columns, each a 1D FFTW_ESTIMATE plan: the
 * columns in blocks of COL_BLOCK copied into contiguous scratch (one cache
 * line of each row per block), because FFTW_ESTIMATE's own in-place 2D plan
 * walks the columns with the row stride and, for power-of-two sides, runs
 * ~4x slower (1024^2: 96 ms against 24 ms; bench/NOTES.md). FFTW_MEASURE
 * finds a fast 2D plan itself, but costs 2-4 s of planning per unseen side and
 * picks its plan by timing, so frames would change bits from run to run.
 * Every row and every column goes through the same single-threaded 1D plan
 * (chosen by the row's alignment only), so the result does not depend on the
 * number of threads. */
enum { COL_BLOCK = 8, MAX_THREADS = 64, MAX_ROW_PLANS = 8 };

typedef struct {
    int ny, nx, nthreads;
    int n_row;                        /* distinct row alignments planned */
    int row_align[MAX_ROW_PLANS];     /* fftwf_alignment_of of the row start */
    fftwf_plan row[MAX_ROW_PLANS];    /* one row, in place */
    fftwf_plan row_unaligned;         /* made on first use for a misaligned buffer */
    fftwf_plan col, col_rest;         /* COL_BLOCK (and nx % COL_BLOCK) contiguous columns of ny */
    fftwf_complex *scratch;           /* nthreads * COL_BLOCK * ny */
    int native;                       /* enqueue as a native kernel (else map/unmap) */
    cl_command_queue queue;           /* retained; destroy waits for queued transforms */
    planner_guard guard;              /* the context's planner lock */
} fftw_state;

/* One FFTW planning behind the "fft" failure-injection site (hooks.h); the
 * caller holds the planner lock. howmany 1D transforms of n, stride 1, distance n. */
static fftwf_plan plan_1d(int n, int howmany, fftwf_complex *a, unsigned flags)
{
    if (turb__inject("fft")) return NULL;
    return fftwf_plan_many_dft(1, &n, howmany, a, NULL, 1, n, a, NULL, 1, n, FFTW_BACKWARD, flags);
}

static void destroy(void *state)
{
    fftw_state *s = state;
    if (!s) return;
    if (s->queue) {
        clFinish(s->queue); /* a queued native kernel still refers to s */
        clReleaseCommandQueue(s->queue);
    }
    planner_enter(&s->guard);
    for (int i = 0; i < s->n_row; ++i) fftwf_destroy_plan(s->row[i]);
    if (s->row_unaligned) fftwf_destroy_plan(s->row_unaligned);
    if (s->col) fftwf_destroy_plan(s->col);
    if (s->col_rest) fftwf_destroy_plan(s->col_rest);
    planner_leave(&s->guard);
    fftwf_free(s->scratch);
    free(s);
}

void turb__fftw_planner_enter(const turb_context *ctx)
{
    const planner_guard g = guard_of(ctx);
    planner_enter(&g);
}
void turb__fftw_planner_leave(const turb_context *ctx)
{
    const planner_guard g = guard_of(ctx);
    planner_leave(&g);
}

static int native_supported(turb_context *ctx);
int turb__fftw_native(turb_context *ctx) { return native_supported(ctx); }

static int native_supported(turb_context *ctx)
{
    if (ctx->fftw_map) return 0;
    cl_device_exec_capabilities caps = 0;
    if (clGetDeviceInfo(ctx->device, CL_DEVICE_EXECUTION_CAPABILITIES, sizeof caps, &caps, NULL) != CL_SUCCESS)
        return 0;
    return (caps & CL_EXEC_NATIVE_KERNEL) != 0;
}

static turb_status create(turb_context *ctx, int ny, int nx, void **state)
{
    *state = NULL;
    pthread_once(&fftw_once, fftw_setup);
    int nt = ctx->opts.fftw_threads;
    fftw_state *s = calloc(1, sizeof *s);
    if (s) s->guard = guard_of(ctx);
    /* planning storage: MAX_ROW_PLANS rows (one per possible start alignment) */
    fftwf_complex *a = fftwf_malloc(sizeof(fftwf_complex) * (size_t)nx * (MAX_ROW_PLANS + 1));
    if (s) s->scratch = fftwf_malloc(sizeof(fftwf_complex) * (size_t)nt * COL_BLOCK * ny);
    if (!s || !a || !s->scratch) {
        if (s) fftwf_free(s->scratch);
        free(s);
        fftwf_free(a);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (FFTW plan %dx%d)", ny, nx);
    }
    s->ny = ny, s->nx = nx, s->nthreads = nt;
    int ok = 1, rest = nx % COL_BLOCK;
    planner_enter(&s->guard);
    /* PoCL aligns buffers to 128 bytes; row y starts y*nx complex floats later */
    for (int y = 0; y < MAX_ROW_PLANS && y < ny && ok; ++y) {
        int al = fftwf_alignment_of((float *)(a + (size_t)y * nx)), seen = 0;
        for (int i = 0; i < s->n_row; ++i) seen |= s->row_align[i] == al;
        if (seen) continue;
        s->row_align[s->n_row] = al;
        ok = (s->row[s->n_row] = plan_1d(nx, 1, a + (size_t)y * nx, FFTW_ESTIMATE)) != NULL;
        if (ok) s->n_row++;
    }
    if (ok) ok = (s->col = plan_1d(ny, nx < COL_BLOCK ? nx : COL_BLOCK, s->scratch, FFTW_ESTIMATE)) != NULL;
    if (ok && rest && nx > COL_BLOCK) ok = (s->col_rest = plan_1d(ny, rest, s->scratch, FFTW_ESTIMATE)) != NULL;
    planner_leave(&s->guard);
    fftwf_free(a);
    if (!ok) {
        destroy(s);
        return turb__fail(TURB_ERR_FFT, "FFTW planning failed for a %dx%d single-precision transform", ny, nx);
    }
    s->native = native_supported(ctx);
    clRetainCommandQueue(ctx->queue);
    s->queue = ctx->queue;
    *state = s;
    return TURB_OK;
}

typedef struct {
    fftw_state *s;
    fftwf_complex *data;
    int part;  /* this worker's share: rows, then column blocks */
    int pass;  /* 0 rows, 1 columns */
    int ncols; /* columns [0, ncols) are transformed (enqueue_backward_cols) */
} work;

static fftwf_plan row_plan(fftw_state *s, fftwf_complex *row)
{
    int al = fftwf_alignment_of((float *)row);
    for (int i = 0; i < s->n_row; ++i)
        if (s->row_align[i] == al) return s->row[i];
    /* a buffer less aligned than FFTW's planning storage (not PoCL) */
    planner_enter(&s->guard);
    if (!s->row_unaligned)
        s->row_unaligned = fftwf_plan_dft_1d(s->nx, row, row, FFTW_BACKWARD, FFTW_ESTIMATE | FFTW_UNALIGNED);
    planner_leave(&s->guard);
    return s->row_unaligned;
}

static void *run_part(void *arg)
{
    work *w = arg;
    fftw_state *s = w->s;
    int ny = s->ny, nx = s->nx, T = s->nthreads;
    if (w->pass == 0) {
        for (int y = (int)((long)ny * w->part / T); y < (int)((long)ny * (w->part + 1) / T); ++y) {
            fftwf_complex *r = w->data + (size_t)y * nx;
            fftwf_execute_dft(row_plan(s, r), r, r);
        }
        return NULL;
    }
    int nblocks = (w->ncols + COL_BLOCK - 1) / COL_BLOCK;
    fftwf_complex *sc = s->scratch + (size_t)w->part * COL_BLOCK * ny;
    for (int b = (int)((long)nblocks * w->part / T); b < (int)((long)nblocks * (w->part + 1) / T); ++b) {
        int x0 = b * COL_BLOCK, bw = nx - x0 < COL_BLOCK ? nx - x0 : COL_BLOCK;
        for (int y = 0; y < ny; ++y) {
            const fftwf_complex *r = w->data + (size_t)y * nx + x0;
            for (int k = 0; k < bw; ++k) sc[(size_t)k * ny + y][0] = r[k][0], sc[(size_t)k * ny + y][1] = r[k][1];
        }
        fftwf_execute_dft(bw == COL_BLOCK || !s->col_rest ? s->col : s->col_rest, sc, sc);
        for (int y = 0; y < ny; ++y) {
            fftwf_complex *r = w->data + (size_t)y * nx + x0;
            for (int k = 0; k < bw; ++k) r[k][0] = sc[(size_t)k * ny + y][0], r[k][1] = sc[(size_t)k * ny + y][1];
        }
    }
    return NULL;
}

/* The transform on host storage p (the buffer's own memory): each pass split
 * over nthreads (the calling thread takes part 0). */
static void execute(fftw_state *s, void *p, int ncols)
{
    work w[MAX_THREADS];
    pthread_t th[MAX_THREADS];
    int started[MAX_THREADS];
    for (int pass = 0; pass < 2; ++pass) {
        for (int i = 0; i < s->nthreads; ++i) w[i] = (work){s, p, i, pass, ncols};
        for (int i = 1; i < s->nthreads; ++i) started[i] = pthread_create(&th[i], NULL, run_part, &w[i]) == 0;
        run_part(&w[0]);
        for (int i = 1; i < s->nthreads; ++i) {
            if (started[i]) pthread_join(th[i], NULL);
            else run_part(&w[i]); /* no thread: do its share here */
        }
    }
}

typedef struct {
    fftw_state *s;
    void *data;    /* the cl_mem, replaced by the host address before the call */
    size_t offset; /* bytes: a sub-buffer's origin in that memory object */
    int ncols;
} native_args;

static void CL_CALLBACK native_fft(void *args)
{
    native_args *a = args;
    execute(a->s, (char *)a->data + a->offset, a->ncols);
}

static turb_status enqueue_map(fftw_state *s, turb_context *ctx, cl_mem buf, int ncols)
{
    size_t bytes = sizeof(fftwf_complex) * (size_t)s->ny * s->nx;
    cl_int err;
    void *p = clEnqueueMapBuffer(ctx->queue, buf, CL_TRUE, CL_MAP_READ | CL_MAP_WRITE, 0, bytes, 0, NULL, NULL, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueMapBuffer (FFTW transform)");
    execute(s, p, ncols);
    err = clEnqueueUnmapMemObject(ctx->queue, buf, p, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clEnqueueUnmapMemObject (FFTW transform)");
}

/* ncols: only the column blocks holding columns [0, ncols) get their column
 * transforms, each as in the full transform through the same plan, so those
 * columns are bit for bit the full transform's (the others are left with their
 * row transforms only). */
static turb_status enqueue_backward_cols(void *state, turb_context *ctx, cl_mem buf, int ncols)
{
    fftw_state *s = state;
    ncols = ncols < 1 || ncols > s->nx ? s->nx : ncols;
    if (s->native) {
        /* A sub-buffer (the range planes' grids, plan/depth_plan.c) goes in as its parent
         * and origin: PoCL 3.1 hands a native kernel the parent's address for a sub-buffer
         * (measured: the planes' transforms hit the parent's first grid). */
        cl_mem mem = buf, parent = NULL;
        size_t origin = 0;
        if (clGetMemObjectInfo(buf, CL_MEM_ASSOCIATED_MEMOBJECT, sizeof parent, &parent, NULL) == CL_SUCCESS &&
            parent && clGetMemObjectInfo(buf, CL_MEM_OFFSET, sizeof origin, &origin, NULL) == CL_SUCCESS)
            mem = parent;
        else
            origin = 0;
        native_args a = {s, (void *)mem, origin, ncols};
        const void *loc[1] = {&a.data};
        cl_int err = clEnqueueNativeKernel(ctx->queue, native_fft, &a, sizeof a, 1, &mem, loc, 0, NULL, NULL);
        if (err == CL_SUCCESS) return TURB_OK;
        fprintf(stderr, "libturb: clEnqueueNativeKernel refused (%s); FFTW transforms of %dx%d go through map/unmap\n",
                turb__cl_error_name(err), s->ny, s->nx);
        s->native = 0;
    }
    return enqueue_map(s, ctx, buf, ncols);
}

static turb_status enqueue_backward(void *state, turb_context *ctx, cl_mem buf)
{
    return enqueue_backward_cols(state, ctx, buf, 0);
}

/* Plan-time transforms of host doubles, in place: FFTW_ESTIMATE plans on the
 * caller's array (it does not touch the data). */
static turb_status fft2_double(turb_context *ctx, int ny, int nx, int batch, double *data, turb__fft_direction dir)
{
    pthread_once(&fftw_once, fftw_setup);
    int n[2] = {ny, nx};
    int dist = ny * nx;
    fftw_complex *c = (fftw_complex *)data;
    const planner_guard g = guard_of(ctx);
    planner_enter(&g);
    if (fftw_threads_ok) fftw_plan_with_nthreads(ctx->opts.fftw_threads);
    fftw_plan p = turb__inject("fft") ? NULL
                                      : fftw_plan_many_dft(2, n, batch, c, NULL, 1, dist, c, NULL, 1, dist,
                                                           dir == TURB_FFT_FORWARD ? FFTW_FORWARD : FFTW_BACKWARD,
                                                           FFTW_ESTIMATE);
    planner_leave(&g);
    if (!p) return turb__fail(TURB_ERR_FFT, "FFTW planning failed for %d double-precision %dx%d transforms", batch, ny, nx);
    fftw_execute(p);
    planner_enter(&g);
    fftw_destroy_plan(p);
    planner_leave(&g);
    return TURB_OK;
}

/* ---------------------------------------------------------------- batched
 *
 * The batched transform (fft.h, create_many): `batch` consecutive ny x nx
 * single-precision complex grids of a CPU device's buffer, in place, either direction.
 *
 * As the frame transform above: the buffer's own host storage, as a native kernel on
 * the in-order queue (or map/unmap where the device lacks native kernels). One FFTW_ESTIMATE
 * 2D plan per direction for a single grid, run on every grid with fftwf_execute_dft; the
 * grids are split over turb_context_opts.fftw_threads threads, each grid through the same
 * single-threaded plan, so the bits do not depend on the thread count. The grids here are
 * small (the pupil fields, up to 2048^2 and typically 128^2-256^2), where FFTW's own 2D plan
 * keeps a grid in cache. */
enum { MANY_MAX_THREADS = 64 };

typedef struct {
    int ny, nx, batch, nthreads, align;
    fftwf_plan plan[2][2]; /* [direction: forward, backward][aligned as planned, unaligned] */
    int native;
    turb_context *ctx;
    cl_command_queue queue; /* retained; destroy waits for queued transforms */
} many_state;

static int dir_index(turb__fft_direction dir) { return dir == TURB_FFT_FORWARD ? 0 : 1; }

static void fftw_destroy_many(void *state)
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

static turb_status fftw_create_many(turb_context *ctx, int ny, int nx, int batch, void **state)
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
        fftw_destroy_many(s);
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

static void execute_many(many_state *s, void *p, int dir)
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
    execute_many(a->s, a->data, a->dir);
}

static turb_status fftw_enqueue_many(void *state, turb_context *ctx, cl_mem buf, turb__fft_direction dir)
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
    execute_many(s, p, d);
    err = clEnqueueUnmapMemObject(ctx->queue, buf, p, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clEnqueueUnmapMemObject (FFTW batched transform)");
}

/* "native" or "map": how create() would run a frame transform on ctx. */
const char *turb__fftw_mode(turb_context *ctx) { return native_supported(ctx) ? "native" : "map"; }

const turb__fft_backend turb__fft_backend_fftw = {
    .name = "FFTW",
    .create = create,
    .enqueue_backward = enqueue_backward,
    .destroy = destroy,
    .fft2_double = fft2_double,
    .cost = turb__fftw_cost,
    .create_many = fftw_create_many,
    .enqueue_many = fftw_enqueue_many,
    .destroy_many = fftw_destroy_many,
    .enqueue_backward_cols = enqueue_backward_cols,
};
