/* blur = random, opts.blur_model = TURB_BLUR_MODEL_FIELD: the sub-pixel regime's statistically
 * equivalent per-pixel model (docs/blur.md "The breathing field").
 *
 * Where a pixel's PSF decorrelates within about a pixel (fig10-12: the planner's pixel
 * decorrelation length 0.8-1.8 px), the PSF of pixel x at frame t is taken as
 *   K(x, t) = Kbar + c(x, t) psi,
 * Kbar the mean short-exposure PSF of blur mean (OTF T = exp(l) diff, l = min(0, -D/2 + 2 pi^2
 * s^2 nu^2) <= 0 the tilt-removed residual's log), psi = dK/de of exp((1 + e) l) diff at e = 0:
 * OTF T l, the pixel's residual structure function breathing by the factor 1 + c. psi is even and
 * sums to 0, so out = Kbar * I + c (psi * I): two mirror convolutions (blur.c) and a product.
 * Frame averages are Kbar's (c has zero mean).
 *
 * Variance. A pixel's sharpness (energy within R = lambda / (2 r0) of the centroid, psf_scales.c)
 * is s = sum K g = sbar + c sum psi g, so Var c = (CV_pix sbar / sum psi g)^2 with the planner's
 * pixel_sharpness_cv: sigma_c = CV_pix / |gain|, gain = sum psi g / sum Kbar g over the pixel band.
 *
 * Correlation. c = sum_j sqrt(share_j) g_j, one g_j per layer of the flow's cut of the path
 * (turb_layers): g_j has layer j's part of the planner's pixel-box-averaged overlap correlation,
 * rho_j(d) = <sum_{i in j} w_i A(kappa |d + a - b| t_i / f theta_D)^2>_box / (its value at 0), and
 * share_j that part's value at 0 over the whole (turb__psf_layer_box), so that sum_j share_j rho_j
 * is the planner's c_pix. g_j = h_j * n_j, h_j the real, even "square root" of rho_j on the pixel
 * lattice (the inverse DFT of sqrt(DTFT rho_j), cut to the radius R holding all but
 * FIELD_KERNEL_CUT of every kernel's energy, renormalised): its covariance is the autocorrelation
 * of h_j at integer lags, exactly (the design the tests hold the realised field to).
 *
 * Time. With wind the field of layer j is frozen in its own frame and drifts along the flow
 * layer's image shift, at a fraction a of it. A rigid drift at the layer's own image speed (a = 1)
 * would carry the spatial scale into time (0.05 one frame later at fig10, 0.25 m/s, against the
 * layered reference's 0.75): the sharpness of a pixel decorrelates in time as its footprints move
 * through each layer, slower than the image moves. a is set so that c one frame later is the
 * second-order theory's correlation of a pixel's sharpness one frame later
 * (physics/sharpness_theory.c: the path's own winds, no fitted constant; 0.755 at fig10 under 0.25
 * m/s against the Monte Carlo's 0.750 +- 0.019). Where the theory does not apply (D/r0 beyond its
 * pupil samples) a = 1/kappa, kappa = 1.14 sqrt(D/r0) the planner's spatial scale. The other lags'
 * space-time cross terms are this model's, not derived. The field
 * is periodic on its FFT grid (G >= H + 2R: the image sees no wrap-around covariance), its noise
 * spectra are made once per seed, and frame t applies the exact Fourier shift by drift_j t: no
 * noise per frame, the same covariance at every sub-pixel position. Layer j's part recurs after
 * G / |drift_j| frames. Without wind c is redrawn per frame, as one field of the summed spectrum
 * sum_j share_j H_j^2 (the same covariance, one noise field).  * Boiling is not modelled (refused). */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur_field.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/launch.h"
#include "imaging/crossfade.h"
#include "fft/fft.h"
#include "physics/psf_scales.h"

#define FIELD_MAX_LAYERS TURB__FIELD_MAX_LAYERS
#define FIELD_LAG 32           /* rho_j is tabulated for |lag| <= FIELD_LAG px per axis */
#define FIELD_DESIGN TURB__FIELD_DESIGN
#define FIELD_MAX_RADIUS 32    /* kernels are cut at this radius at most */
#define FIELD_KERNEL_CUT 1e-3  /* kernel energy allowed beyond the radius */
#define FIELD_TAG 0x426c4669u  /* "BlFi": the field's Philox stream */
/* blur random, model auto: the field where the planner's pixel decorrelation length is at most this
 * [px]. The field is validated against the layered reference at fig10 (1.21 px; docs/blur.md "The
 * breathing field"), and fig11 / fig12 (1.72 / 1.10 px) lie in the same sub-pixel regime; the long
 * focal scene (9.85 px), where one PSF spans many correlated pixels, stays physical. */
#define FIELD_AUTO_MAX_PX 2.0
#define TURB__FIELD_MAX_SUB 32 /* sub-frame times per spectrum pass */

