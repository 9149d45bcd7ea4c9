/* blur = random at the spatial scale the physics sets (docs/blur.md, "Spatial scales"):
 * the layout TURB_BLUR_LAYOUT_POOLED. The planner's decorrelation length of a pixel's
 * sharpness, l = psf_scales.pixel_decorrelation_px (physics/psf_scales.c), sets a lattice
 * of nodes cell = max(1, l / h) px apart, h = the half-correlation of the normalised
 * bilinear blend in cells (turb__blend_half_cells, 0.754), so that the blended PSFs'
 * sharpness correlation falls to 1/2 at l. Each node takes one of the frame's P patch
 * PSFs, drawn independently, by a hash of (seed, frame, node), and the pixel's PSF is the
 * mean PSF plus the blended deviations scaled by shrink = n_eff^-1/2: the average over the
 * n_eff independent isoplanatic patches inside one pixel has the deviation variance of one
 * patch / n_eff (kernels/blur_subpixel.cl). The lattice is offset by a random (ox, oy) per
 * frame, so the statistics do not depend on the position in the image. */
#include "imaging/blur_random_internal.h"

#include <math.h>
#include <stdio.h>

/* splitmix64 (Steele, Lea & Flood, OOPSLA 2014): the frame's keys and offset. */
static uint64_t splitmix64(uint64_t z)
{
    z += 0x9E3779B97F4A7C15ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

void turb__rb_pooled_keys(uint64_t seed, int64_t index, uint32_t k[2], double off[2])
{
    uint64_t z = splitmix64(seed ^ splitmix64((uint64_t)index ^ (RB_STREAM_TAG << 32)));
    uint64_t z2 = splitmix64(z);
    k[0] = (uint32_t)z, k[1] = (uint32_t)(z >> 32);
    off[0] = (double)(z2 & 0xFFFFFF) / 16777216.0, off[1] = (double)((z2 >> 24) & 0xFFFFFF) / 16777216.0;
}

void turb__rb_pooled_release(turb__blur_random *r)
{
    if (r->dev_mean) clReleaseMemObject(r->dev_mean), r->dev_mean = NULL;
    if (r->k_pool_c) clReleaseKernel(r->k_pool_c), r->k_pool_c = NULL;
}

turb_status turb__rb_pooled_setup(turb__blur_random *r)
{
    int M = r->M;
    double l = r->scales.pixel_decorrelation_px, h = turb__blend_half_cells();
    r->cell = isfinite(l) && l / h > 1 ? l / h : 1;
    r->shrink = 1 / sqrt(r->scales.n_eff > 1 ? r->scales.n_eff : 1);
    /* the mean PSF: the M x M inverse DFT of the target OTF T_SE on the band nu = k / M, which
     * the patch PSFs average to (blur_random.c, the correction C); taps as the PSFs' */
    double *a = malloc(sizeof(double) * 2 * (size_t)M * M), *col = malloc(sizeof(double) * 2 * M);
    float *m = malloc(sizeof(float) * (size_t)M * M);
    if (!a || !col || !m) {
        free(a), free(col), free(m);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: mean PSF)");
    }
    for (int ky = 0; ky < M; ++ky)
        for (int kx = 0; kx < M; ++kx) {
            double T;
            turb__mtf_eval(&r->p, &r->op, TURB_MTF_SHORT, TURB_ATM_KOLMOGOROV, (double)turb__wrap(kx, M) / M,
                           (double)turb__wrap(ky, M) / M, &T);
            a[2 * ((size_t)ky * M + kx)] = T, a[2 * ((size_t)ky * M + kx) + 1] = 0;
        }
    turb__rb_fft2(a, M, &r->tabM, +1, col);
    for (int v = 0; v < M; ++v)
        for (int u = 0; u < M; ++u) {
            int iu = (u - M / 2 + M) % M, iv = (v - M / 2 + M) % M;
            m[v * M + u] = (float)(a[2 * ((size_t)iv * M + iu)] / ((double)M * M));
        }
    free(a), free(col);
    cl_int err;
    r->dev_mean = turb__create_buffer(r->ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                      sizeof(float) * (size_t)M * M, m, &err);
    free(m);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (blur random mean PSF)");
    r->info.cell_spacing = r->cell, r->info.pixel_shrink = r->shrink;
    return TURB_OK;
}

turb_status turb__rb_pooled_launch(turb__blur_random *r, uint64_t seed, int64_t index, int channels, cl_mem out)
{
    turb_status st;
    if (r->kpc != channels) {
        if (r->k_pool_c) clReleaseKernel(r->k_pool_c), r->k_pool_c = NULL;
        r->kpc = 0;
        char opts[64];
        snprintf(opts, sizeof opts, "-DRB_M=%d -DRB_C=%d", r->M, channels);
        if ((st = turb__kernel_create(r->ctx, "blur_subpixel.cl", "blur_subpixel_pooled", opts, &r->k_pool_c)) != TURB_OK)
            return st;
        r->kpc = channels;
    }
    uint32_t k[2];
    double off[2];
    turb__rb_pooled_keys(seed, index, k, off);
    cl_uint W = (cl_uint)r->W, H = (cl_uint)r->H, P = (cl_uint)r->P, k0 = k[0], k1 = k[1];
    float oy = (float)off[0], ox = (float)off[1], inv = (float)(1 / r->cell), sh = (float)r->shrink;
    size_t g[2] = {W, H};
    return TURB_LAUNCH(r->ctx->queue, r->k_pool_c, 2, g, TURB_ARG(W), TURB_ARG(H), TURB_ARG(P), TURB_ARG(k0),
                       TURB_ARG(k1), TURB_ARG(ox), TURB_ARG(oy), TURB_ARG(inv), TURB_ARG(sh), TURB_ARG(r->pad),
                       TURB_ARG(r->dev_psf), TURB_ARG(r->dev_mean), TURB_ARG(out));
}

void turb__rb_layout_report(const turb__blur_random *r, double design, char *out, size_t n)
{
    if (r->layout == TURB_BLUR_LAYOUT_POOLED) {
        snprintf(out, n,
                 "; pooled layout (pixel sharpness decorrelates over %.3g px, %.3g patches per pixel): each node "
                 "of a %.3g px lattice takes a pool PSF by hash, deviations from the mean PSF x %.3g",
                 r->scales.pixel_decorrelation_px, r->scales.n_eff, r->cell, r->shrink);
        return;
    }
    /* The patch grid's design is `design` apart (blur_random.c). Where the patch cap makes it
     * coarser, the bilinear blend carries each patch's PSF over more pixels than the physics does,
     * and the blur comes out too correlated within a spacing (against the layered reference:
     * docs/blur.md, "What the gap is"). */
    double wide = fmax(r->info.spacing_x, r->info.spacing_y);
    int k = snprintf(out, n, "; patch layout (pixel sharpness decorrelates over %.3g px)",
                     r->scales.pixel_decorrelation_px);
    if (k >= 0 && (size_t)k < n && isfinite(design) && wide > 1.01 * design)
        snprintf(out + k, n - (size_t)k,
                 ", patches %.3g px apart: coarser than the %.3g px (half that length) the sharpness needs, at most "
                 "%d patches; the blend over-correlates the blur within a spacing",
                 wide, design, RB_MAX_PATCHES);
}
