/* blur = random, the convolution by FFT tiles (docs/blur.md, "Convolution by patch tiles";
 * kernels/blur_tiles.cl): the direct sum's operator, patch layout, exactly (to float32 rounding),
 * at a cost that does not grow with the M^2 taps.
 *
 * The direct sum blends each pixel's PSF from the 4 nearest patch PSFs with bilinear weights taken
 * at the output pixel (kernels/blur.cl blur_random_fixed), so
 *   out(x) = sum_u (sum_p w_p(x) psf_p(u)) I(x - u) = sum_p w_p(x) (psf_p * I)(x)
 * (Nagy & O'Leary, SIAM J. Sci. Comput. 19, 1998: piecewise interpolated PSFs). Tiles of the
 * half-sample-mirrored frame, 2-3-5-7-smooth sides, transformed in batches through the FFT layer
 * (FFTW or clFFT), times the OTFs (the PSFs' transforms, two per complex grid, one batch per
 * frame), back, and blended per pixel with the direct sum's own weights, in one of two layouts:
 * - a tile per patch over the two spacings where w_p != 0 (plus M - 1), times its own OTF; two
 *   channels per complex tile, the last channel of an odd count two patches per tile, their
 *   spectra split by Hermitian symmetry before the product: ceil(P / 2) (1 + 2 (C mod 2)) +
 *   2 P floor(C / 2) transforms (RGB at 17 x 17 patches: 1013; 192^2 at 1024^2, M = 32);
 * - a tile per cell between 4 neighbouring centres (one spacing plus M - 1), whose pixels share
 *   their 4 patches, times each corner's OTF into 4 products; two channels per complex tile, a
 *   lone channel two corners per backward transform: ceil(P / 2) + n (5 floor(C / 2) + 3 (C mod 2))
 *   transforms for n cells (RGB at 1024^2, M = 32: 2193 of 120^2, 0.77 of the flops above).
 * A patch tile covers four cells' area, a cell tile is mostly its margin where the spacing is small
 * against M: the plan takes the layout the cost model finds cheaper for RGB (cells at long focal
 * 1024^2, patches at 256^2 with wind and at fig10's M = 64).
 *
 * The cost model (flops, as blur_basis.c's): direct 2 W H M^2 (4 + C); tiles the transforms'
 * 5 N log2 N each plus ~20 flops-worth per tile point and pass (place, image, product) and 8 C
 * per pixel for the blend, times RB_TILES_EFFICIENCY, the direct kernel's flop rate over the
 * tiles' measured on the PoCL CPU device (below). The patch layout only: the pooled layout's
 * lattice (kernels/blur_subpixel.cl) assigns pool PSFs to nodes ~1.6 px apart at fig10, so every
 * pool PSF is needed all over the frame and a tile per node would cost more than the sum. */
#include "imaging/blur_random_internal.h"

#include <math.h>

#include "fft/fft.h"

/* The direct kernel's flop rate over the tiles' (their flops by the count above), measured at
 * the long-focal scene with wind, 1024^2 RGB, 17 x 17 patches, M = 32, 2-core AMD EPYC, PoCL CPU
 * device, FFTW, load ~9 (docs/blur.md, "Convolution by patch tiles"): the direct sum's 14.7 Gflop
 * in 2.83 s against the tiles' 4.6 Gflop (192^2) in 1.49 s, 1.67 (an earlier run, 168^2 tiles:
 * 1.7). fig10's run gave 0.46, but there the convolution is the blur stage less a 10.6 s PSF
 * stage, so its 0.58 s is the less certain figure. Measured on the per-patch tiles before the cell
 * tiles; these took 0.74-0.93 of those tiles' time at 0.77 of their flops (long focal), so the rate
 * stands. */
#define RB_TILES_EFFICIENCY 1.7
/* "auto" plans the tiles only where the direct sum costs more than this [flops]: about 0.25 s of
 * the direct kernel on that CPU device (4-5 Gflop/s in the runs above). Below, both forms cost little
 * beside the frame's PSF stage (64^2-256^2: their blur stages differed by less than the PSF
 * stage's run-to-run spread), and the direct sum keeps the earlier frames' bits. */
