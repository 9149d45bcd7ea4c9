/* Joint draw of range planes: the two-scale plan's hook (depth_joint.h). */
#define _POSIX_C_SOURCE 200809L
#include "synthesis/depth_joint.h"

#include <math.h>
#include <stdlib.h>

#include "core/launch.h"

turb_status turb__ts_block_wavenumbers(const turb__two_scale *ts, double **out, size_t *n)
{
    const turb__ts_design *d = &ts->d;
    int Mx = d->Mhx, My = d->Mhy, N = d->N, side = ts->side, J = (ts->side - 1) / 2;
    size_t n_hi = (size_t)Mx * My, n_lo = (size_t)N * N, nw = (size_t)side * side;
    double *k = malloc(sizeof(double) * (n_hi + n_lo + nw));
    if (!k) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth: cell wavenumbers)");
    /* the frequencies of two_scale.c's spectra: high 2 pi j / M, coarse 2 pi j / (N s),
     * waves (i - J) 2 pi / M2 */
    for (int iy = 0; iy < My; ++iy) {
        double ky = TURB_TWO_PI * turb__wrap(iy, My) / My;
        for (int ix = 0; ix < Mx; ++ix) {
            double kx = TURB_TWO_PI * turb__wrap(ix, Mx) / Mx;
            k[(size_t)iy * Mx + ix] = hypot(kx, ky);
        }
    }
    double dk = TURB_TWO_PI / ((double)N * d->s), h = TURB_TWO_PI / d->M2;
    for (int iy = 0; iy < N; ++iy)
        for (int ix = 0; ix < N; ++ix) k[n_hi + (size_t)iy * N + ix] = dk * hypot(turb__wrap(ix, N), turb__wrap(iy, N));
    for (int a = 0; a < side; ++a)
        for (int b = 0; b < side; ++b) k[n_hi + n_lo + (size_t)a * side + b] = h * hypot(a - J, b - J);
    *out = k;
    *n = n_hi + n_lo + nw;
    return TURB_OK;
}

/* Fractional index of k in the increasing table t[0..n-1] (t[0] = 0), clamped to [0, n - 1]. */
static float table_position(const double *t, int n, double k)
{
    if (!(k > t[0])) return 0.0f;
    if (k >= t[n - 1]) return (float)(n - 1) - 1e-3f; /* stays inside the last interval's reads */
    int lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (t[mid] <= k) lo = mid;
        else hi = mid;
    }
    return (float)lo + (float)((k - t[lo]) / (t[hi] - t[lo]));
}

turb_status turb__depth_noise_create(const turb__two_scale *ts, int n_streams, struct turb__depth_noise **out)
{
    turb_context *ctx = ts->env.ctx;
    const turb__ts_design *d = &ts->d;
    struct turb__depth_noise *z = calloc(1, sizeof *z);
    if (!z) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth: shared noise)");
    z->n_streams = n_streams;
    z->cells[0] = (cl_uint)((size_t)d->Mhx * d->Mhy), z->cells[1] = (cl_uint)((size_t)d->N * d->N);
    turb_status st = TURB_OK;
    for (int i = 0; i < 2 && st == TURB_OK; ++i) {
        z->groups[i] = (z->cells[i] + 7) / 8;
        size_t bytes = (size_t)n_streams * z->groups[i] * 32 * sizeof(float);
        if (bytes > ctx->max_alloc) {
            st = turb__fail(TURB_ERR_TOO_LARGE, "depth: the %d planes' noises need %zu bytes in one buffer, the "
                            "device's largest allocation is %llu", n_streams, bytes,
                            (unsigned long long)ctx->max_alloc);
            break;
        }
        cl_int err;
        z->z[i] = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, bytes, NULL, &err);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "clCreateBuffer (depth: the planes' noises)");
    }
    if (st == TURB_OK) st = turb__kernel_create(ctx, "noise.cl+depth.cl", "depth_joint_draw", NULL, &z->k_draw);
    if (st != TURB_OK) {
        turb__depth_noise_free(z);
        return st;
    }
    *out = z;
    return TURB_OK;
}

