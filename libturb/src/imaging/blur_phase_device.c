/* blur = TURB_BLUR_RANDOM: the patches' raw pupil phases made on the device (kernels/blur_phase.cl;
 * docs/blur.md "Phases on the device"), into the phase buffer that blur_random_device.c's PSF
 * kernels read, so that a frame of independent patch screens needs no host pass: per frame only
 * launches, whose scalar arguments (the frame's stream, epochs, crossfade weights and the layers'
 * whole-sample shifts) the host computes as blur_random_psf.c / blur_random_keyed.c do.
 *
 * Two of the phase models (blur_random.c) run here; the layered screens shared by the patches stay
 * on the host (their per-frame cost is one set of screens, not P of them):
 * - independent screens without wind: one complex screen of side n per pair of patches, the
 *   normals of make_screen's stream in a kernel, a batched forward FFT of n x n, the subharmonics
 *   (coefficients from the same stream, a table of their row and column factors);
 * - position-keyed screens with wind: per complex screen (two layers) and epoch, the keyed noise
 *   of every patch's window, a batched backward FFT of G x G, x K, a forward FFT, the window
 *   weighted into the phases.
 * Chunks of patches (pairs) hold at most RBP_CHUNK_BYTES of grids. Float32; the FFTs through the
 * FFT layer (FFTW on a CPU device, clFFT elsewhere), the host's directions. */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur_random_internal.h"
#include "imaging/blur_phase_device.h"
#include "fft/fft.h"

#include <math.h>

#define RBP_CHUNK_BYTES ((size_t)64 << 20)
#define RB_KEYED_TAG 0x426Bu /* blur_random_keyed.c's "Bk" */
#define RB_LAYER_TAG 0x424Cu /* blur_random_keyed.c's "BL" (layer-keyed screens) */

enum { RBP_PAIRS = 1, RBP_KEYED = 2 };

struct turb__rb_phase_device {
    int mode, G, nb, nchunks, units; /* grid side, units (pairs or patches) per chunk, chunks, units */
    int layer_keyed;                 /* keyed screens shared by the patches (no wind), else per patch */
    size_t bytes;                    /* device memory held */
    cl_mem grid, amp, sh, rot, coef, etab, off, kern[RB_MAX_LAYERS / 2];
    turb__fft_many *fft;
    cl_kernel k_noise, k_sub, k_cut, k_filter, k_add;
};

void turb__rbp_destroy(turb__rb_phase_device *d)
{
    if (!d) return;
    turb__fft_many_destroy(d->fft);
    cl_mem m[] = {d->grid, d->amp, d->sh, d->rot, d->coef, d->etab, d->off};
    for (size_t i = 0; i < sizeof m / sizeof *m; ++i)
        if (m[i]) clReleaseMemObject(m[i]);
    for (int i = 0; i < RB_MAX_LAYERS / 2; ++i)
        if (d->kern[i]) clReleaseMemObject(d->kern[i]);
    cl_kernel k[] = {d->k_noise, d->k_sub, d->k_cut, d->k_filter, d->k_add};
    for (size_t i = 0; i < sizeof k / sizeof *k; ++i)
        if (k[i]) clReleaseKernel(k[i]);
    free(d);
}

/* A read-only copy of n doubles as floats. */
static cl_mem floats(turb__blur_random *r, const double *v, size_t n, turb_status *st, const char *what)
{
    if (*st != TURB_OK) return NULL;
    float *f = malloc(sizeof(float) * (n ? n : 1));
    if (!f) {
        *st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: %s)", what);
        return NULL;
    }
    for (size_t i = 0; i < n; ++i) f[i] = (float)v[i];
    cl_int err;
    cl_mem m = turb__create_buffer(r->ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(float) * n, f, &err);
    free(f);
    if (err != CL_SUCCESS) *st = turb__cl_fail(err, "clCreateBuffer (blur random phases)");
    return m;
}

