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
 * kernel like the complex transform, fft_fftw.c, or through map/unmap): every row pair forward
 * (its channels taken apart into planar scratch, transformed, and stored back in blocks of
 * COL_BLOCK columns, to_blocks), then each block of COL_BLOCK columns read into scratch,
 * filtered (forward, multiply, inverse fused: filter_pair) and written back, then every row
 * pair inverse (back from the blocks, transformed, interleaved into the frame). The
 * reordering, twiddle and multiplication loops run on planar arrays, where they vectorise;
 * the FFTs are out of place. Each row and column goes through the same 1D plan, so the result
 * does not depend on the number of threads.
 *
 * Where the time goes (bench/bench_dct.c; 1024^2 RGB, fig10's band, one thread, thread CPU
 * on the 2-core EPYC): the complex FFTs 5.4 ms of 17.5, the rest mostly the frame's trips
 * through memory, three passes of up to 12 MiB each (a plain read-and-write pass over it takes
 * 1.4 ms). The scalar version this replaced took 19.5-23.0 ms against 16.1-19.0 in one
 * session, its arithmetic unvectorised, its FFTs in place (1.39 against 1.01 us) and its
 * column pass unprefetched.
 *
 * Band limit: where the filter is 0 at every kx >= band_x (blur.c leaves out the columns whose
 * factors are all below its cut), the forward row pass stores only the column blocks that
 * start below band_x (zeros from band_x on), the column pass filters those blocks only, and
 * the inverse row pass reads them and takes the rest as 0; so the column pass costs band_x /
 * nx of a full one. With band_x = nx nothing changes. */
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
    float *twr, *twi;               /* e^{-i pi k / 2nx}, k < nx (rows), planar */
    float *phr, *phi;               /* e^{i pi k / ny}, k < ny (columns), planar */
    float *scratch;                 /* nthreads x per_thread floats, grown by enqueue for the channel count */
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
    fftwf_free(s->twr), fftwf_free(s->twi), fftwf_free(s->phr), fftwf_free(s->phi), fftwf_free(s->scratch);
    free(s);
}

/* Out of place: FFTW_ESTIMATE's in-place plans of these sizes copy through a buffer
 * (fftwf_cpy1d), 1.39 against 1.01 us at n = 1024, 2.34 against 2.01 at 1080 (thread CPU,
 * 2-core EPYC). */
static fftwf_plan plan_1d(int n, fftwf_complex *a, fftwf_complex *b, int sign)
{
    if (turb__inject("fft")) return NULL;
    return fftwf_plan_dft_1d(n, a, b, sign, FFTW_ESTIMATE);
}

/* e^{i a k}, k < n, planar: *re, *im */
static int phases(int n, double a, float **re, float **im)
{
    *re = fftwf_malloc(sizeof(float) * (size_t)n), *im = fftwf_malloc(sizeof(float) * (size_t)n);
    for (int k = 0; *re && *im && k < n; ++k) (*re)[k] = (float)cos(a * k), (*im)[k] = (float)sin(a * k);
    return *re && *im;
}

