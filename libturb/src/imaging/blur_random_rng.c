/* blur = TURB_BLUR_RANDOM's host tools (docs/blur.md), used by blur_random.c,
 * blur_random_psf.c and blur_random_flow.c: the host copy of the library's Philox
 * generator, a radix-2 complex FFT for the small screens and pupil fields, and Cn^2
 * along the path. */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur_random_internal.h"

/* ------------------------------------------------------------ Philox (host) */

/* Philox4x32-10 as kernels/noise.cl (Salmon et al., SC'11): key (seed_lo, seed_hi),
 * counter (block_lo, block_hi, stream_lo, stream_hi). */
static void philox(uint32_t c[4], uint64_t seed)
{
    uint32_t k0 = (uint32_t)seed, k1 = (uint32_t)(seed >> 32);
    for (int r = 0; r < 10; ++r) {
        if (r) k0 += 0x9E3779B9u, k1 += 0xBB67AE85u;
        uint64_t p0 = (uint64_t)0xD2511F53u * c[0], p1 = (uint64_t)0xCD9E8D57u * c[2];
        uint32_t n0 = (uint32_t)(p1 >> 32) ^ c[1] ^ k0, n1 = (uint32_t)p1, n2 = (uint32_t)(p0 >> 32) ^ c[3] ^ k1,
                 n3 = (uint32_t)p0;
        c[0] = n0, c[1] = n1, c[2] = n2, c[3] = n3;
    }
}


/* unit: an independent sub-stream (one screen) of a stream. */
void turb__rb_rng_init(rng *g, uint64_t seed, uint64_t stream, uint32_t unit)
{
    g->seed = seed, g->stream = stream;
    g->block = (uint64_t)unit << 40, g->pos = 4;
}

double turb__rb_gauss(rng *g)
{
    if (g->pos == 4) {
        uint32_t c[4] = {(uint32_t)g->block, (uint32_t)(g->block >> 32), (uint32_t)g->stream,
                         (uint32_t)(g->stream >> 32)};
        g->block++;
        philox(c, g->seed);
        /* u in (0, 1), exact in float; Box-Muller in float (log and sincos were half the PSF time) */
        for (int i = 0; i < 2; ++i) {
            float u1 = (float)(c[2 * i] >> 8) * 0x1p-24f + 0x1p-25f, u2 = (float)(c[2 * i + 1] >> 8) * 0x1p-24f + 0x1p-25f;
            float rr = sqrtf(-2.0f * logf(u1)), a = 6.28318530717958648f * u2;
            g->v[2 * i] = rr * cosf(a), g->v[2 * i + 1] = rr * sinf(a);
        }
        g->pos = 0;
    }
    return g->v[g->pos++];
}

void turb__rb_normals4(uint64_t seed, uint32_t c0, uint32_t c1, uint32_t c2, uint32_t c3, double v[4])
{
    uint32_t c[4] = {c0, c1, c2, c3};
    philox(c, seed);
    for (int i = 0; i < 2; ++i) {
        float u1 = (float)(c[2 * i] >> 8) * 0x1p-24f + 0x1p-25f, u2 = (float)(c[2 * i + 1] >> 8) * 0x1p-24f + 0x1p-25f;
        float rr = sqrtf(-2.0f * logf(u1)), a = 6.28318530717958648f * u2;
        v[2 * i] = rr * cosf(a), v[2 * i + 1] = rr * sinf(a);
    }
}

/* ------------------------------------------------------------------- FFT */


int turb__rb_tab_init(fft_table *t, int n)
{
    t->n = n, t->tw = malloc(sizeof(double) * (size_t)n);
    if (!t->tw) return 0;
    for (int k = 0; k < n / 2; ++k) t->tw[2 * k] = cos(-2 * TURB_PI * k / n), t->tw[2 * k + 1] = sin(-2 * TURB_PI * k / n);
    return 1;
}

/* In-place radix-2 transform of n complex points a[i*stride], unnormalised, kernel e^{-sign i 2 pi jk/n}: the table
 * holds e^{-i 2 pi k/n} and sign multiplies its imaginary part, so sign -1 takes e^{+i}, +1 e^{-i}. */
static void fft1(double *a, int n, int stride, const fft_table *t, int sign)
{
    for (int i = 1, j = 0; i < n; ++i) {
        int bit = n >> 1;
        for (; j & bit; bit >>= 1) j ^= bit;
        j ^= bit;
        if (i < j) {
            double *p = a + 2 * (size_t)i * stride, *q = a + 2 * (size_t)j * stride, t0 = p[0], t1 = p[1];
            p[0] = q[0], p[1] = q[1], q[0] = t0, q[1] = t1;
        }
    }
    for (int len = 2; len <= n; len <<= 1) {
        int step = n / len;
        for (int i = 0; i < n; i += len)
            for (int k = 0; k < len / 2; ++k) {
                double wr = t->tw[2 * k * step], wi = sign * t->tw[2 * k * step + 1];
                double *u = a + 2 * (size_t)(i + k) * stride, *v = a + 2 * (size_t)(i + k + len / 2) * stride;
                double xr = v[0] * wr - v[1] * wi, xi = v[0] * wi + v[1] * wr;
                v[0] = u[0] - xr, v[1] = u[1] - xi;
                u[0] += xr, u[1] += xi;
            }
    }
}

/* n x n complex, rows then columns (a column is copied out for locality). Only rows < rows are
 * transformed (the rest must be 0), and, if cols is not NULL, only the ncols columns listed
 * (the others are left half done). */
void turb__rb_fft2_part(double *a, int n, const fft_table *t, int sign, double *col, int rows, const int *cols,
                      int ncols)
{
    for (int y = 0; y < rows; ++y) fft1(a + 2 * (size_t)y * n, n, 1, t, sign);
    for (int i = 0; i < (cols ? ncols : n); ++i) {
        int x = cols ? cols[i] : i;
        for (int y = 0; y < n; ++y) col[2 * y] = a[2 * ((size_t)y * n + x)], col[2 * y + 1] = a[2 * ((size_t)y * n + x) + 1];
        fft1(col, n, 1, t, sign);
        for (int y = 0; y < n; ++y) a[2 * ((size_t)y * n + x)] = col[2 * y], a[2 * ((size_t)y * n + x) + 1] = col[2 * y + 1];
    }
}

void turb__rb_fft2(double *a, int n, const fft_table *t, int sign, double *col)
{
    turb__rb_fft2_part(a, n, t, sign, col, n, NULL, 0);
}

int turb__rb_pow2_at_least(int n)
{
    int m = 1;
    while (m < n) m *= 2;
    return m;
}

/* round(d (t + u)) as a whole sample count; beyond 2^62 samples reduced (deterministic, finite). */
int64_t turb__rb_shift(double d, int64_t t, double u)
{
    double D = d * (double)t;
    if (u != 0) D += d * u;
    if (!(fabs(D) < 0x1p62)) D = fmod(D, 0x1p62);
    return (int64_t)llround(D);
}
