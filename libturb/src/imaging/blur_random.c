/* blur = TURB_BLUR_RANDOM: per-frame random, spatially varying short-exposure
 * PSFs (docs/blur.md, "blur = random").
 *
 * Phase. The point source's pupil phase is the sum of n_L layered Kolmogorov
 * screens cut from the scene's Cn^2 path: layer j holds an equal share of
 * r0^(-5/3) ~ \int Cn^2 (1 - xi)^(5/3) dxi (spherical-wave weight, xi from the
 * camera), so r0_j = r0 n_L^(3/5) in pupil units (a screen at xi seen through a
 * footprint D (1 - xi), rescaled to the pupil). The ray of image angle theta
 * crosses the layer at theta xi L, i.e. at theta L xi / (1 - xi) in pupil units;
 * the layer's effective t_j = xi_j / (1 - xi_j) is chosen so that
 *   t_j^(5/3) = \int_j Cn^2 xi^(5/3) / \int_j Cn^2 (1 - xi)^(5/3),
 * which makes the model's angular structure function of the point phase
 * sum_j 6.88 r0_j^(-5/3) (theta t_j L)^(5/3) = 2.91 k^2 theta^(5/3) \int Cn^2 z^(5/3) dz
 * = (theta / theta0)^(5/3) exactly, the library's theta0 (optics.c), as well as r0.
 * Screens: FFT screens, PSD 0.023 r0^(-5/3) f^(-11/3) (f in cycles/m), plus three
 * levels of 3x3 subharmonics (Lane et al. 1992; Johansson & Gavel 1994; Schmidt,
 * "Numerical Simulation of Optical Wave Propagation", 2010, Listing 9.3); one
 * complex FFT gives two independent real screens (real and imaginary parts).
 * When the layer screens would not fit (footprints far apart: theta0 << patch
 * spacing), every patch gets its own independent screen instead.
 * Piston and Z-tilt (least-squares plane over the pupil samples) are removed.
 *
 * PSF. Pupil samples dx = lambda f / (pitch M s): the pupil-field
 * autocorrelation at the lag s k is the OTF at nu = k / M cycles/px, the
 * frequencies of an M x M pixel PSF. Per patch the OTF O(k) (two FFTs: |F|^2,
 * then its transform) is multiplied by a fixed correction C(k) = T_SE(k) /
 * T_model(k) and transformed to the M x M PSF (periodic: the mass beyond the
 * support folds back in, so every PSF sums to C(0) = 1). T_SE is the library's
 * consistent mean short exposure x diffraction (turb_mtf SHORT, what blur mean
 * uses); T_model is this model's own mean OTF, exactly, for a Gaussian phase with
 * D(r) = 6.88 (r/r0)^(5/3) and the same discrete pupil and tilt removal:
 *   T_model(r) = (1/N_p) sum_{x, x+r in P} exp(-V(x, r) / 2),
 *   V = D(r) + sum_m d_m (h_m(x) - h_m(x+r)) - d^T G d / 2,
 * q_m the orthonormal tilt modes, d_m = q_m(x) - q_m(x+r), h_m = D * q_m (over
 * the pupil), G_mn = q_m . h_n (the variance of a difference of the residual
 * (I - Pi) phi with Cov = -D/2 on zero-sum vectors). So the frame average of the
 * PSFs is the mean PSF of blur mean, up to the screens' own departures from
 * Kolmogorov. C also absorbs Z against G tilt: the warp's sigma is the G-tilt's.
 *
 * Rendering (kernels/blur.cl, blur_random_pad / blur_random_fixed): per pixel the PSF is the bilinear
 * (partition of unity) blend of the 4 nearest patch centres' PSFs, applied as a
 * direct sum with the half-sample mirror at the edges (as blur mean's). */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur_random_internal.h"

/* Layer t_j = xi_j / (1 - xi_j) from equal shares of \int Cn^2 (1-xi)^(5/3) (composite 6-point
 * Gauss-Legendre on NQ cells, cumulative, boundaries by linear interpolation of the cumulative). */
static void layer_positions(const turb_params *p, int nl, double *t)
{
    enum { NQ = 4096 };
    static const double gx[6] = {-0.9324695142031521, -0.6612093864662645, -0.2386191860831969,
                                 0.2386191860831969,  0.6612093864662645,  0.9324695142031521};
    static const double gw[6] = {0.1713244923791704, 0.3607615730481386, 0.4679139345726910,
                                 0.4679139345726910, 0.3607615730481386, 0.1713244923791704};
    double *cs = malloc(sizeof(double) * (NQ + 1)), *cc = malloc(sizeof(double) * (NQ + 1));
    if (!cs || !cc) {
        free(cs), free(cc);
        for (int j = 0; j < nl; ++j) t[j] = 1;
        return;
    }
    cs[0] = cc[0] = 0;
    for (int i = 0; i < NQ; ++i) {
        double a = (double)i / NQ, h = 0.5 / NQ, s = 0, c = 0;
        for (int q = 0; q < 6; ++q) {
            double x = a + h + h * gx[q], w = gw[q] * h * turb__cn2_at(p, x);
            s += w * pow(1 - x, 5.0 / 3.0), c += w * pow(x, 5.0 / 3.0);
        }
        cs[i + 1] = cs[i] + s, cc[i + 1] = cc[i] + c;
    }
    double prev_s = 0, prev_c = 0;
    int i = 0;
    for (int j = 0; j < nl; ++j) {
        double ts = cs[NQ] * (j + 1) / nl, tc;
        if (j == nl - 1) tc = cc[NQ], ts = cs[NQ];
        else {
            while (i < NQ && cs[i + 1] < ts) ++i;
            double f = cs[i + 1] > cs[i] ? (ts - cs[i]) / (cs[i + 1] - cs[i]) : 0;
            tc = cc[i] + f * (cc[i + 1] - cc[i]);
        }
        double R = (ts - prev_s) > 0 ? (tc - prev_c) / (ts - prev_s) : 0;
        t[j] = pow(R, 0.6);
        prev_s = ts, prev_c = tc;
    }
    free(cs), free(cc);
}

