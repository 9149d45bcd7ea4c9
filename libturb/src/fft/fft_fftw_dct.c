/* The FFTW backend's mirror filter (fft.h, turb__fft_dct): a real, even filter applied to
 * each channel of an ny x nx x C float frame under its half-sample mirror, in place, by
 * discrete cosine transforms.
 *
 * The half-sample mirror of period 2n, y = (x_0 .. x_{n-1}, x_{n-1} .. x_0), has the DFT
 *   Y_k = e^{i pi k / 2n} C_k,  C_k = 2 sum_j x_j cos(pi (j + 1/2) k / n)   (FFTW's REDFT10),
 * with Y_n = 0 and C_{2n-k} = -C_k. A filter with a real, even DFT T_k keeps the symmetry,
 * so the circular convolution of y with it is again such a mirror, whose first n samples are
 *   z_j = (1/2n) [T_0 C_0 + 2 sum_{k=1}^{n-1} T_k C_k cos(pi (j + 1/2) k / n)]
 *       = REDFT01(T C)_j / 2n                                               (FFTW's REDFT01)
 * (Martucci, "Symmetric convolution and the discrete sine and cosine transforms", IEEE Trans.
 * Signal Process. 42, 1994, type-2 symmetric convolution). The 2D case is separable: the
 * tables hold T(kx / 2nx, ky / 2ny) / (4 nx ny). So this is exactly the complex-FFT filter on
 * the 2ny x 2nx grid of the full mirror, with a quarter of its points in real transforms.
 *
 * Three passes over the frame, on the frame's own storage (a CPU device; enqueued as a native
 * kernel like the complex transform, fft_fftw.c, or through map/unmap): every row forward,
 * then each block of COL_BLOCK columns gathered into scratch, forward, multiplied, inverse and
 * scattered back, then every row inverse. Each row and column goes through the same 1D plan,
 * so the result does not depend on the number of threads. */
#define _POSIX_C_SOURCE 200809L
#include "fft/fft.h"

#include <fftw3.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void turb__fftw_planner_enter(const turb_context *ctx); /* fft_fftw.c */
void turb__fftw_planner_leave(const turb_context *ctx);
int turb__fftw_native(turb_context *ctx);

enum { COL_BLOCK = 8, MAX_THREADS = 64, ALIGN_FLOATS = 16 };

typedef struct {
    int ny, nx, ldx, ldy, nthreads, native;
    fftwf_plan row[2];              /* one row of nx, REDFT10 / REDFT01, in place */
    fftwf_plan col[2], col_rest[2]; /* COL_BLOCK (and nx % COL_BLOCK) columns of ny, distance ldy */
    cl_command_queue queue;         /* retained; destroy waits for queued filters */
    turb_context *ctx;
} dct_state;

static int round_up(int n) { return (n + ALIGN_FLOATS - 1) / ALIGN_FLOATS * ALIGN_FLOATS; }

static void dct_destroy(void *state)
{
    dct_state *s = state;
    if (!s) return;
    if (s->queue) {
        clFinish(s->queue); /* a queued native kernel still refers to s */
        clReleaseCommandQueue(s->queue);
    }
    turb__fftw_planner_enter(s->ctx);
    for (int d = 0; d < 2; ++d) {
        if (s->row[d]) fftwf_destroy_plan(s->row[d]);
        if (s->col[d]) fftwf_destroy_plan(s->col[d]);
        if (s->col_rest[d]) fftwf_destroy_plan(s->col_rest[d]);
    }
    turb__fftw_planner_leave(s->ctx);
    free(s);
}

static fftwf_plan plan_r2r(int n, int howmany, int dist, float *a, fftwf_r2r_kind kind)
{
    if (turb__inject("fft")) return NULL;
    return fftwf_plan_many_r2r(1, &n, howmany, a, NULL, 1, dist, a, NULL, 1, dist, &kind, FFTW_ESTIMATE);
}

