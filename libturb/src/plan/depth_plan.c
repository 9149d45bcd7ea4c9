/* Range planes drawn jointly (docs/depth.md, "Joint draw"): P two-scale plans of
 * the scene moved to the planes' ranges, one grid design, and per Fourier cell
 * the Cholesky factor of the planes' coherence C_pq(k) = S_pq / sqrt(S_pp S_qq)
 * from the two-range cross-spectrum (turb_depth_spectrum). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/errors.h"
#include "core/launch.h"
#include "imaging/warp_internal.h"
#include "plan/plan_internal.h"
#include "synthesis/depth_joint.h"

struct turb_depth_plan {
    int P, H, W;
    turb_plan **planes;
    int n_tab;
    double *k_tab; /* n_tab increasing wavenumbers [rad/px] */
    double *M;     /* n_tab x P x P: the unit-row lower factor of C at each node */
    /* The blend on the device (turb_depth_plan_set_weights / _field / _render):
     * the planes' fields lie in one buffer, plane p at p * stride float2s (each
     * plane's plan->out is its sub-buffer there), the per-pixel weights P x H x W,
     * the blended field (the warp's input) and the render state of the warp. */
    pthread_mutex_t lock;
    int lock_ok;
    cl_mem fields, blend, weights;
    cl_uint stride;
    int used[TURB_DEPTH_MAX_PLANES]; /* plane p has a non-zero weight somewhere */
    cl_kernel k_blend;
    turb__render_state render;
    struct turb__depth_noise *noise; /* the planes' shared filter pass: each frame pair's noises drawn once */
};

/* The table's wavenumbers [rad/px]. Node 0 is k = 0: the origin of the wave lattice
 * (its moment correction) carries the power of |k| < h/2, so node 0 holds the coherence
 * of that power, sum S_pq k dk / sqrt(sum S_pp k dk sum S_qq k dk) over the disc of the
 * origin cell's area (radius h / sqrt(pi), N_ORIGIN points geometric in k). Every other
 * cell has |k| >= h (the lattice spacing; the grids' spacings are larger), so nodes 1..
 * run geometric at 40 per decade from 0.99 h to K_GEOM, then in steps of DK_LIN up to
 * the pixel grid's corner pi sqrt 2. The coherence of R1 < R2 oscillates like the beat
 * cos(y1 - y2) of docs/depth.md, period 2 pi (2 R_1 / L) / f theta_D in k: 0.63 rad/px
 * at fig10 (f theta_D = 2 px), 200 m against 2000 m; DK_LIN resolves it 250 times. */
#define K_GEOM 0.05
#define DK_LIN 0.0025
#define N_ORIGIN 32

static int table_nodes(double k0, double k1, double *k)
{
    int n = 1;
    if (k) k[0] = 0.0;
    double r = pow(10.0, 1.0 / 40);
    for (double x = k0; x < K_GEOM; x *= r) {
        if (k) k[n] = x;
        ++n;
    }
    for (double x = K_GEOM; x < k1 + DK_LIN; x += DK_LIN) {
        if (k) k[n] = x;
        ++n;
    }
    return n;
}

/* Lower factor of the unit-diagonal P x P matrix C with unit rows: the Cholesky
 * factor where C is positive definite; a pivot <= 1e-9 (a plane in the span of the
 * nearer ones at this k, or rounding below zero) gets a zero column. */
static void unit_factor(int P, const double *C, double *L)
{
    memset(L, 0, sizeof(double) * P * P);
    for (int j = 0; j < P; ++j) {
        double d = C[j * P + j];
        for (int k = 0; k < j; ++k) d -= L[j * P + k] * L[j * P + k];
        if (d <= 1e-9) continue;
        double ljj = sqrt(d);
        L[j * P + j] = ljj;
        for (int i = j + 1; i < P; ++i) {
            double s = C[i * P + j];
            for (int k = 0; k < j; ++k) s -= L[i * P + k] * L[j * P + k];
            L[i * P + j] = s / ljj;
        }
    }
    for (int i = 0; i < P; ++i) {
        double n = 0;
        for (int q = 0; q <= i; ++q) n += L[i * P + q] * L[i * P + q];
        if (n > 0) {
            double g = 1.0 / sqrt(n);
            for (int q = 0; q <= i; ++q) L[i * P + q] *= g;
        } else {
            L[i * P + i] = 1.0;
        }
    }
    L[0] = 1.0; /* plane 0 is its own flat field */
}