void turb__blur_random_destroy(turb__blur_random *r)
{
    if (!r) return;
    turb__rbf_free(r);
    turb__rbx_free(r);
    for (int i = 0; i < r->n_screens; ++i) free(r->scr[i].tab.tw), free(r->scr[i].amp), free(r->scr[i].kern);
    for (int k = 0; k < RB_MAX_THREADS; ++k)
        free(r->tb[k].work), free(r->tb[k].col), free(r->tb[k].phase), free(r->tb[k].tmp), free(r->tb[k].scr),
            free(r->tb[k].wbuf);
    free(r->lagcols);
    free(r->tabN.tw), free(r->tabM.tw);
    free(r->mask), free(r->corr), free(r->off), free(r->scrbuf);
    free(r->psf_host);
    turb__rbd_destroy(r->dev);
    if (r->dev_psf) clReleaseMemObject(r->dev_psf);
    if (r->scratch) clReleaseMemObject(r->scratch);
    if (r->pad) clReleaseMemObject(r->pad);
    if (r->k_pad_c) clReleaseKernel(r->k_pad_c);
    if (r->k_fixed_c) clReleaseKernel(r->k_fixed_c);
    turb__rb_pooled_release(r);
    turb__rb_basis_release(r);
    turb__rb_tiles_release(r);
    free(r);
}

/* The mean PSF (inverse DFT of T_SE on an nb x nb pixel grid) and the smallest power-of-two
 * support holding RB_SUPPORT_MASS of it, clamped at RB_MAX_SUPPORT; *tail: the mass beyond. */
static turb_status choose_support(turb__blur_random *r, int *M, double *tail)
{
    int nb = 512;
    fft_table t;
    double *a = malloc(sizeof(double) * 2 * nb * nb), *col = malloc(sizeof(double) * 2 * nb);
    if (!a || !col || !turb__rb_tab_init(&t, nb)) {
        free(a), free(col);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: mean PSF)");
    }
    for (int y = 0; y < nb; ++y)
        for (int x = 0; x < nb; ++x) {
            double T;
            turb__mtf_eval(&r->p, &r->op, TURB_MTF_SHORT, TURB_ATM_KOLMOGOROV, (double)turb__wrap(x, nb) / nb,
                           (double)turb__wrap(y, nb) / nb, &T);
            a[2 * ((size_t)y * nb + x)] = T, a[2 * ((size_t)y * nb + x) + 1] = 0;
        }
    turb__rb_fft2(a, nb, &t, +1, col);
    *M = RB_MAX_SUPPORT;
    *tail = 0;
    for (int m = 8; m <= RB_MAX_SUPPORT; m *= 2) {
        double in = 0;
        for (int v = -m / 2; v < m / 2; ++v)
            for (int u = -m / 2; u < m / 2; ++u) in += a[2 * ((size_t)((v + nb) % nb) * nb + (u + nb) % nb)];
        in /= (double)nb * nb;
        *M = m, *tail = 1 - in;
        if (in >= RB_SUPPORT_MASS) break;
    }
    free(a), free(col), free(t.tw);
    return TURB_OK;
}

/* Subharmonic amplitudes: sqrt of the PSD integrated over each subharmonic cell (side df / 3^p
 * centred at (a, b) df / 3^p; 16 x 16 midpoint sub-grid), not the PSD at its centre. The centre
 * value under-fills the steep f^(-11/3) spectrum near DC: measured on the exact structure function
 * of a 512-sample screen (r0 = 57 samples), centre sampling gives 0.88 / 0.75 / 0.68 of
 * Kolmogorov's D at lags 8 / 86 / 170, cell integration 0.98 / 0.95 / 0.93. */
static void subharmonic_amplitudes(screen_spec *sc, int n)
{
    double df = 1 / (n * sc->dx), c = KOL_PSD * pow(sc->r0[0], -5.0 / 3.0);
    for (int lev = 1; lev <= 3; ++lev) {
        double dfp = df / pow(3, lev);
        for (int i = 0; i < 9; ++i) {
            int a = i % 3 - 1, b = i / 3 - 1;
            double acc = 0;
            if (a || b)
                for (int v = 0; v < 16; ++v)
                    for (int u = 0; u < 16; ++u) {
                        double fx = (a + (u + 0.5) / 16 - 0.5) * dfp, fy = (b + (v + 0.5) / 16 - 0.5) * dfp;
                        acc += c * pow(fx * fx + fy * fy, -11.0 / 6.0);
                    }
            sc->sh[lev - 1][i] = sqrt(acc / 256) * dfp;
        }
    }
}

/* The phase structure function of the model's own screens on the K x K lag grid (wrapped,
 * |lag| < K/2 per axis, in samples): a screen's real part has the covariance
 * sum_f A(f)^2 cos(2 pi f . l) (FFT cells and subharmonics alike, E|c|^2 = 2 A^2), so
 * D(l) = 2 sum_f A(f)^2 (1 - cos(2 pi f . l)), summed over the layers a patch sees. Exact for
 * these Gaussian screens (periodic and subharmonic terms are stationary); it replaces the ideal
 * 6.88 (r/r0)^(5/3) so that the correction also absorbs what the screens miss (power beyond
 * their Nyquist frequency and below their lowest subharmonic). */
