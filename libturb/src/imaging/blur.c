/* Mean short-exposure blur of rendered frames (docs/blur.md).
 *
 * Each frame is the tilt warp followed by the mean tilt-removed PSF, spatially
 * invariant: frame = warp(image) * PSF_SE, with the OTF
 *   T(nu) = min(1, LE_atm(nu) / exp(-2 pi^2 sigma^2 nu^2)) x diffraction(nu)
 * (turb_mtf kind SHORT), so that the blur and the library's Gaussian tilt jitter
 * of the same sigma reproduce the long exposure on average. The pixel MTF is not
 * applied: the input image is taken as the scene already sampled by the pixels.
 *
 * Edges: the frame is extended by a half-sample mirror onto a periodic grid
 * (kernels/blur.cl), padded per side by at least the radius P beyond which the
 * PSF's marginal holds less than BLUR_WRAP_MASS; once P reaches half the image
 * the grid holds the full mirror (side >= 2n: the periodic symmetric extension,
 * whose only seam lies >= n/2 beyond the edges), so PSFs wider than the image
 * work. The sides are the cheapest in [need, 1.5 need] by the FFT backend's
 * cost model. A constant image stays constant.
 *
 * Only inverse transforms are needed (the FFT layer's one operation): for a
 * real, even OTF T and z = a + i b (two channels),
 *   F^-1[T F(z)] = (1/N) B(T conj(B(conj z))),   B the unnormalised inverse,
 * because F(z) = conj(B(conj z)). blur_pad writes conj z, blur_multiply takes
 * the conjugate and multiplies by T/N, and a second B finishes. */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur.h"
#include "imaging/blur_random.h"
#include "imaging/blur_field.h"
#include "physics/psf_scales.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fft/fft.h"
#include "core/launch.h"
#include "synthesis/spectral.h"

/* Mass of the PSF's marginal allowed beyond the padding. The scene beyond the
 * frame is unknown and the mirror is a modelling choice; what wraps around is at
 * most this share of the mirrored content, at the edge pixels, decaying inward.
 * (The long-exposure halo falls like r^(-11/3), its mass beyond R like R^(-5/3):
 * at fig10 1e-2 needs 40 px, 1e-3 about 190 px.) */
#define BLUR_WRAP_MASS 1e-2
/* Length of the 1D transform used to estimate the marginal's tail. */
#define BLUR_MARGINAL_MAX 65536

#define BLUR_MAX_WAVELENGTHS 16

/* The DCT path's band limit: frequency columns kx (of the full mirror's 2W grid) whose OTF is
 * below this at every ky, in every band, are left out (fft_fftw_dct.c skips them). The error
 * is the filter T - T' applied to the mirror, so by Parseval its rms over the frame is at most
 * max |T - T'| <= BLUR_BAND_CUT times the image's rms: at the level of float32 rounding
 * (6e-8 relative). The mean PSF is not compact in space (fig10: 9 % of its mass beyond 16 px,
 * 0.3 % beyond 128 px, the halo of the r^(5/3) cusp) but its OTF is in frequency (fig10:
 * below 1e-7 beyond 0.33 cycles/px), so a third of the columns go. */
#define BLUR_BAND_CUT 1e-7

struct turb__blur {
    turb_context *ctx;
    turb_blur_info info;
    int H, W, Mx, My;
    cl_mem otf, grid;
    /* colour (opts.wavelengths): channel c is blurred with otf_c[band[c]], the OTF of the
     * params at wavelength lambda[band[c]] with the shared tilt's sigma; n_bands = 0: one OTF */
    int n_channels, n_bands, band[BLUR_MAX_WAVELENGTHS];
    turb_params band_params[BLUR_MAX_WAVELENGTHS];
    turb_optics band_optics[BLUR_MAX_WAVELENGTHS];
    cl_mem otf_c[BLUR_MAX_WAVELENGTHS];
    cl_kernel k_pad, k_mul, k_crop;
    turb__fft *fft;
    /* CPU devices with FFTW: the full mirror by DCTs (fft_fftw_dct.c) instead of the padded
     * complex grid; dct_table[band] (one without colour) on the host, [kx * H + ky] */
    turb__fft_dct *dct;
    float *dct_table[BLUR_MAX_WAVELENGTHS];
    int band_x; /* columns kx < band_x are filtered, the rest left out (BLUR_BAND_CUT) */
    turb__blur_random *rnd; /* blur random (blur_random.c) */
    /* blur random with TURB_BLUR_MODEL_FIELD (blur_field.c): psi's tables beside Kbar's, a frame copy */
    turb__blur_field *field;
    float *psi_table;
    cl_mem otf_psi, copy;
    size_t copy_bytes;
    char report[3072];
};

