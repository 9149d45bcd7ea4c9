/* blur = TURB_BLUR_RANDOM, per frame on the host (docs/blur.md): the host copy of
 * the library's Philox generator, a radix-2 complex FFT for the small screens and
 * pupil fields, the layered (or per-patch) phase screens, and each patch's PSF,
 * threads over the patches. The model and the device side are in blur_random.c. */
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

/* unit: an independent sub-stream (one screen) of frame `index`. */
static void rng_init(rng *g, uint64_t seed, int64_t index, uint32_t unit)
{
    turb__rb_rng_init(g, seed, (RB_STREAM_TAG << 32) ^ (uint64_t)index, unit);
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

/* ------------------------------------------------------------------- FFT */


int turb__rb_tab_init(fft_table *t, int n)
{
    t->n = n, t->tw = malloc(sizeof(double) * (size_t)n);
    if (!t->tw) return 0;
    for (int k = 0; k < n / 2; ++k) t->tw[2 * k] = cos(-2 * TURB_PI * k / n), t->tw[2 * k + 1] = sin(-2 * TURB_PI * k / n);
    return 1;
}

/* In-place radix-2 transform of n complex points a[i*stride]; sign -1 forward (e^-i), +1 inverse (unnormalised). */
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
static void fft2_part(double *a, int n, const fft_table *t, int sign, double *col, int rows, const int *cols,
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
    fft2_part(a, n, t, sign, col, n, NULL, 0);
}

int turb__rb_pow2_at_least(int n)
{
    int m = 1;
    while (m < n) m *= 2;
    return m;
}


/* One complex screen of side n into z (n x n complex): real and imaginary parts are independent
 * Kolmogorov screens with Fried parameter r0 [m] at spacing dx [m] (header). */
static void make_screen(double *z, int n, const screen_spec *sc, double *col, rng *g)
{
    double dx = sc->dx, df = 1 / (n * dx);
    for (size_t i = 0; i < (size_t)n * n; ++i) {
        double a = sc->amp[i], g1 = turb__rb_gauss(g), g2 = turb__rb_gauss(g);
        z[2 * i] = a * g1, z[2 * i + 1] = a * g2;
    }
    turb__rb_fft2(z, n, &sc->tab, +1, col);
    /* subharmonics: levels p = 1..3, frequencies (a, b) df / 3^p, (a, b) in {-1, 0, 1}^2 \ (0, 0) */
    double *ex = malloc(sizeof(double) * 4 * n);
    if (!ex) return;
    for (int lev = 1; lev <= 3; ++lev) {
        double dfp = df / pow(3, lev);
        for (int b = -1; b <= 1; ++b)
            for (int a = -1; a <= 1; ++a) {
                if (!a && !b) continue;
                double amp = sc->sh[lev - 1][(b + 1) * 3 + a + 1];
                double cr = amp * turb__rb_gauss(g), ci = amp * turb__rb_gauss(g);
                for (int i = 0; i < n; ++i) {
                    double px = 2 * TURB_PI * a * dfp * i * dx, py = 2 * TURB_PI * b * dfp * i * dx;
                    ex[2 * i] = cos(px), ex[2 * i + 1] = sin(px), ex[2 * n + 2 * i] = cos(py),
                              ex[2 * n + 2 * i + 1] = sin(py);
                }
                for (int y = 0; y < sc->used; ++y) {
                    double yr = ex[2 * n + 2 * y], yi = ex[2 * n + 2 * y + 1];
                    double wr = cr * yr - ci * yi, wi = cr * yi + ci * yr;
                    double *row = z + 2 * (size_t)y * n;
                    for (int x = 0; x < sc->used; ++x) {
                        double xr = ex[2 * x], xi = ex[2 * x + 1];
                        row[2 * x] += wr * xr - wi * xi, row[2 * x + 1] += wr * xi + wi * xr;
                    }
                }
            }
    }
    free(ex);
}

/* Frame (seed, index): every patch's PSF into psfs (P x M x M, centred) and, if wanted, phases. */
/* Patch pi's phase (and PSF) of frame (seed, index), with thread t's buffers. Mode B: patches 2m
 * and 2m + 1 share one complex screen, drawn at 2m, so a thread takes whole pairs in order. */
static void patch_psf(turb__blur_random *r, rb_thread *t, uint64_t seed, int64_t index, int raw, int pi, float *psfs,
                      float *phases)
{
    int B = r->B, N = r->N, M = r->M, s = r->s;
    size_t NN = (size_t)N * N;
    double cx = 0.5 * (B - 1);
    double *ph = t->phase;
    memset(ph, 0, sizeof(double) * (size_t)B * B);
    if (r->wind) {
        turb__rbf_phase(r, t->scr, t->col, seed, index, pi, ph);
    } else if (r->nl) {
        size_t stride = (size_t)r->info.screen_side * r->info.screen_side;
        for (int j = 0; j < r->nl; ++j) {
            int si = j / 2, part = j % 2, n = r->scr[si].side;
            const double *z = r->scrbuf + 2 * si * stride;
            int oy = r->off[2 * (pi * r->nl + j)], ox = r->off[2 * (pi * r->nl + j) + 1];
            for (int y = 0; y < B; ++y)
                for (int x = 0; x < B; ++x)
                    ph[y * B + x] += z[2 * ((size_t)((oy + y) % n) * n + (ox + x) % n) + part];
        }
    } else if (r->n_screens) {
        /* independent screens: patches 2m and 2m + 1 share one complex screen */
        int n = r->scr[0].side, part = pi % 2;
        if (part == 0) {
            rng g;
            rng_init(&g, seed, index, (uint32_t)(pi / 2));
            make_screen(t->scr, n, &r->scr[0], t->col, &g);
        }
        for (int y = 0; y < B; ++y)
            for (int x = 0; x < B; ++x) ph[y * B + x] = t->scr[2 * ((size_t)y * n + x) + part];
    }
    /* piston and Z-tilt: least squares over the (symmetric) pupil, where 1, X, Y are orthogonal */
    double s0 = 0, s1 = 0, s2 = 0;
    for (int y = 0; y < B; ++y)
        for (int x = 0; x < B; ++x)
            if (r->mask[y * B + x]) {
                double v = ph[y * B + x];
                s0 += v, s1 += v * (x - cx), s2 += v * (y - cx);
            }
    double c0 = s0 / r->np, ax = s1 / r->sx2, ay = s2 / r->sy2;
    if (phases) {
        float *o = phases + (size_t)pi * B * B;
        for (int y = 0; y < B; ++y)
            for (int x = 0; x < B; ++x)
                o[y * B + x] = !r->mask[y * B + x] ? 0.0f
                               : raw              ? (float)ph[y * B + x]
                                                  : (float)(ph[y * B + x] - c0 - ax * (x - cx) - ay * (y - cx));
    }
    if (!psfs) return;
    /* field P exp(i phi) in the corner of the N x N grid; |F|^2; its transform: N^2 c(-j) */
    double *w = t->work;
    memset(w, 0, sizeof(double) * 2 * NN);
    for (int y = 0; y < B; ++y)
        for (int x = 0; x < B; ++x)
            if (r->mask[y * B + x]) {
                double v = ph[y * B + x] - c0 - ax * (x - cx) - ay * (y - cx);
                w[2 * ((size_t)y * N + x)] = cos(v), w[2 * ((size_t)y * N + x) + 1] = sin(v);
            }
    fft2_part(w, N, &r->tabN, -1, t->col, B, NULL, 0); /* rows >= B are 0 */
    for (size_t i = 0; i < NN; ++i) w[2 * i] = w[2 * i] * w[2 * i] + w[2 * i + 1] * w[2 * i + 1], w[2 * i + 1] = 0;
    fft2_part(w, N, &r->tabN, -1, t->col, N, r->lagcols, r->nlagcols); /* only the columns of lags s k */
    double g0 = w[0];
    /* O(k) = G(s k) / G(0), times C(k); beyond the autocorrelation's support B: 0 */
    double *tmp = t->tmp;
    for (int ky = 0; ky < M; ++ky)
        for (int kx = 0; kx < M; ++kx) {
            int ry = s * turb__wrap(ky, M), rx = s * turb__wrap(kx, M);
            double C = r->corr[(size_t)ky * M + kx], vr = 0, vi = 0;
            if (C != 0 && abs(rx) < B && abs(ry) < B) {
                size_t j = (size_t)((ry + N) % N) * N + (rx + N) % N;
                vr = C * w[2 * j] / g0, vi = C * w[2 * j + 1] / g0;
            }
            tmp[2 * ((size_t)ky * M + kx)] = vr, tmp[2 * ((size_t)ky * M + kx) + 1] = vi;
        }
    turb__rb_fft2(tmp, M, &r->tabM, +1, t->col);
    float *o = psfs + (size_t)pi * M * M;
    for (int v = 0; v < M; ++v)
        for (int u = 0; u < M; ++u) {
            int iu = (u - M / 2 + M) % M, iv = (v - M / 2 + M) % M;
            o[v * M + u] = (float)(tmp[2 * ((size_t)iv * M + iu)] / ((double)M * M));
        }
}

typedef struct {
    turb__blur_random *r;
    rb_thread *t;
    uint64_t seed;
    int64_t index;
    int raw, p0, p1;
    float *psfs, *phases;
} rb_job;

static void *patch_range(void *arg)
{
    rb_job *j = arg;
    for (int pi = j->p0; pi < j->p1; ++pi) patch_psf(j->r, j->t, j->seed, j->index, j->raw, pi, j->psfs, j->phases);
    return NULL;
}

/* Frame (seed, index): every patch's PSF into psfs (P x M x M, centred) and, if wanted, phases.
 * The patches are split over r->nt threads (whole pairs each); the bits do not depend on it. */
turb_status turb__rb_frame_psfs(turb__blur_random *r, uint64_t seed, int64_t index, int raw, float *psfs, float *phases)
{
    /* layered screens, drawn once per frame (with wind: once per epoch) */
    if (r->wind) turb__rbf_frame(r, seed, index);
    else if (r->nl)
        for (int i = 0; i < r->n_screens; ++i) {
            rng g;
            rng_init(&g, seed, index, (uint32_t)i);
            int n = r->scr[i].side;
            make_screen(r->scrbuf + 2 * (size_t)i * r->info.screen_side * r->info.screen_side, n, &r->scr[i],
                        r->tb[0].col, &g);
        }
    int pairs = (r->P + 1) / 2, nt = r->nt < pairs ? r->nt : pairs;
    rb_job jobs[RB_MAX_THREADS];
    pthread_t th[RB_MAX_THREADS];
    int started[RB_MAX_THREADS] = {0};
    for (int k = 0; k < nt; ++k) {
        int a = 2 * (pairs * k / nt), b = 2 * (pairs * (k + 1) / nt);
        jobs[k] = (rb_job){r, &r->tb[k], seed, index, raw, a, b < r->P ? b : r->P, psfs, phases};
        if (k > 0) started[k] = pthread_create(&th[k], NULL, patch_range, &jobs[k]) == 0;
    }
    if (nt > 0) patch_range(&jobs[0]);
    for (int k = 1; k < nt; ++k) {
        if (started[k]) pthread_join(th[k], NULL);
        else patch_range(&jobs[k]); /* no thread: do it here */
    }
    return TURB_OK;
}