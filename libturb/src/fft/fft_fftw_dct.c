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
 * Each 1D DCT is Makhoul's ("A fast cosine transform in one and multidimensions", IEEE Trans.
 * ASSP 28, 1980): with v_m = x_{2m}, v_{n-1-m} = x_{2m+1} and V = FFT(v),
 *   C_k = 2 Re(e^{-i pi k / 2n} V_k),
 * and back, with U_k = e^{i pi k / 2n} (D_k - i D_{n-k}) (D_n = 0) and u = the unnormalised
 * inverse FFT of U (real), REDFT01(D)_{2m} = u_m, REDFT01(D)_{2m+1} = u_{n-1-m}. Two channels
 * share each complex transform (v_a + i v_b; V_a,b from V_k and conj V_{n-k}), so a pair of
 * channels costs one complex FFT of n per row and column and direction. (FFTW's own REDFT10
 * with FFTW_ESTIMATE runs scalar codelets: 4.5 us for n = 1024 against 1.3 us for a complex FFT,
 * thread CPU time on the 2-core EPYC.)
 *
 * Three passes over the frame, on the frame's own storage (a CPU device; enqueued as a native
 * kernel like the complex transform, fft_fftw.c, or through map/unmap): every row forward in
 * place (a row is in L1), then each block of COL_BLOCK columns copied into scratch, filtered
 * (forward, multiply, inverse fused: filter_column) and copied back, then every row inverse.
 * Each row and column goes through the same 1D plan, so the result does not depend on the
 * number of threads. */
#define _POSIX_C_SOURCE 200809L
#include "fft/fft.h"

#include <fftw3.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void turb__fftw_planner_enter(const turb_context *ctx); /* fft_fftw.c */
void turb__fftw_planner_leave(const turb_context *ctx);
int turb__fftw_native(turb_context *ctx);

enum { COL_BLOCK = 16, MAX_THREADS = 64 };

typedef struct {
    int ny, nx, nthreads, native;
    fftwf_plan row[2], col[2];      /* complex FFTs of nx and ny, forward / backward, in place */
    fftwf_complex *tw_x;            /* e^{-i pi k / 2nx}, k < nx (rows) */
    fftwf_complex *ph_y;            /* e^{i pi k / ny}, k < ny (columns) */
    cl_command_queue queue;         /* retained; destroy waits for queued filters */
    turb_context *ctx;
} dct_state;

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
    }
    turb__fftw_planner_leave(s->ctx);
    fftwf_free(s->tw_x), fftwf_free(s->ph_y);
    free(s);
}

static fftwf_plan plan_1d(int n, fftwf_complex *a, int sign)
{
    if (turb__inject("fft")) return NULL;
    return fftwf_plan_dft_1d(n, a, a, sign, FFTW_ESTIMATE);
}

/* e^{i a k}, k < n */
static fftwf_complex *phases(int n, double a)
{
    fftwf_complex *t = fftwf_malloc(sizeof(fftwf_complex) * (size_t)n);
    for (int k = 0; t && k < n; ++k) t[k][0] = (float)cos(a * k), t[k][1] = (float)sin(a * k);
    return t;
}