struct turb__blur_field {
    turb_context *ctx;
    int H, W, R, gx, gy, layers, pairs, wind;
    double sigma, share[FIELD_MAX_LAYERS], drift[FIELD_MAX_LAYERS][2]; /* drift px/frame (x, y) */
    int tables;   /* 1 without wind (one field of the summed spectrum), else layers */
    int T;        /* with wind: frames per epoch (FIELD_MIN_EPOCH..; crossfaded, docs/blur.md) */
    int K;        /* with an exposure: c of frame t is the mean over K sub-frames t + (k + 1/2) E / K (K > 1) */
    double E;
    int nsub_max; /* times the shift tables hold (1, or the exposure's sub-frames up to TURB__FIELD_MAX_SUB) */
    int valid[2]; /* with wind: slot s holds the noise spectra of (seed[s], epoch[s]); epoch e in slot e & 1 */
    int64_t epoch[2];
    uint64_t seed[2];
    cl_mem grid, grid2, spec, H_tab, bx, by, m, amp;
    float *bx_h, *by_h;
    turb__fft_many *fwd, *bwd;
    cl_kernel k_noise, k_spec, k_sum, k_apply;
};

double turb__blur_field_psi(double T, double diff)
{
    if (!(T > 0) || !(diff > 0)) return 0;
    double l = log(T / diff);
    return l < 0 ? T * l : 0;
}

int turb__blur_field_band(const float *psi, int W, int H, int band_x, double cut)
{
    for (int ix = W - 1; ix >= band_x; --ix)
        for (int iy = 0; iy < H; ++iy)
            if (fabs(psi[(size_t)ix * H + iy]) >= cut) return ix + 1;
    return band_x;
}

turb_blur_model turb__blur_field_choose(const turb_opts *o, const turb_blur_info *info, const char *pre, char *why,
                                        size_t n)
{
    int k = snprintf(why, n, "%.380s%s", pre, *pre ? "; " : "");
    if (k < 0 || (size_t)k >= n) k = 0;
    why += k, n -= (size_t)k;
    if (info->blur != TURB_BLUR_RANDOM) {
        if (k >= 2) why[-2] = 0; /* no model: the blur's reason alone */
        return TURB_BLUR_MODEL_PHYSICAL;
    }
    if (o->blur_model != TURB_BLUR_MODEL_AUTO) {
        snprintf(why, n, "model %s requested", o->blur_model == TURB_BLUR_MODEL_FIELD ? "field" : "physical");
        return o->blur_model;
    }
    double l = info->scales.pixel_decorrelation_px;
    int layers = o->n_layers ? o->n_layers : 4;
    const char *no = NULL;
    if (!isfinite(info->optics.r0) || !(info->optics.d_over_r0 > 0)) no = "Cn^2 = 0";
    else if (o->wind && o->boiling > 0) no = "boiling (the field is frozen in its layers)";
    else if (layers < 1 || layers > FIELD_MAX_LAYERS) no = "more layers than the field has";
    else if (o->blur_basis_tolerance != 0 || o->blur_convolution != TURB_BLUR_CONVOLUTION_AUTO ||
             o->blur_phases != TURB_BLUR_PHASES_AUTO)
        no = "a physical-model option set (blur_basis_tolerance, blur_convolution or blur_phases)";
    int field = !no && l > 0 && l <= FIELD_AUTO_MAX_PX;
    if (field)
        snprintf(why, n, "model auto: pixel decorrelation %.3g px <= %.3g px, the sub-pixel regime: the breathing field",
                 l, FIELD_AUTO_MAX_PX);
    else if (no)
        snprintf(why, n, "model auto: physical (%s)", no);
    else
        snprintf(why, n, "model auto: pixel decorrelation %.3g px > %.3g px: physical patch PSFs", l, FIELD_AUTO_MAX_PX);
    return field ? TURB_BLUR_MODEL_FIELD : TURB_BLUR_MODEL_PHYSICAL;
}

static uint64_t splitmix64(uint64_t z)
{
    z += 0x9E3779B97F4A7C15ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

void turb__blur_field_destroy(turb__blur_field *f)
{
    if (!f) return;
    cl_mem mm[] = {f->grid, f->grid2, f->spec, f->H_tab, f->bx, f->by, f->m, f->amp};
    for (int i = 0; i < 8; ++i)
        if (mm[i]) clReleaseMemObject(mm[i]);
    cl_kernel k[] = {f->k_noise, f->k_spec, f->k_sum, f->k_apply};
    for (int i = 0; i < 4; ++i)
        if (k[i]) clReleaseKernel(k[i]);
    turb__fft_many_destroy(f->fwd);
    turb__fft_many_destroy(f->bwd);
    free(f->bx_h);
    free(f->by_h);
    free(f);
}

/* sum psi g / sum Kbar g over the pixel band |nu_x|, |nu_y| <= 1/2 (64 x 64 frequencies, the
 * pixel PSF's), g = exp(-|u|^2 / 2 R^2) with R = lambda / (2 r0) px: its transform is
 * proportional to exp(-2 pi^2 R^2 nu^2). */
static turb_status gain_of(const turb_params *p, const turb_optics *op, double *gain)
{
    double R = 0.5 * op->lambda_over_r0_px, a = 0, b = 0;
    for (int ky = -32; ky < 32; ++ky)
        for (int kx = -32; kx < 32; ++kx) {
            double nx = kx / 64.0, ny = ky / 64.0, T, dif, g = exp(-2 * TURB_PI * TURB_PI * R * R * (nx * nx + ny * ny));
            turb_status st = turb__mtf_eval(p, op, TURB_MTF_SHORT, TURB_ATM_KOLMOGOROV, nx, ny, &T);
            if (st == TURB_OK) st = turb__mtf_eval(p, op, TURB_MTF_DIFFRACTION, TURB_ATM_KOLMOGOROV, nx, ny, &dif);
            if (st != TURB_OK) return st;
            a += T * g, b += turb__blur_field_psi(T, dif) * g;
        }
    *gain = b / a;
    return TURB_OK;
}

/* Layer j's kernel h (side 2R + 1 after the cut) from rho on |l| <= FIELD_LAG: sqrt of the DTFT.
 * full: FIELD_DESIGN^2 real values, centred at 0 (wrapped). */
static turb_status kernel_of(turb_context *ctx, const double *rho, double *full)
{
    int n = FIELD_DESIGN;
    double *z = calloc((size_t)2 * n * n, sizeof(double));
    if (!z) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur field design)");
    for (int ly = -FIELD_LAG; ly <= FIELD_LAG; ++ly)
        for (int lx = -FIELD_LAG; lx <= FIELD_LAG; ++lx)
            z[2 * (((ly + n) % n) * n + (lx + n) % n)] = rho[abs(ly) * (FIELD_LAG + 1) + abs(lx)];
    turb_status st = turb__fft2_double(ctx, n, n, 1, z, TURB_FFT_FORWARD);
    if (st == TURB_OK) {
        for (int i = 0; i < n * n; ++i) z[2 * i] = sqrt(fmax(0, z[2 * i])), z[2 * i + 1] = 0;
        st = turb__fft2_double(ctx, n, n, 1, z, TURB_FFT_BACKWARD);
    }
    if (st == TURB_OK)
        for (int i = 0; i < n * n; ++i) full[i] = z[2 * i] / ((double)n * n);
    free(z);
    return st;
}

