/* blur = TURB_BLUR_RANDOM with wind, independent patch screens (docs/blur.md, "With wind"):
 * position-keyed screens that translate rigidly for as long as their layer moves.
 *
 * A patch's layer j is the field
 *   phi_j(X) = sum_u k(u) n_j(X - u),   X in Z^2 (pupil samples),
 * n_j white Gaussian noise keyed by (seed, patch, layer, epoch, X) in Philox4x32-10 (the
 * counter holds the position, so every sample is a pure function of its key), k a fixed real,
 * even kernel of radius R. Frame t reads the window X = x - D_j(t), D_j(t) = round(d_j t)
 * (blur_random_flow.c), so the frames of one epoch see one infinite frozen screen moving by
 * whole samples: no wrap, no life set by a screen side. Boiling alone renews the noise (epochs
 * of T = frame_rate / boiling frames, crossfaded as in blur_random_flow.c: w_A^2 + w_B^2 = 1).
 *
 * Kernel. k = (1/G) sum_f A(f) e^{2 pi i f.u}, A the Kolmogorov amplitude sqrt(PSD) df of the
 * G x G periodic screen (blur_random.c, 0 at f = 0), cut to |u| <= R with R = (G - B) / 2 and
 * G = the power of two >= 3B (so R >= B, the kernel spans two pupils; turb__rbk_side). A window of B samples
 * then needs noise on B + 2R <= G samples, and the circular convolution by FFTs on G is the
 * linear one on the window. The field's covariance is the kernel's autocorrelation,
 * sum_u k(u) k(u + l) = sum_f (|K(f)| / G)^2 e^{2 pi i f.l} for |l| < B (no wrap: 2R + B <= G),
 * so the screen spec's amplitudes become |K| / G and the model's structure function
 * (blur_random.c, model_structure) and with it the correction C stay exact: the frame-average
 * PSF is still the mean PSF. What the cut leaves out is the power below ~1/(2R) (an outer
 * scale of ~2 D): measured on the exact structure functions at fig10 (B = 84, G = 256), the
 * tilt-removed residual variance is 1.022 of Noll's (the periodic screen with subharmonics
 * of the earlier version: 1.013) and D is 0.96 / 0.92 / 0.89 of 6.88 (r/r0)^(5/3) at 8 / 40 / 80
 * samples. No subharmonics: those would have to be periodic in X. */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur_random_internal.h"

#include <math.h>

#define RB_KEYED_TAG 0x426Bu /* "Bk" */
#define RB_LAYER_TAG 0x424Cu /* "BL": layer-keyed screens, no wind */

/* The kernel's spectrum K (real: k is real and even) into sc->kern, and |K| / G into sc->amp,
 * from sc->amp holding the periodic screen's amplitudes A on G (blur_random.c). */
static turb_status kernel(screen_spec *sc, int B)
{
    int G = sc->side, R = (G - B) / 2;
    size_t GG = (size_t)G * G;
    double *k = malloc(sizeof(double) * 2 * GG), *col = malloc(sizeof(double) * 2 * G);
    sc->kern = malloc(sizeof(double) * GG);
    if (!k || !col || !sc->kern) {
        free(k), free(col);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: keyed screens)");
    }
    for (size_t i = 0; i < GG; ++i) k[2 * i] = sc->amp[i], k[2 * i + 1] = 0;
    turb__rb_fft2(k, G, &sc->tab, +1, col);
    for (int y = 0; y < G; ++y)
        for (int x = 0; x < G; ++x) {
            int u = turb__wrap(x, G), v = turb__wrap(y, G);
            size_t i = (size_t)y * G + x;
            double keep = (double)u * u + (double)v * v <= (double)R * R;
            k[2 * i] = keep * k[2 * i] / G, k[2 * i + 1] = 0;
        }
    turb__rb_fft2(k, G, &sc->tab, -1, col);
    for (size_t i = 0; i < GG; ++i) sc->kern[i] = k[2 * i], sc->amp[i] = fabs(k[2 * i]) / G;
    memset(sc->sh, 0, sizeof sc->sh);
    sc->used = B;
    free(k), free(col);
    return TURB_OK;
}

/* G >= 3B (R >= B); pupils wider than 682 samples take G >= 2B (R >= B / 2, a shorter kernel, its
 * covariance still exact in C) rather than 4096^2 grids per thread and screen. */
int turb__rbk_side(int B)
{
    int G = turb__rb_pow2_at_least(3 * B);
    return G > 2048 ? turb__rb_pow2_at_least(2 * B) : G;
}

turb_status turb__rbk_setup(turb__blur_random *r)
{
    r->keyed = 1;
    for (int i = 0; i < r->n_screens; ++i) {
        turb_status st = kernel(&r->scr[i], r->B);
        if (st != TURB_OK) return st;
    }
    return TURB_OK;
}

/* Layer-keyed screens (no wind). Layer j is one infinite keyed screen phi_j(X) as above, its noise
 * keyed by (seed, layer, frame, X) only, so every patch reading it shares it exactly: patch p reads
 * the window X = x + o_pj, o_pj = round(theta_p t_j L / dx) its footprint offset (blur_random.c's
 * layered model), for any span of the footprints (no screen side to cap it, the layered FFT
 * screens' RB_MAX_SCREEN). The covariance between two patches' windows is the kernel's
 * autocorrelation at their offset, the same stationary field (0 beyond 2R, ~2 D: an outer scale).
 * Each frame is a new epoch (T = 1, no crossfade): frame t a pure function of (seed, t). */