turb_status turb__rbp_create(turb__blur_random *r, turb__rb_phase_device **out, char *why, size_t why_size)
{
    *out = NULL;
    why[0] = 0;
    int mode = r->keyed ? RBP_KEYED : (!r->nl && !r->wind && r->n_screens == 1) ? RBP_PAIRS : 0;
    if (!mode) {
        snprintf(why, why_size, "%s", r->nl ? "layered screens shared by the patches" : "no phase");
        return TURB_ERR_UNSUPPORTED;
    }
    int G = r->scr[0].side, B = r->B;
    for (int i = 1; i < r->n_screens; ++i)
        if (r->scr[i].side != G) {
            snprintf(why, why_size, "screens of different sides");
            return TURB_ERR_UNSUPPORTED;
        }
    turb__rb_phase_device *d = calloc(1, sizeof *d);
    if (!d) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: device phases)");
    d->mode = mode, d->G = G, d->layer_keyed = r->keyed && !r->wind;
    d->units = mode == RBP_PAIRS ? (r->P + 1) / 2 : r->P;
    size_t grid = sizeof(float) * 2 * (size_t)G * G;
    size_t cap = RBP_CHUNK_BYTES < r->ctx->max_alloc ? RBP_CHUNK_BYTES : (size_t)r->ctx->max_alloc;
    int most = (int)(cap / grid) < 1 ? 1 : (int)(cap / grid);
    d->nchunks = (d->units + most - 1) / most;
    d->nb = (d->units + d->nchunks - 1) / d->nchunks;
    turb_status st = TURB_OK;
    cl_int err;
    d->grid = turb__create_buffer(r->ctx->context, CL_MEM_READ_WRITE, grid * d->nb, NULL, &err);
    if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (blur random phase screens)");
    if (mode == RBP_PAIRS) {
        const screen_spec *sc = &r->scr[0];
        /* the amplitudes in make_screen's order, the turns to the pupil's centre c and the table of
         * exp(2 pi i (k - c) / (n 3^p)) - 1 = (-2 sin^2(h / 2), sin h) (kernels/blur_phase.cl) */
        double sh[24], rot[48], c = 0.5 * (B - 1), *et = malloc(sizeof(double) * 6 * (size_t)B);
        for (int lev = 0, q = 0; lev < 3; ++lev) {
            double per = (double)G * (lev == 0 ? 3 : lev == 1 ? 9 : 27);
            for (int i = 0; i < 9; ++i) {
                int a = i % 3 - 1, b = i / 3 - 1;
                if (!a && !b) continue;
                double h = 2 * TURB_PI * (a + b) * c / per;
                sh[q] = sc->sh[lev][i], rot[2 * q] = cos(h), rot[2 * q + 1] = sin(h), ++q;
            }
            for (int k = 0; et && k < B; ++k) {
                double h = 2 * TURB_PI * (k - c) / per, s2 = sin(0.5 * h);
                et[2 * (lev * B + k)] = -2 * s2 * s2, et[2 * (lev * B + k) + 1] = sin(h);
            }
        }
        if (!et && st == TURB_OK) st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: device phases)");
        d->rot = floats(r, rot, 48, &st, "subharmonic turns");
        d->amp = floats(r, sc->amp, (size_t)G * G, &st, "screen amplitudes");
        d->sh = floats(r, sh, 24, &st, "subharmonic amplitudes");
        d->etab = floats(r, et, 6 * (size_t)B, &st, "subharmonic factors");
        free(et);
        if (st == TURB_OK) {
            d->coef = turb__create_buffer(r->ctx->context, CL_MEM_READ_WRITE, sizeof(float) * 2 * 24 * (size_t)d->nb,
                                          NULL, &err);
            if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (blur random subharmonics)");
        }
    } else {
        for (int i = 0; i < r->n_screens; ++i) d->kern[i] = floats(r, r->scr[i].kern, (size_t)G * G, &st, "kernel");
        /* layer-keyed screens: each patch's footprint offsets (blur_random_keyed.c); else one unused int */
        size_t no = r->nl ? 2 * (size_t)r->P * r->nl : 1;
        int zero = 0;
        d->off = turb__create_buffer(r->ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(int) * no,
                                     r->nl ? (void *)r->off : (void *)&zero, &err);
        if (err != CL_SUCCESS && st == TURB_OK) st = turb__cl_fail(err, "clCreateBuffer (blur random layer offsets)");
    }
    if (st == TURB_OK) st = turb__fft_many_create(r->ctx, G, G, d->nb, &d->fft);
    d->bytes = grid * d->nb + sizeof(float) * (size_t)G * G * (mode == RBP_PAIRS ? 1 : r->n_screens);
    const char *pn[] = {"blur_phase_pairs_noise", "blur_phase_pairs_sub", "blur_phase_pairs_cut"};
    const char *kn[] = {"blur_phase_keyed_noise", "blur_phase_keyed_filter", "blur_phase_keyed_add"};
    cl_kernel *pk[] = {&d->k_noise, &d->k_sub, &d->k_cut}, *kk[] = {&d->k_noise, &d->k_filter, &d->k_add};
    for (int i = 0; i < 3 && st == TURB_OK; ++i)
        st = turb__kernel_create(r->ctx, "noise.cl+blur_phase.cl", mode == RBP_PAIRS ? pn[i] : kn[i], "",
                                 mode == RBP_PAIRS ? pk[i] : kk[i]);
    if (st != TURB_OK) {
        turb__rbp_destroy(d);
        return st;
    }
    *out = d;
    return TURB_OK;
}

