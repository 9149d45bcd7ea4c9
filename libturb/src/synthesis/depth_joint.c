/* Joint draw of range planes: the two-scale plan's hook (depth_joint.h). */
#define _POSIX_C_SOURCE 200809L
#include "synthesis/depth_joint.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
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

/* n rounded up to a multiple of m */
static size_t round_up(size_t n, size_t m) { return (n + m - 1) / m * m; }

static turb_status new_buffer(turb_context *ctx, size_t bytes, cl_mem *out, const char *what)
{
    if (bytes > ctx->max_alloc)
        return turb__fail(TURB_ERR_TOO_LARGE, "depth: %s need %zu bytes in one buffer, the device's largest "
                          "allocation is %llu", what, bytes, (unsigned long long)ctx->max_alloc);
    cl_int err;
    *out = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, bytes, NULL, &err);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clCreateBuffer (depth: the planes' shared grids)");
}

turb_status turb__depth_noise_create(const turb__two_scale *ts, int n_streams, struct turb__depth_noise **out)
{
    turb_context *ctx = ts->env.ctx;
    const turb__ts_design *d = &ts->d;
    struct turb__depth_noise *z = calloc(1, sizeof *z);
    if (!z) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (depth: shared filter pass)");
    z->n_streams = n_streams;
    z->cells[0] = (cl_uint)((size_t)d->Mhx * d->Mhy), z->cells[1] = (cl_uint)((size_t)d->N * d->N);
    /* sub-buffer origins must be multiples of the device's base address alignment */
    cl_uint align_bits = 0;
    cl_int err = clGetDeviceInfo(ctx->device, CL_DEVICE_MEM_BASE_ADDR_ALIGN, sizeof align_bits, &align_bits, NULL);
    if (err != CL_SUCCESS) {
        free(z);
        return turb__cl_fail(err, "clGetDeviceInfo (depth: sub-buffer alignment)");
    }
    size_t align = align_bits >= 128 ? align_bits / 8 : 16; /* bytes */
    size_t P = (size_t)n_streams, np = P * (P + 1) / 2;
    turb_status st = TURB_OK;
    for (int i = 0; i < 2 && st == TURB_OK; ++i) {
        size_t fs = round_up(z->cells[i], align / 16 ? align / 16 : 1), ss = round_up(z->cells[i], align / 8);
        size_t ws = round_up(z->cells[i], 8);
        if (fs > UINT32_MAX || ss > UINT32_MAX) {
            st = turb__fail(TURB_ERR_TOO_LARGE, "depth: %u cells per grid, at most %u", z->cells[i], UINT32_MAX);
            break;
        }
        z->groups[i] = (z->cells[i] + 7) / 8;
        z->filt_stride[i] = (cl_uint)fs, z->spec_stride[i] = (cl_uint)ss, z->w_stride[i] = (cl_uint)ws;
        if ((st = new_buffer(ctx, P * fs * 4 * sizeof(float), &z->filt[i], "the planes' filters")) ||
            (st = new_buffer(ctx, np * ws * sizeof(float), &z->w[i], "the planes' mixing weights")) ||
            (st = new_buffer(ctx, 2 * P * ss * 2 * sizeof(float), &z->spec[i], "the planes' spectra")))
            break;
    }
    /* the waves: their noise blocks follow the two grids' cells (two_scale_device.c) */
    size_t nw = (size_t)ts->side * ts->side;
    z->n_waves = (cl_uint)nw, z->first_wave = z->cells[0] + z->cells[1];
    z->wave_stride = (cl_uint)round_up(nw, align / 16 ? align / 16 : 1);
    z->ww_stride = (cl_uint)round_up((z->first_wave & 7) + nw, 8);
    size_t wf = P * z->wave_stride * 4 * sizeof(float);
    if (st == TURB_OK && (st = new_buffer(ctx, wf, &z->wfilt, "the planes' wave filters")) == TURB_OK &&
        (st = new_buffer(ctx, wf, &z->coef, "the planes' wave coefficients")) == TURB_OK)
        st = new_buffer(ctx, np * z->ww_stride * sizeof(float), &z->w_waves, "the planes' wave weights");
    char opt[32];
    snprintf(opt, sizeof opt, "-DTURB_DEPTH_PLANES=%d", n_streams);
    if (st == TURB_OK) st = turb__kernel_create(ctx, "noise.cl+depth.cl", "depth_joint_filter_all", opt, &z->k_filter);
    if (st == TURB_OK) st = turb__kernel_create(ctx, "noise.cl+depth.cl", "depth_joint_waves_all", opt, &z->k_waves);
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
    for (int i = 0; i < 2; ++i) {
        cl_mem g[3] = {z->filt[i], z->w[i], z->spec[i]};
        for (int j = 0; j < 3; ++j)
            if (g[j]) clReleaseMemObject(g[j]);
    }
    cl_mem b[3] = {z->wfilt, z->coef, z->w_waves};
    for (int j = 0; j < 3; ++j)
        if (b[j]) clReleaseMemObject(b[j]);
    if (z->k_filter) clReleaseKernel(z->k_filter);
    if (z->k_waves) clReleaseKernel(z->k_waves);
    free(z);
}