void turb__depth_noise_free(struct turb__depth_noise *z)
{
    if (!z) return;
    for (int i = 0; i < 2; ++i)
        if (z->z[i]) clReleaseMemObject(z->z[i]);
    if (z->k_draw) clReleaseKernel(z->k_draw);
    free(z);
}

turb_status turb__depth_joint_attach(turb__two_scale *ts, int plane, int n_tab, const double *k_tab,
                                     const double *mix, struct turb__depth_noise *noise)
{
    if (ts->flow) return turb__fail(TURB_ERR_INVALID_ARG, "depth: the joint draw of range planes needs independent "
                                                       "frames (frozen flow with depth is not built)");
    if (ts->joint) return turb__fail(TURB_ERR_INTERNAL, "depth: the plan already draws jointly");
    if (n_tab < 2) return turb__fail(TURB_ERR_INTERNAL, "depth: the coherence table needs two wavenumbers");
    turb_context *ctx = ts->env.ctx;
    struct turb__depth_joint *j = calloc(1, sizeof *j);
    double *k = NULL;
    float *w = NULL;
    size_t n = 0, np = (size_t)plane + 1;
    turb_status st;
    if (!j) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth: joint draw)");
    j->plane = plane;
    j->noise = noise;
    if (!noise || plane >= noise->n_streams) {
        st = turb__fail(TURB_ERR_INTERNAL, "depth: plane %d has no shared noise", plane);
        goto out;
    }
    if ((st = turb__ts_block_wavenumbers(ts, &k, &n)) != TURB_OK) goto out;
    const turb__ts_design *d = &ts->d;
    size_t part[3] = {(size_t)d->Mhx * d->Mhy, (size_t)d->N * d->N, (size_t)ts->side * ts->side}, off = 0;
    for (int i = 0; i < 3; off += part[i], ++i) {
        size_t stride = (part[i] + 7) / 8 * 8;
        j->stride[i] = (cl_uint)stride;
        free(w);
        w = calloc(np * stride, sizeof(float));
        if (!w) {
            st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth: joint draw)");
            goto out;
        }
        /* the row of M at the cell's |k|: linear between the table's nodes, then unit norm */
        for (size_t c = 0; c < part[i]; ++c) {
            float u = table_position(k_tab, n_tab, k[off + c]);
            int t = (int)u;
            double f = (double)u - t, row[TURB_DEPTH_JOINT_MAX], nrm = 0;
            for (size_t q = 0; q < np; ++q) {
                row[q] = (1 - f) * mix[t * np + q] + f * mix[(t + 1) * np + q];
                nrm += row[q] * row[q];
            }
            double g = nrm == 1.0 ? 1.0 : nrm > 0 ? 1.0 / sqrt(nrm) : 0.0;
            for (size_t q = 0; q < np; ++q) w[q * stride + c] = (float)(g * row[q]);
        }
        cl_int err;
        j->w[i] = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                      sizeof(float) * np * stride, w, &err);
        if (err != CL_SUCCESS) {
            st = turb__cl_fail(err, "clCreateBuffer (depth: cell weights)");
            goto out;
        }
    }
    if ((st = turb__kernel_create(ctx, "noise.cl+depth.cl", "depth_joint_filter", NULL, &j->k_filter)) ||
        (st = turb__kernel_create(ctx, "noise.cl+depth.cl", "depth_joint_waves", NULL, &j->k_waves)))
        goto out;
    ts->joint = j;
    j = NULL;
out:
    turb__depth_joint_free(j);
    free(k), free(w);
    return st;
}

/* Streams 0 .. upto - 1 of (seed, pair) in the shared noise: those not stored yet
 * (a plane asked before the nearer ones of its pair) are drawn here. */