#define RB_TILES_MIN_FLOPS 1e9
/* Largest tile buffer (one channel pair's tiles or products) the plan allocates [bytes]; beyond,
 * direct. */
#define RB_TILES_MAX_BYTES ((size_t)512 << 20)

struct rb_tiles {
    int cells;              /* 1: a tile per cell between 4 centres; 0: a tile per patch */
    int Tx, Ty, Rx, Ry;
    int nx, ny, n;          /* tile origins per row / column and tiles: cells, or the patches */
    int use[17];            /* per channel count: 1 where the tiles run */
    int *ox, *oy;           /* tile origins (x0 - M/2 + 1, per column / row of tiles) */
    cl_mem dox, doy, otf, tiles, outs; /* outs: the cells' 4 products per tile */
    turb__fft_many *fft_otf, *fft_tiles, *fft_outs, *fft_lone; /* batches ceil(P/2), n; cells 4 n, 2 n */
    cl_kernel k_psf, k_img, k_prod, k_pair, k_gather;
};

/* the grids one channel pair's pass holds beyond the OTFs: the tiles (and a cell's 4 products) */
static size_t pass_grids(int cells, size_t n) { return cells ? 5 * n : n; }

size_t turb__rb_tiles_bytes(const turb__blur_random *r)
{
    const struct rb_tiles *t = r->tiles;
    if (!t) return 0;
    size_t grid = sizeof(float) * 2 * (size_t)t->Tx * t->Ty;
    return grid * ((size_t)(r->P + 1) / 2 + pass_grids(t->cells, (size_t)t->n)) + sizeof(int) * (size_t)(t->nx + t->ny);
}

void turb__rb_tiles_release(turb__blur_random *r)
{
    struct rb_tiles *t = r ? r->tiles : NULL;
    if (!t) return;
    free(t->ox), free(t->oy);
    cl_mem m[] = {t->dox, t->doy, t->otf, t->tiles, t->outs};
    for (size_t i = 0; i < sizeof m / sizeof *m; ++i)
        if (m[i]) clReleaseMemObject(m[i]);
    turb__fft_many_destroy(t->fft_otf), turb__fft_many_destroy(t->fft_tiles);
    turb__fft_many_destroy(t->fft_outs), turb__fft_many_destroy(t->fft_lone);
    cl_kernel k[] = {t->k_psf, t->k_img, t->k_prod, t->k_pair, t->k_gather};
    for (size_t i = 0; i < sizeof k / sizeof *k; ++i)
        if (k[i]) clReleaseKernel(k[i]);
    free(t);
    r->tiles = NULL;
}

double turb__rb_cost_direct(const turb__blur_random *r, int C)
{
    double taps = (double)r->M * r->M, blend = r->layout == TURB_BLUR_LAYOUT_POOLED ? 5 : 4;
    return 2.0 * r->W * r->H * taps * (blend + C);
}

static int cells_along(int patches) { return patches > 1 ? patches - 1 : 1; }

/* Transforms per frame: the OTFs ceil(P / 2); per channel pair the tiles forward and back (patches:
 * 2 P; a lone channel two patches per tile, 2 ceil(P / 2)) or the cells' forward and 4 products
 * back (5 n; a lone channel 3 n). */
static double cost_tiles(const turb__blur_random *r, int cells, int Tx, int Ty, int C)
{
    double N = (double)Tx * Ty, P = r->P, half = (r->P + 1) / 2,
           n = (double)cells_along(r->info.patches_x) * cells_along(r->info.patches_y),
           grids = half + (cells ? n * (5 * (C / 2) + 3 * (C % 2)) : 2 * (P * (C / 2) + (C % 2) * half));
    return RB_TILES_EFFICIENCY * (grids * 5 * N * log2(N) + grids * 20 * N + 8.0 * C * r->W * r->H);
}

double turb__rb_tiles_cost(const turb__blur_random *r, int C)
{
    const struct rb_tiles *t = r ? r->tiles : NULL;
    return t && C >= 1 && C <= 16 && t->use[C] ? cost_tiles(r, t->cells, t->Tx, t->Ty, C) : INFINITY;
}

