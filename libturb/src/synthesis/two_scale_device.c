/* The two-scale method on the device: upload of its filters, wave phases and
 * spline taps, and per frame pair the noise + filter of both grids, their
 * inverse FFTs, the wave lattice on the coarse crop nodes, then per frame the
 * B-spline interpolation added to the high part (kernels/synth.cl). */
#define _POSIX_C_SOURCE 200809L
#include "synthesis/two_scale.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/launch.h"
#include "synthesis/depth_joint.h"

static turb_status make_buffer(turb_context *ctx, cl_mem *b, cl_mem_flags fl, size_t bytes, void *host, const char *what)
{
    cl_int err;
    *b = turb__create_buffer(ctx->context, fl | (host ? CL_MEM_COPY_HOST_PTR : 0), bytes ? bytes : 16, host, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, what);
    return TURB_OK;
}

turb_status turb__ts_upload(turb__two_scale *ts)
{
    const turb__ts_model *m = ts->m;
    turb_context *ctx = ts->env.ctx;
    const turb__ts_design *d = &m->d;
    int H = ts->env.H, W = ts->env.W, N = d->N, s = d->s, side = m->side, ncx = d->ncx, ncy = d->ncy;
    size_t cells = (size_t)d->Mhx * d->Mhy, nc = (size_t)N * N, nw = (size_t)side * side;
    double sigma = ts->env.params->sigma_px;
    turb_status st;
    /* the whole path's filters serve independent frames only: frozen flow filters each
     * layer apart (flow_device.c) */
    int flow = ts->flow != NULL;
    float *fh = flow ? NULL : turb__filters_2x2(m->P_hi, cells, sigma);
    float *fl = flow ? NULL : turb__filters_2x2(m->P_lo, nc, sigma);
    float *fw = flow ? NULL : turb__filters_2x2(m->wP, nw, sigma);
    float *tx = malloc(sizeof(float) * 2 * side * ncx), *ty = malloc(sizeof(float) * 2 * side * ncy);
    float *wx = malloc(sizeof(float) * 4 * W), *wy = malloc(sizeof(float) * 4 * H);
    int *ix = malloc(sizeof(int) * W), *iy = malloc(sizeof(int) * H);
    if ((!flow && (!fh || !fl || !fw)) || !tx || !ty || !wx || !wy || !ix || !iy) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (two-scale upload)");
        goto out;
    }
    /* wave phases on the crop nodes n = i - 1 (coarse coordinate n s px) */
    for (int b = 0; b < side; ++b)
        for (int i = 0; i < ncx; ++i) {
            double ph = m->wk[b] * (double)(i - 1) * s;
            tx[2 * ((size_t)b * ncx + i)] = (float)cos(ph), tx[2 * ((size_t)b * ncx + i) + 1] = (float)sin(ph);
        }
    for (int i = 0; i < ncy; ++i)
        for (int a = 0; a < side; ++a) {
            double ph = m->wk[a] * (double)(i - 1) * s;
            ty[2 * ((size_t)i * side + a)] = (float)cos(ph), ty[2 * ((size_t)i * side + a) + 1] = (float)sin(ph);
        }
    /* spline taps: pixel p at coarse coordinate p / s uses crop nodes floor(p/s) .. +3 */
    for (int p = 0; p < W; ++p) {
        double w[4];
        ix[p] = turb__bspline3_weights((double)p / s, w) + 1;
        for (int t = 0; t < 4; ++t) wx[4 * p + t] = (float)w[t];
    }
    for (int p = 0; p < H; ++p) {
        double w[4];
        iy[p] = turb__bspline3_weights((double)p / s, w) + 1;
        for (int t = 0; t < 4; ++t) wy[4 * p + t] = (float)w[t];
    }
    const cl_mem_flags RO = CL_MEM_READ_ONLY, RW = CL_MEM_READ_WRITE;
    if ((st = make_buffer(ctx, &ts->filt, RO, flow ? 0 : cells * 4 * sizeof(float), fh, "clCreateBuffer (high filter)")) ||
        (st = make_buffer(ctx, &ts->ex, RW, cells * 2 * sizeof(float), NULL, "clCreateBuffer (field x)")) ||
        (st = make_buffer(ctx, &ts->ey, RW, cells * 2 * sizeof(float), NULL, "clCreateBuffer (field y)")) ||
        (st = make_buffer(ctx, &ts->lfilt, RO, flow ? 0 : nc * 4 * sizeof(float), fl, "clCreateBuffer (coarse filter)")) ||
        (st = make_buffer(ctx, &ts->lx, RW, nc * 2 * sizeof(float), NULL, "clCreateBuffer (coarse x)")) ||
        (st = make_buffer(ctx, &ts->ly, RW, nc * 2 * sizeof(float), NULL, "clCreateBuffer (coarse y)")) ||
        (st = make_buffer(ctx, &ts->wfilt, RO, flow ? 0 : nw * 4 * sizeof(float), fw, "clCreateBuffer (wave filter)")) ||
        (st = make_buffer(ctx, &ts->coef, RW, nw * 4 * sizeof(float), NULL, "clCreateBuffer (wave coefficients)")) ||
        (st = make_buffer(ctx, &ts->tx, RO, sizeof(float) * 2 * side * ncx, tx, "clCreateBuffer (wave phases)")) ||
        (st = make_buffer(ctx, &ts->ty, RO, sizeof(float) * 2 * side * ncy, ty, "clCreateBuffer (wave phases)")) ||
        (st = make_buffer(ctx, &ts->rc, RW, sizeof(float) * 4 * side * ncy, NULL, "clCreateBuffer (wave rows)")) ||
        (st = make_buffer(ctx, &ts->nodes, RW, sizeof(float) * 4 * ncx * ncy, NULL, "clCreateBuffer (nodes)")) ||
        (st = make_buffer(ctx, &ts->wx, RO, sizeof(float) * 4 * W, wx, "clCreateBuffer (spline)")) ||
        (st = make_buffer(ctx, &ts->wy, RO, sizeof(float) * 4 * H, wy, "clCreateBuffer (spline)")) ||
        (st = make_buffer(ctx, &ts->ix, RO, sizeof(int) * W, ix, "clCreateBuffer (spline)")) ||
        (st = make_buffer(ctx, &ts->iy, RO, sizeof(int) * H, iy, "clCreateBuffer (spline)")) ||
        (st = make_buffer(ctx, &ts->srows, RW, sizeof(float) * 2 * W * ncy, NULL, "clCreateBuffer (spline rows)")))
        goto out;
    /* The lattice side as a compile-time constant lets PoCL unroll the wave loops
     * (synth_coarse_nodes: 1 ms against 4 ms per 1024^2 frame with a run-time side); it
     * is fixed per tier, so this is one program per tier. */
    char side_opt[64];
    snprintf(side_opt, sizeof side_opt, "-DTURB_WAVE_SIDE=%d", side);
    const char *src = "noise.cl+synth.cl";
    if ((st = turb__kernel_create(ctx, src, "synth_apply_filter", NULL, &ts->k_filter)) ||
        (st = turb__kernel_create(ctx, src, "synth_wave_coefficients", NULL, &ts->k_coef)) ||
        (st = turb__kernel_create(ctx, src, "synth_wave_rows", side_opt, &ts->k_rows)) ||
        (st = turb__kernel_create(ctx, src, "synth_coarse_nodes", side_opt, &ts->k_nodes)) ||
        (st = turb__kernel_create(ctx, src, "synth_spline_rows", NULL, &ts->k_srows)) ||
        (st = turb__kernel_create(ctx, src, "synth_two_scale_field", NULL, &ts->k_field)))
        goto out;
    if ((st = turb__fft_create(ctx, d->Mhy, d->Mhx, &ts->fft_hi)) != TURB_OK) goto out;
    st = turb__fft_create(ctx, N, N, &ts->fft_lo);