static turb_status dct_create(turb_context *ctx, int ny, int nx, void **state)
{
    *state = NULL;
    dct_state *s = calloc(1, sizeof *s);
    if (!s) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (FFTW DCT plan %dx%d)", ny, nx);
    s->ctx = ctx, s->ny = ny, s->nx = nx;
    s->nthreads = ctx->opts.fftw_threads;
    /* plans on fftwf_malloc storage, as the per-thread scratch they run on */
    fftwf_complex *a = fftwf_malloc(sizeof(fftwf_complex) * (size_t)(nx > ny ? nx : ny));
    s->tw_x = phases(nx, -TURB_PI / (2.0 * nx)), s->ph_y = phases(ny, TURB_PI / ny);
    if (!a || !s->tw_x || !s->ph_y) {
        fftwf_free(a);
        dct_destroy(s);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (FFTW DCT plan %dx%d)", ny, nx);
    }
    const int signs[2] = {FFTW_FORWARD, FFTW_BACKWARD};
    int ok = 1;
    turb__fftw_planner_enter(ctx);
    for (int d = 0; d < 2 && ok; ++d) {
        ok = (s->row[d] = plan_1d(nx, a, signs[d])) != NULL;
        if (ok) ok = (s->col[d] = plan_1d(ny, a, signs[d])) != NULL;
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

/* One 1D transform of two channels: element i of channel a at xa[i * st], of b at xb[i * st]
 * (xb NULL: a lone channel), read into and written back from z (n complex of scratch) in
 * Makhoul's order, v_m = x_{2m}, v_{n-1-m} = x_{2m+1}. */
static void load_pair(int n, const float *xa, const float *xb, size_t st, fftwf_complex *restrict z)
{
    for (int m = 0; 2 * m < n; ++m) z[m][0] = xa[2 * m * st], z[m][1] = xb ? xb[2 * m * st] : 0.0f;
    for (int m = 0; 2 * m + 1 < n; ++m)
        z[n - 1 - m][0] = xa[(2 * m + 1) * st], z[n - 1 - m][1] = xb ? xb[(2 * m + 1) * st] : 0.0f;
}

static void store_pair(int n, float *xa, float *xb, size_t st, const fftwf_complex *restrict z)
{
    for (int m = 0; 2 * m < n; ++m) {
        xa[2 * m * st] = z[m][0];
        if (xb) xb[2 * m * st] = z[m][1];
    }
    for (int m = 0; 2 * m + 1 < n; ++m) {
        xa[(2 * m + 1) * st] = z[n - 1 - m][0];
        if (xb) xb[(2 * m + 1) * st] = z[n - 1 - m][1];
    }
}

/* A row's REDFT10 of channels a and b (stride st, in place) through one complex FFT
 * (Makhoul, above); tw: e^{-i pi k / 2n}. */
static void dct2_pair(fftwf_plan p, int n, const fftwf_complex *restrict tw, float *xa, float *xb, size_t st,
                      fftwf_complex *restrict z)
{
    load_pair(n, xa, xb, st, z);
    fftwf_execute_dft(p, z, z);
    for (int k = 0; k < n; ++k) {
        int j = k ? n - k : 0; /* V_k and V_{n-k}: s = a + conj b, d = a - conj b */
        float sr = z[k][0] + z[j][0], si = z[k][1] - z[j][1], dr = z[k][0] - z[j][0], di = z[k][1] + z[j][1];
        float wr = tw[k][0], wi = tw[k][1];
        xa[k * st] = wr * sr - wi * si; /* Re(w s) */
        if (xb) xb[k * st] = wr * di + wi * dr; /* Im(w d) */
    }
}

/* A row's REDFT01 of channels a and b in place (the inverse of dct2_pair up to 2n). */
static void dct3_pair(fftwf_plan p, int n, const fftwf_complex *restrict tw, float *xa, float *xb, size_t st,
                      fftwf_complex *restrict z)
{
    /* U = conj(w) (D_k - i D_{n-k}) per channel (D_n = 0), packed as U_a + i U_b */
    for (int k = 0; k < n; ++k) {
        float wr = tw[k][0], wi = -tw[k][1];
        float ar = xa[k * st], ai = k ? -xa[(n - k) * st] : 0.0f;
        float br = xb ? xb[k * st] : 0.0f, bi = xb && k ? -xb[(n - k) * st] : 0.0f;
        z[k][0] = (wr * ar - wi * ai) - (wr * bi + wi * br);
        z[k][1] = (wr * ai + wi * ar) + (wr * br - wi * bi);
    }
    fftwf_execute_dft(p, z, z);
    store_pair(n, xa, xb, st, z);
}

/* Rows in place on the frame (a row of C channels is 4 C nx bytes, in L1), channels in pairs. */
static void rows(work *w, int dir, fftwf_complex *z)
{
    const dct_state *s = w->s;
    int nx = s->nx, C = w->C, T = s->nthreads;
    for (int y = (int)((long)s->ny * w->part / T); y < (int)((long)s->ny * (w->part + 1) / T); ++y) {
        float *f = w->frame + (size_t)y * nx * C;
        for (int c = 0; c < C; c += 2) {
            float *xb = c + 1 < C ? f + c + 1 : NULL;
            if (dir == 0)
                dct2_pair(s->row[0], nx, s->tw_x, f + c, xb, (size_t)C, z);
            else
                dct3_pair(s->row[1], nx, s->tw_x, f + c, xb, (size_t)C, z);
        }
    }
}

/* The column pass fuses REDFT10, the multiplication and REDFT01 into one complex FFT pair:
 * with V = FFT(v) of the Makhoul order of a real column, q = w_k V_k, C_k = 2 Re q and
 * C_{n-k} = -2 Im q, so U_k = conj(w_k) (T_k C_k - i T_{n-k} C_{n-k}) becomes
 *   U_k = (T_k + T_{n-k}) V_k + (T_k - T_{n-k}) e^{i pi k / n} conj(V_k)
 * (T_n = T_0 at k = 0), and for two columns with the same T packed as Z = V_a + i V_b
 * (conj(V_a) + i conj(V_b) = Z_{n-k}):  U_k = (T_k + T_{n-k}) Z_k + (T_k - T_{n-k}) e^{i pi k / n} Z_{n-k}.
 * t: the column's factors T_0 .. T_{n-1}. */
static void filter_column(const dct_state *s, const float *restrict t, float *xa, float *xb, size_t st,
                          fftwf_complex *restrict z)
{
    int n = s->ny;
    const fftwf_complex *restrict ph = s->ph_y;
    load_pair(n, xa, xb, st, z);
    fftwf_execute_dft(s->col[0], z, z);
    z[0][0] *= 2 * t[0], z[0][1] *= 2 * t[0];
    for (int k = 1; k < n - k; ++k) {
        int j = n - k;
        float ar = z[k][0], ai = z[k][1], br = z[j][0], bi = z[j][1];
        float sp = t[k] + t[j], sm = t[k] - t[j];
        /* z_k = sp a + sm ph_k b,  z_j = sp b - sm ph_j a */
        float pr = ph[k][0] * br - ph[k][1] * bi, pi = ph[k][0] * bi + ph[k][1] * br;
        float qr = ph[j][0] * ar - ph[j][1] * ai, qi = ph[j][0] * ai + ph[j][1] * ar;
        z[k][0] = sp * ar + sm * pr, z[k][1] = sp * ai + sm * pi;
        z[j][0] = sp * br - sm * qr, z[j][1] = sp * bi - sm * qi;
    }
    if (n % 2 == 0 && n > 1) z[n / 2][0] *= 2 * t[n / 2], z[n / 2][1] *= 2 * t[n / 2];
    fftwf_execute_dft(s->col[1], z, z);
    store_pair(n, xa, xb, st, z);
}

/* Blocks of COL_BLOCK columns: their rows copied whole into scratch (sc[y][k][c]), each
 * column filtered there, copied back. tables[c][x * ny + y]: the filter of channel c at
 * (kx = x, ky = y), so a column's factors are contiguous. */
static void columns(work *w, float *sc, fftwf_complex *z)
{
    const dct_state *s = w->s;
    int nx = s->nx, ny = s->ny, C = w->C, T = s->nthreads;
    int nblocks = (nx + COL_BLOCK - 1) / COL_BLOCK;
    for (int b = (int)((long)nblocks * w->part / T); b < (int)((long)nblocks * (w->part + 1) / T); ++b) {
        int x0 = b * COL_BLOCK, bw = nx - x0 < COL_BLOCK ? nx - x0 : COL_BLOCK;
        size_t row = (size_t)bw * C;
        for (int y = 0; y < ny; ++y) memcpy(sc + y * row, w->frame + ((size_t)y * nx + x0) * C, row * sizeof(float));
        for (int k = 0; k < bw; ++k)
            for (int c = 0; c < C;) {
                /* channels with the same filter share a transform */
                int pair = c + 1 < C && w->tables[c + 1] == w->tables[c];
                float *xa = sc + (size_t)k * C + c;
                filter_column(s, w->tables[c] + (size_t)(x0 + k) * ny, xa, pair ? xa + 1 : NULL, row, z);
                c += pair ? 2 : 1;
            }
        for (int y = 0; y < ny; ++y) memcpy(w->frame + ((size_t)y * nx + x0) * C, sc + y * row, row * sizeof(float));
    }
}

static void *run_part(void *arg)
{
    work *w = arg;
    const dct_state *s = w->s;
    float *sc = w->pass == 1 ? fftwf_malloc(sizeof(float) * (size_t)w->C * COL_BLOCK * s->ny) : NULL;
    fftwf_complex *z = fftwf_malloc(sizeof(fftwf_complex) * (size_t)(s->nx > s->ny ? s->nx : s->ny));
    if (!z || (w->pass == 1 && !sc)) {
        w->failed = 1;
    } else if (w->pass == 1) {
        columns(w, sc, z);
    } else {
        rows(w, w->pass == 0 ? 0 : 1, z);
    }
    fftwf_free(sc), fftwf_free(z);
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