/* Tile i's first and one-past-last pixel along an axis of n px, npt centres s apart, widened by
 * 2 px against float rounding of x / s: patch i's pixels where blur_random_fixed gives it a weight
 * (floor(x / s) = i - 1 or i), or cell i's (floor(x / s) = i: corners i, i + 1). */
static void span(int cells, int i, int npt, double s, int n, int *a, int *b)
{
    if (npt <= 1) {
        *a = 0, *b = n;
        return;
    }
    int lo = (int)floor((cells ? i : i - 1) * s) - 2, hi = (int)ceil((i + 1) * s) + 3;
    if (i >= npt - 2) hi = n; /* x / s beyond the last centre: clamped onto the last two */
    *a = lo < 0 ? 0 : lo, *b = hi > n ? n : hi;
}

/* A layout's tile sides: the pair of smooth sizes up to 1.5x the need (the widest tile plus M - 1)
 * that the backend's measured cost table (fft/fft_*_cost.c) predicts fastest (at M = 32, 1024^2:
 * 192 against 168 for the patch tiles' 164, 120 for the cells' 100). */
static void tile_sides(turb__blur_random *r, int cells, int *Tx, int *Ty, int *Rx, int *Ry)
{
    int npx = r->info.patches_x, npy = r->info.patches_y, a, b;
    int kx = cells ? cells_along(npx) : npx, ky = cells ? cells_along(npy) : npy;
    *Rx = *Ry = 0;
    for (int i = 0; i < kx; ++i) span(cells, i, npx, (float)r->info.spacing_x, r->W, &a, &b), *Rx = b - a > *Rx ? b - a : *Rx;
    for (int i = 0; i < ky; ++i) span(cells, i, npy, (float)r->info.spacing_y, r->H, &a, &b), *Ry = b - a > *Ry ? b - a : *Ry;
    int nx = *Rx + r->M - 1, ny = *Ry + r->M - 1;
    *Tx = turb__smooth_size(nx), *Ty = turb__smooth_size(ny);
    double best = turb__fft_time(r->ctx, *Ty, *Tx);
    for (int ty = *Ty; ty <= ny + ny / 2; ty = turb__smooth_size(ty + 1))
        for (int tx = turb__smooth_size(nx); tx <= nx + nx / 2; tx = turb__smooth_size(tx + 1)) {
            double c = turb__fft_time(r->ctx, ty, tx);
            if (c < best) best = c, *Ty = ty, *Tx = tx;
        }
}