turb_status turb__blur_check_opts(const turb_opts *o)
{
    if (o->wavelengths || o->n_wavelengths) {
        if (!o->wavelengths || o->n_wavelengths < 1 || o->n_wavelengths > BLUR_MAX_WAVELENGTHS)
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "opts.n_wavelengths = %d with opts.wavelengths %s: need 1..%d wavelengths (or NULL and 0)",
                              o->n_wavelengths, o->wavelengths ? "set" : "NULL", BLUR_MAX_WAVELENGTHS);
        for (int c = 0; c < o->n_wavelengths; ++c)
            if (!isfinite(o->wavelengths[c]) || !(o->wavelengths[c] > 0 && o->wavelengths[c] <= 1e-3))
                return turb__fail(TURB_ERR_INVALID_ARG, "opts.wavelengths[%d] = %g m: must be in (0, 1e-3]", c,
                                  o->wavelengths[c]);
        if (o->blur == TURB_BLUR_RANDOM)
            return turb__fail(TURB_ERR_UNSUPPORTED,
                              "opts.wavelengths with opts.blur = TURB_BLUR_RANDOM: the random blur renders one "
                              "wavelength; use TURB_BLUR_MEAN or AUTO for colour");
    }
    if (o->blur != TURB_BLUR_NONE && o->blur != TURB_BLUR_MEAN && o->blur != TURB_BLUR_AUTO &&
        o->blur != TURB_BLUR_RANDOM && o->blur != TURB_BLUR_AUTO_RANDOM)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "opts.blur = %d: must be TURB_BLUR_NONE (0), TURB_BLUR_MEAN (1), TURB_BLUR_RANDOM (2), "
                          "TURB_BLUR_AUTO (3) or TURB_BLUR_AUTO_RANDOM (4)",
                          (int)o->blur);
    return TURB_OK;
}

/* In-place radix-2 complex FFT (forward, e^{-i}) of n = 2^m points, re/im interleaved. */
static void fft_radix2(double *a, int n)
{
    for (int i = 1, j = 0; i < n; ++i) {
        int bit = n >> 1;
        for (; j & bit; bit >>= 1) j ^= bit;
        j ^= bit;
        if (i < j) {
            double t0 = a[2 * i], t1 = a[2 * i + 1];
            a[2 * i] = a[2 * j], a[2 * i + 1] = a[2 * j + 1];
            a[2 * j] = t0, a[2 * j + 1] = t1;
        }
    }
    for (int len = 2; len <= n; len <<= 1) {
        double ang = -2 * TURB_PI / len;
        for (int i = 0; i < n; i += len)
            for (int k = 0; k < len / 2; ++k) {
                double wr = cos(ang * k), wi = sin(ang * k);
                double *u = a + 2 * (i + k), *v = a + 2 * (i + k + len / 2);
                double xr = v[0] * wr - v[1] * wi, xi = v[0] * wi + v[1] * wr;
                v[0] = u[0] - xr, v[1] = u[1] - xi;
                u[0] += xr, u[1] += xi;
            }
    }
}

/* The smallest P with sum_{|n| > P} |m(n)| <= BLUR_WRAP_MASS, m the PSF's marginal
 * along one axis (by the projection-slice theorem the 1D inverse DFT of T(nu, 0)),
 * on a 1D grid of N points (the PSF as the infinite pixel grid sees it, up to
 * N/2). *tail receives the mass beyond the P returned. */
static turb_status pad_radius(const turb_params *p, const turb_optics *o, int n_image, int *P, double *tail)
{
    int N = 1024;
    while (N < 4 * n_image && N < BLUR_MARGINAL_MAX) N *= 2;
    double *a = malloc(sizeof(double) * 2 * N);
    if (!a) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur marginal)");
    for (int j = 0; j < N; ++j) {
        double T;
        turb__mtf_eval(p, o, TURB_MTF_SHORT, TURB_ATM_KOLMOGOROV, (double)turb__wrap(j, N) / N, 0, &T);
        a[2 * j] = T, a[2 * j + 1] = 0;
    }
    fft_radix2(a, N); /* T is even: forward = inverse up to 1/N */
    /* tail from the outside in */
    double acc = 0;
    int r = N / 2;
    for (; r > 0; --r) {
        double m1 = fabs(a[2 * r]) / N, m2 = r < N - r ? fabs(a[2 * (N - r)]) / N : 0;
        if (acc + m1 + m2 > BLUR_WRAP_MASS) break;
        acc += m1 + m2;
    }
    free(a);
    *P = r, *tail = acc;
    return TURB_OK;
}

/* ----------------------------------------------------------------- planner */

void turb__blur_destroy(turb__blur *b)
{
    if (!b) return;
    turb__blur_random_destroy(b->rnd);
    turb__blur_field_destroy(b->field);
    free(b->psi_table);
    if (b->otf_psi) clReleaseMemObject(b->otf_psi);
    if (b->copy) clReleaseMemObject(b->copy);
    turb__fft_destroy(b->fft);
    turb__fft_dct_destroy(b->dct);
    for (int i = 0; i < BLUR_MAX_WAVELENGTHS; ++i) free(b->dct_table[i]);
    cl_mem m[] = {b->otf, b->grid};
    for (int i = 0; i < 2; ++i)
        if (m[i]) clReleaseMemObject(m[i]);
    for (int i = 0; i < b->n_bands; ++i)
        if (b->otf_c[i]) clReleaseMemObject(b->otf_c[i]);
    cl_kernel k[] = {b->k_pad, b->k_mul, b->k_crop};
    for (int i = 0; i < 3; ++i)
        if (k[i]) clReleaseKernel(k[i]);
    free(b);
}