static turb_status pairs(turb__blur_random *r, turb__rb_phase_device *d, uint64_t seed, int64_t index, cl_mem mask,
                         cl_mem phase)
{
    cl_command_queue q = r->ctx->queue;
    uint64_t stream = (RB_STREAM_TAG << 32) ^ (uint64_t)index; /* blur_random_psf.c's rng_init */
    cl_uint k0 = (cl_uint)seed, k1 = (cl_uint)(seed >> 32), s0 = (cl_uint)stream, s1 = (cl_uint)(stream >> 32);
    cl_int n = d->G, np = d->units, cB = r->B, cP = r->P, nb = d->nb;
    turb_status st;
    for (int c = 0; c < d->nchunks; ++c) {
        cl_int m0 = c * d->nb;
        size_t gn[3] = {(size_t)n / 8, (size_t)n, (size_t)d->nb}, gs[1] = {24 * (size_t)d->nb},
               gc[3] = {(size_t)cB, (size_t)cB, 2 * (size_t)d->nb};
        if ((st = TURB_LAUNCH(q, d->k_noise, 3, gn, TURB_ARG(n), TURB_ARG(np), TURB_ARG(m0), TURB_ARG(k0), TURB_ARG(k1),
                              TURB_ARG(s0), TURB_ARG(s1), TURB_ARG(d->amp), TURB_ARG(d->grid))) ||
            (st = TURB_LAUNCH(q, d->k_sub, 1, gs, TURB_ARG(n), TURB_ARG(np), TURB_ARG(m0), TURB_ARG(nb), TURB_ARG(k0), TURB_ARG(k1),
                              TURB_ARG(s0), TURB_ARG(s1), TURB_ARG(d->sh), TURB_ARG(d->rot), TURB_ARG(d->coef))) ||
            (st = turb__fft_many_enqueue(d->fft, d->grid, TURB_FFT_FORWARD)) || /* make_screen: sign +1, e^-i */
            (st = TURB_LAUNCH(q, d->k_cut, 3, gc, TURB_ARG(n), TURB_ARG(cB), TURB_ARG(cP), TURB_ARG(m0),
                              TURB_ARG(d->grid), TURB_ARG(d->coef), TURB_ARG(d->etab), TURB_ARG(mask), TURB_ARG(phase))))
            return st;
    }
    return TURB_OK;
}