static turb_status model_structure(const turb__blur_random *r, int K, double *Dl)
{
    memset(Dl, 0, sizeof(double) * (size_t)K * K);
    /* with wind every layer has its own share: its part weighs scale_j^2 (1 without) */
    int nparts = r->wind ? r->wl : r->nl ? r->nl : (r->n_screens ? 1 : 0);
    for (int j = 0; j < nparts; ++j) {
        const screen_spec *sc = &r->scr[r->nl || r->wind ? j / 2 : 0];
        double wj = r->wind ? r->scale[j] * r->scale[j] : 1;
        int n = sc->side;
        double *c = malloc(sizeof(double) * 2 * (size_t)n * n), *col = malloc(sizeof(double) * 2 * n);
        if (!c || !col) {
            free(c), free(col);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: structure function)");
        }
        for (size_t i = 0; i < (size_t)n * n; ++i) c[2 * i] = sc->amp[i] * sc->amp[i], c[2 * i + 1] = 0;
        turb__rb_fft2(c, n, &sc->tab, +1, col);
        double c00 = c[0], df = 1 / (n * sc->dx);
        for (int y = 0; y < K; ++y)
            for (int x = 0; x < K; ++x) {
                int ly = turb__wrap(y, K), lx = turb__wrap(x, K);
                size_t i = (size_t)((ly % n + n) % n) * n + (lx % n + n) % n;
                double d = 2 * (c00 - c[2 * i]);
                for (int lev = 1; lev <= 3; ++lev) {
                    double dfp = df / pow(3, lev);
                    for (int b = -1; b <= 1; ++b)
                        for (int a = -1; a <= 1; ++a) {
                            if (!a && !b) continue;
                            double A = sc->sh[lev - 1][(b + 1) * 3 + a + 1], A2 = A * A;
                            d += 2 * A2 * (1 - cos(2 * TURB_PI * dfp * (a * lx + b * ly) * sc->dx));
                        }
                }
                Dl[(size_t)y * K + x] += wj * d;
            }
        free(c), free(col);
    }
    return TURB_OK;
}

/* The model's mean OTF on the M x M band and the correction C = T_SE / T_model (header). */
static turb_status build_correction(turb__blur_random *r)
{
    int B = r->B, M = r->M, s = r->s;
    int K = turb__rb_pow2_at_least(2 * B);
    size_t KK = (size_t)K * K;
    double *Dl = malloc(sizeof(double) * KK);
    turb_status st0 = Dl ? model_structure(r, K, Dl) : turb__fail(TURB_ERR_NO_MEMORY, "out of host memory");
    if (st0 != TURB_OK) {
        free(Dl);
        return st0;
    }
    double *dk = calloc(2 * KK, sizeof(double)), *g = calloc(2 * KK, sizeof(double)), *col = malloc(sizeof(double) * 2 * K);
    double *h = malloc(sizeof(double) * 2 * (size_t)B * B);
    fft_table t;
    r->corr = calloc((size_t)M * M, sizeof(double));
    if (!dk || !g || !col || !h || !r->corr || !turb__rb_tab_init(&t, K)) {
        free(dk), free(g), free(col), free(h), free(Dl);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: correction)");
    }
    double cx = 0.5 * (B - 1), nx = sqrt(r->sx2), ny = sqrt(r->sy2);
    /* h_m = D * (q_m P) by circular convolution on K >= 2B (lags |.| < B stay apart) */
    for (size_t i = 0; i < KK; ++i) dk[2 * i] = Dl[i];
    turb__rb_fft2(dk, K, &t, -1, col);
    for (int y = 0; y < B; ++y)
        for (int x = 0; x < B; ++x)
            if (r->mask[y * B + x]) {
                g[2 * ((size_t)y * K + x)] = (x - cx) / nx;     /* q_1 in the real part */
                g[2 * ((size_t)y * K + x) + 1] = (y - cx) / ny; /* q_2 in the imaginary part (D real and even) */
            }
    turb__rb_fft2(g, K, &t, -1, col);
    for (size_t i = 0; i < KK; ++i) {
        double ar = g[2 * i], ai = g[2 * i + 1], br = dk[2 * i], bi = dk[2 * i + 1];
        g[2 * i] = ar * br - ai * bi, g[2 * i + 1] = ar * bi + ai * br;
    }
    turb__rb_fft2(g, K, &t, +1, col);
    double G11 = 0, G12 = 0, G22 = 0;
    for (int y = 0; y < B; ++y)
        for (int x = 0; x < B; ++x) {
            double h1 = g[2 * ((size_t)y * K + x)] / KK, h2 = g[2 * ((size_t)y * K + x) + 1] / KK;
            h[2 * (y * B + x)] = h1, h[2 * (y * B + x) + 1] = h2;
            if (r->mask[y * B + x]) {
                double q1 = (x - cx) / nx, q2 = (y - cx) / ny;
                G11 += q1 * h1, G22 += q2 * h2, G12 += 0.5 * (q1 * h2 + q2 * h1);
            }
        }
    double cmax = 0;
    for (int ky = -M / 2; ky < M / 2; ++ky)
        for (int kx = -M / 2; kx < M / 2; ++kx) {
            int rx = s * kx, ry = s * ky;
            double Tm = 0;
            if (abs(rx) < B && abs(ry) < B) {
                double d1 = -rx / nx, d2 = -ry / ny, Dr = Dl[(size_t)((ry + K) % K) * K + (rx + K) % K];
                double quad = 0.5 * (d1 * d1 * G11 + 2 * d1 * d2 * G12 + d2 * d2 * G22), acc = 0;
                for (int y = (ry < 0 ? -ry : 0); y < (ry > 0 ? B - ry : B); ++y)
                    for (int x = (rx < 0 ? -rx : 0); x < (rx > 0 ? B - rx : B); ++x) {
                        int i0 = y * B + x, i1 = (y + ry) * B + x + rx;
                        if (!r->mask[i0] || !r->mask[i1]) continue;
                        double V = Dr + d1 * (h[2 * i0] - h[2 * i1]) + d2 * (h[2 * i0 + 1] - h[2 * i1 + 1]) - quad;
                        acc += exp(-0.5 * (V > 0 ? V : 0));
                    }
                Tm = acc / r->np;
            }
            double Ts;
            turb__mtf_eval(&r->p, &r->op, TURB_MTF_SHORT, TURB_ATM_KOLMOGOROV, (double)kx / M, (double)ky / M, &Ts);
            double C = Tm > 1e-12 && Ts > 0 ? Ts / Tm : 0;
            r->corr[(size_t)((ky + M) % M) * M + (kx + M) % M] = C;
            if (Ts > 1e-3) cmax = fmax(cmax, fabs(C - 1));
        }
    r->info.correction_max = cmax;
    free(Dl);
    free(dk), free(g), free(col), free(h), free(t.tw);
    return TURB_OK;
}