turb_status turb__rb_tiles_setup(turb__blur_random *r, turb_blur_convolution how, char *report, size_t report_size)
{
    r->info.tiles_grid_y = r->info.tiles_grid_x = 0;
    if (how != TURB_BLUR_CONVOLUTION_AUTO && how != TURB_BLUR_CONVOLUTION_TILES) return TURB_OK;
    size_t len = strlen(report);
    if (r->layout != TURB_BLUR_LAYOUT_PATCHES) {
        if (how == TURB_BLUR_CONVOLUTION_TILES)
            snprintf(report + len, report_size > len ? report_size - len : 0,
                     "; no patch tiles (they need the patch layout): the direct sum");
        return TURB_OK;
    }
    int npx = r->info.patches_x, npy = r->info.patches_y, M = r->M, P = r->P;
    /* the layout the cost model finds cheaper for RGB: cells where the spacing is large against the
     * support (each patch tile spans four cells), patches where it is not (a cell tile is mostly
     * its M - 1 margin, and takes 4 products) */
    int side[2][4];
    size_t need[2]; /* the layout's largest buffer: a channel pair's tiles, or the cells' products */
    for (int c = 0; c < 2; ++c) {
        tile_sides(r, c, &side[c][0], &side[c][1], &side[c][2], &side[c][3]);
        need[c] = sizeof(float) * 2 * (size_t)side[c][0] * side[c][1] *
                  (c ? 4 * (size_t)cells_along(npx) * cells_along(npy) : (size_t)P);
    }
    /* the cheaper of those within RB_TILES_MAX_BYTES */
    int cells = need[1] <= RB_TILES_MAX_BYTES &&
                (need[0] > RB_TILES_MAX_BYTES ||
                 cost_tiles(r, 1, side[1][0], side[1][1], 3) < cost_tiles(r, 0, side[0][0], side[0][1], 3));
    int Tx = side[cells][0], Ty = side[cells][1], Rx = side[cells][2], Ry = side[cells][3];
    int tx = cells ? cells_along(npx) : npx, ty = cells ? cells_along(npy) : npy, n = tx * ty;
    size_t bytes = need[cells];
    int any = 0, use[17] = {0};
    for (int C = 1; C <= 16; ++C) {
        double d = turb__rb_cost_direct(r, C);
        use[C] = how == TURB_BLUR_CONVOLUTION_TILES || (d > RB_TILES_MIN_FLOPS && cost_tiles(r, cells, Tx, Ty, C) < d);
        if (bytes > RB_TILES_MAX_BYTES) use[C] = 0;
        any |= use[C];
    }
    if (!any) {
        if (how == TURB_BLUR_CONVOLUTION_TILES)
            snprintf(report + len, report_size > len ? report_size - len : 0,
                     "; no patch tiles (%d %s tiles of %dx%d exceed %zu MiB): the direct sum", cells ? 4 * n : n,
                     cells ? "cell" : "patch", Ty, Tx, RB_TILES_MAX_BYTES >> 20);
        return TURB_OK;
    }
    struct rb_tiles *t = calloc(1, sizeof *t);
    if (!t) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur tiles)");
    r->tiles = t;
    t->cells = cells, t->Tx = Tx, t->Ty = Ty, t->Rx = Rx, t->Ry = Ry, t->nx = tx, t->ny = ty, t->n = n;
    memcpy(t->use, use, sizeof use);
    t->ox = malloc(sizeof(int) * tx), t->oy = malloc(sizeof(int) * ty);
    if (!t->ox || !t->oy) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur tiles)");
    int a, b;
    for (int i = 0; i < tx; ++i) span(cells, i, npx, (float)r->info.spacing_x, r->W, &a, &b), t->ox[i] = a - M / 2 + 1;
    for (int i = 0; i < ty; ++i) span(cells, i, npy, (float)r->info.spacing_y, r->H, &a, &b), t->oy[i] = a - M / 2 + 1;
    cl_int err;
    cl_context c = r->ctx->context;
    t->dox = turb__create_buffer(c, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(int) * tx, t->ox, &err);
    if (err == CL_SUCCESS)
        t->doy = turb__create_buffer(c, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(int) * ty, t->oy, &err);
    size_t grid = sizeof(float) * 2 * (size_t)Tx * Ty;
    if (err == CL_SUCCESS) t->otf = turb__create_buffer(c, CL_MEM_READ_WRITE, grid * ((P + 1) / 2), NULL, &err);
    if (err == CL_SUCCESS) t->tiles = turb__create_buffer(c, CL_MEM_READ_WRITE, grid * n, NULL, &err);
    if (err == CL_SUCCESS && cells) t->outs = turb__create_buffer(c, CL_MEM_READ_WRITE, grid * 4 * n, NULL, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (blur tiles)");
    turb_status st;
    const char *src = "blur_tiles.cl";
    if ((st = turb__fft_many_create(r->ctx, Ty, Tx, (P + 1) / 2, &t->fft_otf)) != TURB_OK ||
        (st = turb__fft_many_create(r->ctx, Ty, Tx, n, &t->fft_tiles)) != TURB_OK ||
        (cells && (st = turb__fft_many_create(r->ctx, Ty, Tx, 4 * n, &t->fft_outs)) != TURB_OK) ||
        (cells && (st = turb__fft_many_create(r->ctx, Ty, Tx, 2 * n, &t->fft_lone)) != TURB_OK) ||
        (st = turb__kernel_create(r->ctx, src, "blur_tiles_psf", NULL, &t->k_psf)) != TURB_OK ||
        (st = turb__kernel_create(r->ctx, src, "blur_tiles_image", NULL, &t->k_img)) != TURB_OK ||
        (st = turb__kernel_create(r->ctx, src, cells ? "blur_tiles_cell_product" : "blur_tiles_product", NULL,
                                  &t->k_prod)) != TURB_OK ||
        (!cells && (st = turb__kernel_create(r->ctx, src, "blur_tiles_product_pair", NULL, &t->k_pair)) != TURB_OK) ||
        (st = turb__kernel_create(r->ctx, src, cells ? "blur_tiles_cell_gather" : "blur_tiles_gather", NULL,
                                  &t->k_gather)) != TURB_OK)
        return st;
    r->info.tiles_grid_y = Ty, r->info.tiles_grid_x = Tx;
    len = strlen(report);
    snprintf(report + len, report_size > len ? report_size - len : 0,
             "; convolution by %d %s tiles of %dx%d (FFT%s, the direct sum's operator)%s", n, cells ? "cell" : "patch",
             Ty, Tx, cells ? ", one per cell between 4 patch centres" : "",
             use[3] ? "" : " for other channel counts than 3 (RGB: the direct sum is cheaper)");
    return TURB_OK;
}