/* Replace *b (bytes long) by the sub-buffer of parent at origin, copying its content first when copy. */
static turb_status move_into(turb_context *ctx, cl_mem *b, cl_mem parent, size_t origin, size_t bytes, int copy)
{
    cl_int err = CL_SUCCESS;
    if (copy) {
        err = clEnqueueCopyBuffer(ctx->queue, *b, parent, 0, origin, bytes, 0, NULL, NULL);
        if (err == CL_SUCCESS) err = clFinish(ctx->queue);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueCopyBuffer (depth: a plane's filter)");
    }
    cl_buffer_region reg = {origin, bytes};
    cl_mem sub = clCreateSubBuffer(parent, CL_MEM_READ_WRITE, CL_BUFFER_CREATE_TYPE_REGION, &reg, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateSubBuffer (depth: a plane's grid)");
    clReleaseMemObject(*b);
    *b = sub;
    return TURB_OK;
}

turb_status turb__depth_joint_attach(turb__two_scale *ts, int plane, int n_tab, const double *k_tab,
                                     const double *mix, struct turb__depth_noise *noise, int64_t *cached)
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
        st = turb__fail(TURB_ERR_INTERNAL, "depth: plane %d has no shared filter pass", plane);
        goto out;
    }
    if ((st = turb__ts_block_wavenumbers(ts, &k, &n)) != TURB_OK) goto out;
    const turb__ts_design *d = &ts->d;
    size_t part[3] = {(size_t)d->Mhx * d->Mhy, (size_t)d->N * d->N, (size_t)ts->side * ts->side}, off = 0;
    if (part[0] != noise->cells[0] || part[1] != noise->cells[1] || part[2] != noise->n_waves) {
        st = turb__fail(TURB_ERR_INTERNAL, "depth: plane %d has another grid design", plane);
        goto out;
    }
    for (int i = 0; i < 3; off += part[i], ++i) {
        /* the waves' weights start at lane first_wave & 7 of their eight-block group */
        size_t lane = i == 2 ? noise->first_wave & 7 : 0, stride = round_up(lane + part[i], 8);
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
            for (size_t q = 0; q < np; ++q) w[q * stride + lane + c] = (float)(g * row[q]);
        }
        /* the rows go to the shared passes' weights, row p after rows 0 .. p - 1 */
        cl_int err = clEnqueueWriteBuffer(ctx->queue, i < 2 ? noise->w[i] : noise->w_waves, CL_TRUE,
                                          (size_t)plane * (plane + 1) / 2 * stride * sizeof(float),
                                          np * stride * sizeof(float), w, 0, NULL, NULL);
        if (err != CL_SUCCESS) {
            st = turb__cl_fail(err, "clEnqueueWriteBuffer (depth: cell weights)");
            goto out;
        }
    }
    /* the plane's filters, copied into the shared passes', and its spectra and wave
     * coefficients, there too */
    size_t fb = noise->filt_stride[0] * 4 * sizeof(float), lb = noise->filt_stride[1] * 4 * sizeof(float);
    size_t wb = noise->wave_stride * 4 * sizeof(float);
    size_t sb = noise->spec_stride[0] * 2 * sizeof(float), sl = noise->spec_stride[1] * 2 * sizeof(float);
    if ((st = move_into(ctx, &ts->filt, noise->filt[0], plane * fb, part[0] * 16, 1)) ||
        (st = move_into(ctx, &ts->lfilt, noise->filt[1], plane * lb, part[1] * 16, 1)) ||
        (st = move_into(ctx, &ts->ex, noise->spec[0], 2 * plane * sb, part[0] * 8, 0)) ||
        (st = move_into(ctx, &ts->ey, noise->spec[0], (2 * plane + 1) * sb, part[0] * 8, 0)) ||
        (st = move_into(ctx, &ts->lx, noise->spec[1], 2 * plane * sl, part[1] * 8, 0)) ||
        (st = move_into(ctx, &ts->ly, noise->spec[1], (2 * plane + 1) * sl, part[1] * 8, 0)) ||
        (st = move_into(ctx, &ts->wfilt, noise->wfilt, plane * wb, part[2] * 16, 1)) ||
        (st = move_into(ctx, &ts->coef, noise->coef, plane * wb, part[2] * 16, 0)))
        goto out;
    noise->cached[plane] = cached;
    noise->valid = 0;
    ts->joint = j;
    j = NULL;
out:
    turb__depth_joint_free(j);
    free(k), free(w);
    return st;
}