/* Screen sides and per-patch offsets for the layered model; 0 when a screen would exceed the cap. */
static int plan_layers(turb__blur_random *r)
{
    int P = r->P, nl = r->wind ? r->wl : RB_LAYERS; /* with wind: the flow's layers (turb__rbf_layers) */
    if (!r->wind) layer_positions(&r->p, nl, r->t);
    double rad_per_px = r->p.pixel_pitch / r->p.focal_length, L = r->p.distance;
    double omin[RB_MAX_LAYERS][2], omax[RB_MAX_LAYERS][2];
    for (int j = 0; j < nl; ++j) omin[j][0] = omin[j][1] = INFINITY, omax[j][0] = omax[j][1] = -INFINITY;
    double *o = malloc(sizeof(double) * 2 * P * nl);
    if (!o) return 0;
    for (int iy = 0; iy < r->info.patches_y; ++iy)
        for (int ix = 0; ix < r->info.patches_x; ++ix) {
            int pi = iy * r->info.patches_x + ix;
            double ty = (iy * r->info.spacing_y - 0.5 * (r->H - 1)) * rad_per_px,
                   tx = (ix * r->info.spacing_x - 0.5 * (r->W - 1)) * rad_per_px;
            for (int j = 0; j < nl; ++j) {
                double oy = ty * r->t[j] * L / r->dx, ox = tx * r->t[j] * L / r->dx;
                o[2 * (pi * nl + j)] = oy, o[2 * (pi * nl + j) + 1] = ox;
                omin[j][0] = fmin(omin[j][0], oy), omax[j][0] = fmax(omax[j][0], oy);
                omin[j][1] = fmin(omin[j][1], ox), omax[j][1] = fmax(omax[j][1], ox);
            }
        }
    int side[RB_MAX_LAYERS];
    for (int j = 0; j < nl; ++j) {
        double span = fmax(omax[j][0] - omin[j][0], omax[j][1] - omin[j][1]);
        if (!(span < 4.0 * RB_MAX_SCREEN)) {
            free(o);
            return 0;
        }
        /* twice the footprints' extent: a periodic screen's structure function peaks at half its side */
        side[j] = turb__rb_pow2_at_least((int)fmax(2.0 * r->B, 2.0 * (r->B + ceil(span) + 1)));
        if (side[j] > RB_MAX_SCREEN) {
            free(o);
            return 0;
        }
    }
    r->off = malloc(sizeof(int) * 2 * P * nl);
    if (!r->off) {
        free(o);
        return 0;
    }
    for (int pi = 0; pi < P; ++pi)
        for (int j = 0; j < nl; ++j) {
            r->off[2 * (pi * nl + j)] = (int)lround(o[2 * (pi * nl + j)] - omin[j][0]);
            r->off[2 * (pi * nl + j) + 1] = (int)lround(o[2 * (pi * nl + j) + 1] - omin[j][1]);
        }
    free(o);
    r->nl = nl;
    r->n_screens = (nl + 1) / 2;
    int omax_r[RB_MAX_LAYERS] = {0};
    for (int pi = 0; pi < P; ++pi)
        for (int j = 0; j < nl; ++j) {
            int a = r->off[2 * (pi * nl + j)], b = r->off[2 * (pi * nl + j) + 1];
            if (a > omax_r[j]) omax_r[j] = a;
            if (b > omax_r[j]) omax_r[j] = b;
        }
    double r0j = r->r0 * pow((double)nl, 0.6);
    for (int i = 0; i < r->n_screens; ++i) {
        screen_spec *sc = &r->scr[i];
        sc->layer[0] = 2 * i, sc->layer[1] = 2 * i + 1 < nl ? 2 * i + 1 : -1;
        sc->side = side[2 * i];
        if (sc->layer[1] >= 0 && side[2 * i + 1] > sc->side) sc->side = side[2 * i + 1];
        int om = omax_r[2 * i];
        if (sc->layer[1] >= 0 && omax_r[2 * i + 1] > om) om = omax_r[2 * i + 1];
        sc->used = r->B + om + 1 < sc->side ? r->B + om + 1 : sc->side;
        sc->r0[0] = sc->r0[1] = r0j;
    }
    return 1;
}

/* Pupil sampling for at least `need` samples across D: lag step s, dx, the pupil box and mask,
 * the largest lag and the field grid. */