static turb_status draw_streams(struct turb__depth_noise *z, cl_command_queue q, uint64_t seed, int64_t pair,
                                int upto)
{
    if (z->seed != seed || z->pair != pair) z->drawn = 0, z->seed = seed, z->pair = pair;
    if (z->drawn >= upto) return TURB_OK;
    cl_ulong s = seed, pr = (cl_ulong)pair, first[2] = {0, z->cells[0]};
    cl_uint q0 = (cl_uint)z->drawn, q1 = (cl_uint)upto;
    for (int i = 0; i < 2; ++i) {
        size_t g[2] = {z->groups[i], (size_t)(upto - z->drawn)};
        turb_status st = TURB_LAUNCH(q, z->k_draw, 2, g, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(z->cells[i]),
                                     TURB_ARG(first[i]), TURB_ARG(q0), TURB_ARG(q1), TURB_ARG(z->groups[i]),
                                     TURB_ARG(z->z[i]));
        if (st != TURB_OK) {
            z->drawn = 0;
            return st;
        }
    }
    z->drawn = upto;
    return TURB_OK;
}

turb_status turb__depth_joint_filter(turb__two_scale *ts, uint64_t seed, int64_t pair)
{
    struct turb__depth_joint *j = ts->joint;
    struct turb__depth_noise *z = j->noise;
    cl_command_queue q = ts->env.ctx->queue;
    int p = j->plane;
    cl_ulong s = seed, pr = (cl_ulong)pair, first_hi = 0, first_lo = z->cells[0];
    cl_uint plane = (cl_uint)p;
    cl_uint first_w = z->cells[0] + z->cells[1], nw = (cl_uint)(ts->side * ts->side);
    size_t g_hi = z->groups[0], g_lo = z->groups[1], gw = nw;
    turb_status st;
    if ((st = draw_streams(z, q, seed, pair, p)) != TURB_OK) return st;
    /* the plane's own stream goes to the buffer when it is not there yet and a farther plane reads it */
    cl_uint store = z->drawn == p && p + 1 < z->n_streams;
    if ((st = TURB_LAUNCH(q, j->k_filter, 1, &g_hi, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(z->cells[0]),
                          TURB_ARG(ts->filt), TURB_ARG(ts->ex), TURB_ARG(ts->ey), TURB_ARG(first_hi), TURB_ARG(plane),
                          TURB_ARG(j->w[0]), TURB_ARG(j->stride[0]), TURB_ARG(z->z[0]), TURB_ARG(z->groups[0]),
                          TURB_ARG(store))) ||
        (st = TURB_LAUNCH(q, j->k_filter, 1, &g_lo, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(z->cells[1]),
                          TURB_ARG(ts->lfilt), TURB_ARG(ts->lx), TURB_ARG(ts->ly), TURB_ARG(first_lo), TURB_ARG(plane),
                          TURB_ARG(j->w[1]), TURB_ARG(j->stride[1]), TURB_ARG(z->z[1]), TURB_ARG(z->groups[1]),
                          TURB_ARG(store))) ||
        (st = TURB_LAUNCH(q, j->k_waves, 1, &gw, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(first_w), TURB_ARG(nw),
                          TURB_ARG(ts->wfilt), TURB_ARG(ts->coef), TURB_ARG(plane), TURB_ARG(j->w[2]),
                          TURB_ARG(j->stride[2])))) {
        z->drawn = 0;
        return st;
    }
    if (store) z->drawn = p + 1;
    return TURB_OK;
}

void turb__depth_joint_free(struct turb__depth_joint *j)
{
    if (!j) return;
    for (int i = 0; i < 3; ++i)
        if (j->w[i]) clReleaseMemObject(j->w[i]);
    if (j->k_filter) clReleaseKernel(j->k_filter);
    if (j->k_waves) clReleaseKernel(j->k_waves);
    free(j);
}