/* h: the wave lattice's spacing; k1: the largest |k| of a cell. */
static turb_status coherence_table(turb_depth_plan *dp, const turb_params *params, const double *ranges, double h,
                                   double k1)
{
    int P = dp->P, n = table_nodes(0.99 * h, k1, NULL), npair = P * (P + 1) / 2, ns = N_ORIGIN + n - 1;
    dp->n_tab = n;
    dp->k_tab = malloc(sizeof(double) * n);
    dp->M = malloc(sizeof(double) * (size_t)n * P * P);
    size_t m = (size_t)ns * npair;
    double *k = malloc(sizeof(double) * m), *r1 = malloc(sizeof(double) * m), *r2 = malloc(sizeof(double) * m),
           *S = malloc(sizeof(double) * m), *C = malloc(sizeof(double) * P * P), *I = malloc(sizeof(double) * npair);
    int *pi = malloc(sizeof(int) * npair * 2);
    turb_status st = TURB_OK;
    if (!dp->k_tab || !dp->M || !k || !r1 || !r2 || !S || !C || !I || !pi) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth: coherence table)");
        goto out;
    }
    table_nodes(0.99 * h, k1, dp->k_tab);
    /* the origin disc: the trapezoid rule in ln k of S k^2 from 1e-6 rho to rho (S ~ 1/k
     * at small k, so the integrand vanishes like k below) */
    double rho = h / sqrt(TURB_PI), lq = log(1e-6), kq[N_ORIGIN], wq[N_ORIGIN];
    for (int i = 0; i < N_ORIGIN; ++i) {
        kq[i] = rho * exp(lq * (1.0 - (double)i / (N_ORIGIN - 1)));
        wq[i] = (i == 0 || i == N_ORIGIN - 1 ? 0.5 : 1.0) * kq[i] * kq[i];
    }
    /* grouped by pair: turb_depth_spectrum builds one table per consecutive pair */
    for (int p = 0, c = 0; p < P; ++p)
        for (int q = 0; q <= p; ++q, ++c) {
            pi[2 * c] = p, pi[2 * c + 1] = q;
            for (int i = 0; i < ns; ++i) {
                size_t j = (size_t)c * ns + i;
                k[j] = i < N_ORIGIN ? kq[i] : dp->k_tab[i - N_ORIGIN + 1], r1[j] = ranges[p], r2[j] = ranges[q];
            }
        }
    if ((st = turb_depth_spectrum(params, m, k, r1, r2, S)) != TURB_OK) goto out;
    for (int c = 0; c < npair; ++c) {
        I[c] = 0;
        for (int i = 0; i < N_ORIGIN; ++i) I[c] += wq[i] * S[(size_t)c * ns + i];
    }
    for (int i = 0; i < n; ++i) {
        double dg[TURB_DEPTH_MAX_PLANES];
#define S_AT(c) (i == 0 ? I[c] : S[(size_t)(c) * ns + N_ORIGIN + i - 1])
        for (int p = 0; p < P; ++p) dg[p] = sqrt(fmax(S_AT(p * (p + 1) / 2 + p), 0.0));
        for (int c = 0; c < npair; ++c) {
            int p = pi[2 * c], q = pi[2 * c + 1];
            double den = dg[p] * dg[q], v = S_AT(c);
            /* a plane without power at this k is drawn alone */
            double coh = p == q ? 1.0 : den > 0 && isfinite(den) && isfinite(v) ? fmin(1.0, fmax(-1.0, v / den)) : 0.0;
            C[p * P + q] = C[q * P + p] = coh;
        }
#undef S_AT
        unit_factor(P, C, dp->M + (size_t)i * P * P);
    }