static turb_status sampling(turb__blur_random *r, double need)
{
    const turb_optics *op = &r->op;
    int M = r->M;
    r->s = (int)ceil(need / (M * op->cutoff) - 1e-12);
    if (r->s < 1) r->s = 1;
    double nD = r->s * M * op->cutoff;
    if (!(nD <= RB_MAX_FFT))
        return turb__fail(TURB_ERR_TOO_LARGE,
                          "blur random: the pupil needs %.4g samples across D (a %d px PSF support at a diffraction "
                          "cut-off of %.3g cycles/px, D/r0 %.3g), more than %d; use blur mean",
                          nD, M, op->cutoff, op->d_over_r0, RB_MAX_FFT);
    r->dx = r->p.wavelength * r->p.focal_length / (r->p.pixel_pitch * M * r->s);
    /* pupil box B x B, centred samples (i - (B-1)/2) dx, mask |x| <= D/2 */
    int B = (int)ceil(nD) + 1;
    free(r->mask);
    r->B = B, r->np = 0, r->sx2 = r->sy2 = 0;
    r->mask = calloc((size_t)B * B, 1);
    if (!r->mask) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: pupil)");
    double c = 0.5 * (B - 1), rad = 0.5 * nD;
    for (int y = 0; y < B; ++y)
        for (int x = 0; x < B; ++x)
            if ((x - c) * (x - c) + (y - c) * (y - c) <= rad * rad) {
                r->mask[y * B + x] = 1, r->np++;
                r->sx2 += (x - c) * (x - c), r->sy2 += (y - c) * (y - c);
            }
    if (r->np < 5) return turb__fail(TURB_ERR_INTERNAL, "blur random: pupil of %d samples", r->np);
    r->lagmax = r->s * M / 2 < B ? r->s * M / 2 : B;
    r->N = turb__rb_pow2_at_least(B + r->lagmax + 1);
    if (r->N > 2 * RB_MAX_FFT)
        return turb__fail(TURB_ERR_TOO_LARGE, "blur random: pupil-field grid %d > %d", r->N, 2 * RB_MAX_FFT);
    r->info.pupil_samples = nD;
    return TURB_OK;
}