static double kernel_at(const double *full, int y, int x)
{
    int n = FIELD_DESIGN;
    return full[((y + n) % n) * n + (x + n) % n];
}

turb_status turb__blur_field_create(turb_context *ctx, const turb_params *p, const turb_optics *op,
                                    const turb_opts *o, int height, int width, turb_blur_info *info,
                                    turb__blur_field **out, char *rep, size_t nrep)
{
    *out = NULL;
    if (o->wind && o->boiling > 0)
        return turb__fail(TURB_ERR_UNSUPPORTED, "opts.boiling = %g with opts.blur_model = TURB_BLUR_MODEL_FIELD: the "
                          "breathing field is frozen in its layers' frames (boiling is not modelled); use 0 or "
                          "TURB_BLUR_MODEL_PHYSICAL", o->boiling);
    if (!isfinite(op->r0) || !(op->d_over_r0 > 0))
        return turb__fail(TURB_ERR_UNSUPPORTED, "opts.blur_model = TURB_BLUR_MODEL_FIELD with Cn^2 = 0: no turbulence "
                          "to breathe; use TURB_BLUR_MODEL_PHYSICAL or blur mean");
    int n = o->n_layers ? o->n_layers : 4;
    if (n < 1 || n > FIELD_MAX_LAYERS)
        return turb__fail(TURB_ERR_INVALID_ARG, "n_layers = %d with opts.blur_model = TURB_BLUR_MODEL_FIELD: must be "
                          "in 1..%d", n, FIELD_MAX_LAYERS);
    turb_layer L[FIELD_MAX_LAYERS];
    double still[3] = {0, 0, 0};
    turb_status st = o->wind ? turb_layers(p, o->geometry, n, o->wind, o->n_wind, o->frame_rate, L)
                             : turb_layers(p, o->geometry, n, still, 1, 30, L);
    if (st != TURB_OK) return st;
    turb__blur_field *f = calloc(1, sizeof *f);
    if (!f) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur field)");
    f->ctx = ctx, f->H = height, f->W = width, f->layers = n, f->wind = o->wind != NULL;
    f->pairs = f->wind ? (n + 1) / 2 : 1;
    double gain;
    if ((st = gain_of(p, op, &gain)) != TURB_OK) goto fail;
    f->sigma = fabs(gain) > 0 ? info->scales.pixel_sharpness_cv / fabs(gain) : 0;
    double kappa = turb__psf_kappa(op);
    /* rho_j on the lags, shares */
    int nl = FIELD_LAG + 1;
    double *rho = malloc(sizeof(double) * nl * nl * n), *full = malloc(sizeof(double) * FIELD_DESIGN * FIELD_DESIGN * n);
    if (!rho || !full) {
        free(rho), free(full);
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur field design)");
        goto fail;
    }
    double tot = 0, xi[PSF_SCALES_CELLS], cc[PSF_SCALES_CELLS];
    for (int ly = 0; ly < nl; ++ly)
        for (int lx = 0; lx <= ly; ++lx) { /* the box is symmetric under x <-> y */
            turb__psf_cells_box(p, op, lx, ly, xi, cc);
            for (int j = 0; j < n; ++j) {
                double v = 0;
                for (int i = 0; i < PSF_SCALES_CELLS; ++i) v += xi[i] >= L[j].xi_a && (xi[i] < L[j].xi_b || j == n - 1) ? cc[i] : 0;
                rho[(size_t)j * nl * nl + ly * nl + lx] = rho[(size_t)j * nl * nl + lx * nl + ly] = v;
            }
        }
    for (int j = 0; j < n; ++j) {
        double *r = rho + (size_t)j * nl * nl, r0 = r[0];
        f->share[j] = r0, tot += r0;
        for (int i = 0; i < nl * nl; ++i) r[i] = r0 > 0 ? r[i] / r0 : i == 0; /* an empty layer: white, share 0 */
    }
    for (int j = 0; j < n; ++j) f->share[j] = tot > 0 ? f->share[j] / tot : 1.0 / n;
    /* kernels and the radius */
    int R = 0;
    double worst = 0;
    for (int j = 0; j < n && st == TURB_OK; ++j) st = kernel_of(ctx, rho + (size_t)j * nl * nl, full + (size_t)j * FIELD_DESIGN * FIELD_DESIGN);
    if (st == TURB_OK)
        for (R = 0; R < FIELD_MAX_RADIUS; ++R) {
            worst = 0;
            for (int j = 0; j < n; ++j) {
                double in = 0, all = 0;
                for (int y = -FIELD_DESIGN / 2; y < FIELD_DESIGN / 2; ++y)
                    for (int x = -FIELD_DESIGN / 2; x < FIELD_DESIGN / 2; ++x) {
                        double v = kernel_at(full + (size_t)j * FIELD_DESIGN * FIELD_DESIGN, y, x);
                        all += v * v;
                        if (abs(x) <= R && abs(y) <= R) in += v * v;
                    }
                worst = fmax(worst, all > 0 ? 1 - in / all : 0);
            }
            if (worst <= FIELD_KERNEL_CUT) break;
        }
    f->R = R;
    /* the cut kernels, renormalised; their autocorrelations (design) */
    int side = 2 * R + 1;
    double corr[3] = {0, 0, 0}, cframe = 0;
    double *hk = malloc(sizeof(double) * side * side * n);
    if (!hk && st == TURB_OK) st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur field design)");
    for (int j = 0; j < n && st == TURB_OK; ++j) {
        double *h = hk + (size_t)j * side * side, e = 0;
        for (int y = -R; y <= R; ++y)
            for (int x = -R; x <= R; ++x) {
                double v = kernel_at(full + (size_t)j * FIELD_DESIGN * FIELD_DESIGN, y, x);
                h[(y + R) * side + x + R] = v, e += v * v;
            }
        for (int i = 0; i < side * side; ++i) h[i] /= sqrt(e);
        /* autocorrelation at lag (lx, ly) */
#define ACF(lx, ly, res)                                                                         \
    do {                                                                                         \
        double a_ = 0;                                                                           \
        for (int y_ = 0; y_ < side; ++y_)                                                        \
            for (int x_ = 0; x_ < side; ++x_) {                                                  \
                int yy_ = y_ + (ly), xx_ = x_ + (lx);                                            \
                if (yy_ >= 0 && yy_ < side && xx_ >= 0 && xx_ < side) a_ += h[y_ * side + x_] * h[yy_ * side + xx_]; \
            }                                                                                    \
        res = a_;                                                                                \
    } while (0)
        double c1, c2, c4;
        ACF(1, 0, c1);
        ACF(2, 0, c2);
        ACF(4, 0, c4);
        corr[0] += f->share[j] * c1, corr[1] += f->share[j] * c2, corr[2] += f->share[j] * c4;
#undef ACF
    }
    free(rho);
    if (st != TURB_OK) {
        free(full), free(hk);
        goto fail;
    }
    /* with wind, the drift (blur_field_drift.c): the fraction of the layers' shifts that gives c one frame
     * later the second-order theory's correlation, the crossfade's factor included */
    turb__field_drift dr = {.frac = 1 / kappa};
    if (f->wind && (st = turb__blur_field_drift(ctx, p, o, n, L, f->share, hk, R, height, width, kappa, &dr)) != TURB_OK) {
        free(full), free(hk);
        goto fail;
    }
    for (int j = 0; j < n && f->wind; ++j) f->drift[j][0] = dr.frac * L[j].shift_x, f->drift[j][1] = dr.frac * L[j].shift_y;
    /* the FFT grid: pixel (y, x) at cell (y + R, x + R); the field is periodic on it, and G >= H + 2R
     * keeps every pair of image pixels closer than G - 2R along the wrap, so the covariance the
     * image sees is the kernels' (no wrap-around term) */
    /* With wind, epochs: epoch e's field (noise keyed by (seed, e)) serves frames |t - e T| < T with
     * weight cos(pi (t - e T) / 2T), crossfaded into e + 1 (w_e^2 + w_{e+1}^2 = 1, so c's variance and
     * spatial covariance stay exact). Over its life of 2T frames a layer drifting by d px/frame moves
     * 2 T |d|; with 2 T |d| <= G - H - 2R - 1 no pixel of the image is ever reached again by what has
     * left the window (no wrap in time): so no part of c recurs, at any frame (epochs are independent,
     * Philox-keyed up to 2^56). The grid gets room for FIELD_MIN_EPOCH frames, within a bound (blur_field_drift.c). */
    turb__blur_field_grid(height, width, R, n, f->wind, (const double (*)[2])f->drift, &f->gy, &f->gx, &f->T);
    if (dr.redraw) f->T = 1;
    if (dr.T > 0 && dr.T < f->T) f->T = dr.T; /* the epoch chosen with the drift (within the grid's room) */
    size_t cells = (size_t)f->gx * f->gy;
    f->tables = f->wind ? n : 1;
    float *Ht = malloc(sizeof(float) * cells * n);
    double *z = malloc(sizeof(double) * 2 * cells);
    if (!Ht || !z) st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur field tables)");
    for (int j = 0; j < n && st == TURB_OK; ++j) {
        memset(z, 0, sizeof(double) * 2 * cells);
        const double *h = hk + (size_t)j * side * side;
        for (int y = -R; y <= R; ++y)
            for (int x = -R; x <= R; ++x)
                z[2 * (((size_t)(y + f->gy) % f->gy) * f->gx + (x + f->gx) % f->gx)] = h[(y + R) * side + x + R];
        if ((st = turb__fft2_double(ctx, f->gy, f->gx, 1, z, TURB_FFT_FORWARD)) != TURB_OK) break;
        for (size_t i = 0; i < cells; ++i) Ht[(size_t)j * cells + i] = (float)z[2 * i]; /* h even: real */
    }
    /* one frame later (wind): c moves by drift_j in layer j, exactly (a Fourier shift of the periodic
     * field), so its correlation is sum_j share_j sum_k H_j^2 cos(2 pi k' . drift_j / G) / sum_k H_j^2 */
    for (int j = 0; j < n && st == TURB_OK && f->wind; ++j) {
        double num = 0, den = 0;
        for (int ky = 0; ky < f->gy; ++ky)
            for (int kx = 0; kx < f->gx; ++kx) {
                double hh = Ht[(size_t)j * cells + (size_t)ky * f->gx + kx], kxs = kx <= f->gx / 2 ? kx : kx - f->gx,
                       kys = ky <= f->gy / 2 ? ky : ky - f->gy;
                hh *= hh;
                num += hh * cos(2 * TURB_PI * (kxs * f->drift[j][0] / f->gx + kys * f->drift[j][1] / f->gy)), den += hh;
            }
        cframe += f->share[j] * num / den;
    }
    /* the crossfade: frames t and t + 1 share w_e(t) w_e(t+1) + w_{e+1}(t) w_{e+1}(t+1) = cos(pi / 2T) */
    if (f->wind) cframe *= cos(TURB_PI / (2.0 * f->T));
    /* without wind one field of the summed spectrum: sum_j share_j H_j^2 has the covariance sum_j share_j
     * (h_j * h_j), with one noise field per frame instead of one per layer */
    if (st == TURB_OK && !f->wind)
        for (size_t i = 0; i < cells; ++i) {
            double v = 0;
            for (int j = 0; j < n; ++j) v += f->share[j] * (double)Ht[(size_t)j * cells + i] * Ht[(size_t)j * cells + i];
            Ht[i] = (float)sqrt(v);
        }
    free(z), free(full), free(hk);
    cl_int err = CL_SUCCESS;
    if (st == TURB_OK) {
        f->H_tab = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(float) * cells * f->tables, Ht, &err);
        if (err == CL_SUCCESS) f->grid = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, sizeof(float) * 2 * cells * f->pairs, NULL, &err);
        if (err == CL_SUCCESS && f->wind)
            f->grid2 = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, sizeof(float) * 2 * cells * f->pairs, NULL, &err);
        if (err == CL_SUCCESS) f->spec = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, sizeof(float) * 2 * cells, NULL, &err);
        if (err == CL_SUCCESS) f->bx = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY, sizeof(float) * 2 * f->gx * n, NULL, &err);
        if (err == CL_SUCCESS) f->by = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY, sizeof(float) * 2 * f->gy * n, NULL, &err);
        cl_int zero[2 * FIELD_MAX_LAYERS] = {0}; /* lattice offsets: epoch 0's window at the origin */
        if (err == CL_SUCCESS)
            f->m = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(cl_int) * 2 * n, zero, &err);
        if (err == CL_SUCCESS) f->amp = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY, sizeof(float) * 2 * n, NULL, &err);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (blur field)");
    }
    free(Ht);
    if (st == TURB_OK && !(f->bx_h = malloc(sizeof(float) * 2 * f->gx * n))) st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory");
    if (st == TURB_OK && !(f->by_h = malloc(sizeof(float) * 2 * f->gy * n))) st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory");
    f->nsub_max = 1;
    if (st == TURB_OK)
        st = turb__kernel_create(ctx, "noise.cl+blur_field.cl", f->wind ? "blur_field_noise_spectrum" : "blur_field_noise",
                                 NULL, &f->k_noise);
    if (st == TURB_OK) st = turb__kernel_create(ctx, "noise.cl+blur_field.cl", "blur_field_spectrum", NULL, &f->k_spec);
    if (st == TURB_OK) st = turb__kernel_create(ctx, "noise.cl+blur_field.cl", "blur_field_apply", NULL, &f->k_apply);
    if (st == TURB_OK && !f->wind) st = turb__fft_many_create(ctx, f->gy, f->gx, f->pairs, &f->fwd);
    if (st == TURB_OK) st = turb__fft_many_create(ctx, f->gy, f->gx, 1, &f->bwd);
    if (st != TURB_OK) goto fail;
    info->field.layers = n, info->field.radius = R, info->field.grid_height = f->gy, info->field.grid_width = f->gx;
    info->field.sigma = f->sigma, info->field.gain = gain, info->field.kernel_mass = worst;
    for (int i = 0; i < 3; ++i) info->field.corr[i] = corr[i];
    info->field.corr_frame = cframe;
    info->field.corr_frame_theory = dr.derived ? dr.theory_lags[0] : NAN;
    info->field.drift_fraction = f->wind ? dr.frac : 0;
    info->field.epoch_frames = f->wind ? f->T : 0;
    for (int k = 0; k < TURB__FIELD_LAGS; ++k)
        info->field.corr_lags_theory[k] = dr.theory_lags[k], info->field.corr_lags[k] = f->wind ? dr.design_lags[k] : NAN;
    snprintf(rep, nrep,
             "breathing field: K = Kbar + c psi (psi's OTF T ln(T/diffraction)), c Gaussian, sd %.3g (pixel sharpness "
             "CV %.3g / gain %.3g), %d layers (kernel radius %d px, %.1e of its energy left out; %dx%d field grid), "
             "design correlation %.2f / %.2f / %.2f at 1 / 2 / 4 px%s",
             f->sigma, info->scales.pixel_sharpness_cv, fabs(gain), n, R, worst, f->gy, f->gx, corr[0], corr[1],
             corr[2], "");
    size_t len = strlen(rep);
    if (f->wind)
        snprintf(rep + len, nrep - len, ", %.2f one frame later (frozen in the flow's layers, drifting along their "
                 "shifts at %.3g of their speed, %s; epochs of %d frames crossfaded, so no part of c recurs)",
                 cframe, dr.frac,
                 !dr.derived  ? "1/kappa: D/r0 beyond the second-order theory's pupil samples"
                 : dr.redraw  ? "none: the second-order theory decorrelates it within a frame, so it is redrawn every frame"
                 : dr.clamped ? "the most it drifts, where the second-order theory decorrelates faster"
                           : "so that c one frame later is the second-order theory's",
                 f->T);
    len = strlen(rep);
    if (f->wind && dr.T > 0)
        snprintf(rep + len, nrep - len, "; 2 / 3 / 4 frames later %.2f / %.2f / %.2f against the theory's %.2f / %.2f / "
                 "%.2f (the epoch length chosen with the drift to match them)", dr.design_lags[1], dr.design_lags[2],
                 dr.design_lags[3], dr.theory_lags[1], dr.theory_lags[2], dr.theory_lags[3]);
    else if (!f->wind)
        snprintf(rep + len, nrep - len, ", redrawn every frame (no wind)");
    *out = f;
    return TURB_OK;