out:
    free(fh), free(fl), free(fw), free(tx), free(ty), free(wx), free(wy), free(ix), free(iy);
    return st;
}

/* Noise blocks of a pair: high cells [0, n_hi), coarse cells [n_hi, n_hi + n_lo),
 * waves after them -- disjoint, so the three parts are independent. Eight
 * Philox blocks per work-item. */
static turb_status synthesise(turb__two_scale *ts, uint64_t seed, int64_t pair, const double *times);

turb_status turb__ts_synthesise_pair(void *state, uint64_t seed, int64_t pair)
{
    return synthesise(state, seed, pair, NULL);
}

turb_status turb__ts_synthesise_times(void *state, uint64_t seed, const double t[2], int *paired)
{
    turb__two_scale *ts = state;
    if (!ts->flow) return turb__fail(TURB_ERR_INTERNAL, "sub-frames need frozen flow");
    *paired = *paired && turb__flow_pairable(ts->flow, t);
    const double one[2] = {t[0], t[0]};
    return synthesise(ts, seed, 0, *paired ? t : one);
}

/* times == NULL: frames 2 pair, 2 pair + 1; else frozen flow at times[0], times[1]. */
static turb_status synthesise(turb__two_scale *ts, uint64_t seed, int64_t pair, const double *times)
{
    cl_command_queue q = ts->env.ctx->queue;
    turb__profile *prof = ts->env.prof;
    turb_status st;
    const turb__ts_design *d = &ts->d;
    size_t n_hi = (size_t)d->Mhx * d->Mhy, n_lo = (size_t)d->N * d->N;
    cl_ulong s = seed, pr = (cl_ulong)pair, first_hi = 0, first_lo = n_hi;
    cl_uint cells_hi = (cl_uint)n_hi, cells_lo = (cl_uint)n_lo;
    size_t g_hi = (n_hi + 7) / 8, g_lo = (n_lo + 7) / 8;
    turb__profile_start(prof);
    if (ts->flow) {
        if ((st = times ? turb__flow_fill_times(ts, seed, times) : turb__flow_fill_pair(ts, seed, pair)) != TURB_OK)
            return st;
    } else if (ts->joint) {
        if ((st = turb__depth_joint_filter(ts, seed, pair)) != TURB_OK) return st;
    } else if ((st = TURB_LAUNCH(q, ts->k_filter, 1, &g_hi, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(cells_hi),
                                 TURB_ARG(ts->filt), TURB_ARG(ts->ex), TURB_ARG(ts->ey), TURB_ARG(first_hi))) ||
               (st = TURB_LAUNCH(q, ts->k_filter, 1, &g_lo, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(cells_lo),
                                 TURB_ARG(ts->lfilt), TURB_ARG(ts->lx), TURB_ARG(ts->ly), TURB_ARG(first_lo))))
        return st;
    turb__profile_stage(prof, TURB_STAGE_FILTER);
    if ((st = turb__fft_enqueue_backward_cols(ts->fft_hi, ts->ex, ts->hi_columns)) ||
        (st = turb__fft_enqueue_backward(ts->fft_lo, ts->lx)) ||
        (st = turb__fft_enqueue_backward_cols(ts->fft_hi, ts->ey, ts->hi_columns)) ||
        (st = turb__fft_enqueue_backward(ts->fft_lo, ts->ly)))
        return st;
    turb__profile_stage(prof, TURB_STAGE_FFT);
    cl_uint first = (cl_uint)(n_hi + n_lo), nw = (cl_uint)(ts->side * ts->side);
    cl_uint side = (cl_uint)ts->side, ncy = (cl_uint)d->ncy, ncx = (cl_uint)d->ncx, N = (cl_uint)d->N;
    size_t gw = nw, g2[2] = {side, ncy}, g3[2] = {ncx, ncy};
    if ((!ts->flow && !ts->joint && (st = TURB_LAUNCH(q, ts->k_coef, 1, &gw, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(first),
                                        TURB_ARG(nw), TURB_ARG(ts->wfilt), TURB_ARG(ts->coef)))) ||
        (st = TURB_LAUNCH(q, ts->k_rows, 2, g2, TURB_ARG(side), TURB_ARG(ncy), TURB_ARG(ts->coef), TURB_ARG(ts->ty),
                          TURB_ARG(ts->rc))) ||
        (st = TURB_LAUNCH(q, ts->k_nodes, 2, g3, TURB_ARG(ncx), TURB_ARG(ncy), TURB_ARG(N), TURB_ARG(ts->lx),
                          TURB_ARG(ts->ly), TURB_ARG(side), TURB_ARG(ts->tx), TURB_ARG(ts->rc), TURB_ARG(ts->nodes))))
        return st;
    turb__profile_stage(prof, TURB_STAGE_WAVES);
    return TURB_OK;
}