static turb_status dct_create(turb_context *ctx, int ny, int nx, void **state)
{
    *state = NULL;
    dct_state *s = calloc(1, sizeof *s);
    if (!s) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (FFTW DCT plan %dx%d)", ny, nx);
    s->ctx = ctx, s->ny = ny, s->nx = nx, s->ldx = round_up(nx), s->ldy = round_up(ny);
    s->nthreads = ctx->opts.fftw_threads;
    /* plans on storage laid out as the scratch will be (fftwf_malloc, 64-byte strides) */
    float *a = fftwf_malloc(sizeof(float) * ((size_t)s->ldx + (size_t)COL_BLOCK * s->ldy));
    if (!a) {
        free(s);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (FFTW DCT plan %dx%d)", ny, nx);
    }
    const fftwf_r2r_kind kinds[2] = {FFTW_REDFT10, FFTW_REDFT01};
    int ok = 1, rest = nx % COL_BLOCK;
    turb__fftw_planner_enter(ctx);
    for (int d = 0; d < 2 && ok; ++d) {
        ok = (s->row[d] = plan_r2r(nx, 1, s->ldx, a, kinds[d])) != NULL;
        if (ok) ok = (s->col[d] = plan_r2r(ny, nx < COL_BLOCK ? nx : COL_BLOCK, s->ldy, a, kinds[d])) != NULL;
        if (ok && rest && nx > COL_BLOCK) ok = (s->col_rest[d] = plan_r2r(ny, rest, s->ldy, a, kinds[d])) != NULL;
    }
    turb__fftw_planner_leave(ctx);
    fftwf_free(a);
    if (!ok) {
        dct_destroy(s);
        return turb__fail(TURB_ERR_FFT, "FFTW planning failed for a %dx%d single-precision DCT", ny, nx);
    }
    s->native = turb__fftw_native(ctx);
    clRetainCommandQueue(ctx->queue);
    s->queue = ctx->queue;
    *state = s;
    return TURB_OK;
}

typedef struct {
    dct_state *s;
    float *frame;
    int C, pass, part; /* pass 0 rows forward, 1 columns, 2 rows inverse */
    const float *const *tables;
    int failed;
} work;

static void rows(work *w, int dir, float *sc)
{
    const dct_state *s = w->s;
    int nx = s->nx, C = w->C, T = s->nthreads;
    for (int y = (int)((long)s->ny * w->part / T); y < (int)((long)s->ny * (w->part + 1) / T); ++y) {
        float *f = w->frame + (size_t)y * nx * C;
        for (int x = 0; x < nx; ++x)
            for (int c = 0; c < C; ++c) sc[(size_t)c * s->ldx + x] = f[(size_t)x * C + c];
        for (int c = 0; c < C; ++c) fftwf_execute_r2r(s->row[dir], sc + (size_t)c * s->ldx, sc + (size_t)c * s->ldx);
        for (int x = 0; x < nx; ++x)
            for (int c = 0; c < C; ++c) f[(size_t)x * C + c] = sc[(size_t)c * s->ldx + x];
    }
}

/* tables[c][x * ny + y]: the filter of channel c at (kx = x, ky = y), transposed so that a
 * column's factors are contiguous. */
static void columns(work *w, float *sc)
{
    const dct_state *s = w->s;
    int nx = s->nx, ny = s->ny, C = w->C, T = s->nthreads, ldy = s->ldy;
    int nblocks = (nx + COL_BLOCK - 1) / COL_BLOCK;
    for (int b = (int)((long)nblocks * w->part / T); b < (int)((long)nblocks * (w->part + 1) / T); ++b) {
        int x0 = b * COL_BLOCK, bw = nx - x0 < COL_BLOCK ? nx - x0 : COL_BLOCK;
        for (int y = 0; y < ny; ++y) {
            const float *f = w->frame + ((size_t)y * nx + x0) * C;
            for (int k = 0; k < bw; ++k)
                for (int c = 0; c < C; ++c) sc[((size_t)c * COL_BLOCK + k) * ldy + y] = f[(size_t)k * C + c];
        }
        int full = bw == COL_BLOCK || !s->col_rest[0];
        for (int c = 0; c < C; ++c) {
            float *blk = sc + (size_t)c * COL_BLOCK * ldy;
            fftwf_execute_r2r(full ? s->col[0] : s->col_rest[0], blk, blk);
            for (int k = 0; k < bw; ++k) {
                float *col = blk + (size_t)k * ldy;
                const float *t = w->tables[c] + (size_t)(x0 + k) * ny;
                for (int y = 0; y < ny; ++y) col[y] *= t[y];
            }
            fftwf_execute_r2r(full ? s->col[1] : s->col_rest[1], blk, blk);
        }
        for (int y = 0; y < ny; ++y) {
            float *f = w->frame + ((size_t)y * nx + x0) * C;
            for (int k = 0; k < bw; ++k)
                for (int c = 0; c < C; ++c) f[(size_t)k * C + c] = sc[((size_t)c * COL_BLOCK + k) * ldy + y];
        }
    }
}