fail:
    turb__blur_field_destroy(f);
    return st;
}

/* s t mod g for t < 2^63 without losing the fraction: t = t_hi 2^26 + t_lo. */
static double shift_mod(double s, int64_t t, int g)
{
    double hi = fmod(fmod(s * 67108864.0, g) * (double)(t >> 26), g), lo = fmod(s * (double)(t & 67108863), g);
    double a = fmod(hi + lo, g);
    return a < 0 ? a + g : a;
}

/* Epoch e's noise spectra into buffer g. With wind drawn in frequency (blur_field_noise_spectrum: the law of
 * the FFT of white noise, without the FFT); without wind the frame's (e = index): the noise kernel, then one
 * batched forward FFT (the frames of earlier builds, bit for bit). */
static turb_status noise_enqueue(turb__blur_field *f, uint64_t seed, uint64_t epoch, cl_mem g)
{
    uint64_t key = splitmix64(seed ^ ((uint64_t)FIELD_TAG << 32));
    cl_uint k0 = (cl_uint)key, k1 = (cl_uint)(key >> 32), c2 = (cl_uint)epoch,
            c3 = ((cl_uint)(epoch >> 32) << 8) ^ (FIELD_TAG & 0xffffff00u);
    cl_int gx = f->gx, gy = f->gy, nn = f->wind ? f->layers : 1;
    size_t g3[3] = {(size_t)f->gx, (size_t)f->gy, (size_t)f->pairs};
    if (f->wind) {
        cl_float scale = (cl_float)sqrt((double)f->gx * f->gy);
        return TURB_LAUNCH(f->ctx->queue, f->k_noise, 3, g3, TURB_ARG(gx), TURB_ARG(gy), TURB_ARG(k0), TURB_ARG(k1),
                           TURB_ARG(c2), TURB_ARG(c3), TURB_ARG(scale), TURB_ARG(g));
    }
    turb_status st = TURB_LAUNCH(f->ctx->queue, f->k_noise, 3, g3, TURB_ARG(gx), TURB_ARG(gy), TURB_ARG(nn),
                                 TURB_ARG(k0), TURB_ARG(k1), TURB_ARG(c2), TURB_ARG(c3), TURB_ARG(f->m), TURB_ARG(g));
    return st ? st : turb__fft_many_enqueue(f->fwd, g, TURB_FFT_FORWARD);
}

