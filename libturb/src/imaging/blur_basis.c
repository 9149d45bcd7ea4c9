/* blur = random, the convolution stage by a low-rank PSF basis (docs/blur.md, "Convolution by a
 * PSF basis"; kernels/blur_basis.cl). Opt-in: opts.blur_basis_tolerance = tol > 0 (0, the
 * default: the direct sum of kernels/blur.cl and kernels/blur_subpixel.cl, bit for bit).
 *
 * Every pixel's PSF is a linear blend of the frame's P patch PSFs K_p:
 *   patch layout   K_x = sum_n w_n(x) K_n,                     w the bilinear weights (sum 1),
 *   pooled layout  K_x = mean + a(x) sum_n w_n(x) (K_node_n - mean),   0 < a <= 1.
 * With K_p = psi_0 + D_p (psi_0 the patches' average, or the mean PSF in the pooled layout) and
 * an orthonormal basis psi_1..psi_B of the deviations D_p, D_p ~ sum_b c_pb psi_b, the blend is
 *   K_x ~ psi_0 + sum_b c_b(x) psi_b,   c_b(x) the same blend of the patch coefficients c_pb
 * (the blend is linear, so the blended PSF's projection is the blend of the projections), and
 *   out(x) = (psi_0 * I)(x) + sum_b c_b(x) (psi_b * I)(x),
 * B + 1 convolutions by FFT through the library's FFT layer (FFTW or clFFT) instead of M^2 taps
 * per pixel. Error bound: with e_p the residual D_p - sum_b c_pb psi_b, the pixel's PSF error is
 * (a) sum_n w_n e_n, whose l1 norm is <= max_p |e_p|_1 (triangle inequality, w >= 0, sum w = 1,
 * a <= 1), so |out - out_direct| <= max_p |e_p|_1 max|I| (the PSFs sum to 1: a relative bound).
 * The basis: pivoted modified Gram-Schmidt on the deviations (a rank-revealing QR, Golub & Van
 * Loan, "Matrix Computations", 4th ed., sec. 5.4.2), the pivot the largest remaining l2 residual,
 * reorthogonalised once ("twice is enough", Giraud et al., Numer. Math. 101, 2005), stopped at
 * the first B where max_p |e_p|_1 <= tol: the bound is measured on the actual residuals, not
 * predicted from singular values. A cost model (flops of the direct sum against the transforms,
 * per channel count) gives the largest B worth it; a frame whose PSFs need more takes the
 * direct sum (TURB_BLUR_CONVOLUTION_BASIS: never). Frame t stays a pure function of (seed, t): B follows from the frame's PSFs. */
#include "imaging/blur_random_internal.h"

#include <math.h>

#include "fft/fft.h"

struct rb_basis {
    double tol;
    int Ny, Nx;         /* the convolution grid: smooth sizes >= H + M, W + M */
    int bmax[17];       /* per channel count: the cost model's largest B (-1: direct always) */
    double *mean;       /* pooled layout: the mean PSF (M x M, the taps' layout) */
    double *dev, *res;  /* P x M^2 */
    double *q;          /* (P + 1) x M^2 working basis */
    float *psi, *coef;  /* (P + 1) x M^2 and P x (P + 1), uploaded */
    cl_mem dpsi, dcoef, kern, work;
    cl_mem spec[16];    /* the channels' spectra, made on first use of a channel */
    turb__fft *fft;
    cl_kernel k_img, k_place, k_prod, k_acc;
};

void turb__rb_basis_bytes(const turb__blur_random *r, int channels, size_t *device, size_t *host)
{
    const struct rb_basis *b = r->basis;
    *device = *host = 0;
    if (!b) return;
    size_t MM = (size_t)r->M * r->M, P = (size_t)r->P, grid = sizeof(float) * 2 * (size_t)b->Ny * b->Nx;
    *host = sizeof(double) * (3 * P + 1 + (b->mean ? 1 : 0)) * MM + sizeof(float) * ((P + 1) * MM + P * (P + 1));
    *device = sizeof(float) * ((P + 1) * MM + P * (P + 1)) + grid * (2 + (size_t)channels); /* kern, work, spectra */
}

