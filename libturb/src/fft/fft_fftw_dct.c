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
 * place (a row is in L1), then each block of COL_BLOCK columns read into scratch, filtered
 * (forward, multiply, inverse fused: filter_pair) and written back, then every row inverse.
 * Each row and column goes through the same 1D plan, so the result does not depend on the
 * number of threads.
 *
 * Band limit: where the filter is 0 at every kx >= band_x (blur.c leaves out the columns whose
 * factors are all below its cut), the forward row pass stores 0 there and the column pass
 * skips those columns (blocks wholly beyond band_x), so it costs band_x / nx of a full one; the
 * inverse row pass reads the zeros. With band_x = nx nothing changes. */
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
    fftwf_complex *scratch;         /* nthreads x per_thread, grown by enqueue for the channel count */
    size_t per_thread;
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
    fftwf_free(s->tw_x), fftwf_free(s->ph_y), fftwf_free(s->scratch);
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
    int band;          /* band_x: coefficients kx >= band are 0 */
    const float *const *tables;
} work;

/* One 1D transform of two channels: element i of channel a at xa[i * st], of b at xb[i * st]
 * (xb NULL: a lone channel), read into and written back from z (n complex of scratch) in
 * Makhoul's order, v_m = x_{2m}, v_{n-1-m} = x_{2m+1}. */
static void load_pair(int n, const float *xa, const float *xb, size_t st, fftwf_complex *restrict z)
{
    if (!xb) {
        for (int m = 0; 2 * m < n; ++m) z[m][0] = xa[2 * m * st], z[m][1] = 0.0f;
        for (int m = 0; 2 * m + 1 < n; ++m) z[n - 1 - m][0] = xa[(2 * m + 1) * st], z[n - 1 - m][1] = 0.0f;
        return;
    }
    for (int m = 0; 2 * m < n; ++m) z[m][0] = xa[2 * m * st], z[m][1] = xb[2 * m * st];
    for (int m = 0; 2 * m + 1 < n; ++m) z[n - 1 - m][0] = xa[(2 * m + 1) * st], z[n - 1 - m][1] = xb[(2 * m + 1) * st];
}

static void store_pair(int n, float *xa, float *xb, size_t st, const fftwf_complex *restrict z)
{
    if (!xb) {
        for (int m = 0; 2 * m < n; ++m) xa[2 * m * st] = z[m][0];
        for (int m = 0; 2 * m + 1 < n; ++m) xa[(2 * m + 1) * st] = z[n - 1 - m][0];
        return;
    }
    for (int m = 0; 2 * m < n; ++m) xa[2 * m * st] = z[m][0], xb[2 * m * st] = z[m][1];
    for (int m = 0; 2 * m + 1 < n; ++m) xa[(2 * m + 1) * st] = z[n - 1 - m][0], xb[(2 * m + 1) * st] = z[n - 1 - m][1];
}

/* A row's REDFT10 of sequences a and b (stride st, in place) through one complex FFT
 * (Makhoul, above); tw: e^{-i pi k / 2n}. With V_k, V_{n-k} of z = v_a + i v_b,
 * s = V_k + conj V_{n-k} = 2 V_a,k and d = V_k - conj V_{n-k} = 2i V_b,k, so C_a,k = Re(w_k s)
 * and C_b,k = Im(w_k d); at n - k the same s and d conjugated and negated. Coefficients
 * k >= band are stored as 0 (the band limit). */
static void dct2_pair(fftwf_plan p, int n, int band, const fftwf_complex *restrict tw, float *xa, float *xb,
                      size_t st, fftwf_complex *restrict z)
{
    load_pair(n, xa, xb, st, z);
    fftwf_execute_dft(p, z, z);
    xa[0] = 2 * z[0][0];
    if (xb) xb[0] = 2 * z[0][1];
    for (int k = 1; k <= n - k; ++k) {
        int j = n - k;
        float sr = z[k][0] + z[j][0], si = z[k][1] - z[j][1], dr = z[k][0] - z[j][0], di = z[k][1] + z[j][1];
        /* at j: s_j = conj s_k, d_j = -conj d_k */
        float mk = k < band ? 1.0f : 0.0f, mj = j < band ? 1.0f : 0.0f;
        xa[k * st] = mk * (tw[k][0] * sr - tw[k][1] * si);
        xa[j * st] = mj * (tw[j][0] * sr + tw[j][1] * si);
        if (xb) {
            xb[k * st] = mk * (tw[k][0] * di + tw[k][1] * dr);
            xb[j * st] = mj * (tw[j][0] * di - tw[j][1] * dr);
        }
    }
}