/* Host and device tables of the frame's Fourier shifts and amplitudes for up to m times. */
static turb_status tables_for(turb__blur_field *f, int m)
{
    if (m <= f->nsub_max) return TURB_OK;
    int n = f->tables;
    float *bx = malloc(sizeof(float) * 2 * f->gx * n * m), *by = malloc(sizeof(float) * 2 * f->gy * n * m);
    cl_int err = CL_SUCCESS;
    cl_mem dbx = NULL, dby = NULL, damp = NULL;
    if (bx && by) dbx = turb__create_buffer(f->ctx->context, CL_MEM_READ_ONLY, sizeof(float) * 2 * f->gx * n * m, NULL, &err);
    if (bx && by && err == CL_SUCCESS) dby = turb__create_buffer(f->ctx->context, CL_MEM_READ_ONLY, sizeof(float) * 2 * f->gy * n * m, NULL, &err);
    if (bx && by && err == CL_SUCCESS) damp = turb__create_buffer(f->ctx->context, CL_MEM_READ_ONLY, sizeof(float) * 2 * n * m, NULL, &err);
    if (!bx || !by || err != CL_SUCCESS) {
        free(bx), free(by);
        if (dbx) clReleaseMemObject(dbx);
        if (dby) clReleaseMemObject(dby);
        return !bx || !by ? turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur field exposure tables)")
                          : turb__cl_fail(err, "clCreateBuffer (blur field exposure tables)");
    }
    free(f->bx_h), free(f->by_h);
    clReleaseMemObject(f->bx), clReleaseMemObject(f->by), clReleaseMemObject(f->amp);
    f->bx_h = bx, f->by_h = by, f->bx = dbx, f->by = dby, f->amp = damp, f->nsub_max = m;
    return TURB_OK;
}

