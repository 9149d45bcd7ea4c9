/* blur = TURB_BLUR_RANDOM, per frame on the host (docs/blur.md): the host copy of
 * the layered (or per-patch) phase screens and each patch's PSF, threads over the
 * patches (the generator and the FFT: blur_random_rng.c). The model and the device
 * side are in blur_random.c; screens that move with the wind in blur_random_flow.c. */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur_random_internal.h"

/* unit: an independent sub-stream (one screen) of frame `index`. */
static void rng_init(rng *g, uint64_t seed, int64_t index, uint32_t unit)
{
    turb__rb_rng_init(g, seed, (RB_STREAM_TAG << 32) ^ (uint64_t)index, unit);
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

/* Patch pi's phase (and PSF) of frame (seed, index) at time index + u, with thread t's buffers. Mode B: patches 2m
 * and 2m + 1 share one complex screen, drawn at 2m, so a thread takes whole pairs in order. */
static void patch_psf(turb__blur_random *r, rb_thread *t, uint64_t seed, int64_t index, double u, int raw, int pi,
                      float *psfs, float *phases)
{
    int B = r->B, N = r->N, M = r->M, s = r->s;
    size_t NN = (size_t)N * N;
    double cx = 0.5 * (B - 1);
    double *ph = t->phase;
    memset(ph, 0, sizeof(double) * (size_t)B * B);
    if (r->wind) {
        turb__rbf_phase(r, t, seed, index, u, pi, ph);
    } else if (r->keyed) {
        turb__rbk_phase(r, t, seed, index, 0, pi, ph); /* layer-keyed screens shared by the patches */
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
    if (r->raw_out) { /* the device's input (blur_random_device.c), beside what the caller asked */
        float *o = r->raw_out + (size_t)pi * B * B;
        for (int i = 0; i < B * B; ++i) o[i] = r->mask[i] ? (float)ph[i] : 0.0f;
    }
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
    turb__rb_fft2_part(w, N, &r->tabN, -1, t->col, B, NULL, 0); /* rows >= B are 0 */
    for (size_t i = 0; i < NN; ++i) w[2 * i] = w[2 * i] * w[2 * i] + w[2 * i + 1] * w[2 * i + 1], w[2 * i + 1] = 0;
    turb__rb_fft2_part(w, N, &r->tabN, -1, t->col, N, r->lagcols, r->nlagcols); /* only the columns of lags s k */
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
    double u;
    int raw, p0, p1;
    float *psfs, *phases;
} rb_job;

static void *patch_range(void *arg)
{
    rb_job *j = arg;
    for (int pi = j->p0; pi < j->p1; ++pi) patch_psf(j->r, j->t, j->seed, j->index, j->u, j->raw, pi, j->psfs, j->phases);
    return NULL;
}

/* Frame (seed, index) at time index + u: every patch's PSF into psfs (P x M x M, centred) and, if
 * wanted, phases. The patches are split over r->nt threads (whole pairs each); the bits do not depend
 * on it. */
turb_status turb__rb_frame_psfs(turb__blur_random *r, uint64_t seed, int64_t index, double u, int raw, float *psfs,
                                float *phases)
{
    /* layered screens, drawn once per frame (with wind: once per epoch) */
    if (r->wind) turb__rbf_frame(r, seed, index, u);
    else if (r->nl && !r->keyed)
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
        jobs[k] = (rb_job){r, &r->tb[k], seed, index, u, raw, a, b < r->P ? b : r->P, psfs, phases};
        if (k > 0) started[k] = pthread_create(&th[k], NULL, patch_range, &jobs[k]) == 0;
    }
    if (nt > 0) patch_range(&jobs[0]);
    for (int k = 1; k < nt; ++k) {
        if (started[k]) pthread_join(th[k], NULL);
        else patch_range(&jobs[k]); /* no thread: do it here */
    }
    return TURB_OK;
}