void turb__rb_basis_release(turb__blur_random *r)
{
    struct rb_basis *b = r ? r->basis : NULL;
    if (!b) return;
    free(b->mean), free(b->dev), free(b->res), free(b->q), free(b->psi), free(b->coef);
    if (b->dpsi) clReleaseMemObject(b->dpsi);
    if (b->dcoef) clReleaseMemObject(b->dcoef);
    for (int c = 0; c < 16; ++c)
        if (b->spec[c]) clReleaseMemObject(b->spec[c]);
    if (b->kern) clReleaseMemObject(b->kern);
    if (b->work) clReleaseMemObject(b->work);
    turb__fft_destroy(b->fft);
    if (b->k_img) clReleaseKernel(b->k_img);
    if (b->k_place) clReleaseKernel(b->k_place);
    if (b->k_prod) clReleaseKernel(b->k_prod);
    if (b->k_acc) clReleaseKernel(b->k_acc);
    free(b);
    r->basis = NULL;
}

/* The cost model in flops, for C channels and B bases. Direct: per pixel and tap, the 4-PSF blend
 * (or 5 with the pooled layout's mean) and C multiply-adds. Basis: per frame C image transforms,
 * ceil((B + 1) / 2) basis-pair transforms and C inverse transforms per pair, 5 N log2 N flops each
 * (Cooley-Tukey's count), the grid passes (~20 flops-worth per point each: place, product,
 * accumulate with its blend) and the host's Gram-Schmidt, 3 P M^2 per basis; all of it times
 * RB_BASIS_EFFICIENCY, the direct kernel's flop rate over the transforms' measured at fig10
 * 1024^2 RGB (2-core AMD EPYC, PoCL CPU device, FFTW: 24 s for the direct sum's 69 Gflop against
 * 74 s for 267 transforms and passes, 152 Mflop each by this count: 5.5). */
#define RB_BASIS_EFFICIENCY 5.5

static double cost_basis(const turb__blur_random *r, const struct rb_basis *b, int C, int B)
{
    double N = (double)b->Ny * b->Nx, pairs = (B + 2) / 2, ffts = C + pairs * (1 + C);
    return RB_BASIS_EFFICIENCY * (ffts * N * 5 * log2(N) + (C + pairs * (1 + 2 * C)) * 20 * N +
                                  3.0 * r->P * r->M * r->M * B + (double)B * C * r->W * r->H * 10);
}