/* One channel pair (c1 >= C: c0 alone) of the patch tiles: tiles, forward, times the OTFs, back, the
 * gather of the pixel's 4 patches' tiles. */
static turb_status patch_pass(turb__blur_random *r, cl_mem frame, cl_uint C, cl_uint c0, cl_mem out)
{
    struct rb_tiles *t = r->tiles;
    cl_command_queue q = r->ctx->queue;
    turb_status st;
    cl_uint W = (cl_uint)r->W, H = (cl_uint)r->H, Tx = (cl_uint)t->Tx, Ty = (cl_uint)t->Ty, M = (cl_uint)r->M,
            P = (cl_uint)r->P, npx = (cl_uint)r->info.patches_x, npy = (cl_uint)r->info.patches_y;
    float sx = (float)r->info.spacing_x, sy = (float)r->info.spacing_y, inv_n = (float)(1.0 / ((double)t->Tx * t->Ty));
    /* a lone last channel: two patches per tile, ceil(P / 2) tiles (the OTF batch's plan) */
    cl_uint pair = c0 + 1 >= C, c1 = c0 + 1;
    size_t gt[3] = {Tx, Ty, pair ? (P + 1) / 2 : P}, gimg[2] = {W, H};
    turb__fft_many *f = pair ? t->fft_otf : t->fft_tiles;
    if ((st = TURB_LAUNCH(q, t->k_img, 3, gt, TURB_ARG(W), TURB_ARG(H), TURB_ARG(C), TURB_ARG(c0), TURB_ARG(c1),
                          TURB_ARG(Tx), TURB_ARG(Ty), TURB_ARG(npx), TURB_ARG(P), TURB_ARG(pair), TURB_ARG(t->dox),
                          TURB_ARG(t->doy), TURB_ARG(frame), TURB_ARG(t->tiles))) ||
        (st = turb__fft_many_enqueue(f, t->tiles, TURB_FFT_FORWARD)) ||
        (st = pair ? TURB_LAUNCH(q, t->k_pair, 3, gt, TURB_ARG(Tx), TURB_ARG(Ty), TURB_ARG(P), TURB_ARG(inv_n),
                                 TURB_ARG(t->otf), TURB_ARG(t->tiles))
                   : TURB_LAUNCH(q, t->k_prod, 3, gt, TURB_ARG(Tx), TURB_ARG(Ty), TURB_ARG(inv_n), TURB_ARG(t->otf),
                                 TURB_ARG(t->tiles))) ||
        (st = turb__fft_many_enqueue(f, t->tiles, TURB_FFT_BACKWARD)))
        return st;
    return TURB_LAUNCH(q, t->k_gather, 2, gimg, TURB_ARG(W), TURB_ARG(H), TURB_ARG(C), TURB_ARG(c0), TURB_ARG(c1),
                       TURB_ARG(npx), TURB_ARG(npy), TURB_ARG(sx), TURB_ARG(sy), TURB_ARG(Tx), TURB_ARG(Ty),
                       TURB_ARG(M), TURB_ARG(pair), TURB_ARG(t->dox), TURB_ARG(t->doy), TURB_ARG(t->tiles),
                       TURB_ARG(out));
}

/* One channel pair (c1 >= C: c0 alone) of the cell tiles: tiles, forward, the 4 corners' products
 * (a lone channel: two corners per grid), back, the gather of the pixel's own cell. */