/* A row's REDFT01 of sequences a and b in place (the inverse of dct2_pair up to 2n). */
static void dct3_pair(fftwf_plan p, int n, const fftwf_complex *restrict tw, float *xa, float *xb, size_t st,
                      fftwf_complex *restrict z)
{
    /* U = conj(w) (D_k - i D_{n-k}) per sequence (D_n = 0, w_0 = 1), packed as U_a + i U_b */
    z[0][0] = xa[0], z[0][1] = xb ? xb[0] : 0.0f;
    if (!xb) {
        for (int k = 1; k < n; ++k) {
            float wr = tw[k][0], wi = -tw[k][1], ar = xa[k * st], ai = -xa[(n - k) * st];
            z[k][0] = wr * ar - wi * ai, z[k][1] = wr * ai + wi * ar;
        }
    } else {
        for (int k = 1; k < n; ++k) {
            float wr = tw[k][0], wi = -tw[k][1];
            float ar = xa[k * st], ai = -xa[(n - k) * st], br = xb[k * st], bi = -xb[(n - k) * st];
            z[k][0] = (wr * ar - wi * ai) - (wr * bi + wi * br);
            z[k][1] = (wr * ai + wi * ar) + (wr * br - wi * bi);
        }
    }
    fftwf_execute_dft(p, z, z);
    store_pair(n, xa, xb, st, z);
}

/* Rows in place on the frame (a row of C channels is 4 C nx bytes, in L1). The C sequences
 * of rows 2r and 2r + 1 go in pairs (with C = 3: 0+1, 2 + the next row's 0, 1+2), so an odd C
 * wastes no half transform; threads split whole row pairs, so the pairing (and the bits) does
 * not depend on their number. */
static void rows(work *w, int dir, fftwf_complex *z)
{
    const dct_state *s = w->s;
    int nx = s->nx, C = w->C, T = s->nthreads, npairs = (s->ny + 1) / 2;
    float *seq[32];
    for (int r = (int)((long)npairs * w->part / T); r < (int)((long)npairs * (w->part + 1) / T); ++r) {
        int m = 0;
        for (int y = 2 * r; y < 2 * r + 2 && y < s->ny; ++y)
            for (int c = 0; c < C; ++c) seq[m++] = w->frame + (size_t)y * nx * C + c;
        for (int i = 0; i < m; i += 2) {
            float *xb = i + 1 < m ? seq[i + 1] : NULL;
            if (dir == 0)
                dct2_pair(s->row[0], nx, w->band, s->tw_x, seq[i], xb, (size_t)C, z);
            else
                dct3_pair(s->row[1], nx, s->tw_x, seq[i], xb, (size_t)C, z);
        }
    }
}

/* The column pass fuses REDFT10, the multiplication and REDFT01 into one complex FFT pair.
 * With V = FFT(v) of the Makhoul order of a real column, q = w_k V_k: C_k = 2 Re q and
 * C_{n-k} = -2 Im q, so U_k = conj(w_k) (T_k C_k - i T_{n-k} C_{n-k}) becomes
 *   U_k = (T_k + T_{n-k}) V_k + (T_k - T_{n-k}) e^{i pi k / n} conj(V_k)      (T_n = T_0),
 * and U_{n-k} = conj(U_k) (u is real). Two columns a, b (their own T) packed as
 * Z = V_a + i V_b: 2 V_a,k = Z_k + conj Z_{n-k}, 2i V_b,k = Z_k - conj Z_{n-k}, and back
 * Z'_k = U_a,k + i U_b,k, Z'_{n-k} = conj U_a,k + i conj U_b,k. z holds the pair's Makhoul
 * order on entry and on return; ta, tb: the columns' factors T_0 .. T_{n-1}. */