turb_status turb__blur_field_set_exposure(turb__blur_field *f, int K, double E)
{
    if (!f || !f->wind || K <= 1) return TURB_OK;
    turb_status st = f->k_sum ? TURB_OK
                              : turb__kernel_create(f->ctx, "noise.cl+blur_field.cl", "blur_field_spectrum_sum", NULL, &f->k_sum);
    if (st == TURB_OK) st = tables_for(f, K < TURB__FIELD_MAX_SUB ? K : TURB__FIELD_MAX_SUB);
    if (st == TURB_OK) f->K = K, f->E = E;
    return st;
}

/* The noise spectra of epochs e and e + 1 in their slots (e & 1), drawn where not held. */
static turb_status epochs_enqueue(turb__blur_field *f, uint64_t seed, int64_t e)
{
    for (int64_t ee = e; ee <= e + 1; ++ee) {
        int sl = (int)(ee & 1);
        if (f->valid[sl] && f->epoch[sl] == ee && f->seed[sl] == seed) continue;
        f->valid[sl] = 0;
        turb_status st = noise_enqueue(f, seed, (uint64_t)ee, sl ? f->grid2 : f->grid);
        if (st != TURB_OK) return st;
        f->valid[sl] = 1, f->epoch[sl] = ee, f->seed[sl] = seed;
    }
    return TURB_OK;
}