out:
    free(k), free(r1), free(r2), free(S), free(C), free(I), free(pi);
    return st;
}

void turb_depth_plan_destroy(turb_depth_plan *dp)
{
    if (!dp) return;
    if (dp->lock_ok) pthread_mutex_lock(&dp->lock); /* a blend in flight on another thread finishes first */
    for (int p = 0; p < dp->P; ++p) turb_plan_destroy(dp->planes ? dp->planes[p] : NULL);
    turb__depth_noise_free(dp->noise);
    turb__render_state_release(&dp->render);
    if (dp->k_blend) clReleaseKernel(dp->k_blend);
    if (dp->weights) clReleaseMemObject(dp->weights);
    if (dp->blend) clReleaseMemObject(dp->blend);
    if (dp->fields) clReleaseMemObject(dp->fields);
    free(dp->planes), free(dp->k_tab), free(dp->M);
    if (dp->lock_ok) pthread_mutex_unlock(&dp->lock), pthread_mutex_destroy(&dp->lock);
    free(dp);
}

/* The planes' fields in one device buffer: plane p's plan->out becomes the
 * sub-buffer at p * stride float2s (stride aligned to the device's sub-buffer
 * origin alignment), so that one blend pass reads every plane. */
static turb_status blend_buffers(turb_depth_plan *dp, turb_context *ctx)
{
    cl_uint align_bits = 0;
    cl_int err = clGetDeviceInfo(ctx->device, CL_DEVICE_MEM_BASE_ADDR_ALIGN, sizeof align_bits, &align_bits, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clGetDeviceInfo (depth: sub-buffer alignment)");
    size_t n = (size_t)dp->H * dp->W, align = align_bits >= 64 ? align_bits / 64 : 1; /* in float2s */
    size_t stride = (n + align - 1) / align * align;
    if (stride > UINT32_MAX || (size_t)dp->P * stride * 2 * sizeof(float) > ctx->max_alloc)
        return turb__fail(TURB_ERR_TOO_LARGE, "depth: %d planes of %d x %d fields need %zu bytes in one buffer, the "
                          "device's largest allocation is %llu", dp->P, dp->H, dp->W, (size_t)dp->P * stride * 8,
                          (unsigned long long)ctx->max_alloc);
    dp->stride = (cl_uint)stride;
    dp->fields = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, (size_t)dp->P * stride * 2 * sizeof(float), NULL,
                                     &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (depth: the planes' fields)");
    dp->blend = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, n * 2 * sizeof(float), NULL, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (depth: the blended field)");
    for (int p = 0; p < dp->P; ++p) {
        cl_buffer_region reg = {(size_t)p * stride * 2 * sizeof(float), n * 2 * sizeof(float)};
        cl_mem sub = clCreateSubBuffer(dp->fields, CL_MEM_READ_WRITE, CL_BUFFER_CREATE_TYPE_REGION, &reg, &err);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateSubBuffer (depth: plane field)");
        clReleaseMemObject(dp->planes[p]->out);
        dp->planes[p]->out = sub;
    }
    return turb__kernel_create(ctx, "depth_blend.cl", "depth_blend_planes", NULL, &dp->k_blend);
}

/* The plans' grid design: planes that share it filter the same cells. */
static int same_design(const turb_plan_info *a, const turb_plan_info *b)
{
    return a->grid_height == b->grid_height && a->grid_width == b->grid_width && a->coarse_grid == b->coarse_grid &&
           a->coarse_spacing == b->coarse_spacing && a->wave_lattice_side == b->wave_lattice_side &&
           a->wave_lattice_period == b->wave_lattice_period && a->tier == b->tier;
}

static turb_status check_args(turb_context *ctx, const turb_params *params, int height, int width,
                              const turb_opts *opts, int n_planes, const double *ranges)
{
    if (!ctx) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_create: ctx is NULL");
    if (!params) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_create: params is NULL");
    if (n_planes < 1 || n_planes > TURB_DEPTH_MAX_PLANES)
        return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_create: n_planes = %d, must be in 1..%d", n_planes,
                          TURB_DEPTH_MAX_PLANES);
    if (!ranges) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_create: ranges is NULL");
    if (height < 1 || width < 1)
        return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_create: height, width = %d, %d, must be >= 1", height,
                          width);
    if (params->cn2_profile)
        return turb__fail(TURB_ERR_UNSUPPORTED, "turb_depth_plan_create: a Cn^2 profile with depth is not built "
                                                "(give a constant cn2)");
    double L = params->distance;
    if (!(L > 0) || !isfinite(L))
        return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_create: params.distance = %g m, must be > 0", L);
    for (int p = 0; p < n_planes; ++p) {
        double R = ranges[p];
        if (!(R >= 1e-6 * L && R <= L))
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "turb_depth_plan_create: ranges[%d] = %g m, must be in [1e-6 L, L] = [%g, %g] m "
                              "(beyond L the field is the field at L)", p, R, 1e-6 * L, L);
        if (p > 0 && !(R > ranges[p - 1]))
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "turb_depth_plan_create: ranges[%d] = %g m, must be > ranges[%d] = %g m (increasing)",
                              p, R, p - 1, ranges[p - 1]);
    }
    if (opts) {
        if (opts->method != TURB_METHOD_EXACT)
            return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_create: opts.method = %d, must be "
                                                    "TURB_METHOD_EXACT (the two-scale method)", (int)opts->method);
        if (opts->geometry != TURB_GEOMETRY_SPHERICAL)
            return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_create: opts.geometry = %d, must be "
                                                    "TURB_GEOMETRY_SPHERICAL (the two-range physics)",
                              (int)opts->geometry);
        if (opts->wind)
            return turb__fail(TURB_ERR_UNSUPPORTED, "turb_depth_plan_create: opts.wind: frozen flow with depth is "
                                                    "not built");
    }
    return TURB_OK;
}

