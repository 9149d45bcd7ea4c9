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
#include "plan/plan_internal.h"
#include "synthesis/depth_joint.h"

struct turb_depth_plan {
    int P, H, W;
    turb_plan **planes;
    int n_tab;
    double *k_tab; /* n_tab increasing wavenumbers [rad/px] */
    double *M;     /* n_tab x P x P: the unit-row lower factor of C at each node */
    /* The blend on the device (turb_depth_plan_set_weights / _field / _render; depth_blend.c). */
    pthread_mutex_t lock;
    int lock_ok;
    turb_depth_blend *blend;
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
    turb_depth_blend_destroy(dp->blend); /* before the planes it reads */
    for (int p = 0; p < dp->P; ++p) turb_plan_destroy(dp->planes ? dp->planes[p] : NULL);
    turb__depth_noise_free(dp->noise);
    free(dp->planes), free(dp->k_tab), free(dp->M);
    if (dp->lock_ok) pthread_mutex_unlock(&dp->lock), pthread_mutex_destroy(&dp->lock);
    free(dp);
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
    if (st != TURB_OK || (st = turb_depth_blend_create(n_planes, dp->planes, &dp->blend)) != TURB_OK) goto fail;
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
    pthread_mutex_lock(&dp->lock);
    turb_status st = turb_depth_blend_set_weights(dp->blend, weights);
    pthread_mutex_unlock(&dp->lock);
    return st;
}

turb_status turb_depth_plan_field(turb_depth_plan *dp, uint64_t seed, int64_t index, float *out)
{
    if (!dp) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_field: plan is NULL");
    if (!out) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_field: out is NULL");
    pthread_mutex_lock(&dp->lock); /* the planes share their noises */
    turb_status st = turb_depth_blend_field(dp->blend, seed, index, out);
    pthread_mutex_unlock(&dp->lock);
    return st;
}

turb_status turb_depth_plan_render(turb_depth_plan *dp, uint64_t seed, int64_t index, int channels, const float *image,
                                   turb_warp_method method, float *out)
{
    if (!dp) return turb__fail(TURB_ERR_INVALID_ARG, "turb_depth_plan_render: plan is NULL");
    pthread_mutex_lock(&dp->lock);
    turb_status st = turb_depth_blend_render(dp->blend, seed, index, channels, image, method, out);
    pthread_mutex_unlock(&dp->lock);
    return st;
}