/* The sides needed along each axis for an image side n and its pad radius P: at
 * least n + 2P, or the full mirror 2n (the periodic symmetric extension) once P
 * reaches n/2. */
static int need_side(int n, int P)
{
    int m = 2 * P >= n ? 2 * n : n + 2 * P;
    return m < 2 ? 2 : m;
}

/* The 2-3-5-7-smooth sides in [need, 3 need / 2] with the smallest predicted
 * transform time by the backend's cost model (neighbouring sides differ several
 * times in cost: clFFT on PoCL, 336 costs 3.2x as much per point as 400). */
static void cheap_grid(turb_context *ctx, int ny, int nx, int *My, int *Mx)
{
    /* smooth_size(n) <= 3 n / 2 for every n >= 1, so each range holds a side */
    double best = -1;
    for (int my = turb__smooth_size(ny); my <= ny + ny / 2; my = turb__smooth_size(my + 1))
        for (int mx = turb__smooth_size(nx); mx <= nx + nx / 2; mx = turb__smooth_size(mx + 1)) {
            double t = turb__fft_time(ctx, my, mx);
            if (best < 0 || t < best) best = t, *My = my, *Mx = mx;
        }
}

/* The mean PSF's OTF T at (nx, ny), or with psi its breathing mode's (blur_field.c). */
static double otf_value(const turb_params *p, const turb_optics *o, double nx, double ny, int psi)
{
    double T, d;
    turb__mtf_eval(p, o, TURB_MTF_SHORT, TURB_ATM_KOLMOGOROV, nx, ny, &T);
    if (!psi) return T;
    turb__mtf_eval(p, o, TURB_MTF_DIFFRACTION, TURB_ATM_KOLMOGOROV, nx, ny, &d);
    return turb__blur_field_psi(T, d);
}

/* The OTF of params p (optics o) tabulated on the blur grid, uploaded into *out (psi: the
 * breathing mode's, blur_field.c). */
static turb_status otf_upload(turb__blur *b, const turb_params *p, const turb_optics *o, cl_mem *out, int psi)
{
    size_t cells = (size_t)b->Mx * b->My;
    float *t = malloc(cells * sizeof(float));
    if (!t) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur OTF)");
    for (int iy = 0; iy < b->My; ++iy) {
        double ny = (double)turb__wrap(iy, b->My) / b->My;
        for (int ix = 0; ix < b->Mx; ++ix) {
            double nx = (double)turb__wrap(ix, b->Mx) / b->Mx, T = otf_value(p, o, nx, ny, psi);
            /* below 1e-10 the factor is invisible in float32 frames (DC = 1); zero it so that
             * the inverse FFT meets no tiny values on its way to denormals. 1/N: the
             * normalisation of the unnormalised inverse transforms. */
            t[(size_t)iy * b->Mx + ix] = fabs(T) < 1e-10 ? 0.0f : (float)(T / ((double)b->Mx * b->My));
        }
    }
    cl_int err;
    *out = turb__create_buffer(b->ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, cells * sizeof(float), t, &err);
    free(t);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clCreateBuffer (blur OTF)");
}

/* The DCT path's factors (fft.h, turb__fft_dct): T(kx / 2W, ky / 2H) / (4 H W) at
 * [kx * H + ky], the OTF at the frequencies of the full mirror's 2H x 2W grid (DCT index k is
 * the grid's frequency k / 2n; T is even). */
static turb_status dct_table(const turb__blur *b, const turb_params *p, const turb_optics *o, float **out, int psi)
{
    float *t = malloc((size_t)b->W * b->H * sizeof(float));
    if (!t) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur OTF)");
    double norm = 4.0 * b->W * b->H;
    for (int ix = 0; ix < b->W; ++ix)
        for (int iy = 0; iy < b->H; ++iy) {
            double T = otf_value(p, o, ix / (2.0 * b->W), iy / (2.0 * b->H), psi);
            t[(size_t)ix * b->H + iy] = fabs(T) < 1e-10 ? 0.0f : (float)(T / norm); /* as otf_upload */
        }
    *out = t;
    return TURB_OK;
}

/* The band limit of the DCT tables: band_x = 1 + the last column kx holding a factor
 * >= BLUR_BAND_CUT in any band (at least 1: kx = 0 holds T(0) = 1), and the largest factor
 * left out (info.dropped_otf, as an OTF value: the tables hold T / (4 H W)). */