turb_status turb__blur_random_create(turb_context *ctx, const turb_params *params, const turb_optics *op,
                                     const turb_opts *o, int height, int width, turb__blur_random **out, char *report,
                                     size_t report_size)
{
    *out = NULL;
    turb_status st;
    turb__blur_random *r = calloc(1, sizeof *r);
    if (!r) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random)");
    r->ctx = ctx, r->p = *params, r->op = *op, r->H = height, r->W = width, r->r0 = op->r0;
    r->phases_at = o ? o->blur_phases : TURB_BLUR_PHASES_AUTO;
    turb_blur_random_info *in = &r->info;
    /* patch grid. The scales (psf_scales.c): where a grid half the pixel sharpness's decorrelation
     * length apart fits in RB_MAX_PATCHES, that grid (layered screens then give the patches their
     * angular correlation; the bilinear blend between centres half a decorrelation length apart
     * keeps it). Otherwise the earlier rule, spacing theta0 / 2, at least RB_MIN_SPACING px,
     * widened until at most RB_MAX_PATCHES patches, and the patches become a pool
     * (TURB_BLUR_LAYOUT_POOLED, blur_subpixel.c). */
    if ((st = turb__psf_scales(&r->p, op, &r->scales)) != TURB_OK) goto fail;
    double Sphys = fmax(1.0, 0.5 * r->scales.pixel_decorrelation_px);
    int npy, npx, phys = 0, windy = o && o->wind;
    /* with wind the patches' screens move with the flow (blur_random_flow.c) and a node's pool entry
     * would be redrawn every frame: the earlier grid and the patch layout, not the pooled one */
    if (isfinite(Sphys) && !windy) {
        npy = height > 1 ? (int)ceil((height - 1) / Sphys - 1e-9) + 1 : 1;
        npx = width > 1 ? (int)ceil((width - 1) / Sphys - 1e-9) + 1 : 1;
        long np = (long)npy * npx; /* 2: only with position-keyed layer screens (blur_random_keyed.c) */
        phys = np <= RB_MAX_PATCHES ? 1 : np <= RB_MAX_KEYED_PATCHES && Sphys > 1 ? 2 : 0;
    }
    double S = fmax(RB_MIN_SPACING, 0.5 * op->theta0_px);
    for (; !phys; S *= 1.05) {
        npy = height > 1 ? (int)ceil((height - 1) / S - 1e-9) + 1 : 1;
        npx = width > 1 ? (int)ceil((width - 1) / S - 1e-9) + 1 : 1;
        if (!isfinite(S) || (long)npy * npx <= RB_MAX_PATCHES) break;
    }
    if (!phys && !isfinite(S)) npy = height > 1 ? 2 : 1, npx = width > 1 ? 2 : 1;
    in->patches_y = npy, in->patches_x = npx, r->P = npy * npx;
    in->spacing_y = npy > 1 ? (double)(height - 1) / (npy - 1) : 0;
    in->spacing_x = npx > 1 ? (double)(width - 1) / (npx - 1) : 0;
    if ((st = choose_support(r, &r->M, &r->tail)) != TURB_OK) goto fail;
    int M = r->M;
    /* Pupil sampling, as a whole lag step s. Independent patches: dx <= r0 / 4 and >= 32 samples
     * across D. Layered screens also need the footprint offsets at theta0 (0.31 r0 in all: D(theta0)
     * = 1 rad^2) to span several samples, since an FFT screen's structure function falls short of
     * Kolmogorov's at lags of a few samples (at 2-3 samples by ~40 %): dx <= r0 / 20, up to 128
     * samples across D. */
    /* with wind: the flow's layers and their motion (blur_random_flow.c) */
    if (o && o->wind && isfinite(r->r0) && (st = turb__rbf_layers(r, o)) != TURB_OK) goto fail;
    double dr = isfinite(op->d_over_r0) ? op->d_over_r0 : 0;
    double basic = fmax(32.0, 4.0 * dr), fine = fmax(basic, fmin(20.0 * dr, 128.0));
    int layered = 0;
    if (isfinite(r->r0) && fine > basic && sampling(r, fine) == TURB_OK) layered = plan_layers(r);
    else if (isfinite(r->r0) && fine <= basic && (st = sampling(r, basic)) == TURB_OK) layered = plan_layers(r);
    if (!layered && phys && Sphys > 1 && isfinite(r->r0)) { /* no wind, > 2 px (else pooled): keyed layers */
        turb__clear_error(), layer_positions(&r->p, RB_LAYERS, r->t);
        if ((st = sampling(r, basic)) != TURB_OK || (st = turb__rbk_layers(r)) != TURB_OK) goto fail;
    }
    if (!layered && !r->nl) {
        free(r->off), r->off = NULL;
        r->nl = 0;
        turb__clear_error();
        if ((st = sampling(r, basic)) != TURB_OK) goto fail;
        if (isfinite(r->r0) && r->wind) {
            /* each patch its own position-keyed screen per layer (blur_random_keyed.c), two layers per
             * complex filter pass, made per frame (not cached: P of them); frozen flow without wrap */
            turb__rbf_motion(r);
            int side = turb__rbk_side(r->B);
            r->keyed = 1;
            r->n_screens = (r->wl + 1) / 2;
            for (int i = 0; i < r->n_screens; ++i) {
                screen_spec *sc = &r->scr[i];
                sc->side = side, sc->used = r->B, sc->r0[0] = sc->r0[1] = r->r0 * pow((double)r->wl, 0.6);
                sc->layer[0] = 2 * i, sc->layer[1] = 2 * i + 1 < r->wl ? 2 * i + 1 : -1;
            }
        } else if (isfinite(r->r0)) {
            r->n_screens = 1;
            r->scr[0].side = turb__rb_pow2_at_least(2 * r->B), r->scr[0].r0[0] = r->scr[0].r0[1] = r->r0;
            r->scr[0].used = r->B;
        } else
            r->n_screens = 0; /* Cn^2 = 0: no phase */
    }
    /* the layout: the grid's own patches where layered screens at the physical spacing carry the
     * correlation (or Cn^2 = 0: one PSF), else a pool; independent pool screens do not depend on the
     * patches' places, so the pool takes the most patches (the fewest repeats between nodes) */
    r->layout = (r->nl && phys) || !isfinite(r->r0) || windy ? TURB_BLUR_LAYOUT_PATCHES : TURB_BLUR_LAYOUT_POOLED;
    if (r->layout == TURB_BLUR_LAYOUT_POOLED && !r->nl) {
        npy = height > 1 ? 17 : 1, npx = width > 1 ? 17 : 1;
        in->patches_y = npy, in->patches_x = npx, r->P = npy * npx;
        in->spacing_y = npy > 1 ? (double)(height - 1) / (npy - 1) : 0;
        in->spacing_x = npx > 1 ? (double)(width - 1) / (npx - 1) : 0;
    }
    in->layout = r->layout;
    int B = r->B;
    double nD = r->info.pupil_samples;
    int maxside = 0;
    for (int i = 0; i < r->n_screens; ++i) {
        screen_spec *sc = &r->scr[i];
        int n = sc->side;
        sc->dx = r->dx;
        sc->amp = malloc(sizeof(double) * (size_t)n * n);
        if (!sc->amp || !turb__rb_tab_init(&sc->tab, n)) {
            st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: screens)");
            goto fail;
        }
        double df = 1 / (n * r->dx), a0 = sqrt(KOL_PSD * pow(sc->r0[0], -5.0 / 3.0)) * df;
        for (int y = 0; y < n; ++y)
            for (int x = 0; x < n; ++x) {
                double fx = turb__wrap(x, n) * df, fy = turb__wrap(y, n) * df, f2 = fx * fx + fy * fy;
                sc->amp[(size_t)y * n + x] = f2 > 0 ? a0 * pow(f2, -11.0 / 12.0) : 0;
            }
        subharmonic_amplitudes(sc, n);
        if (r->scr[i].side > maxside) maxside = r->scr[i].side;
    }
    r->info.screen_side = maxside;
    if (r->keyed && (st = turb__rbk_setup(r)) != TURB_OK) goto fail;
    if (r->wind && (st = turb__rbf_lives(r)) != TURB_OK) goto fail;
    if ((st = build_correction(r)) != TURB_OK) goto fail;
    int big = maxside > r->N ? maxside : r->N;
    size_t nscr = r->nl ? (size_t)r->n_screens : 1;
    /* threads: the context's blur_threads (the host's processors by default), at most
     * RB_MAX_THREADS (tests check that the bits do not depend on it) */
    long ncpu = ctx->opts.blur_threads;
    r->nt = ncpu < 1 ? 1 : ncpu > RB_MAX_THREADS ? RB_MAX_THREADS : (int)ncpu;
    /* and at most 512 MiB of per-thread buffers (a 2048^2 field grid takes 64 MiB each) */
    int own = (!r->nl || r->keyed) && r->n_screens; /* a screen buffer per thread */
    size_t per = turb__rb_thread_bytes(r);
    while (r->nt > 1 && per * r->nt > ((size_t)512 << 20)) r->nt--;
    int bufs_ok = 1;
    for (int k = 0; k < r->nt; ++k) {
        rb_thread *t = &r->tb[k];
        t->work = malloc(sizeof(double) * 2 * (size_t)r->N * r->N);
        t->col = malloc(sizeof(double) * 2 * (size_t)big);
        t->phase = malloc(sizeof(double) * (size_t)B * B);
        t->tmp = malloc(sizeof(double) * 2 * (size_t)M * M);
        if (own) t->scr = malloc(sizeof(double) * 2 * (size_t)maxside * maxside);
        if (r->wind || r->keyed) t->wbuf = malloc(sizeof(double) * 12 * (size_t)B);
        if (!t->work || !t->col || !t->phase || !t->tmp || (own && !t->scr) || ((r->wind || r->keyed) && !t->wbuf))
            bufs_ok = 0;
    }
    r->scrbuf = r->nl && !r->wind && !r->keyed ? malloc(sizeof(double) * 2 * nscr * (size_t)maxside * maxside) : NULL;
    r->psf_host = malloc(sizeof(float) * (size_t)r->P * M * M);
    r->lagcols = malloc(sizeof(int) * (size_t)M);
    r->nlagcols = 0;
    for (int kx = 0; r->lagcols && kx < M; ++kx) {
        int rx = r->s * turb__wrap(kx, M);
        if (abs(rx) < B) r->lagcols[r->nlagcols++] = (rx + r->N) % r->N;
    }
    if (!r->lagcols || !bufs_ok || (r->nl && !r->wind && !r->keyed && !r->scrbuf) || !r->psf_host || !turb__rb_tab_init(&r->tabN, r->N) ||
        !turb__rb_tab_init(&r->tabM, M)) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: buffers)");
        goto fail;
    }
    cl_int err;
    r->dev_psf = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, sizeof(float) * (size_t)r->P * M * M, NULL, &err);
    if (err != CL_SUCCESS) {
        st = turb__cl_fail(err, "clCreateBuffer (blur random PSFs)");
        goto fail;
    }
    /* the PSFs on the device (blur_random_device.c); where that cannot be planned, the host's */
    char dev_note[384], why[160] = "";
    if (turb__rbd_create(r, why, sizeof why) == TURB_OK) {
        char g[320];
        turb__rbd_describe(r->dev, g, sizeof g);
        snprintf(dev_note, sizeof dev_note, "PSFs made on the device in float32 (%s)", g);
    } else {
        if (!why[0]) snprintf(why, sizeof why, "%s", turb_last_error());
        snprintf(dev_note, sizeof dev_note, "PSFs made on the host (%s)", why);
        turb__clear_error();
    }
    if (r->layout == TURB_BLUR_LAYOUT_POOLED && (st = turb__rb_pooled_setup(r)) != TURB_OK) goto fail;
    in->support = M, in->support_mass = r->tail, in->pupil_grid = B, in->fft_grid = r->N;
    in->pupil_samples = nD, in->pupil_dx = r->dx, in->oversample = r->s, in->layers = r->nl;
    in->screen_side = maxside;
    snprintf(report, report_size,
             "per-frame random PSFs: %dx%d patches %.3g/%.3g px apart (theta0 %.3g px), PSF support %d px (mean PSF "
             "mass beyond %.2g, folded in%s), pupil %.1f samples (dx %.3g mm, lag step %d, FFT %d), %s, "
             "Z-tilt removed, correction to the consistent SE up to %.2g",
             npy, npx, in->spacing_y, in->spacing_x, op->theta0_px, M, r->tail,
             r->tail > 1 - RB_SUPPORT_MASS ? "; support clamped at 64 px" : "", nD, r->dx * 1e3, r->s, r->N,
             !isfinite(r->r0) ? "no phase (Cn^2 = 0)"
             : r->keyed && !r->wind ? "4 position-keyed layer screens shared by the patches (angular correlation from the path)"
             : r->nl     ? "4 layered screens shared by the patches (angular correlation from the path)"
                         : "independent screens per patch (layer screens too large: patches decorrelated)",
             in->correction_max);
    size_t len = strlen(report);
    turb__rb_layout_report(r, Sphys, report + len, report_size > len ? report_size - len : 0);
    if (r->wind) {
        size_t used = strlen(report);
        turb__rbf_report(r, report + used, report_size > used ? report_size - used : 0);
    }
    len = strlen(report);
    snprintf(report + len, report_size > len ? report_size - len : 0, "; %s", dev_note);
    if (o && ((st = turb__rb_tiles_setup(r, o->blur_convolution, report, report_size)) != TURB_OK ||
              (st = turb__rb_basis_setup(r, o->blur_basis_tolerance, o->blur_convolution, report, report_size)) !=
                  TURB_OK))
        goto fail;
    in->convolution = r->basis && in->basis_max >= 0 ? TURB_BLUR_CONVOLUTION_BASIS
                      : turb__rb_tiles_cost(r, 3) < INFINITY ? TURB_BLUR_CONVOLUTION_TILES
                                                             : TURB_BLUR_CONVOLUTION_DIRECT;
    in->last_convolution = TURB_BLUR_CONVOLUTION_DIRECT;
    *out = r;
    return TURB_OK;