turb_status turb_depth_plan_create(turb_context *ctx, const turb_params *params, int height, int width,
                                   const turb_opts *opts, int n_planes, const double *ranges, turb_depth_plan **out)
{
    if (!out) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_create: out is NULL");
    *out = NULL;
    turb_status st = check_args(ctx, params, height, width, opts, n_planes, ranges);
    if (st != TURB_OK) return st;
    turb_opts o;
    if (opts) o = *opts;
    else {
        turb_opts_default(&o);
        o.geometry = TURB_GEOMETRY_SPHERICAL;
    }
    o.blur = TURB_BLUR_NONE; /* the planes give fields; a range-dependent blur is not built */
    turb_params base = *params;
    if ((st = turb_params_derive(&base)) != TURB_OK) return st;
    turb_depth_plan *dp = calloc(1, sizeof *dp);
    if (!dp) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth plan)");
    dp->H = height, dp->W = width;
    dp->planes = calloc((size_t)n_planes, sizeof *dp->planes);
    if (!dp->planes) {
        free(dp);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth plan)");
    }
    /* one design for all planes: a plane that steps to a finer tier takes every plane there */
    for (int attempt = 0; attempt < 3; ++attempt) {
        dp->P = n_planes;
        double finest = o.tolerance;
        int same = 1;
        turb_plan_info first, info;
        for (int p = 0; p < n_planes; ++p) {
            turb_params pp = base;
            pp.distance = ranges[p];
            if ((st = turb_params_derive(&pp)) != TURB_OK || (st = turb_plan_create(ctx, &pp, height, width, &o,
                                                                                    &dp->planes[p])) != TURB_OK)
                goto fail;
            turb_plan_info_get(dp->planes[p], p ? &info : &first);
            if (p) same = same && same_design(&first, &info);
            finest = fmin(finest, p ? info.tier : first.tier);
        }
        if (same) break;
        for (int p = 0; p < n_planes; ++p) turb_plan_destroy(dp->planes[p]), dp->planes[p] = NULL;
        if (attempt == 2) {
            st = turb__fail(TURB_ERR_NUMERIC, "turb_depth_plan_create: the range planes did not reach one grid design");
            goto fail;
        }
        o.tolerance = finest;
    }
    for (int p = 0; p < n_planes; ++p)
        if (dp->planes[p]->ops != &turb__method_two_scale) {
            st = turb__fail(TURB_ERR_INTERNAL, "turb_depth_plan_create: a plane is not a two-scale plan");
            goto fail;
        }
    /* the table spans every cell's |k|: the wave lattice's spacing to the pixel grid's corner */
    const turb__two_scale *ts0 = dp->planes[0]->method;
    if ((st = coherence_table(dp, &base, ranges, TURB_TWO_PI / ts0->d.M2, TURB_PI * sqrt(2.0))) != TURB_OK)
        goto fail;
    double *row = malloc(sizeof(double) * (size_t)dp->n_tab * n_planes);
    if (!row) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth plan)");
        goto fail;
    }
    st = turb__depth_noise_create(ts0, n_planes, &dp->noise);
    for (int p = 0; p < n_planes && st == TURB_OK; ++p) {
        for (int i = 0; i < dp->n_tab; ++i)
            for (int q = 0; q <= p; ++q) row[(size_t)i * (p + 1) + q] = dp->M[((size_t)i * n_planes + p) * n_planes + q];
        st = turb__depth_joint_attach(dp->planes[p]->method, p, dp->n_tab, dp->k_tab, row, dp->noise,
                                      &dp->planes[p]->cached_pair);
        dp->planes[p]->cached_pair = -1;
    }
    free(row);
    if (st != TURB_OK || (st = blend_buffers(dp, ctx)) != TURB_OK) goto fail;
    if (pthread_mutex_init(&dp->lock, NULL) != 0) {
        st = turb__fail(TURB_ERR_INTERNAL, "turb_depth_plan_create: pthread_mutex_init failed");
        goto fail;
    }
    dp->lock_ok = 1;
    *out = dp;
    return TURB_OK;