static void band_limit(turb__blur *b)
{
    double norm = 4.0 * b->W * b->H, cut = BLUR_BAND_CUT / norm, dropped = 0;
    int band = 1;
    for (int j = 0; j < (b->n_bands ? b->n_bands : 1); ++j)
        for (int ix = b->W - 1; ix >= band; --ix) {
            const float *t = b->dct_table[j] + (size_t)ix * b->H;
            int keep = 0;
            for (int iy = 0; iy < b->H && !keep; ++iy) keep = t[iy] >= cut;
            if (keep) {
                band = ix + 1;
                break;
            }
        }
    for (int j = 0; j < (b->n_bands ? b->n_bands : 1); ++j)
        for (size_t i = (size_t)band * b->H; i < (size_t)b->W * b->H; ++i)
            dropped = fmax(dropped, b->dct_table[j][i] * norm);
    b->band_x = band, b->info.dropped_otf = dropped;
}

static turb_status blur_upload(turb__blur *b, const turb_params *p)
{
    turb_context *ctx = b->ctx;
    size_t cells = (size_t)b->Mx * b->My;
    if (cells * 8 > ctx->max_alloc)
        return turb__fail(TURB_ERR_TOO_LARGE,
                          "blur grid %dx%d (image %dx%d with mirror padding) needs %zu bytes, device max allocation %llu",
                          b->My, b->Mx, b->H, b->W, cells * 8, (unsigned long long)ctx->max_alloc);
    cl_int err;
    turb_status st;
    if (b->n_bands == 0) {
        if ((st = otf_upload(b, p, &b->info.optics, &b->otf, 0)) != TURB_OK) return st;
        if (b->info.model == TURB_BLUR_MODEL_FIELD && (st = otf_upload(b, p, &b->info.optics, &b->otf_psi, 1)) != TURB_OK)
            return st;
    } else {
        for (int i = 0; i < b->n_bands; ++i)
            if ((st = otf_upload(b, &b->band_params[i], &b->band_optics[i], &b->otf_c[i], 0)) != TURB_OK) return st;
    }
    b->grid = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, cells * 2 * sizeof(float), NULL, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (blur grid)");
    if ((st = turb__kernel_create(ctx, "blur.cl", "blur_pad", NULL, &b->k_pad)) != TURB_OK) return st;
    if ((st = turb__kernel_create(ctx, "blur.cl", "blur_multiply", NULL, &b->k_mul)) != TURB_OK) return st;
    if ((st = turb__kernel_create(ctx, "blur.cl", "blur_crop", NULL, &b->k_crop)) != TURB_OK) return st;
    return turb__fft_create(ctx, b->My, b->Mx, &b->fft);
}

/* Colour: the distinct wavelengths of opts.wavelengths as bands, band[c] the band of channel
 * c, each band's params at its wavelength with the shared tilt's sigma (the field is drawn at
 * p->wavelength, so SE_c = LE_c / jitter(sigma) keeps blur_c + the shared jitter = LE_c). */
static turb_status make_bands(const turb_params *p, const turb_opts *o, int *n_bands, int *band, turb_params *bp,
                              turb_optics *bo)
{
    *n_bands = 0;
    for (int c = 0; c < o->n_wavelengths; ++c) {
        int j = 0;
        while (j < *n_bands && bp[j].wavelength != o->wavelengths[c]) ++j;
        band[c] = j;
        if (j < *n_bands) continue;
        bp[j] = *p;
        bp[j].wavelength = o->wavelengths[c];
        turb_status st = turb_params_derive(&bp[j]);
        if (st == TURB_OK) st = turb_optics_derive(&bp[j], &bo[j]);
        if (st != TURB_OK) return st;
        bp[j].sigma_px = p->sigma_px;
        ++*n_bands;
    }
    return TURB_OK;
}

/* The planner's choice (info->blur) and the reason; info->optics must be filled. With
 * n_bands > 0 the deviation is the largest over the bands. */