fail:
    turb__blur_random_destroy(r);
    return st;
}

turb_status turb__blur_random_sample(turb__blur_random *r, uint64_t seed, int64_t index, int raw, float *psfs,
                                     float *phases, float *pupil)
{
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "index = %lld: must be >= 0", (long long)index);
    if (raw != 0 && raw != 1) return turb__fail(TURB_ERR_INVALID_ARG, "raw = %d: must be 0 or 1", raw);
    for (int i = 0; pupil && i < r->B * r->B; ++i) pupil[i] = r->mask[i];
    if (!psfs && !phases) return TURB_OK;
    if (r->Kx) return turb__rbx_sample(r, seed, index, raw, psfs, phases);
    if (!r->dev || (!psfs && !turb__rbd_device_phases(r->dev)))
        return turb__rb_frame_psfs(r, seed, index, 0, raw, psfs, phases);
    /* the PSFs (and phases) the render uses: the device's */
    turb_status st = turb__rbd_psfs(r, seed, index, 0, raw, phases);
    if (st != TURB_OK || !psfs) return st;
    cl_int err = clEnqueueReadBuffer(r->ctx->queue, r->dev_psf, CL_TRUE, 0, sizeof(float) * (size_t)r->P * r->M * r->M,
                                     psfs, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clEnqueueReadBuffer (blur random PSFs)");
}