static void *run_part(void *arg)
{
    work *w = arg;
    const dct_state *s = w->s;
    size_t need = (size_t)w->C * (w->pass == 1 ? (size_t)COL_BLOCK * s->ldy : (size_t)s->ldx);
    float *sc = fftwf_malloc(sizeof(float) * need);
    if (!sc) {
        w->failed = 1;
        return NULL;
    }
    if (w->pass == 1)
        columns(w, sc);
    else
        rows(w, w->pass == 0 ? 0 : 1, sc);
    fftwf_free(sc);
    return NULL;
}

/* Returns 0, or -1 when scratch memory ran out (the frame is then not filtered). */
static int execute(dct_state *s, float *frame, int C, const float *const *tables)
{
    work w[MAX_THREADS];
    pthread_t th[MAX_THREADS];
    int started[MAX_THREADS], failed = 0;
    for (int pass = 0; pass < 3 && !failed; ++pass) {
        for (int i = 0; i < s->nthreads; ++i) w[i] = (work){s, frame, C, pass, i, tables, 0};
        for (int i = 1; i < s->nthreads; ++i) started[i] = pthread_create(&th[i], NULL, run_part, &w[i]) == 0;
        run_part(&w[0]);
        for (int i = 1; i < s->nthreads; ++i) {
            if (started[i]) pthread_join(th[i], NULL);
            else run_part(&w[i]);
        }
        for (int i = 0; i < s->nthreads; ++i) failed |= w[i].failed;
    }
    return failed ? -1 : 0;
}

typedef struct {
    dct_state *s;
    void *frame; /* the cl_mem, replaced by the host address before the call */
    int C;
    const float *tables[16];
} native_args;

static void CL_CALLBACK native_dct(void *args)
{
    native_args *a = args;
    if (execute(a->s, a->frame, a->C, a->tables) != 0)
        fprintf(stderr, "libturb: out of host memory in the blur's DCT (%dx%d); frame left unblurred\n", a->s->ny,
                a->s->nx);
}

static turb_status dct_enqueue(void *state, turb_context *ctx, cl_mem frame, int channels, const float *const *tables)
{
    dct_state *s = state;
    if (channels < 1 || channels > 16)
        return turb__fail(TURB_ERR_INVALID_ARG, "channels = %d: must be in 1..16", channels);
    native_args a = {.s = s, .frame = (void *)frame, .C = channels};
    for (int c = 0; c < channels; ++c) a.tables[c] = tables[c];
    if (s->native) {
        const void *loc[1] = {&a.frame};
        cl_int err = clEnqueueNativeKernel(ctx->queue, native_dct, &a, sizeof a, 1, &frame, loc, 0, NULL, NULL);
        if (err == CL_SUCCESS) return TURB_OK;
        fprintf(stderr, "libturb: clEnqueueNativeKernel refused (%s); FFTW DCTs of %dx%d go through map/unmap\n",
                turb__cl_error_name(err), s->ny, s->nx);
        s->native = 0;
    }
    size_t bytes = sizeof(float) * (size_t)s->ny * s->nx * channels;
    cl_int err;
    void *p = clEnqueueMapBuffer(ctx->queue, frame, CL_TRUE, CL_MAP_READ | CL_MAP_WRITE, 0, bytes, 0, NULL, NULL, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueMapBuffer (FFTW DCT)");
    int failed = execute(s, p, channels, a.tables);
    err = clEnqueueUnmapMemObject(ctx->queue, frame, p, 0, NULL, NULL);
    if (failed) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur DCT scratch)");
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clEnqueueUnmapMemObject (FFTW DCT)");
}

const turb__fft_dct_ops turb__fftw_dct_ops = {
    .create = dct_create,
    .enqueue = dct_enqueue,
    .destroy = dct_destroy,
};