/* The passes over every plane's cells and waves for (seed, pair): both grids' spectra
 * and the waves' coefficients of all planes. */
static turb_status filter_all(struct turb__depth_noise *z, cl_command_queue q, uint64_t seed, int64_t pair)
{
    cl_ulong s = seed, pr = (cl_ulong)pair, first[2] = {0, z->cells[0]};
    size_t gw = ((z->first_wave & 7) + (size_t)z->n_waves + 7) / 8;
    z->valid = 0;
    for (int i = 0; i < 2; ++i) {
        size_t g = z->groups[i];
        turb_status st = TURB_LAUNCH(q, z->k_filter, 1, &g, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(z->cells[i]),
                                     TURB_ARG(first[i]), TURB_ARG(z->filt[i]), TURB_ARG(z->filt_stride[i]),
                                     TURB_ARG(z->w[i]), TURB_ARG(z->w_stride[i]), TURB_ARG(z->spec[i]),
                                     TURB_ARG(z->spec_stride[i]));
        if (st != TURB_OK) return st;
    }
    turb_status st = TURB_LAUNCH(q, z->k_waves, 1, &gw, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(z->first_wave),
                                 TURB_ARG(z->n_waves), TURB_ARG(z->wfilt), TURB_ARG(z->w_waves),
                                 TURB_ARG(z->ww_stride), TURB_ARG(z->coef), TURB_ARG(z->wave_stride));
    if (st != TURB_OK) return st;
    z->valid = 1, z->seed = seed, z->pair = pair;
    for (int p = 0; p < z->n_streams; ++p) z->ready[p] = 1;
    return TURB_OK;
}

turb_status turb__depth_joint_filter(turb__two_scale *ts, uint64_t seed, int64_t pair)
{
    struct turb__depth_joint *j = ts->joint;
    struct turb__depth_noise *z = j->noise;
    int p = j->plane;
    if (!(z->valid && z->seed == seed && z->pair == pair && z->ready[p])) {
        turb_status st = filter_all(z, ts->env.ctx->queue, seed, pair);
        if (st != TURB_OK) return st;
        /* every other plane's grids and waves now hold this pair's spectra */
        for (int r = 0; r < z->n_streams; ++r)
            if (r != p && z->cached[r]) *z->cached[r] = -1;
    }
    z->ready[p] = 0; /* its transforms follow */
    return TURB_OK;
}

void turb__depth_joint_free(struct turb__depth_joint *j)
{
    if (!j) return;
    free(j);
}