static turb_status cell_pass(turb__blur_random *r, cl_mem frame, cl_uint C, cl_uint c0, cl_mem out)
{
    struct rb_tiles *t = r->tiles;
    cl_command_queue q = r->ctx->queue;
    turb_status st;
    cl_uint W = (cl_uint)r->W, H = (cl_uint)r->H, Tx = (cl_uint)t->Tx, Ty = (cl_uint)t->Ty, P = (cl_uint)r->P,
            npx = (cl_uint)r->info.patches_x, npy = (cl_uint)r->info.patches_y, ncx = (cl_uint)t->nx, none = 0;
    float sx = (float)r->info.spacing_x, sy = (float)r->info.spacing_y, inv_n = (float)(1.0 / ((double)t->Tx * t->Ty));
    cl_uint lone = c0 + 1 >= C, c1 = c0 + 1;
    size_t gt[3] = {Tx, Ty, (size_t)t->n}, gimg[2] = {W, H};
    if ((st = TURB_LAUNCH(q, t->k_img, 3, gt, TURB_ARG(W), TURB_ARG(H), TURB_ARG(C), TURB_ARG(c0), TURB_ARG(c1),
                          TURB_ARG(Tx), TURB_ARG(Ty), TURB_ARG(ncx), TURB_ARG(P), TURB_ARG(none), TURB_ARG(t->dox),
                          TURB_ARG(t->doy), TURB_ARG(frame), TURB_ARG(t->tiles))) ||
        (st = turb__fft_many_enqueue(t->fft_tiles, t->tiles, TURB_FFT_FORWARD)) ||
        (st = TURB_LAUNCH(q, t->k_prod, 3, gt, TURB_ARG(Tx), TURB_ARG(Ty), TURB_ARG(ncx), TURB_ARG(npx), TURB_ARG(npy),
                          TURB_ARG(lone), TURB_ARG(inv_n), TURB_ARG(t->otf), TURB_ARG(t->tiles), TURB_ARG(t->outs))) ||
        (st = turb__fft_many_enqueue(lone ? t->fft_lone : t->fft_outs, t->outs, TURB_FFT_BACKWARD)))
        return st;
    return TURB_LAUNCH(q, t->k_gather, 2, gimg, TURB_ARG(W), TURB_ARG(H), TURB_ARG(C), TURB_ARG(c0), TURB_ARG(c1),
                       TURB_ARG(npx), TURB_ARG(npy), TURB_ARG(sx), TURB_ARG(sy), TURB_ARG(ncx), TURB_ARG(Tx),
                       TURB_ARG(Ty), TURB_ARG(lone), TURB_ARG(t->dox), TURB_ARG(t->doy), TURB_ARG(t->outs),
                       TURB_ARG(out));
}

turb_status turb__rb_tiles_launch(turb__blur_random *r, cl_mem frame, int channels, cl_mem out, int *used)
{
    struct rb_tiles *t = r->tiles;
    *used = 0;
    if (!t || channels < 1 || channels > 16 || !t->use[channels]) return TURB_OK;
    turb_status st;
    cl_uint Tx = (cl_uint)t->Tx, Ty = (cl_uint)t->Ty, M = (cl_uint)r->M, P = (cl_uint)r->P;
    size_t gpsf[3] = {Tx, Ty, (P + 1) / 2};
    /* the frame's OTFs, two PSFs per grid */
    if ((st = TURB_LAUNCH(r->ctx->queue, t->k_psf, 3, gpsf, TURB_ARG(Tx), TURB_ARG(Ty), TURB_ARG(M), TURB_ARG(P),
                          TURB_ARG(r->dev_psf), TURB_ARG(t->otf))) ||
        (st = turb__fft_many_enqueue(t->fft_otf, t->otf, TURB_FFT_FORWARD)))
        return st;
    for (cl_uint c0 = 0; c0 < (cl_uint)channels; c0 += 2)
        if ((st = (t->cells ? cell_pass : patch_pass)(r, frame, (cl_uint)channels, c0, out)) != TURB_OK) return st;
    *used = 1;
    return TURB_OK;
}