static const char *decide(const turb_params *p, const turb_opts *o, turb_blur_info *info, char *buf, size_t size,
                          int n_bands, const turb_params *bp, const turb_optics *bo)
{
    const turb_optics *op = &info->optics;
    /* Deviation of the blur from identity over the sampled band: T is radial and, with
     * its clamp, not always monotone, so scan |nu| up to the band's corner sqrt(2)/2. */
    double dev = 0;
    for (int j = 0; j < (n_bands ? n_bands : 1); ++j)
        for (int i = 0; i <= 4096; ++i) {
            double T, nu = (sqrt(0.5) * i) / 4096;
            if (n_bands)
                turb__mtf_eval(&bp[j], &bo[j], TURB_MTF_SHORT, TURB_ATM_KOLMOGOROV, nu, 0, &T);
            else
                turb__mtf_eval(p, op, TURB_MTF_SHORT, TURB_ATM_KOLMOGOROV, nu, 0, &T);
            dev = fmax(dev, fabs(1 - T));
        }
    info->max_deviation = dev;
    info->requested = o->blur;
    if (turb__psf_scales(p, op, &info->scales) != TURB_OK) turb__clear_error(); /* scales stay 0: reported only */
    if (o->blur == TURB_BLUR_NONE || o->blur == TURB_BLUR_MEAN || o->blur == TURB_BLUR_RANDOM) {
        info->blur = o->blur;
        return "requested";
    }
    if (dev <= o->tolerance) {
        info->blur = TURB_BLUR_NONE;
        snprintf(buf, size, "auto: the PSF changes no sampled frequency by more than %.3g <= tolerance %.3g", dev,
                 o->tolerance);
        return buf;
    }
    /* random against mean: the mean PSF is the ensemble mean exactly; what it leaves out is the
     * PSF's fluctuation. In the sharpness of a pixel (psf_scales.c) that is a share CV^2 of the
     * second moment, the error measure of opts.tolerance (docs/blur.md "What auto picks"). Only
     * AUTO_RANDOM acts on it (one wavelength: the random blur has no colour bands); AUTO reports it. */
    double cv2 = info->scales.pixel_sharpness_cv * info->scales.pixel_sharpness_cv;
    int random_wanted = cv2 > o->tolerance;
    if (o->blur == TURB_BLUR_AUTO_RANDOM && random_wanted && !n_bands) {
        info->blur = TURB_BLUR_RANDOM;
        snprintf(buf, size,
                 "auto random: the predicted pixel sharpness variance CV^2 = %.3g > tolerance %.3g (CV %.3g over "
                 "%.3g px)",
                 cv2, o->tolerance, info->scales.pixel_sharpness_cv, info->scales.pixel_decorrelation_px);
        return buf;
    }
    info->blur = TURB_BLUR_MEAN;
    snprintf(buf, size, "auto: the PSF changes sampled frequencies by up to %.3g > tolerance %.3g; predicted pixel "
             "sharpness variance CV^2 = %.3g %s tolerance%s",
             dev, o->tolerance, cv2, random_wanted ? ">" : "<=",
             !random_wanted ? ", so the mean PSF is the model"
             : o->blur == TURB_BLUR_AUTO_RANDOM ? " (random has one wavelength: mean for colour)"
                                                : ", so blur random would model this scene better (blur auto_random picks it)");
    return buf;
}

turb_status turb_blur_choose(const turb_params *params, const turb_opts *opts, turb_blur_info *info)
{
    turb_status st;
    if ((st = turb__check_ptr(params, "params")) != TURB_OK) return st;
    if ((st = turb__check_ptr(info, "info")) != TURB_OK) return st;
    turb_opts o;
    turb_opts_default(&o);
    if (opts) o = *opts;
    if (!(o.tolerance > 0) || !(o.tolerance < 1))
        return turb__fail(TURB_ERR_INVALID_ARG, "opts.tolerance = %g: must be in (0, 1)", o.tolerance);
    if ((st = turb__blur_check_opts(&o)) != TURB_OK) return st;
    turb_params p = *params;
    memset(info, 0, sizeof *info);
    if ((st = turb_params_derive(&p)) != TURB_OK) return st;
    if ((st = turb_optics_derive(&p, &info->optics)) != TURB_OK) return st;
    int n_bands, band[BLUR_MAX_WAVELENGTHS];
    turb_params bp[BLUR_MAX_WAVELENGTHS];
    turb_optics bo[BLUR_MAX_WAVELENGTHS];
    if ((st = make_bands(&p, &o, &n_bands, band, bp, bo)) != TURB_OK) return st;
    char buf[384];
    decide(&p, &o, info, buf, sizeof buf, n_bands, bp, bo);
    if (info->blur == TURB_BLUR_RANDOM) info->model = turb__blur_field_choose(&o, info, "", buf, sizeof buf);
    return TURB_OK;
}

/* blur random with TURB_BLUR_MODEL_FIELD: the mean blur's grid is made (report in b->report); add
 * the field and say so. */
static turb_status field_finish(turb__blur *b, const turb_params *p, const turb_opts *o, const char *head,
                                const char *why)
{
    char rep[768], conv[1024];
    turb_status st = turb__blur_field_create(b->ctx, p, &b->info.optics, o, b->H, b->W, &b->info, &b->field, rep,
                                             sizeof rep);
    if (st != TURB_OK) return st;
    /* the mean blur's sentence, from its path's description on */
    const char *path = strstr(b->report, "diffraction ");
    snprintf(conv, sizeof conv, "%s", path ? path + strlen("diffraction ") : "");
    snprintf(b->report, sizeof b->report, "%.300s; blur random (%.300s): %.700s; Kbar and psi convolved %.600s", head, why, rep, conv);
    return TURB_OK;
}

static void append_colour(turb__blur *b)
{
    for (int c = 0; c < b->n_channels; ++c) { /* colour */
        size_t len = strlen(b->report);
        const turb_optics *bo = &b->band_optics[b->band[c]];
        snprintf(b->report + len, sizeof b->report - len, "%s channel %d at %.4g nm (r0 %.3g mm, lambda/r0 %.3g px)",
                 c ? "," : "; colour, tilt shared:", c, b->band_params[b->band[c]].wavelength * 1e9, bo->r0 * 1e3,
                 bo->lambda_over_r0_px);
    }
}