turb_status turb__blur_random_enqueue(turb__blur_random *r, uint64_t seed, int64_t index, cl_mem frame, int channels)
{
    turb_status st;
    cl_command_queue q = r->ctx->queue;
    size_t bytes = (size_t)r->H * r->W * channels * sizeof(float), M = (size_t)r->M;
    if (r->scratch_bytes < bytes) {
        if (r->scratch) clReleaseMemObject(r->scratch);
        cl_int err;
        r->scratch = turb__create_buffer(r->ctx->context, CL_MEM_READ_WRITE, bytes, NULL, &err);
        r->scratch_bytes = err == CL_SUCCESS ? bytes : 0;
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (blur random scratch)");
    }
    cl_int err;
    if (r->dev) {
        if ((st = turb__rbx_device(r, seed, index)) != TURB_OK) return st;
        /* a PSF basis (blur_basis.c) is built on the host from psf_host: the device's PSFs read back */
        if (r->basis && (err = clEnqueueReadBuffer(q, r->dev_psf, CL_TRUE, 0, sizeof(float) * r->P * M * M,
                                                   r->psf_host, 0, NULL, NULL)) != CL_SUCCESS)
            return turb__cl_fail(err, "clEnqueueReadBuffer (blur random PSFs)");
    } else if ((st = turb__rbx_host(r, seed, index, r->psf_host)) != TURB_OK)
        return st;
    int by_basis = 0;
    if ((st = turb__rb_basis_launch(r, seed, index, frame, channels, r->scratch, &by_basis)) != TURB_OK) return st;
    r->info.last_convolution = by_basis ? TURB_BLUR_CONVOLUTION_BASIS : TURB_BLUR_CONVOLUTION_DIRECT;
    if (by_basis) {
        cl_int e = clEnqueueCopyBuffer(q, r->scratch, frame, 0, 0, bytes, 0, NULL, NULL);
        return e == CL_SUCCESS ? TURB_OK : turb__cl_fail(e, "clEnqueueCopyBuffer (blur basis)");
    }
    if (!r->dev &&
        (err = clEnqueueWriteBuffer(q, r->dev_psf, CL_TRUE, 0, sizeof(float) * r->P * M * M, r->psf_host, 0, NULL,
                                    NULL)) != CL_SUCCESS)
        return turb__cl_fail(err, "clEnqueueWriteBuffer (blur random PSFs)");
    int by_tiles = 0;
    if ((st = turb__rb_tiles_launch(r, frame, channels, r->scratch, &by_tiles)) != TURB_OK) return st;
    if (by_tiles) {
        r->info.last_convolution = TURB_BLUR_CONVOLUTION_TILES;
        cl_int e = clEnqueueCopyBuffer(q, r->scratch, frame, 0, 0, bytes, 0, NULL, NULL);
        return e == CL_SUCCESS ? TURB_OK : turb__cl_fail(e, "clEnqueueCopyBuffer (blur tiles)");
    }
    cl_uint W = (cl_uint)r->W, H = (cl_uint)r->H, npx = (cl_uint)r->info.patches_x, npy = (cl_uint)r->info.patches_y;
    float sx = (float)r->info.spacing_x, sy = (float)r->info.spacing_y;
    size_t g[2] = {W, H};
    /* the kernel built for this support and channel count (first use of a channel count) */
    if (r->kc != channels) {
        if (r->k_pad_c) clReleaseKernel(r->k_pad_c), r->k_pad_c = NULL;
        if (r->k_fixed_c) clReleaseKernel(r->k_fixed_c), r->k_fixed_c = NULL;
        r->kc = 0;
        char opts[64];
        snprintf(opts, sizeof opts, "-DRB_M=%d -DRB_C=%d", r->M, channels);
        if ((st = turb__kernel_create(r->ctx, "blur.cl", "blur_random_pad", opts, &r->k_pad_c)) != TURB_OK ||
            (st = turb__kernel_create(r->ctx, "blur.cl", "blur_random_fixed", opts, &r->k_fixed_c)) != TURB_OK)
            return st;
        r->kc = channels;
    }
    size_t pbytes = (size_t)(r->H + M) * (r->W + M) * channels * sizeof(float);
    if (r->pad_bytes < pbytes) {
        if (r->pad) clReleaseMemObject(r->pad);
        r->pad = turb__create_buffer(r->ctx->context, CL_MEM_READ_WRITE, pbytes, NULL, &err);
        r->pad_bytes = err == CL_SUCCESS ? pbytes : 0;
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (blur random pad)");
    }
    size_t gp[2] = {W + M, H + M};
    if ((st = TURB_LAUNCH(q, r->k_pad_c, 2, gp, TURB_ARG(W), TURB_ARG(H), TURB_ARG(frame), TURB_ARG(r->pad))))
        return st;
    if (r->layout == TURB_BLUR_LAYOUT_POOLED) st = turb__rb_pooled_launch(r, seed, index, channels, r->scratch);
    else
        st = TURB_LAUNCH(q, r->k_fixed_c, 2, g, TURB_ARG(W), TURB_ARG(H), TURB_ARG(npx), TURB_ARG(npy), TURB_ARG(sx),
                         TURB_ARG(sy), TURB_ARG(r->pad), TURB_ARG(r->dev_psf), TURB_ARG(r->scratch));
    if (st) return st;
    err = clEnqueueCopyBuffer(q, r->scratch, frame, 0, 0, bytes, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clEnqueueCopyBuffer (blur random)");
}

const turb_blur_random_info *turb__blur_random_info(const turb__blur_random *r) { return r ? &r->info : NULL; }
double turb__blur_random_tail(const turb__blur_random *r) { return r ? r->tail : 0; }