turb_status turb__rb_basis_setup(turb__blur_random *r, double tol, turb_blur_convolution how, char *report,
                                 size_t report_size)
{
    r->info.basis_max = r->info.basis_functions = -1;
    if (!(tol > 0) || how == TURB_BLUR_CONVOLUTION_DIRECT || how == TURB_BLUR_CONVOLUTION_TILES) return TURB_OK;
    struct rb_basis *b = calloc(1, sizeof *b);
    if (!b) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur basis)");
    r->basis = b;
    int M = r->M, P = r->P;
    size_t MM = (size_t)M * M;
    b->tol = tol;
    b->Ny = turb__smooth_size(r->H + M), b->Nx = turb__smooth_size(r->W + M);
    for (int C = 1; C <= 16; ++C) {
        /* against the cheaper exact form: the direct sum or the patch tiles (blur_tiles.c) */
        double d = fmin(turb__rb_cost_direct(r, C), turb__rb_tiles_cost(r, C));
        b->bmax[C] = -1;
        for (int B = 0; B <= P && cost_basis(r, b, C, B) < d; ++B) b->bmax[C] = B;
        if (how == TURB_BLUR_CONVOLUTION_BASIS) b->bmax[C] = P; /* rank <= P: always met */
    }
    b->dev = malloc(sizeof(double) * P * MM), b->res = malloc(sizeof(double) * P * MM);
    b->q = malloc(sizeof(double) * (P + 1) * MM);
    b->psi = malloc(sizeof(float) * (P + 1) * MM), b->coef = calloc((size_t)P * (P + 1), sizeof(float));
    if (!b->dev || !b->res || !b->q || !b->psi || !b->coef)
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur basis)");
    cl_int err;
    if (r->layout == TURB_BLUR_LAYOUT_POOLED) {
        /* the mean PSF blur_subpixel.c made for the pooled blend, read back once */
        float *m = malloc(sizeof(float) * MM);
        b->mean = malloc(sizeof(double) * MM);
        if (!m || !b->mean) {
            free(m);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur basis)");
        }
        err = clEnqueueReadBuffer(r->ctx->queue, r->dev_mean, CL_TRUE, 0, sizeof(float) * MM, m, 0, NULL, NULL);
        for (size_t i = 0; i < MM; ++i) b->mean[i] = m[i];
        free(m);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueReadBuffer (blur basis mean PSF)");
    }
    b->dpsi = turb__create_buffer(r->ctx->context, CL_MEM_READ_ONLY, sizeof(float) * (P + 1) * MM, NULL, &err);
    if (err == CL_SUCCESS)
        b->dcoef = turb__create_buffer(r->ctx->context, CL_MEM_READ_ONLY, sizeof(float) * P * (P + 1), NULL, &err);
    size_t gbytes = sizeof(float) * 2 * (size_t)b->Ny * b->Nx;
    if (err == CL_SUCCESS) b->kern = turb__create_buffer(r->ctx->context, CL_MEM_READ_WRITE, gbytes, NULL, &err);
    if (err == CL_SUCCESS) b->work = turb__create_buffer(r->ctx->context, CL_MEM_READ_WRITE, gbytes, NULL, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (blur basis)");
    turb_status st;
    /* the pool hash (lowbias32, pool_node) is blur_subpixel.cl's */
    const char *src = "blur_subpixel.cl+blur_basis.cl";
    if ((st = turb__fft_create(r->ctx, b->Ny, b->Nx, &b->fft)) != TURB_OK ||
        (st = turb__kernel_create(r->ctx, src, "blur_basis_image", NULL, &b->k_img)) != TURB_OK ||
        (st = turb__kernel_create(r->ctx, src, "blur_basis_place", NULL, &b->k_place)) != TURB_OK ||
        (st = turb__kernel_create(r->ctx, src, "blur_basis_product", NULL, &b->k_prod)) != TURB_OK ||
        (st = turb__kernel_create(r->ctx, src, "blur_basis_accumulate", NULL, &b->k_acc)) != TURB_OK)
        return st;
    r->info.basis_tolerance = tol;
    r->info.basis_max = b->bmax[3];
    r->info.basis_functions = -1;
    r->info.basis_grid_y = b->Ny, r->info.basis_grid_x = b->Nx;
    size_t len = strlen(report);
    snprintf(report + len, report_size > len ? report_size - len : 0,
             "; convolution by a PSF basis where a frame's PSFs need at most %d basis PSFs (RGB; cost model "
             "against the direct sum) for a pixel PSF error (l1) <= %.3g, %dx%d FFT grid, else the direct sum",
             b->bmax[3], tol, b->Ny, b->Nx);
    return TURB_OK;
}

/* The frame's basis from r->psf_host: psi (B + 1 functions, psi_0 first) and coef (P x (B + 1),
 * column 0 unused); returns B, or -1 where more than bmax are needed; *err: max_p |e_p|_1. */