turb_status turb__blur_create(turb_context *ctx, const turb_params *params, int height, int width, const turb_opts *o,
                              turb__blur **out)
{
    *out = NULL;
    turb_status st;
    if ((st = turb__blur_check_opts(o)) != TURB_OK) return st;
    turb__blur *b = calloc(1, sizeof *b);
    if (!b) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur)");
    b->ctx = ctx, b->H = height, b->W = width;
    b->info.requested = o->blur;
    turb_params p = *params;
    if ((st = turb_params_derive(&p)) == TURB_OK) st = turb_optics_derive(&p, &b->info.optics);
    if (st != TURB_OK) {
        free(b);
        return st;
    }
    if ((st = make_bands(&p, o, &b->n_bands, b->band, b->band_params, b->band_optics)) != TURB_OK) {
        free(b);
        return st;
    }
    b->n_channels = o->n_wavelengths;
    const turb_optics *op = &b->info.optics;
    char whybuf[384];
    const char *why = decide(&p, o, &b->info, whybuf, sizeof whybuf, b->n_bands, b->band_params, b->band_optics);
    char head[320];
    snprintf(head, sizeof head,
             "; optics: r0 %.3g mm, D/r0 %.3g, lambda/r0 %.3g px, theta0 %.3g urad = %.3g px, tilt sigma %.3g px "
             "(Fried Z-tilt %.3g px)",
             op->r0 * 1e3, op->d_over_r0, op->lambda_over_r0_px, op->theta0 * 1e6, op->theta0_px, op->sigma_px,
             op->sigma_fried_px);
    if (b->info.blur == TURB_BLUR_NONE) {
        snprintf(b->report, sizeof b->report, "%s; blur none (%s)", head, why);
        *out = b;
        return TURB_OK;
    }
    char wbuf[600];
    int field = turb__blur_field_choose(o, &b->info, why, wbuf, sizeof wbuf) == TURB_BLUR_MODEL_FIELD;
    why = wbuf;
    if (field) b->info.model = TURB_BLUR_MODEL_FIELD;
    if (b->info.blur == TURB_BLUR_RANDOM && !field) {
        char rep[1280]; /* the random blur's report: ~1100 characters at 1024^2 with wind and tiles */
        st = turb__blur_random_create(ctx, &p, op, o, height, width, &b->rnd, rep, sizeof rep);
        if (st == TURB_OK) {
            b->info.tail_mass = turb__blur_random_tail(b->rnd);
            snprintf(b->report, sizeof b->report, "%s; blur random (%s): %s", head, why, rep);
            *out = b;
            return TURB_OK;
        }
        if (o->blur != TURB_BLUR_AUTO_RANDOM) {
            free(b);
            return st;
        }
        /* auto random must not fail where mean works (an unsamplable pupil, memory): mean, and why */
        snprintf(whybuf, sizeof whybuf, "auto random wanted random, which failed (%s): mean", turb_last_error());
        turb__clear_error();
        why = whybuf;
        b->info.blur = TURB_BLUR_MEAN;
    }
    if ((st = turb__fft_dct_create(ctx, height, width, &b->dct)) == TURB_OK) {
        /* The full mirror: the 2H x 2W grid of the half-sample mirror is periodic, so no
         * PSF mass wraps around and no pad radius is needed (tail_mass 0). */
        b->Mx = 2 * width, b->My = 2 * height;
        b->info.grid_width = b->Mx, b->info.grid_height = b->My;
        b->info.pad_x = width / 2, b->info.pad_y = height / 2;
        b->info.tail_mass = 0;
        for (int j = 0; j < (b->n_bands ? b->n_bands : 1) && st == TURB_OK; ++j)
            st = b->n_bands ? dct_table(b, &b->band_params[j], &b->band_optics[j], &b->dct_table[j], 0)
                            : dct_table(b, &p, op, &b->dct_table[0], 0);
        if (st == TURB_OK && field) st = dct_table(b, &p, op, &b->psi_table, 1);
        if (st != TURB_OK) {
            turb__blur_destroy(b);
            return st;
        }
        band_limit(b);
        if (field) b->band_x = turb__blur_field_band(b->psi_table, b->W, b->H, b->band_x, BLUR_BAND_CUT / (4.0 * b->W * b->H));
        snprintf(b->report, sizeof b->report,
                 "%s; blur mean short-exposure PSF (%s): OTF min(1, LE/tilt jitter) x diffraction on the full "
                 "half-sample mirror (%dx%d periodic grid, by %dx%d DCTs; nothing wraps)",
                 head, why, b->My, b->Mx, height, width);
        if (b->band_x < width) {
            size_t len = strlen(b->report);
            snprintf(b->report + len, sizeof b->report - len,
                     "; frequency columns %d..%d of %d left out (OTF <= %.2g there, below the cut %.0e)", b->band_x,
                     width - 1, width, b->info.dropped_otf, BLUR_BAND_CUT);
        }
        append_colour(b);
        if (field && (st = field_finish(b, &p, o, head, why)) != TURB_OK) {
            turb__blur_destroy(b);
            return st;
        }
        *out = b;
        return TURB_OK;
    }
    if (st != TURB_ERR_UNSUPPORTED) {
        turb__blur_destroy(b);
        return st;
    }
    int Px, Py;
    double tx, ty;
    if ((st = pad_radius(&p, op, width, &Px, &tx)) == TURB_OK) st = pad_radius(&p, op, height, &Py, &ty);
    for (int j = 0; j < b->n_bands && st == TURB_OK; ++j) { /* colour: the widest band's PSF */
        int qx, qy;
        double ux, uy;
        if ((st = pad_radius(&b->band_params[j], &b->band_optics[j], width, &qx, &ux)) == TURB_OK)
            st = pad_radius(&b->band_params[j], &b->band_optics[j], height, &qy, &uy);
        if (j == 0 || qx > Px) Px = qx, tx = ux;
        if (j == 0 || qy > Py) Py = qy, ty = uy;
    }
    if (st != TURB_OK) {
        free(b);
        return st;
    }
    cheap_grid(ctx, need_side(height, Py), need_side(width, Px), &b->My, &b->Mx);
    b->info.pad_x = (b->Mx - width) / 2, b->info.pad_y = (b->My - height) / 2;
    /* auto must not make a plan fail that works tilt-only: when the blur grid (complex
     * grid + OTF, 12 bytes a cell) does not fit the device, it falls back to none and says so */
    size_t need = (size_t)b->Mx * b->My * 12;
    if ((o->blur == TURB_BLUR_AUTO || o->blur == TURB_BLUR_AUTO_RANDOM) && ((size_t)b->Mx * b->My * 8 > ctx->max_alloc || need > ctx->global_mem / 4)) {
        b->info.blur = TURB_BLUR_NONE;
        snprintf(b->report, sizeof b->report,
                 "%s; blur none (auto: the mean blur was wanted, %s, but its %dx%d grid needs %zu bytes, more than "
                 "the device allows (max allocation %llu, a quarter of its memory %llu); TURB_BLUR_MEAN fails "
                 "instead)",
                 head, why, b->My, b->Mx, need, (unsigned long long)ctx->max_alloc,
                 (unsigned long long)(ctx->global_mem / 4));
        b->Mx = b->My = 0;
        b->info.pad_x = b->info.pad_y = 0;
        *out = b;
        return TURB_OK;
    }
    b->info.grid_width = b->Mx, b->info.grid_height = b->My;
    b->info.tail_mass = fmax(tx, ty);
    if ((st = blur_upload(b, &p)) != TURB_OK) {
        turb__blur_destroy(b);
        return st;
    }
    snprintf(b->report, sizeof b->report,
             "%s; blur mean short-exposure PSF (%s): OTF min(1, LE/tilt jitter) x diffraction on a %dx%d grid, mirror "
             "pad %d/%d px (PSF marginal beyond %d/%d px: %.2g/%.2g%s)",
             head, why, b->My, b->Mx, b->info.pad_y, b->info.pad_x, Py, Px, ty, tx,
             (2 * Py >= height || 2 * Px >= width) ? "; full mirror where the PSF is wider than half the image" : "");
    append_colour(b);
    if (field && (st = field_finish(b, &p, o, head, why)) != TURB_OK) {
        turb__blur_destroy(b);
        return st;
    }
    *out = b;
    return TURB_OK;
}