static void filter_pair(const dct_state *s, const float *restrict ta, const float *restrict tb,
                        fftwf_complex *restrict z)
{
    int n = s->ny;
    const fftwf_complex *restrict ph = s->ph_y;
    fftwf_execute_dft(s->col[0], z, z);
    z[0][0] *= 2 * ta[0], z[0][1] *= 2 * tb[0]; /* V_a,0 = Re Z_0, V_b,0 = Im Z_0, both real */
    for (int k = 1; k < n - k; ++k) {
        int j = n - k;
        /* V_a = (ar, ai), V_b = (br, bi) at k */
        float ar = 0.5f * (z[k][0] + z[j][0]), ai = 0.5f * (z[k][1] - z[j][1]);
        float br = 0.5f * (z[k][1] + z[j][1]), bi = 0.5f * (z[j][0] - z[k][0]);
        float spa = ta[k] + ta[j], sma = ta[k] - ta[j], spb = tb[k] + tb[j], smb = tb[k] - tb[j];
        float pr = ph[k][0], pi = ph[k][1];
        /* U = sp V + sm ph conj(V) */
        float uar = spa * ar + sma * (pr * ar + pi * ai), uai = spa * ai + sma * (pi * ar - pr * ai);
        float ubr = spb * br + smb * (pr * br + pi * bi), ubi = spb * bi + smb * (pi * br - pr * bi);
        z[k][0] = uar - ubi, z[k][1] = uai + ubr;
        z[j][0] = uar + ubi, z[j][1] = ubr - uai;
    }
    if (n % 2 == 0 && n > 1) z[n / 2][0] *= 2 * ta[n / 2], z[n / 2][1] *= 2 * tb[n / 2];
    fftwf_execute_dft(s->col[1], z, z);
}

/* The distance of the scratch's complex columns: a multiple of 64 bytes (the alignment FFTW's
 * plans were made for) plus 64, so that the columns written row by row do not lie a multiple of
 * 4 KiB apart (sharing cache sets: the pass ran 3x slower). */
static size_t col_stride(int ny) { return (size_t)(ny + 7) / 8 * 8 + 8; }

/* Blocks of COL_BLOCK columns, those that start below the band limit. The block's m = bw C real columns (column x0 + i / C, channel
 * i % C) go in consecutive pairs into m/2 complex columns of scratch, already in Makhoul's
 * order, read row by row from the frame (each row of the block is 4 m contiguous bytes) and
 * written back the same way: the frame is walked along its rows, and every complex column is
 * filtered where it lies contiguous. tables[c][x * ny + y]: the filter of channel c at
 * (kx = x, ky = y), so a column's factors are contiguous. */
static void columns(work *w, fftwf_complex *zs)
{
    const dct_state *s = w->s;
    int nx = s->nx, ny = s->ny, C = w->C, T = s->nthreads;
    size_t ld = col_stride(ny);
    int nblocks = (w->band + COL_BLOCK - 1) / COL_BLOCK;
    for (int b = (int)((long)nblocks * w->part / T); b < (int)((long)nblocks * (w->part + 1) / T); ++b) {
        int x0 = b * COL_BLOCK, bw = nx - x0 < COL_BLOCK ? nx - x0 : COL_BLOCK, m = bw * C, np = (m + 1) / 2;
        for (int y = 0; y < ny; ++y) {
            const float *f = w->frame + ((size_t)y * nx + x0) * C;
            size_t pos = y % 2 ? (size_t)(ny - 1 - y / 2) : (size_t)(y / 2);
            for (int p = 0; p < m / 2; ++p) zs[p * ld + pos][0] = f[2 * p], zs[p * ld + pos][1] = f[2 * p + 1];
            if (m % 2) zs[(np - 1) * ld + pos][0] = f[m - 1], zs[(np - 1) * ld + pos][1] = 0.0f;
        }
        for (int p = 0; p < np; ++p) {
            int i = 2 * p;
            const float *ta = w->tables[i % C] + (size_t)(x0 + i / C) * ny;
            const float *tb = i + 1 < m ? w->tables[(i + 1) % C] + (size_t)(x0 + (i + 1) / C) * ny : ta;
            filter_pair(s, ta, tb, zs + p * ld);
        }
        for (int y = 0; y < ny; ++y) {
            float *f = w->frame + ((size_t)y * nx + x0) * C;
            size_t pos = y % 2 ? (size_t)(ny - 1 - y / 2) : (size_t)(y / 2);
            for (int p = 0; p < m / 2; ++p) f[2 * p] = zs[p * ld + pos][0], f[2 * p + 1] = zs[p * ld + pos][1];
            if (m % 2) f[m - 1] = zs[(np - 1) * ld + pos][0];
        }
    }
}