static int build_basis(turb__blur_random *r, struct rb_basis *b, int bmax, double *err)
{
    int P = r->P;
    size_t MM = (size_t)r->M * r->M;
    double *psi0 = b->q; /* q[0]: psi_0; q[1..]: the orthonormal basis */
    if (b->mean) memcpy(psi0, b->mean, sizeof(double) * MM);
    else {
        memset(psi0, 0, sizeof(double) * MM);
        for (int p = 0; p < P; ++p)
            for (size_t t = 0; t < MM; ++t) psi0[t] += r->psf_host[p * MM + t];
        for (size_t t = 0; t < MM; ++t) psi0[t] /= P;
    }
    for (int p = 0; p < P; ++p)
        for (size_t t = 0; t < MM; ++t) b->res[p * MM + t] = b->dev[p * MM + t] = r->psf_host[p * MM + t] - psi0[t];
    int NB = P + 1, B = 0;
    for (;;) {
        double e1 = 0, l2max = -1;
        int piv = 0;
        for (int p = 0; p < P; ++p) {
            double s1 = 0, s2 = 0;
            const double *e = b->res + p * MM;
            for (size_t t = 0; t < MM; ++t) s1 += fabs(e[t]), s2 += e[t] * e[t];
            if (s1 > e1) e1 = s1;
            if (s2 > l2max) l2max = s2, piv = p;
        }
        *err = e1;
        if (e1 <= b->tol) break;
        if (B >= bmax || B >= P || !(l2max > 0)) return -1;
        double *q = b->q + (size_t)(B + 1) * MM;
        memcpy(q, b->res + piv * MM, sizeof(double) * MM);
        for (int pass = 0; pass < 2; ++pass) {
            for (int k = 1; k <= B; ++k) {
                const double *qk = b->q + (size_t)k * MM;
                double d = 0;
                for (size_t t = 0; t < MM; ++t) d += qk[t] * q[t];
                for (size_t t = 0; t < MM; ++t) q[t] -= d * qk[t];
            }
            double n2 = 0;
            for (size_t t = 0; t < MM; ++t) n2 += q[t] * q[t];
            if (!(n2 > 0)) return -1;
            double inv = 1 / sqrt(n2);
            for (size_t t = 0; t < MM; ++t) q[t] *= inv;
        }
        ++B;
        for (int p = 0; p < P; ++p) {
            double *e = b->res + p * MM, d = 0;
            for (size_t t = 0; t < MM; ++t) d += q[t] * e[t];
            for (size_t t = 0; t < MM; ++t) e[t] -= d * q[t];
            b->coef[p * NB + B] = (float)d; /* MGS: <e, q> = <D_p, q> for an orthonormal basis */
        }
    }
    for (int k = 0; k <= B; ++k)
        for (size_t t = 0; t < MM; ++t) b->psi[k * MM + t] = (float)b->q[k * MM + t];
    return B;
}