const char *turb__blur_report(const turb__blur *b) { return b ? b->report : ""; }

const turb_blur_info *turb__blur_info(const turb__blur *b) { return b ? &b->info : NULL; }

/* ------------------------------------------------------------------ frames */

static turb_status mean_filter(turb__blur *b, cl_mem frame, int channels, int psi);

turb_status turb__blur_enqueue(turb__blur *b, uint64_t seed, int64_t index, cl_mem frame, int channels)
{
    if (!b || b->info.blur == TURB_BLUR_NONE) return TURB_OK;
    if (b->rnd) return turb__blur_random_enqueue(b->rnd, seed, index, frame, channels);
    if (b->field) {
        size_t bytes = (size_t)b->W * b->H * channels * sizeof(float);
        cl_int err = CL_SUCCESS;
        if (bytes > b->copy_bytes) {
            if (b->copy) clReleaseMemObject(b->copy);
            b->copy = turb__create_buffer(b->ctx->context, CL_MEM_READ_WRITE, bytes, NULL, &err);
            b->copy_bytes = err == CL_SUCCESS ? bytes : 0;
            if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (blur field copy)");
        }
        if ((err = clEnqueueCopyBuffer(b->ctx->queue, frame, b->copy, 0, 0, bytes, 0, NULL, NULL)) != CL_SUCCESS)
            return turb__cl_fail(err, "clEnqueueCopyBuffer (blur field)");
        turb_status st = mean_filter(b, frame, channels, 0);
        if (st == TURB_OK) st = mean_filter(b, b->copy, channels, 1);
        return st == TURB_OK ? turb__blur_field_enqueue(b->field, seed, index, frame, b->copy, channels) : st;
    }
    return mean_filter(b, frame, channels, 0);
}