static turb_status keyed(turb__blur_random *r, turb__rb_phase_device *d, uint64_t seed, int64_t index, double u,
                         cl_mem mask, cl_mem phase)
{
    cl_command_queue q = r->ctx->queue;
    cl_int G = d->G, B = r->B, R = (G - B) / 2, w = B + 2 * R, P = r->P;
    double GG = (double)G * G;
    cl_uint k0 = (cl_uint)seed, k1 = (cl_uint)(seed >> 32);
    cl_int first = 1, nl = r->nl, nlay = r->wind ? r->wl : r->nl; /* nl: layer-keyed screens (no wind) */
    cl_uint pm = r->nl ? 0u : ~0u, tag = r->nl ? RB_LAYER_TAG : RB_KEYED_TAG;
    turb_status st;
    for (int i = 0; i < r->n_screens; ++i) {
        cl_int ja = 2 * i, jb = 2 * i + 1;
        cl_int hb = jb < nlay;
        int64_t e0;
        double wt[2];
        turb__crossfade_at(r->T[i], index, u, &e0, wt); /* blur_random_keyed.c: epochs and the crossfade */
        cl_long Y0a = -turb__rb_shift(r->d[ja][0], index, u) - R, X0a = -turb__rb_shift(r->d[ja][1], index, u) - R;
        cl_long Y0b = hb ? -turb__rb_shift(r->d[jb][0], index, u) - R : 0,
                X0b = hb ? -turb__rb_shift(r->d[jb][1], index, u) - R : 0;
        cl_uint c3a = (tag << 16) ^ ((cl_uint)ja << 10), c3b = (tag << 16) ^ ((cl_uint)jb << 10);
        for (int ep = 0; ep < 2; ++ep) {
            if (wt[ep] == 0) continue;
            int64_t e = e0 + ep;
            cl_uint c2 = (uint32_t)(uint64_t)e ^ (uint32_t)((uint64_t)e >> 32) * 0x9E3779B9u;
            cl_float wa = (cl_float)(wt[ep] * r->scale[ja] / GG), wb = hb ? (cl_float)(wt[ep] * r->scale[jb] / GG) : 0;
            for (int c = 0; c < d->nchunks; ++c) {
                cl_int p0 = c * d->nb;
                size_t gg[3] = {(size_t)G, (size_t)G, (size_t)d->nb}, gb[3] = {(size_t)B, (size_t)B, (size_t)d->nb},
                       gw[3] = {(size_t)G / 16 + 1, (size_t)G, (size_t)d->nb};
                if ((st = TURB_LAUNCH(q, d->k_noise, 3, gw, TURB_ARG(G), TURB_ARG(w), TURB_ARG(P), TURB_ARG(p0),
                                      TURB_ARG(k0), TURB_ARG(k1), TURB_ARG(c2), TURB_ARG(c3a), TURB_ARG(c3b), TURB_ARG(hb),
                                      TURB_ARG(Y0a), TURB_ARG(X0a), TURB_ARG(Y0b), TURB_ARG(X0b), TURB_ARG(pm),
                                      TURB_ARG(nl), TURB_ARG(ja), TURB_ARG(jb), TURB_ARG(d->off), TURB_ARG(d->grid))) ||
                    (st = turb__fft_many_enqueue(d->fft, d->grid, TURB_FFT_BACKWARD)) || /* the host's sign -1: e^+i */
                    (st = TURB_LAUNCH(q, d->k_filter, 3, gg, TURB_ARG(G), TURB_ARG(d->kern[i]), TURB_ARG(d->grid))) ||
                    (st = turb__fft_many_enqueue(d->fft, d->grid, TURB_FFT_FORWARD)) ||
                    (st = TURB_LAUNCH(q, d->k_add, 3, gb, TURB_ARG(G), TURB_ARG(B), TURB_ARG(R), TURB_ARG(P), TURB_ARG(p0),
                                      TURB_ARG(first), TURB_ARG(wa), TURB_ARG(wb), TURB_ARG(d->grid), TURB_ARG(mask),
                                      TURB_ARG(phase))))
                    return st;
            }
            first = 0;
        }
    }
    return TURB_OK;
}

turb_status turb__rbp_enqueue(turb__blur_random *r, turb__rb_phase_device *d, uint64_t seed, int64_t index,
                              double u, cl_mem mask, cl_mem phase)
{
    /* independent screens per frame have no wind, so no time within a frame */
    return d->mode == RBP_PAIRS ? pairs(r, d, seed, index, mask, phase) : keyed(r, d, seed, index, u, mask, phase);
}

void turb__rbp_describe(const turb__rb_phase_device *d, char *buf, size_t n)
{
    snprintf(buf, n, "%s, %d^2 grids in %d chunk%s of %d", d->mode == RBP_PAIRS ? "a screen per pair of patches"
                                                           : d->layer_keyed     ? "position-keyed layer screens"
                                                                                : "position-keyed patch screens",
             d->G, d->nchunks, d->nchunks == 1 ? "" : "s", d->nb);
}

size_t turb__rbp_bytes(const turb__rb_phase_device *d) { return d->bytes; }