static void *run_part(void *arg)
{
    work *w = arg;
    fftwf_complex *z = w->s->scratch + (size_t)w->part * w->s->per_thread;
    if (w->pass == 1)
        columns(w, z);
    else
        rows(w, w->pass == 0 ? 0 : 1, z);
    return NULL;
}

static void execute(dct_state *s, float *frame, int C, const float *const *tables, int band)
{
    work w[MAX_THREADS];
    pthread_t th[MAX_THREADS];
    int started[MAX_THREADS];
    for (int pass = 0; pass < 3; ++pass) {
        for (int i = 0; i < s->nthreads; ++i) w[i] = (work){.s = s, .frame = frame, .C = C, .pass = pass, .part = i, .band = band, .tables = tables};
        for (int i = 1; i < s->nthreads; ++i) started[i] = pthread_create(&th[i], NULL, run_part, &w[i]) == 0;
        run_part(&w[0]);
        for (int i = 1; i < s->nthreads; ++i) {
            if (started[i]) pthread_join(th[i], NULL);
            else run_part(&w[i]);
        }
    }
}

typedef struct {
    dct_state *s;
    void *frame; /* the cl_mem, replaced by the host address before the call */
    int C, band;
    const float *tables[16];
} native_args;

static void CL_CALLBACK native_dct(void *args)
{
    native_args *a = args;
    execute(a->s, a->frame, a->C, a->tables, a->band);
}

static turb_status dct_enqueue(void *state, turb_context *ctx, cl_mem frame, int channels, const float *const *tables,
                               int band_x)
{
    dct_state *s = state;
    if (channels < 1 || channels > 16)
        return turb__fail(TURB_ERR_INVALID_ARG, "channels = %d: must be in 1..16", channels);
    if (band_x < 1 || band_x > s->nx)
        return turb__fail(TURB_ERR_INVALID_ARG, "band_x = %d: must be in 1..%d", band_x, s->nx);
    /* scratch per thread: one complex row, or a column block's (COL_BLOCK C + 1) / 2 complex
     * columns; made here (the callbacks cannot fail), grown after the queued filters finish */
    size_t need = (size_t)((COL_BLOCK * channels + 1) / 2) * col_stride(s->ny);
    if (need < (size_t)s->nx) need = (size_t)s->nx;
    if (need > s->per_thread) {
        clFinish(ctx->queue);
        fftwf_free(s->scratch);
        s->per_thread = 0;
        if (!(s->scratch = fftwf_malloc(sizeof(fftwf_complex) * need * (size_t)s->nthreads)))
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur DCT scratch, %zu bytes)",
                              sizeof(fftwf_complex) * need * (size_t)s->nthreads);
        s->per_thread = need;
    }
    native_args a = {.s = s, .frame = (void *)frame, .C = channels, .band = band_x};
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
    execute(s, p, channels, a.tables, band_x);
    err = clEnqueueUnmapMemObject(ctx->queue, frame, p, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clEnqueueUnmapMemObject (FFTW DCT)");
}

const turb__fft_dct_ops turb__fftw_dct_ops = {
    .create = dct_create,
    .enqueue = dct_enqueue,
    .destroy = dct_destroy,
};