/* The mean blur (psi: the breathing mode's filter) of frame in place. */
static turb_status mean_filter(turb__blur *b, cl_mem frame, int channels, int psi)
{
    cl_command_queue q = b->ctx->queue;
    cl_uint W = (cl_uint)b->W, H = (cl_uint)b->H, Mx = (cl_uint)b->Mx, My = (cl_uint)b->My, C = (cl_uint)channels;
    cl_uint n = (cl_uint)((size_t)b->Mx * b->My);
    size_t gpad[2] = {Mx, My}, gimg[2] = {W, H}, gn = n;
    turb_status st;
    if (b->n_bands && channels != b->n_channels)
        return turb__fail(TURB_ERR_INVALID_ARG, "channels = %d: the plan's opts.wavelengths give %d channels", channels,
                          b->n_channels);
    if (b->dct) {
        const float *tables[16];
        for (cl_uint c = 0; c < C; ++c) tables[c] = psi ? b->psi_table : b->dct_table[b->n_bands ? b->band[c] : 0];
        return turb__fft_dct_enqueue(b->dct, frame, channels, tables, b->band_x);
    }
    /* Pairs of channels share one complex transform when they share an OTF (one OTF: 0+1,
     * 2+3, ...; colour: the next channel of the same band, else alone). */
    unsigned done = 0;
    for (cl_uint c0 = 0; c0 < C; ++c0) {
        if (done & (1u << c0)) continue;
        cl_uint c1 = C;
        if (!b->n_bands)
            c1 = c0 + 1;
        else
            for (cl_uint c = c0 + 1; c < C && c1 == C; ++c)
                if (!(done & (1u << c)) && b->band[c] == b->band[c0]) c1 = c;
        done |= 1u << c0;
        if (c1 < C) done |= 1u << c1;
        cl_mem otf = psi ? b->otf_psi : b->n_bands ? b->otf_c[b->band[c0]] : b->otf;
        if ((st = TURB_LAUNCH(q, b->k_pad, 2, gpad, TURB_ARG(W), TURB_ARG(H), TURB_ARG(Mx), TURB_ARG(My), TURB_ARG(C),
                              TURB_ARG(c0), TURB_ARG(c1), TURB_ARG(frame), TURB_ARG(b->grid))) ||
            (st = turb__fft_enqueue_backward(b->fft, b->grid)) ||
            (st = TURB_LAUNCH(q, b->k_mul, 1, &gn, TURB_ARG(n), TURB_ARG(b->grid), TURB_ARG(otf))) ||
            (st = turb__fft_enqueue_backward(b->fft, b->grid)) ||
            (st = TURB_LAUNCH(q, b->k_crop, 2, gimg, TURB_ARG(W), TURB_ARG(H), TURB_ARG(Mx), TURB_ARG(C), TURB_ARG(c0),
                              TURB_ARG(c1), TURB_ARG(b->grid), TURB_ARG(frame))))
            return st;
    }
    return TURB_OK;
}

turb_status turb__blur_check_buffer(const turb__blur *b, void *mem, const char *name)
{
    if (!b || b->info.blur == TURB_BLUR_NONE) return TURB_OK;
    cl_mem_flags f = 0;
    cl_int err = clGetMemObjectInfo((cl_mem)mem, CL_MEM_FLAGS, sizeof f, &f, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clGetMemObjectInfo (flags)");
    if (f & (CL_MEM_WRITE_ONLY | CL_MEM_READ_ONLY))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "%s: the plan blurs its frames in place (blur mean or random), so the buffer must be "
                          "CL_MEM_READ_WRITE",
                          name);
    return TURB_OK;
}

turb__blur_random *turb__blur_random_of(const turb__blur *b) { return b ? b->rnd : NULL; }

turb__blur_field *turb__blur_field_of(const turb__blur *b) { return b ? b->field : NULL; }

void turb__blur_bytes(const turb__blur *b, int channels, size_t *device, size_t *host)
{
    *device = *host = 0;
    if (!b) return;
    turb__blur_random_bytes(b->rnd, channels, device, host);
    if (b->info.blur != TURB_BLUR_MEAN && !b->field) return;
    /* the breathing field: its pairs of noise grids, spectrum and layer tables (8, 8, 4 bytes a cell) */
    size_t fbytes = b->field ? (size_t)b->info.field.grid_width * b->info.field.grid_height *
                                   (size_t)(8 * ((b->info.field.layers + 1) / 2) * (b->info.field.epoch_frames ? 2 : 1) + 8 + 4 * b->info.field.layers)
                             : 0;
    /* the mean blur's grid and OTF, 12 bytes a cell; the DCT path (CPU devices, whose buffers are host
     * memory): its host tables, 4 bytes per pixel and band, at least the planner's floor of 12 bytes a
     * pixel (the scratch, a few column blocks per thread, is below that) */
    size_t px = (size_t)b->W * b->H, grid = (size_t)b->Mx * b->My;
    if (b->dct) *device += fbytes + (b->field ? 12 * px : 4 * px * (size_t)((b->n_bands > 3 ? b->n_bands : 3) + 2));
    else
        *device += fbytes + 12 * grid;
}