fail:
    turb_depth_plan_destroy(dp);
    return st;
}

turb_status turb_depth_plan_fields(turb_depth_plan *dp, uint64_t seed, int64_t index, float *out)
{
    if (!dp) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_fields: plan is NULL");
    if (!out) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_fields: out is NULL");
    size_t n = (size_t)dp->H * dp->W * 2;
    turb_status st = TURB_OK;
    pthread_mutex_lock(&dp->lock); /* the planes share their noises */
    for (int p = 0; p < dp->P && st == TURB_OK; ++p) st = turb_plan_field(dp->planes[p], seed, index, out + (size_t)p * n);
    pthread_mutex_unlock(&dp->lock);
    return st;
}

turb_status turb_depth_plan_plane(const turb_depth_plan *dp, int p, const turb_plan **plane)
{
    if (!dp || !plane) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_plane: plan or plane is NULL");
    if (p < 0 || p >= dp->P)
        return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_plane: p = %d, must be in 0..%d", p, dp->P - 1);
    *plane = dp->planes[p];
    return TURB_OK;
}

int turb_depth_plan_n_planes(const turb_depth_plan *dp)
{
    return dp ? dp->P : 0;
}

turb_status turb_depth_plan_coherence(const turb_depth_plan *dp, int p, int q, size_t n, const double *k, double *out)
{
    if (!dp || (n && (!k || !out)))
        return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_coherence: plan, k or out is NULL");
    if (p < 0 || p >= dp->P || q < 0 || q >= dp->P)
        return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_coherence: p, q = %d, %d, must be in 0..%d", p, q,
                          dp->P - 1);
    int P = dp->P, nt = dp->n_tab;
    for (size_t c = 0; c < n; ++c) {
        if (!(k[c] >= 0) || !isfinite(k[c]))
            return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_coherence: k[%zu] = %g, must be finite >= 0", c,
                              k[c]);
        /* what depth.cl draws: the rows interpolated linearly in the table, rescaled to unit norm */
        double u = 0;
        const double *t = dp->k_tab;
        if (k[c] >= t[nt - 1]) u = nt - 1 - 1e-3;
        else if (k[c] > t[0]) {
            int lo = 0, hi = nt - 1;
            while (hi - lo > 1) {
                int mid = (lo + hi) / 2;
                if (t[mid] <= k[c]) lo = mid;
                else hi = mid;
            }
            u = lo + (k[c] - t[lo]) / (t[hi] - t[lo]);
        }
        int i = (int)u;
        double f = u - i, a[TURB_DEPTH_MAX_PLANES] = {0}, b[TURB_DEPTH_MAX_PLANES] = {0}, na = 0, nb = 0, ab = 0;
        for (int r = 0; r < P; ++r) {
            a[r] = (1 - f) * dp->M[((size_t)i * P + p) * P + r] + f * dp->M[((size_t)(i + 1) * P + p) * P + r];
            b[r] = (1 - f) * dp->M[((size_t)i * P + q) * P + r] + f * dp->M[((size_t)(i + 1) * P + q) * P + r];
            na += a[r] * a[r], nb += b[r] * b[r], ab += a[r] * b[r];
        }
        out[c] = na > 0 && nb > 0 ? ab / sqrt(na * nb) : 0.0;
    }
    return TURB_OK;
}