static turb_status dct_create(turb_context *ctx, int ny, int nx, void **state)
{
    *state = NULL;
    dct_state *s = calloc(1, sizeof *s);
    if (!s) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (FFTW DCT plan %dx%d)", ny, nx);
    s->ctx = ctx, s->ny = ny, s->nx = nx;
    s->nthreads = ctx->opts.fftw_threads;
    /* plans on fftwf_malloc storage, as the per-thread scratch they run on */
    /* input and output 64-byte aligned, as the scratch they run on (FFTW's new-array execute
     * needs the planned alignment) */
    size_t half = (size_t)((nx > ny ? nx : ny) + 7) / 8 * 8;
    fftwf_complex *a = fftwf_malloc(sizeof(fftwf_complex) * half * 2);
    int ok_tw = phases(nx, -TURB_PI / (2.0 * nx), &s->twr, &s->twi);
    if (!phases(ny, TURB_PI / ny, &s->phr, &s->phi)) ok_tw = 0;
    if (!a || !ok_tw) {
        fftwf_free(a);
        dct_destroy(s);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (FFTW DCT plan %dx%d)", ny, nx);
    }
    const int signs[2] = {FFTW_FORWARD, FFTW_BACKWARD};
    int ok = 1;
    turb__fftw_planner_enter(ctx);
    for (int d = 0; d < 2 && ok; ++d) {
        ok = (s->row[d] = plan_1d(nx, a, a + half, signs[d])) != NULL;
        if (ok) ok = (s->col[d] = plan_1d(ny, a, a + half, signs[d])) != NULL;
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

/* Software prefetch. The column pass walks the frame down its rows (12 KiB apart for 1024 RGB
 * pixels), which the hardware prefetchers do not follow: its gather asks for the block's part
 * of the row PREFETCH_ROWS ahead (1024^2 RGB: column pass 8.0 -> 6.7 ms, thread CPU). */
#if defined(__GNUC__)
#define PREFETCH(p) __builtin_prefetch(p)
#else
#define PREFETCH(p) ((void)(p))
#endif
enum { PREFETCH_ROWS = 8 };

/* Scratch sub-buffers start at multiples of 16 floats (64 bytes, the alignment FFTW's plans
 * were made for). */
static size_t align16(size_t n) { return (n + 15) / 16 * 16; }

/* Every loop below is unit-stride or reversed over planar float arrays (GCC vectorises both
 * at -O3 with the baseline SSE2); the interleaved channels and Makhoul's permutation are
 * taken apart and put back in loops of their own. The arithmetic is the same, term for term,
 * as in the scalar version this replaced, so the frames are the same bits. */

/* The C channels of a row (x * C + c) into C planar sequences (c * n + x), and back. The
 * switch gives the compiler the channel counts of grey, RGB and RGBA as constants. */
static inline void deinterleave_c(int n, int C, const float *restrict f, float *restrict p)
{
    for (int x = 0; x < n; ++x)
        for (int c = 0; c < C; ++c) p[(size_t)c * n + x] = f[(size_t)C * x + c];
}

static void deinterleave(int n, int C, const float *restrict f, float *restrict p)
{
    switch (C) {
    case 1: memcpy(p, f, sizeof(float) * (size_t)n); break;
    case 3: deinterleave_c(n, 3, f, p); break;
    case 4: deinterleave_c(n, 4, f, p); break;
    default: deinterleave_c(n, C, f, p);
    }
}

static inline void interleave_c(int n, int C, const float *restrict p, float *restrict f)
{
    for (int x = 0; x < n; ++x)
        for (int c = 0; c < C; ++c) f[(size_t)C * x + c] = p[(size_t)c * n + x];
}

static void interleave(int n, int C, const float *restrict p, float *restrict f)
{
    switch (C) {
    case 1: memcpy(f, p, sizeof(float) * (size_t)n); break;
    case 3: interleave_c(n, 3, p, f); break;
    case 4: interleave_c(n, 4, p, f); break;
    default: interleave_c(n, C, p, f);
    }
}

/* Makhoul's order of the pair a + i b (b NULL: 0) into the interleaved complex z: v_m = x_{2m},
 * v_{n-1-m} = x_{2m+1}; ev, od: n + 1 floats of scratch each. */
static void pack_pair(int n, const float *restrict a, const float *restrict b, float *restrict z,
                      float *restrict ev, float *restrict od)
{
    int h = (n + 1) / 2, l = n / 2;
    float *eb = ev + h, *ob = od + h; /* b's halves (ev, od: h floats each, of 2h) */
    for (int m = 0; m < l; ++m) ev[m] = a[2 * m], od[m] = a[2 * m + 1];
    if (h > l) ev[l] = a[n - 1];
    if (b) {
        for (int m = 0; m < l; ++m) eb[m] = b[2 * m], ob[m] = b[2 * m + 1];
        if (h > l) eb[l] = b[n - 1];
    } else {
        for (int m = 0; m < h; ++m) eb[m] = 0.0f, ob[m] = 0.0f;
    }
    for (int m = 0; m < h; ++m) z[2 * m] = ev[m], z[2 * m + 1] = eb[m];
    for (int q = h; q < n; ++q) z[2 * q] = od[n - 1 - q], z[2 * q + 1] = ob[n - 1 - q];
}

/* The interleaved complex z (n) into planar zr, zi. */
static void split(int n, const float *restrict z, float *restrict zr, float *restrict zi)
{
    for (int k = 0; k < n; ++k) zr[k] = z[2 * k], zi[k] = z[2 * k + 1];
}

/* A row's REDFT10 of sequences a and b (planar, n each; b NULL: a lone sequence) through one
 * complex FFT (Makhoul, above), into A and B (planar; A may be a, B b). With V_k, V_{n-k} of
 * z = v_a + i v_b, s = V_k + conj V_{n-k} = 2 V_a,k and d = V_k - conj V_{n-k} = 2i V_b,k, so
 *   C_a,k = Re(w_k s) = wr_k (Re V_k + Re V_{n-k}) - wi_k (Im V_k - Im V_{n-k}),
 *   C_b,k = Im(w_k d) = wr_k (Im V_k + Im V_{n-k}) + wi_k (Re V_k - Re V_{n-k}),
 * one formula for every 0 < k < n (tw = w: e^{-i pi k / 2n}). Coefficients k >= band are 0
 * (the band limit). z: the FFT's input (2n floats) and output (at align16(2n)), t: 2n + 2 floats. */
static void dct2_pair(fftwf_plan p, int n, int band, const float *restrict twr, const float *restrict twi,
                      const float *a, const float *b, float *A, float *B, float *restrict z, float *restrict t)
{
    pack_pair(n, a, b, z, t, t + n + 1);
    fftwf_execute_dft(p, (fftwf_complex *)z, (fftwf_complex *)(z + align16((size_t)2 * n)));
    float *restrict zr = t, *restrict zi = t + n, *restrict oa = A, *restrict ob = B;
    split(n, z + align16((size_t)2 * n), zr, zi);
    oa[0] = 2 * zr[0];
    for (int k = 1; k < band; ++k) oa[k] = twr[k] * (zr[k] + zr[n - k]) - twi[k] * (zi[k] - zi[n - k]);
    for (int k = band; k < n; ++k) oa[k] = 0.0f;
    if (!ob) return;
    ob[0] = 2 * zi[0];
    for (int k = 1; k < band; ++k) ob[k] = twr[k] * (zi[k] + zi[n - k]) + twi[k] * (zr[k] - zr[n - k]);
    for (int k = band; k < n; ++k) ob[k] = 0.0f;
}

/* U = conj(w) (D_k - i D_{n-k}) per sequence (D_n = 0, w_0 = 1), packed as U_a + i U_b into
 * the interleaved complex z (b NULL: U_b = 0). */
static void dct3_pack(int n, const float *restrict twr, const float *restrict twi, const float *restrict a,
                      const float *restrict b, float *restrict z)
{
    z[0] = a[0], z[1] = b ? b[0] : 0.0f;
    if (!b) {
        for (int k = 1; k < n; ++k) {
            float wr = twr[k], wi = -twi[k], ar = a[k], ai = -a[n - k];
            z[2 * k] = wr * ar - wi * ai, z[2 * k + 1] = wr * ai + wi * ar;
        }
        return;
    }
    for (int k = 1; k < n; ++k) {
        float wr = twr[k], wi = -twi[k];
        float ar = a[k], ai = -a[n - k], br = b[k], bi = -b[n - k];
        z[2 * k] = (wr * ar - wi * ai) - (wr * bi + wi * br);
        z[2 * k + 1] = (wr * ai + wi * ar) + (wr * br - wi * bi);
    }
}

/* Makhoul's order undone: x_{2m} = u_m, x_{2m+1} = u_{n-1-m}. */
static void unpermute(int n, const float *restrict u, float *restrict x)
{
    int h = (n + 1) / 2, l = n / 2;
    for (int m = 0; m < l; ++m) x[2 * m] = u[m], x[2 * m + 1] = u[n - 1 - m];
    if (h > l) x[n - 1] = u[l];
}

/* A row's REDFT01 of planar sequences a and b (b NULL: lone) into qa, qb (may be a, b): the
 * inverse of dct2_pair up to 2n, through dct3_pack, one complex FFT and unpermute. z as for
 * dct2_pair, t: 2n floats of scratch. */
static void dct3_pair(fftwf_plan p, int n, const float *twr, const float *twi, const float *a, const float *b,
                      float *qa, float *qb, float *z, float *t)
{
    dct3_pack(n, twr, twi, a, b, z);
    fftwf_execute_dft(p, (fftwf_complex *)z, (fftwf_complex *)(z + align16((size_t)2 * n)));
    split(n, z + align16((size_t)2 * n), t, t + n);
    unpermute(n, t, qa);
    if (qb) unpermute(n, t + n, qb);
}

/* A row's C planar sequences (c * nx + k, in p) into the row's storage between the passes:
 * blocks of COL_BLOCK columns, column k of channel c at x0 C + c bw + k - x0 (x0 = k - k %
 * COL_BLOCK, bw the block's width), so that a column block is contiguous in every row (planar
 * rows put the channels a multiple of 4 KiB apart at nx = 1024: the column pass ran 1.8x
 * slower); the first nb blocks. */
static void to_blocks(int nx, int C, int nb, const float *restrict p, float *restrict f)
{
    for (int x0 = 0; x0 < nb * COL_BLOCK && x0 < nx; x0 += COL_BLOCK) {
        int bw = nx - x0 < COL_BLOCK ? nx - x0 : COL_BLOCK;
        for (int c = 0; c < C; ++c) {
            const float *restrict src = p + (size_t)c * nx + x0;
            float *restrict dst = f + (size_t)x0 * C + (size_t)c * bw;
            if (bw == COL_BLOCK)
                for (int i = 0; i < COL_BLOCK; ++i) dst[i] = src[i];
            else
                for (int i = 0; i < bw; ++i) dst[i] = src[i];
        }
    }
}

/* The inverse of to_blocks, with zeros from block nb on. */
static void from_blocks(int nx, int C, int nb, const float *restrict f, float *restrict p)
{
    int x1 = nb * COL_BLOCK < nx ? nb * COL_BLOCK : nx;
    for (int x0 = 0; x0 < x1; x0 += COL_BLOCK) {
        int bw = nx - x0 < COL_BLOCK ? nx - x0 : COL_BLOCK;
        for (int c = 0; c < C; ++c) {
            const float *restrict src = f + (size_t)x0 * C + (size_t)c * bw;
            float *restrict dst = p + (size_t)c * nx + x0;
            if (bw == COL_BLOCK)
                for (int i = 0; i < COL_BLOCK; ++i) dst[i] = src[i];
            else
                for (int i = 0; i < bw; ++i) dst[i] = src[i];
        }
    }
    for (int c = 0; c < C; ++c) memset(p + (size_t)c * nx + x1, 0, sizeof(float) * (size_t)(nx - x1));
}

/* Rows, two at a time (row pairs split whole over the threads, so the pairing, and the bits,
 * do not depend on their number). The C sequences of rows 2r and 2r + 1, taken apart into
 * scratch P (sequence i at i * nx), go through the complex transforms in pairs (C = 3: 0+1,
 * 2 + the next row's 0, 1+2), so an odd C wastes no half transform. Between the passes a row
 * holds its coefficients in column blocks (to_blocks), zero from band_x on; the frame is
 * interleaved before the first pass and after the last. */
static void rows(work *w, int dir, float *scratch)
{
    const dct_state *s = w->s;
    int nx = s->nx, C = w->C, T = s->nthreads, npairs = (s->ny + 1) / 2;
    int nb = (w->band + COL_BLOCK - 1) / COL_BLOCK; /* the blocks the column pass filters */
    float *P = scratch, *z = P + align16((size_t)2 * C * nx), *t = z + 2 * align16((size_t)2 * nx); /* t: 2 nx + 2 */
    for (int r = (int)((long)npairs * w->part / T); r < (int)((long)npairs * (w->part + 1) / T); ++r) {
        int nrows = 2 * r + 1 < s->ny ? 2 : 1, m = nrows * C;
        float *f = w->frame + (size_t)2 * r * nx * C;
        for (int y = 0; y < nrows; ++y) {
            float *fy = f + (size_t)y * nx * C, *py = P + (size_t)y * nx * C;
            if (dir == 0)
                deinterleave(nx, C, fy, py);
            else
                from_blocks(nx, C, nb, fy, py);
        }
        for (int i = 0; i < m; i += 2) {
            float *a = P + (size_t)i * nx, *b = i + 1 < m ? a + nx : NULL;
            if (dir == 0)
                dct2_pair(s->row[0], nx, w->band, s->twr, s->twi, a, b, a, b, z, t);
            else
                dct3_pair(s->row[1], nx, s->twr, s->twi, a, b, a, b, z, t);
        }
        for (int y = 0; y < nrows; ++y) {
            float *fy = f + (size_t)y * nx * C, *py = P + (size_t)y * nx * C;
            if (dir == 0)
                to_blocks(nx, C, nb, py, fy);
            else
                interleave(nx, C, py, fy);
        }
    }
}

/* The fused multiplication of filter_pair for 0 < k < n/2 (k < n - k), on planar Z: Z'_k into
 * lr, li and Z'_{n-k} into hr, hi at k. */
static void filter_core(int n, const float *restrict ta, const float *restrict tb, const float *restrict phr,
                        const float *restrict phi, const float *restrict zr, const float *restrict zi,
                        float *restrict lr, float *restrict li, float *restrict hr, float *restrict hi)
{
    int h = (n - 1) / 2;
    for (int k = 1; k <= h; ++k) {
        int j = n - k;
        /* V_a = (ar, ai), V_b = (br, bi) at k */
        float ar = 0.5f * (zr[k] + zr[j]), ai = 0.5f * (zi[k] - zi[j]);
        float br = 0.5f * (zi[k] + zi[j]), bi = 0.5f * (zr[j] - zr[k]);
        float spa = ta[k] + ta[j], sma = ta[k] - ta[j], spb = tb[k] + tb[j], smb = tb[k] - tb[j];
        float pr = phr[k], pi = phi[k];
        /* U = sp V + sm ph conj(V) */
        float uar = spa * ar + sma * (pr * ar + pi * ai), uai = spa * ai + sma * (pi * ar - pr * ai);
        float ubr = spb * br + smb * (pr * br + pi * bi), ubi = spb * bi + smb * (pi * br - pr * bi);
        lr[k] = uar - ubi, li[k] = uai + ubr;
        hr[k] = uar + ubi, hi[k] = ubr - uai;
    }
}

/* The column pass fuses REDFT10, the multiplication and REDFT01 into one complex FFT pair.
 * With V = FFT(v) of the Makhoul order of a real column, q = w_k V_k: C_k = 2 Re q and
 * C_{n-k} = -2 Im q, so U_k = conj(w_k) (T_k C_k - i T_{n-k} C_{n-k}) becomes
 *   U_k = (T_k + T_{n-k}) V_k + (T_k - T_{n-k}) e^{i pi k / n} conj(V_k)      (T_n = T_0),
 * and U_{n-k} = conj(U_k) (u is real). Two columns a, b (their own T) packed as
 * Z = V_a + i V_b: 2 V_a,k = Z_k + conj Z_{n-k}, 2i V_b,k = Z_k - conj Z_{n-k}, and back
 * Z'_k = U_a,k + i U_b,k, Z'_{n-k} = conj U_a,k + i conj U_b,k. z holds the pair's Makhoul
 * order on entry and on return; ta, tb: the columns' factors T_0 .. T_{n-1}; t: 8 n floats
 * of scratch (the FFTs' other side, planar Z, and Z' at k and at n - k for 0 < k < n/2). */
static void filter_pair(const dct_state *s, const float *restrict ta, const float *restrict tb, float *restrict z,
                        float *restrict t)
{
    int n = s->ny, h = (n - 1) / 2; /* 0 < k <= h: k < n - k */
    float *restrict y = t, *restrict zr = y + align16((size_t)2 * n), *restrict zi = zr + n;
    float *restrict lr = zi + n, *restrict li = lr + n, *restrict hr = li + n, *restrict hi = hr + n;
    fftwf_execute_dft(s->col[0], (fftwf_complex *)z, (fftwf_complex *)y);
    split(n, y, zr, zi);
    filter_core(n, ta, tb, s->phr, s->phi, zr, zi, lr, li, hr, hi);
    y[0] *= 2 * ta[0], y[1] *= 2 * tb[0]; /* V_a,0 = Re Z_0, V_b,0 = Im Z_0, both real */
    for (int k = 1; k <= h; ++k) y[2 * k] = lr[k], y[2 * k + 1] = li[k];
    if (n % 2 == 0 && n > 1) y[n] *= 2 * ta[n / 2], y[n + 1] *= 2 * tb[n / 2];
    for (int j = n - h; j < n; ++j) y[2 * j] = hr[n - j], y[2 * j + 1] = hi[n - j];
    fftwf_execute_dft(s->col[1], (fftwf_complex *)y, (fftwf_complex *)z);
}


/* The distance of the scratch's complex columns: a multiple of 64 bytes (the alignment FFTW's
 * plans were made for) plus 64, so that the columns written row by row do not lie a multiple of
 * 4 KiB apart (sharing cache sets: the pass ran 3x slower). */
static size_t col_stride(int ny) { return (size_t)(ny + 7) / 8 * 8 + 8; }

/* Blocks of COL_BLOCK columns, those that start below the band limit. The block's m = bw C
 * real columns (column x0 + i / C, channel i % C: at (i % C) bw + i / C of the block's part of
 * a row, to_blocks) go in consecutive pairs into m/2 complex columns of scratch, already in Makhoul's
 * order, read row by row from the frame and written back the same way: the frame is walked
 * along its rows, and every complex column is filtered where it lies contiguous.
 * tables[c][x * ny + y]: the filter of channel c at (kx = x, ky = y), so a column's factors
 * are contiguous. */
static void columns(work *w, float *scratch)
{
    const dct_state *s = w->s;
    int nx = s->nx, ny = s->ny, C = w->C, T = s->nthreads;
    size_t ld = col_stride(ny);
    fftwf_complex *zs = (fftwf_complex *)scratch;
    float *t = scratch + align16((size_t)2 * ld * ((COL_BLOCK * C + 1) / 2));
    size_t off[COL_BLOCK * 16];
    int nblocks = (w->band + COL_BLOCK - 1) / COL_BLOCK;
    for (int b = (int)((long)nblocks * w->part / T); b < (int)((long)nblocks * (w->part + 1) / T); ++b) {
        int x0 = b * COL_BLOCK, bw = nx - x0 < COL_BLOCK ? nx - x0 : COL_BLOCK, m = bw * C, np = (m + 1) / 2;
        for (int i = 0; i < m; ++i) off[i] = (size_t)(i % C) * bw + i / C;
        for (int y = 0; y < ny; ++y) {
            const float *f = w->frame + ((size_t)y * nx + x0) * C;
            size_t pos = y % 2 ? (size_t)(ny - 1 - y / 2) : (size_t)(y / 2);
            if (y + PREFETCH_ROWS < ny)
                for (int i = 0; i < m; i += 16) PREFETCH(f + (size_t)PREFETCH_ROWS * nx * C + i);
            for (int p = 0; p < m / 2; ++p) zs[p * ld + pos][0] = f[off[2 * p]], zs[p * ld + pos][1] = f[off[2 * p + 1]];
            if (m % 2) zs[(np - 1) * ld + pos][0] = f[off[m - 1]], zs[(np - 1) * ld + pos][1] = 0.0f;
        }
        for (int p = 0; p < np; ++p) {
            int i = 2 * p;
            const float *ta = w->tables[i % C] + (size_t)(x0 + i / C) * ny;
            const float *tb = i + 1 < m ? w->tables[(i + 1) % C] + (size_t)(x0 + (i + 1) / C) * ny : ta;
            filter_pair(s, ta, tb, (float *)(zs + p * ld), t);
        }
        for (int y = 0; y < ny; ++y) {
            float *f = w->frame + ((size_t)y * nx + x0) * C;
            size_t pos = y % 2 ? (size_t)(ny - 1 - y / 2) : (size_t)(y / 2);
            for (int p = 0; p < m / 2; ++p) f[off[2 * p]] = zs[p * ld + pos][0], f[off[2 * p + 1]] = zs[p * ld + pos][1];
            if (m % 2) f[off[m - 1]] = zs[(np - 1) * ld + pos][0];
        }
    }
}

/* Scratch per thread, in floats: the rows' (a row pair's C planar sequences, z, and 2 nx of
 * planar temporaries) or a column block's ((COL_BLOCK C + 1) / 2 complex columns and 6 ny of
 * planar temporaries). */
static size_t scratch_floats(int ny, int nx, int C)
{
    size_t r = align16((size_t)2 * C * nx) + 2 * align16((size_t)2 * nx) + align16((size_t)2 * nx + 2);
    size_t c = align16((size_t)2 * col_stride(ny) * ((COL_BLOCK * C + 1) / 2)) + align16((size_t)2 * ny) +
               align16((size_t)6 * ny);
    return r > c ? r : c;
}

static void *run_part(void *arg)
{
    work *w = arg;
    float *z = w->s->scratch + (size_t)w->part * w->s->per_thread;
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
    /* scratch per thread (scratch_floats); made here (the callbacks cannot fail), grown after
     * the queued filters finish */
    size_t need = scratch_floats(s->ny, s->nx, channels);
    if (need > s->per_thread) {
        clFinish(ctx->queue);
        fftwf_free(s->scratch);
        s->per_thread = 0;
        if (!(s->scratch = fftwf_malloc(sizeof(float) * need * (size_t)s->nthreads)))
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur DCT scratch, %zu bytes)",
                              sizeof(float) * need * (size_t)s->nthreads);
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