turb_status turb__rbk_layers(turb__blur_random *r)
{
    int nl = RB_LAYERS, P = r->P, npx = r->info.patches_x;
    double rad_per_px = r->p.pixel_pitch / r->p.focal_length, L = r->p.distance;
    r->off = malloc(sizeof(int) * 2 * (size_t)P * nl);
    if (!r->off) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: layer offsets)");
    for (int pi = 0; pi < P; ++pi) {
        double ty = ((pi / npx) * r->info.spacing_y - 0.5 * (r->H - 1)) * rad_per_px,
               tx = ((pi % npx) * r->info.spacing_x - 0.5 * (r->W - 1)) * rad_per_px;
        for (int j = 0; j < nl; ++j) {
            double oy = ty * r->t[j] * L / r->dx, ox = tx * r->t[j] * L / r->dx;
            if (!(fabs(oy) < 0x1p29 && fabs(ox) < 0x1p29)) /* the counters hold X / 4 and Y in 32 bits */
                return turb__fail(TURB_ERR_TOO_LARGE, "blur random: footprint offsets of %.3g pupil samples (layer %d)",
                                  fmax(fabs(oy), fabs(ox)), j);
            r->off[2 * (pi * nl + j)] = (int)lround(oy), r->off[2 * (pi * nl + j) + 1] = (int)lround(ox);
        }
    }
    r->nl = nl, r->n_screens = (nl + 1) / 2, r->keyed = 1;
    for (int j = 0; j < nl; ++j) r->scale[j] = 1;
    for (int i = 0; i < r->n_screens; ++i) {
        screen_spec *sc = &r->scr[i];
        sc->side = turb__rbk_side(r->B), sc->used = r->B, sc->r0[0] = sc->r0[1] = r->r0 * pow((double)nl, 0.6);
        sc->layer[0] = 2 * i, sc->layer[1] = 2 * i + 1 < nl ? 2 * i + 1 : -1;
        r->T[i] = 1;
    }
    return TURB_OK;
}

/* The noise of row Y, positions X0 .. X0 + n - 1, into out[2 k] (one real part of a complex row).
 * Counter (X >> 2, Y, c2, c3): one Philox block gives the four normals of X = 4 (X >> 2) + 0..3. */
static void noise_row(uint64_t seed, uint32_t c2, uint32_t c3, int64_t Y, int64_t X0, int n, double *out)
{
    double v[4];
    uint64_t blk = UINT64_MAX;
    for (int k = 0; k < n; ++k) {
        uint64_t X = (uint64_t)(X0 + k);
        if (X >> 2 != blk) {
            blk = X >> 2;
            turb__rb_normals4(seed, (uint32_t)blk, (uint32_t)(uint64_t)Y, c2, c3, v);
        }
        out[2 * k] = v[X & 3];
    }
}

void turb__rbk_phase(turb__blur_random *r, rb_thread *t, uint64_t seed, int64_t index, double u, int pi, double *ph)
{
    int B = r->B, nlay = r->wind ? r->wl : r->nl; /* nl: layer-keyed (no wind), else per patch */
    for (int i = 0; i < r->n_screens; ++i) {
        const screen_spec *sc = &r->scr[i];
        int G = sc->side, R = (G - B) / 2, w = B + 2 * R;
        size_t GG = (size_t)G * G;
        double *z = t->scr, *col = t->col;
        int *cols = (int *)t->wbuf; /* B ints in the first B doubles */
        for (int k = 0; k < B; ++k) cols[k] = R + k;
        int64_t e0;
        double wt[2];
        turb__crossfade_at(r->T[i], index, u, &e0, wt);
        for (int ep = 0; ep < 2; ++ep) {
            if (wt[ep] == 0) continue;
            int64_t e = e0 + ep;
            uint32_t c2 = (uint32_t)(uint64_t)e ^ (uint32_t)((uint64_t)e >> 32) * 0x9E3779B9u;
            memset(z, 0, sizeof(double) * 2 * GG);
            for (int part = 0; part < 2; ++part) {
                int j = 2 * i + part;
                if (j >= nlay) break;
                uint32_t c3 = r->nl ? (RB_LAYER_TAG << 16) ^ ((uint32_t)j << 10)
                                    : (RB_KEYED_TAG << 16) ^ ((uint32_t)j << 10) ^ (uint32_t)pi;
                int64_t oy = r->nl ? r->off[2 * (pi * r->nl + j)] : 0, ox = r->nl ? r->off[2 * (pi * r->nl + j) + 1] : 0;
                int64_t Y0 = oy - turb__rb_shift(r->d[j][0], index, u) - R, X0 = ox - turb__rb_shift(r->d[j][1], index, u) - R;
                for (int y = 0; y < w; ++y) noise_row(seed, c2, c3, Y0 + y, X0, w, z + 2 * (size_t)y * G + part);
            }
            /* phi = k * n: forward (rows >= w are 0), times K, inverse (only the window's columns) */
            turb__rb_fft2_part(z, G, &sc->tab, -1, col, w, NULL, 0);
            for (size_t q = 0; q < GG; ++q) z[2 * q] *= sc->kern[q], z[2 * q + 1] *= sc->kern[q];
            turb__rb_fft2_part(z, G, &sc->tab, +1, col, G, cols, B);
            for (int part = 0; part < 2; ++part) {
                int j = 2 * i + part;
                if (j >= nlay) break;
                double a = wt[ep] * r->scale[j] / (double)GG;
                for (int y = 0; y < B; ++y) {
                    const double *row = z + 2 * ((size_t)(R + y) * G + R) + part;
                    for (int x = 0; x < B; ++x) ph[y * B + x] += a * row[2 * x];
                }
            }
        }
    }
}