turb_status turb__rb_basis_launch(turb__blur_random *r, uint64_t seed, int64_t index, cl_mem frame, int channels,
                                  cl_mem out, int *used)
{
    struct rb_basis *b = r->basis;
    *used = 0;
    if (!b) return TURB_OK;
    int bmax = channels >= 1 && channels <= 16 ? b->bmax[channels] : -1;
    if (bmax < 0) return TURB_OK;
    double e1;
    int B = build_basis(r, b, bmax, &e1);
    r->info.basis_functions = B, r->info.basis_error = B >= 0 ? e1 : 0;
    if (B < 0) return TURB_OK;
    turb_status st;
    cl_int err;
    cl_command_queue q = r->ctx->queue;
    int P = r->P, NB = P + 1;
    size_t MM = (size_t)r->M * r->M, N = (size_t)b->Ny * b->Nx, gbytes = sizeof(float) * 2 * N;
    for (int c = 0; c < channels; ++c)
        if (!b->spec[c]) {
            b->spec[c] = turb__create_buffer(r->ctx->context, CL_MEM_READ_WRITE, gbytes, NULL, &err);
            if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (blur basis spectra)");
        }
    if ((err = clEnqueueWriteBuffer(q, b->dpsi, CL_FALSE, 0, sizeof(float) * (B + 1) * MM, b->psi, 0, NULL, NULL)) !=
            CL_SUCCESS ||
        (err = clEnqueueWriteBuffer(q, b->dcoef, CL_TRUE, 0, sizeof(float) * P * NB, b->coef, 0, NULL, NULL)) !=
            CL_SUCCESS)
        return turb__cl_fail(err, "clEnqueueWriteBuffer (blur basis)");
    cl_uint W = (cl_uint)r->W, H = (cl_uint)r->H, Nx = (cl_uint)b->Nx, Ny = (cl_uint)b->Ny, M = (cl_uint)r->M,
            C = (cl_uint)channels, n = (cl_uint)N, nb = (cl_uint)NB, Pu = (cl_uint)P;
    size_t ggrid[2] = {Nx, Ny}, gimg[2] = {W, H}, gn = N;
    /* the channels' spectra Bt(I_c) */
    for (cl_uint c = 0; c < C; ++c)
        if ((st = TURB_LAUNCH(q, b->k_img, 2, ggrid, TURB_ARG(W), TURB_ARG(H), TURB_ARG(Nx), TURB_ARG(Ny), TURB_ARG(M),
                              TURB_ARG(C), TURB_ARG(c), TURB_ARG(frame), TURB_ARG(b->spec[c]))) ||
            (st = turb__fft_enqueue_backward(b->fft, b->spec[c])))
            return st;
    /* the blend's parameters, as the direct kernels take them */
    cl_int pooled = r->layout == TURB_BLUR_LAYOUT_POOLED;
    cl_uint npx = (cl_uint)r->info.patches_x, npy = (cl_uint)r->info.patches_y, k0 = 0, k1 = 0;
    float sx = (float)r->info.spacing_x, sy = (float)r->info.spacing_y, ox = 0, oy = 0, inv = 1, sh = 1,
          inv_n = (float)(1.0 / (double)N);
    if (pooled) {
        uint32_t k[2];
        double off[2];
        turb__rb_pooled_keys(seed, index, k, off);
        k0 = k[0], k1 = k[1], oy = (float)off[0], ox = (float)off[1], inv = (float)(1 / r->cell),
        sh = (float)r->shrink;
    }
    for (int b0 = 0; b0 <= B; b0 += 2) {
        cl_int i0 = b0, i1 = b0 + 1 <= B ? b0 + 1 : -1;
        if ((st = TURB_LAUNCH(q, b->k_place, 2, ggrid, TURB_ARG(Nx), TURB_ARG(Ny), TURB_ARG(M), TURB_ARG(i0),
                              TURB_ARG(i1), TURB_ARG(b->dpsi), TURB_ARG(b->kern))) ||
            (st = turb__fft_enqueue_backward(b->fft, b->kern)))
            return st;
        for (cl_uint c = 0; c < C; ++c) {
            cl_int first = b0 == 0;
            if ((st = TURB_LAUNCH(q, b->k_prod, 1, &gn, TURB_ARG(n), TURB_ARG(b->spec[c]), TURB_ARG(b->kern),
                                  TURB_ARG(b->work))) ||
                (st = turb__fft_enqueue_backward(b->fft, b->work)) ||
                (st = TURB_LAUNCH(q, b->k_acc, 2, gimg, TURB_ARG(W), TURB_ARG(H), TURB_ARG(Nx), TURB_ARG(C), TURB_ARG(c),
                                  TURB_ARG(i0), TURB_ARG(i1), TURB_ARG(first), TURB_ARG(inv_n), TURB_ARG(b->work),
                                  TURB_ARG(nb), TURB_ARG(b->dcoef), TURB_ARG(pooled), TURB_ARG(npx), TURB_ARG(npy),
                                  TURB_ARG(sx), TURB_ARG(sy), TURB_ARG(Pu), TURB_ARG(k0), TURB_ARG(k1), TURB_ARG(ox),
                                  TURB_ARG(oy), TURB_ARG(inv), TURB_ARG(sh), TURB_ARG(out))))
                return st;
        }
    }
    *used = 1;
    return TURB_OK;
}