/* ------------------------------------------------------------ the blend on the device */

turb_status turb_depth_plan_set_weights(turb_depth_plan *dp, const float *weights)
{
    if (!dp) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_set_weights: plan is NULL");
    if (!weights) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_set_weights: weights is NULL");
    size_t n = (size_t)dp->H * dp->W;
    int used[TURB_DEPTH_MAX_PLANES] = {0};
    for (int p = 0; p < dp->P; ++p)
        for (size_t i = 0; i < n; ++i) {
            float c = weights[(size_t)p * n + i];
            if (!(fabsf(c) <= 1e6f)) /* also NaN */
                return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_set_weights: weights[%d][%zu] = %g, must "
                                  "be finite with |w| <= 1e6", p, i, (double)c);
            used[p] |= c != 0.0f;
        }
    turb_context *ctx = dp->planes[0]->ctx;
    pthread_mutex_lock(&dp->lock);
    cl_int err = CL_SUCCESS;
    if (!dp->weights)
        dp->weights = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY, sizeof(float) * n * dp->P, NULL, &err);
    if (err == CL_SUCCESS)
        err = clEnqueueWriteBuffer(ctx->queue, dp->weights, CL_TRUE, 0, sizeof(float) * n * dp->P, weights, 0, NULL,
                                   NULL);
    turb_status st = TURB_OK;
    if (err != CL_SUCCESS) {
        st = turb__cl_fail(err, "turb_depth_plan_set_weights: uploading the weights");
        if (dp->weights) clReleaseMemObject(dp->weights);
        dp->weights = NULL; /* nothing half set: the next frame asks for weights again */
    } else {
        memcpy(dp->used, used, sizeof used);
    }
    pthread_mutex_unlock(&dp->lock);
    return st;
}

/* The used planes' fields of frame `index` (each plan's own pair cache), then
 * the blend into dp->blend; no wait. Lock held. */
static turb_status enqueue_blend(turb_depth_plan *dp, const char *fn, uint64_t seed, int64_t index)
{
    if (!dp->weights)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: no weights (call turb_depth_plan_set_weights first)", fn);
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "%s: index = %lld, must be >= 0", fn, (long long)index);
    for (int p = 0; p < dp->P; ++p) {
        if (!dp->used[p]) continue;
        turb_plan *pl = dp->planes[p];
        pthread_mutex_lock(&pl->lock);
        turb_status st = turb__plan_enqueue_field(pl, seed, index);
        pthread_mutex_unlock(&pl->lock);
        if (st != TURB_OK) return st;
    }
    cl_uint n = (cl_uint)((size_t)dp->H * dp->W), P = (cl_uint)dp->P;
    size_t global = n;
    return TURB_LAUNCH(dp->planes[0]->ctx->queue, dp->k_blend, 1, &global, TURB_ARG(n), TURB_ARG(P),
                       TURB_ARG(dp->stride), TURB_ARG(dp->fields), TURB_ARG(dp->weights), TURB_ARG(dp->blend));
}