turb_status turb__ts_enqueue_field(void *state, int parity, cl_mem out)
{
    turb__two_scale *ts = state;
    cl_command_queue q = ts->env.ctx->queue;
    const turb__ts_design *d = &ts->d;
    cl_uint W = (cl_uint)ts->env.W, H = (cl_uint)ts->env.H, Mx = (cl_uint)d->Mhx, par = (cl_uint)parity,
            ncx = (cl_uint)d->ncx, ncy = (cl_uint)d->ncy;
    size_t g1[2] = {W, ncy}, g[2] = {W, H};
    turb_status st = TURB_LAUNCH(q, ts->k_srows, 2, g1, TURB_ARG(W), TURB_ARG(ncy), TURB_ARG(ncx), TURB_ARG(par),
                                 TURB_ARG(ts->nodes), TURB_ARG(ts->wx), TURB_ARG(ts->ix), TURB_ARG(ts->srows));
    if (st != TURB_OK) return st;
    return TURB_LAUNCH(q, ts->k_field, 2, g, TURB_ARG(W), TURB_ARG(H), TURB_ARG(Mx), TURB_ARG(par), TURB_ARG(ts->ex),
                       TURB_ARG(ts->ey), TURB_ARG(ts->srows), TURB_ARG(ts->wy), TURB_ARG(ts->iy), TURB_ARG(out));
}

void turb__ts_release_device(turb__two_scale *ts)
{
    turb__depth_joint_free(ts->joint);
    ts->joint = NULL;
    turb__fft_destroy(ts->fft_hi);
    turb__fft_destroy(ts->fft_lo);
    ts->fft_hi = ts->fft_lo = NULL;
    cl_mem b[] = {ts->filt, ts->ex, ts->ey, ts->lfilt, ts->lx, ts->ly, ts->tx, ts->ty, ts->rc, ts->coef,
                  ts->wfilt, ts->nodes, ts->wx, ts->wy, ts->ix, ts->iy, ts->srows};
    for (size_t i = 0; i < sizeof b / sizeof *b; ++i)
        if (b[i]) clReleaseMemObject(b[i]);
    cl_kernel k[] = {ts->k_filter, ts->k_coef, ts->k_rows, ts->k_nodes, ts->k_field, ts->k_srows};
    for (size_t i = 0; i < sizeof k / sizeof *k; ++i)
        if (k[i]) clReleaseKernel(k[i]);
}