/* The epoch of time index + u and its crossfade weights, by slot (e & 1). */
static int64_t epoch_of(const turb__blur_field *f, int64_t index, double u, double w[2])
{
    int64_t e;
    double v[2];
    turb__crossfade_at(f->T, index, u, &e, v);
    w[e & 1] = v[0], w[(e + 1) & 1] = v[1];
    return e;
}

/* c at the m times index + u[s] (one epoch pair; u = {0}: frame index itself), each weighted `weight`,
 * summed into spec (added where accumulate). Layer j is moved by drift_j t, reduced mod G without losing
 * the fraction. */
static turb_status spectrum_enqueue(turb__blur_field *f, uint64_t seed, int64_t index, int m, const double *u,
                                    double weight, int accumulate)
{
    cl_command_queue q = f->ctx->queue;
    int n = f->tables;
    float amp[2 * FIELD_MAX_LAYERS * TURB__FIELD_MAX_SUB];
    double cells = (double)f->gx * f->gy, w[2] = {1, 0};
    int64_t e = index;
    for (int s = 0; s < m; ++s) {
        if (f->wind) e = epoch_of(f, index, u[s], w);
        for (int j = 0; j < n; ++j) {
            double ax = f->wind ? shift_mod(f->drift[j][0], index, f->gx) : 0;
            double ay = f->wind ? shift_mod(f->drift[j][1], index, f->gy) : 0;
            if (u[s] != 0) {
                ax = fmod(ax + f->drift[j][0] * u[s], f->gx), ay = fmod(ay + f->drift[j][1] * u[s], f->gy);
                ax += ax < 0 ? f->gx : 0, ay += ay < 0 ? f->gy : 0;
            }
            for (int sl = 0; sl < 2; ++sl)
                amp[(s * 2 + sl) * n + j] = (float)(weight * f->sigma * (f->wind ? sqrt(f->share[j]) : 1) * w[sl] / cells);
            float *bx = f->bx_h + 2 * ((size_t)s * n + j) * f->gx, *by = f->by_h + 2 * ((size_t)s * n + j) * f->gy;
            for (int k = 0; k < f->gx; ++k) {
                double th = -2 * TURB_PI * (k <= f->gx / 2 ? k : k - f->gx) * ax / f->gx;
                bx[2 * k] = (float)cos(th), bx[2 * k + 1] = (float)sin(th);
            }
            for (int k = 0; k < f->gy; ++k) {
                double th = -2 * TURB_PI * (k <= f->gy / 2 ? k : k - f->gy) * ay / f->gy;
                by[2 * k] = (float)cos(th), by[2 * k + 1] = (float)sin(th);
            }
        }
    }
    cl_int err = clEnqueueWriteBuffer(q, f->amp, CL_TRUE, 0, sizeof(float) * 2 * n * m, amp, 0, NULL, NULL);
    if (err == CL_SUCCESS) err = clEnqueueWriteBuffer(q, f->bx, CL_TRUE, 0, sizeof(float) * 2 * f->gx * n * m, f->bx_h, 0, NULL, NULL);
    if (err == CL_SUCCESS) err = clEnqueueWriteBuffer(q, f->by, CL_TRUE, 0, sizeof(float) * 2 * f->gy * n * m, f->by_h, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueWriteBuffer (blur field)");
    turb_status st = !f->wind ? noise_enqueue(f, seed, (uint64_t)index, f->grid) : epochs_enqueue(f, seed, e);
    if (st != TURB_OK) return st;
    cl_int gx = f->gx, gy = f->gy, nl = n, eps = f->wind ? 2 : 1, ns = m, acc = accumulate;
    cl_mem g2nd = f->wind ? f->grid2 : f->grid;
    size_t g2[2] = {(size_t)f->gx, (size_t)f->gy};
    if (u[0] != 0) /* an exposure's sub-frames (with wind) */
        return TURB_LAUNCH(q, f->k_sum, 2, g2, TURB_ARG(gx), TURB_ARG(gy), TURB_ARG(nl), TURB_ARG(ns), TURB_ARG(f->grid),
                           TURB_ARG(f->grid2), TURB_ARG(f->H_tab), TURB_ARG(f->bx), TURB_ARG(f->by), TURB_ARG(f->amp),
                           TURB_ARG(acc), TURB_ARG(f->spec));
    return TURB_LAUNCH(q, f->k_spec, 2, g2, TURB_ARG(gx), TURB_ARG(gy), TURB_ARG(nl), TURB_ARG(eps), TURB_ARG(f->grid),
                       TURB_ARG(g2nd), TURB_ARG(f->H_tab), TURB_ARG(f->bx), TURB_ARG(f->by), TURB_ARG(f->amp),
                       TURB_ARG(f->spec));
}

/* c of frame index into spec (real part: c on the grid). Without wind: one noise field of epoch `index`,
 * its FFT, times the summed spectrum. With wind: the layers' noise spectra of epochs e = floor(t / T) and
 * e + 1 (each made once, then kept in slot e & 1: a frame draws noise only when it enters a new epoch),
 * each times H_j, its crossfade weight and the Fourier shift e^{-2 pi i k' . drift_j t / G} (k' the signed
 * frequency), summed; with an exposure the mean over its sub-frame times (c is linear in the
 * spectra): one spectrum pass per run of sub-frames in one epoch (at most TURB__FIELD_MAX_SUB a pass), one
 * backward FFT. */
static turb_status field_enqueue(turb__blur_field *f, uint64_t seed, int64_t index)
{
    turb_status st = TURB_OK;
    if (f->K > 1) {
        double u[TURB__FIELD_MAX_SUB], w[2];
        int m = 0, passes = 0;
        int64_t e = 0;
        for (int k = 0; k <= f->K && st == TURB_OK; ++k) {
            double uk = k < f->K ? (k + 0.5) * f->E / f->K : 0;
            int64_t ek = k < f->K ? epoch_of(f, index, uk, w) : e;
            if (m && (k == f->K || ek != e || m == TURB__FIELD_MAX_SUB)) {
                st = spectrum_enqueue(f, seed, index, m, u, 1.0 / f->K, passes++ > 0);
                m = 0;
            }
            if (k < f->K) e = ek, u[m++] = uk;
        }
    } else {
        double u0 = 0;
        st = spectrum_enqueue(f, seed, index, 1, &u0, 1, 0);
    }
    return st == TURB_OK ? turb__fft_many_enqueue(f->bwd, f->spec, TURB_FFT_BACKWARD) : st;
}

turb_status turb__blur_field_enqueue(turb__blur_field *f, uint64_t seed, int64_t index, cl_mem frame, cl_mem psi,
                                     int channels)
{
    turb_status st = field_enqueue(f, seed, index);
    if (st != TURB_OK) return st;
    cl_int w = f->W, h = f->H, C = channels, gx = f->gx, r = f->R;
    size_t g2[2] = {(size_t)f->W, (size_t)f->H};
    return TURB_LAUNCH(f->ctx->queue, f->k_apply, 2, g2, TURB_ARG(w), TURB_ARG(h), TURB_ARG(C), TURB_ARG(gx),
                       TURB_ARG(r), TURB_ARG(f->spec), TURB_ARG(psi), TURB_ARG(frame));
}

turb_status turb__blur_field_sample(turb__blur_field *f, uint64_t seed, int64_t index, float *out)
{
    turb_status st = field_enqueue(f, seed, index);
    if (st != TURB_OK) return st;
    size_t row = sizeof(float) * 2 * f->gx;
    float *tmp = malloc(row * f->H);
    if (!tmp) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur field sample)");
    cl_int err = clEnqueueReadBuffer(f->ctx->queue, f->spec, CL_TRUE, row * f->R, row * f->H, tmp, 0, NULL, NULL);
    if (err == CL_SUCCESS)
        for (int y = 0; y < f->H; ++y)
            for (int x = 0; x < f->W; ++x) out[(size_t)y * f->W + x] = tmp[2 * ((size_t)y * f->gx + x + f->R)];
    free(tmp);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clEnqueueReadBuffer (blur field)");
}