turb_status turb_depth_plan_field(turb_depth_plan *dp, uint64_t seed, int64_t index, float *out)
{
    if (!dp) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_field: plan is NULL");
    if (!out) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_field: out is NULL");
    pthread_mutex_lock(&dp->lock);
    turb_status st = enqueue_blend(dp, "turb_depth_plan_field", seed, index);
    if (st == TURB_OK) {
        cl_int err = clEnqueueReadBuffer(dp->planes[0]->ctx->queue, dp->blend, CL_TRUE, 0,
                                         (size_t)dp->H * dp->W * 2 * sizeof(float), out, 0, NULL, NULL);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "turb_depth_plan_field: reading the field");
    }
    pthread_mutex_unlock(&dp->lock);
    return st;
}

/* As turb_plan_render's warp stage (render.c), with the blended field. Lock held. */
static turb_status render_locked(turb_depth_plan *dp, uint64_t seed, int64_t index, int channels, const float *image,
                                 turb_warp_method method, float *out)
{
    const char *fn = "turb_depth_plan_render";
    if (!image || !out) return turb__fail(TURB_ERR_INVALID_ARG, "%s: image or out is NULL", fn);
    if (channels < 1 || channels > 16)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: channels = %d, must be in 1..16", fn, channels);
    if (method != TURB_WARP_SCATTER && method != TURB_WARP_GATHER)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: method = %d, must be TURB_WARP_SCATTER (0) or TURB_WARP_GATHER "
                          "(1)", fn, (int)method);
    if (!dp->weights)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s: no weights (call turb_depth_plan_set_weights first)", fn);
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "%s: index = %lld, must be >= 0", fn, (long long)index);
    turb_context *ctx = dp->planes[0]->ctx;
    turb_status st = turb__render_state_prepare(&dp->render, ctx, dp->H, dp->W, channels, image);
    if (st != TURB_OK) return st;
    size_t n = (size_t)dp->H * dp->W * channels;
    cl_int err;
    cl_mem frame = dp->render.dev_out[0];
    int zero_copy = turb__zero_copy_ok(ctx, out);
    if (zero_copy) {
        /* rendered into `out` itself, as turb_plan_render does on CPU devices */
        frame = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_USE_HOST_PTR, n * sizeof(float), out, &err);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (depth: frame over the output)");
    }
    if ((st = enqueue_blend(dp, fn, seed, index)) == TURB_OK)
        st = turb__warp_enqueue(dp->render.warp, dp->render.dev_image, dp->blend, method, frame);
    if (st == TURB_OK && zero_copy) {
        void *m = clEnqueueMapBuffer(ctx->queue, frame, CL_TRUE, CL_MAP_READ, 0, n * sizeof(float), 0, NULL, NULL, &err);
        if (err == CL_SUCCESS) err = clEnqueueUnmapMemObject(ctx->queue, frame, m, 0, NULL, NULL);
        if (err == CL_SUCCESS) err = clFinish(ctx->queue);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "mapping the depth frame");
    } else if (st == TURB_OK) {
        err = clEnqueueReadBuffer(ctx->queue, frame, CL_TRUE, 0, n * sizeof(float), out, 0, NULL, NULL);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clEnqueueReadBuffer (depth frame)");
    } else {
        clFinish(ctx->queue);
    }
    if (zero_copy) clReleaseMemObject(frame);
    return st;
}

turb_status turb_depth_plan_render(turb_depth_plan *dp, uint64_t seed, int64_t index, int channels, const float *image,
                                   turb_warp_method method, float *out)
{
    if (!dp) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_render: plan is NULL");
    pthread_mutex_lock(&dp->lock);
    turb_status st = render_locked(dp, seed, index, channels, image, method, out);
    pthread_mutex_unlock(&dp->lock);
    return st;
}
