/* Frozen flow on the device (docs/frozen_flow.md): the layers' filters and screens,
 * and per frame pair the crossfaded, phase-ramped sum of every layer's screens on the
 * three parts of the two-scale method (kernels/flow.cl). The inverse FFTs, the wave
 * rows and the B-spline crop that follow are the independent frames' own. */
#define _POSIX_C_SOURCE 200809L
#include <stdlib.h>
#include <string.h>

#include "core/launch.h"
#include "synthesis/flow_alias.h"
#include "synthesis/two_scale.h"

static turb_status buffer(turb_context *ctx, cl_mem *b, size_t bytes, const char *what)
{
    cl_int err;
    *b = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, bytes ? bytes : 16, NULL, &err);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, what);
}

static turb_status write(turb_context *ctx, cl_mem b, size_t offset, size_t bytes, const void *src, const char *what)
{
    cl_int err = clEnqueueWriteBuffer(ctx->queue, b, CL_TRUE, offset, bytes, src, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, what);
}

/* sigma (Pxx + Pyy)^(1/2) per cell for a rank-one part, |values| < 1e-12 of the
 * largest zeroed as in turb__ts_filters. */
static float *filters_r1(const double *P, size_t n, double sigma)
{
    float *f = malloc(sizeof(float) * (n + 1));
    if (!f) return NULL;
    double pmax = 0;
    for (size_t c = 0; c < n; ++c) pmax = fmax(pmax, P[3 * c] + P[3 * c + 2]);
    double cut = 1e-12 * sqrt(pmax);
    for (size_t c = 0; c < n; ++c) {
        double a = sqrt(fmax(0.0, P[3 * c] + P[3 * c + 2]));
        f[c] = a < cut ? 0.0f : (float)(sigma * a);
    }
    return f;
}

/* One part's per-layer filters into f (layer j at j cells): float4 (Fxx, Fxy, Fyy),
 * or one float per cell when rank_one. */
static turb_status upload_filters(turb_context *ctx, cl_mem f, double *const *P, int n, size_t cells, double sigma,
                                  int rank_one)
{
    size_t per = rank_one ? sizeof(float) : 4 * sizeof(float);
    for (int j = 0; j < n; ++j) {
        float *h = rank_one ? filters_r1(P[j], cells, sigma) : turb__filters_2x2(P[j], cells, sigma);
        if (!h) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (flow filters)");
        turb_status st = write(ctx, f, (size_t)j * cells * per, cells * per, h, "clEnqueueWriteBuffer (flow filters)");
        free(h);
        if (st != TURB_OK) return st;
    }
    return TURB_OK;
}

/* The rank-one grids' directions e (kernels/flow.cl, flow_direction_r1), once per plan: the
 * pixel grid's odd (e = khat) for the rigid screens i f Z, even (+-khat) for the crossfaded
 * ones; the coarse grid's always even. */
static turb_status directions(turb__two_scale *ts)
{
    turb__flow *f = ts->flow;
    const turb__ts_design *d = &ts->d;
    cl_kernel k;
    turb_status st = turb__kernel_create(ts->env.ctx, "noise.cl+flow.cl", "flow_direction_r1", NULL, &k);
    if (st != TURB_OK) return st;
    struct {
        cl_uint ny, nx, odd;
        cl_mem dir;
    } g[2] = {{(cl_uint)d->Mhy, (cl_uint)d->Mhx, (cl_uint)f->rigid, f->dir_hi}, {(cl_uint)d->N, (cl_uint)d->N, 0, f->dir_lo}};
    for (int p = f->r1_hi ? 0 : 1; p < 2 && st == TURB_OK; ++p) {
        size_t g8[2] = {(g[p].nx + 7) / 8, g[p].ny};
        st = TURB_LAUNCH(ts->env.ctx->queue, k, 2, g8, TURB_ARG(g[p].ny), TURB_ARG(g[p].nx), TURB_ARG(g[p].odd),
                         TURB_ARG(g[p].dir));
    }
    clReleaseKernel(k);
    return st;
}

turb_status turb__flow_upload(turb__two_scale *ts)
{
    turb__flow *f = ts->flow;
    turb_context *ctx = ts->env.ctx;
    const turb__ts_design *d = &ts->d;
    int n = f->n, side = ts->side;
    size_t c_hi = (size_t)d->Mhx * d->Mhy, c_lo = (size_t)d->N * d->N, c_w = (size_t)side * side, f4 = 4 * sizeof(float);
    size_t c_max = c_hi > c_lo ? c_hi : c_lo, nr = (size_t)(d->Mhx > d->N ? d->Mhx : d->N);
    if ((size_t)d->Mhy > nr) nr = (size_t)d->Mhy;
    if ((size_t)side > nr) nr = (size_t)side;
    if (c_w > c_max) c_max = c_w;
    double sigma = ts->env.params->sigma_px;
    turb_status st;
    f->host_rx = malloc(sizeof(float) * 2 * 2 * n * (nr + 7)); /* rows padded to whole blocks (ramps) */
    f->host_ry = malloc(sizeof(float) * 2 * 2 * n * nr);
    if (!f->host_rx || !f->host_ry) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (flow ramps)");
    /* rank one without a fold: the coarse grid always, the pixel grid when no alias ring is folded */
    f->r1_hi = d->n_alias == 0;
    size_t fh = f->r1_hi ? sizeof(float) : f4, sh = f->r1_hi ? 2 * sizeof(float) : f4;
    /* screen cells per slot: rows padded to whole blocks of eight cells (kernels/flow.cl) */
    size_t c_hs = turb__flow_block_cells(d->Mhy, d->Mhx), c_ls = turb__flow_block_cells(d->N, d->N);
    if ((st = buffer(ctx, &f->f_hi, n * c_hi * fh, "clCreateBuffer (flow high filters)")) ||
        (st = buffer(ctx, &f->f_lo, n * c_lo * sizeof(float), "clCreateBuffer (flow coarse filters)")) ||
        (st = buffer(ctx, &f->f_w, n * c_w * f4, "clCreateBuffer (flow wave filters)")) ||
        (st = buffer(ctx, &f->s_hi, 3 * n * c_hs * sh, "clCreateBuffer (flow high screens)")) ||
        (st = buffer(ctx, &f->s_lo, 3 * n * c_ls * 2 * sizeof(float), "clCreateBuffer (flow coarse screens)")) ||
        (st = buffer(ctx, &f->dir_hi, (f->r1_hi ? c_hs : 0) * 2 * sizeof(float), "clCreateBuffer (flow directions)")) ||
        (st = buffer(ctx, &f->dir_lo, c_ls * 2 * sizeof(float), "clCreateBuffer (flow directions)")) ||
        (st = buffer(ctx, &f->s_w, 3 * n * c_w * f4, "clCreateBuffer (flow wave screens)")) ||
        (st = buffer(ctx, &f->z, c_max * f4, "clCreateBuffer (flow noise)")) ||
        (st = buffer(ctx, &f->lay[0], 2 * n * f4, "clCreateBuffer (flow weights)")) || /* n float8 */
        (st = buffer(ctx, &f->lay[1], 2 * n * f4, "clCreateBuffer (flow weights)")) ||
        (st = buffer(ctx, &f->rx_hi, 2 * n * ((d->Mhx + 7) & ~7) * 2 * sizeof(float), "clCreateBuffer (flow ramps)")) ||
        (st = buffer(ctx, &f->ry_hi, 2 * n * d->Mhy * 2 * sizeof(float), "clCreateBuffer (flow ramps)")) ||
        (st = buffer(ctx, &f->rx_lo, 2 * n * ((d->N + 7) & ~7) * 2 * sizeof(float), "clCreateBuffer (flow ramps)")) ||
        (st = buffer(ctx, &f->ry_lo, 2 * n * d->N * 2 * sizeof(float), "clCreateBuffer (flow ramps)")) ||
        (st = buffer(ctx, &f->rx_w, 2 * n * side * 2 * sizeof(float), "clCreateBuffer (flow ramps)")) ||
        (st = buffer(ctx, &f->ry_w, 2 * n * side * 2 * sizeof(float), "clCreateBuffer (flow ramps)")))
        return st;
    /* the blocks' padding cells are read by flow_combine_r2 and never written */
    if (!f->r1_hi && (st = turb__flow_zero(ctx, f->s_hi, 3 * n * c_hs * sh)) != TURB_OK) return st;
    if ((st = upload_filters(ctx, f->f_hi, f->P_hi, n, c_hi, sigma, f->r1_hi)) ||
        (st = upload_filters(ctx, f->f_lo, f->P_lo, n, c_lo, sigma, 1)) ||
        (st = upload_filters(ctx, f->f_w, f->wP, n, c_w, sigma, 0)))
        return st;
    const char *src = "noise.cl+flow.cl";
    if ((st = turb__kernel_create(ctx, src, "flow_noise", NULL, &f->k_noise)) ||
        (st = turb__kernel_create(ctx, src, "flow_screen", NULL, &f->k_screen)) ||
        (st = turb__kernel_create(ctx, src, "flow_combine", NULL, &f->k_combine)) ||
        (st = turb__kernel_create(ctx, src, "flow_screen_r1", NULL, &f->k_screen_r1)) ||
        (st = turb__kernel_create(ctx, src, "flow_combine_r1", NULL, &f->k_combine_r1)) ||
        (st = turb__kernel_create(ctx, src, "flow_combine_r2", NULL, &f->k_combine_r2)) ||
        (st = turb__kernel_create(ctx, src, "flow_noise2", NULL, &f->k_noise2)) ||
        (st = turb__kernel_create(ctx, src, "flow_rigid_noise", NULL, &f->k_rigid_noise)) ||
        (st = turb__kernel_create(ctx, src, "flow_rigid_screen_r1", NULL, &f->k_rigid_screen)) ||
        (st = turb__kernel_create(ctx, src, "flow_rigid_noise2", NULL, &f->k_rigid_noise2)) ||
        (st = turb__kernel_create(ctx, src, "flow_rigid_screen2", NULL, &f->k_rigid_screen2)))
        return st;
    if ((st = directions(ts)) != TURB_OK) return st;
    return turb__flow_alias_upload(ts);
}

void turb__flow_release_device(turb__flow *f)
{
    cl_mem b[] = {f->f_hi, f->f_lo,   f->f_w,   f->s_hi,  f->s_lo,  f->s_w,  f->dir_hi, f->dir_lo, f->z,
                  f->lay[0], f->lay[1], f->rx_hi, f->ry_hi, f->rx_lo, f->ry_lo, f->rx_w,   f->ry_w};
    for (size_t i = 0; i < sizeof b / sizeof *b; ++i)
        if (b[i]) clReleaseMemObject(b[i]);
    cl_kernel k[] = {f->k_noise,       f->k_screen,       f->k_combine,       f->k_screen_r1,    f->k_combine_r1,
                     f->k_noise2,      f->k_rigid_noise,  f->k_rigid_screen,  f->k_rigid_noise2, f->k_rigid_screen2,
                     f->k_combine_r2};
    for (size_t i = 0; i < sizeof k / sizeof *k; ++i)
        if (k[i]) clReleaseKernel(k[i]);
    free(f->host_rx), free(f->host_ry);
    f->host_rx = f->host_ry = NULL;
    turb__flow_alias_release(f);
}

/* Screen `e` of layer j's part into slot s: the pixel grid (fine), or the coarse grid
 * and the waves (coarse). Philox stream (e, j); the parts' blocks are disjoint as in
 * independent frames, so the two parts' screens of one epoch index are independent. */
static turb_status make_screen(turb__two_scale *ts, uint64_t seed, int fine, int j, int64_t e, int slot)
{
    turb__flow *f = ts->flow;
    cl_command_queue q = ts->env.ctx->queue;
    const turb__ts_design *d = &ts->d;
    cl_uint side = (cl_uint)ts->side, Mx = (cl_uint)d->Mhx, My = (cl_uint)d->Mhy, N = (cl_uint)d->N;
    cl_ulong c_hi = (cl_ulong)Mx * My, c_lo = (cl_ulong)N * N, c_w = (cl_ulong)side * side;
    struct {
        cl_uint ny, nx, lattice;
        cl_ulong first, cells;
        cl_mem filt, scr;
        int r1;
    } part[3] = {{My, Mx, 0, 0, c_hi, f->f_hi, f->s_hi, f->r1_hi},
                 {N, N, 0, c_hi, c_lo, f->f_lo, f->s_lo, 1},
                 {side, side, 1, c_hi + c_lo, c_w, f->f_w, f->s_w, 0}};
    cl_ulong sd = seed, stream = ((cl_ulong)e << 8) | (cl_ulong)j;
    turb_status st;
    for (int p = fine ? 0 : 1; p < (fine ? 1 : 3); ++p) {
        cl_uint n = (cl_uint)part[p].cells;
        /* the grids' screens in blocks of eight cells of a row (kernels/flow.cl), the waves' not */
        cl_uint blocked = p == 0 && !part[p].r1;
        cl_ulong foff = (cl_ulong)j * part[p].cells,
                 ooff = (cl_ulong)(3 * j + slot) *
                        (p < 2 ? turb__flow_block_cells((int)part[p].ny, (int)part[p].nx) : part[p].cells);
        size_t g1 = (part[p].cells + 7) / 8, g2[2] = {part[p].nx, part[p].ny};
        if (part[p].r1) g1 = (part[p].cells + 15) / 16; /* two cells per block */
        if ((st = TURB_LAUNCH(q, part[p].r1 ? f->k_noise2 : f->k_noise, 1, &g1, TURB_ARG(sd), TURB_ARG(stream),
                              TURB_ARG(part[p].first), TURB_ARG(n), TURB_ARG(f->z))))
            return st;
        if (part[p].r1)
            st = TURB_LAUNCH(q, f->k_screen_r1, 2, g2, TURB_ARG(part[p].ny), TURB_ARG(part[p].nx), TURB_ARG(f->z),
                             TURB_ARG(part[p].filt), TURB_ARG(foff), TURB_ARG(part[p].scr), TURB_ARG(ooff));
        else
            st = TURB_LAUNCH(q, f->k_screen, 2, g2, TURB_ARG(part[p].ny), TURB_ARG(part[p].nx),
                             TURB_ARG(part[p].lattice), TURB_ARG(f->z), TURB_ARG(part[p].filt), TURB_ARG(foff),
                             TURB_ARG(part[p].scr), TURB_ARG(ooff), TURB_ARG(blocked));
        if (st != TURB_OK) return st;
    }
    int pt = fine ? TURB_FLOW_FINE : TURB_FLOW_COARSE;
    f->slot_epoch[pt][j][slot] = e;
    f->slot_seed[pt][j][slot] = seed;
    return TURB_OK;
}

static turb_status ensure(turb__two_scale *ts, uint64_t seed, int part, int j, int64_t e, float *slot)
{
    turb__flow *f = ts->flow;
    int s = (int)(e % 3);
    *slot = (float)(3 * j + s);
    if (f->slot_epoch[part][j][s] == e && f->slot_seed[part][j][s] == seed) return TURB_OK;
    f->slot_epoch[part][j][s] = -1;
    if (part == TURB_FLOW_FINE && f->rigid) return turb__flow_rigid_screen(ts, seed, j, e, s);
    return make_screen(ts, seed, part == TURB_FLOW_FINE, j, e, s);
}

/* Ramps e^{-i k d t} of every layer and both frames along one axis: k_i = k0 wrap(i)
 * (grids) or (i - J) k0 (wave lattice); the phase 2 pi frac(...) in double so that
 * t up to 2^52 keeps it exact to float. blocked: a rank-one grid's x axis for
 * flow_combine_r1, each row (layer, frame) padded to whole blocks of eight values, re[8]
 * then im[8] (kernels/flow.cl); else interleaved complex values. */
static void ramps(const turb__flow *f, int n_idx, int period, int lattice_J, double k0_over_2pi, int axis_y,
                  const double t[2], int blocked, float *out)
{
    size_t row = blocked ? (size_t)((n_idx + 7) & ~7) : (size_t)n_idx;
    for (int j = 0; j < f->n; ++j) {
        double dsh = axis_y ? f->layers.L[j].shift_y : f->layers.L[j].shift_x;
        for (int fr = 0; fr < 2; ++fr)
            for (int i = 0; i < n_idx; ++i) {
                double m = lattice_J >= 0 ? (double)(i - lattice_J) : (double)turb__wrap(i, period);
                double cyc = m * k0_over_2pi * dsh * t[fr];
                cyc -= floor(cyc);
                double ph = -TURB_TWO_PI * cyc;
                size_t c = (size_t)(2 * j + fr) * row + (size_t)i;
                if (blocked) {
                    float *o = out + 2 * (c - (size_t)(i & 7)) + (i & 7);
                    o[0] = (float)cos(ph), o[8] = (float)sin(ph);
                } else {
                    float *o = out + 2 * c;
                    o[0] = (float)cos(ph), o[1] = (float)sin(ph);
                }
            }
    }
}

turb_status turb__flow_fill_pair(turb__two_scale *ts, uint64_t seed, int64_t pair)
{
    const double t[2] = {(double)(2 * pair), (double)(2 * pair + 1)};
    return turb__flow_fill_times(ts, seed, t);
}

/* Frames at the times t[0] <= t[1] [frames] (turb__flow_pairable): frame t[0] in the
 * transform's real part, t[1] in its imaginary part. */
turb_status turb__flow_fill_times(turb__two_scale *ts, uint64_t seed, const double t[2])
{
    turb__flow *f = ts->flow;
    turb_context *ctx = ts->env.ctx;
    cl_command_queue q = ctx->queue;
    const turb__ts_design *d = &ts->d;
    int n = f->n, side = ts->side, J = (side - 1) / 2;
    /* per part and layer (slot A, B, C, w0A, w0B, w1A, w1B, w1C): frame 0 on epochs e,
     * e+1, frame 1 on e .. e+2 (kernels/flow.cl) */
    float lay[2][8 * TURB_FLOW_MAX_LAYERS];
    turb_status st;
    for (int pt = 0; pt < 2; ++pt) {
        for (int j = 0; j < n; ++j) {
            int64_t e0, e1;
            double a0, b0, a1, b1;
            turb__flow_weights_at(f, pt, j, t[0], &e0, &a0, &b0);
            turb__flow_weights_at(f, pt, j, t[1], &e1, &a1, &b1);
            if (e1 > ((int64_t)1 << 55))
                return turb__fail(TURB_ERR_INVALID_ARG, "frame %.17g: beyond the frozen-flow screens' counter", t[1]);
            float *L = lay[pt] + 8 * j;
            double w1[3] = {0, 0, 0};
            if (e1 == e0) w1[0] = a1, w1[1] = b1;
            else w1[1] = a1, w1[2] = b1; /* e1 = e0 + 1 */
            int need[3] = {1, b0 > 0 || w1[1] > 0, w1[2] > 0};
            for (int k = 0; k < 3; ++k) {
                L[k] = (float)(3 * j + (int)((e0 + k) % 3));
                if (need[k] && (st = ensure(ts, seed, pt, j, e0 + k, &L[k])) != TURB_OK) return st;
            }
            L[3] = (float)a0, L[4] = (float)b0, L[5] = (float)w1[0], L[6] = (float)w1[1], L[7] = (float)w1[2];
        }
        if ((st = write(ctx, f->lay[pt], 0, sizeof(float) * 8 * n, lay[pt], "clEnqueueWriteBuffer (flow weights)")))
            return st;
    }
    struct {
        cl_uint ny, nx;
        int lattice;
        double k0y, k0x; /* frequency step / 2 pi per index */
        cl_mem scr, rx, ry, ox, oy;
        cl_uint stride, offx, offy;
        int r1;
    } part[3] = {
        {(cl_uint)d->Mhy, (cl_uint)d->Mhx, 0, 1.0 / d->Mhy, 1.0 / d->Mhx, f->s_hi, f->rx_hi, f->ry_hi, ts->ex, ts->ey, 1, 0,
         0, f->r1_hi},
        {(cl_uint)d->N, (cl_uint)d->N, 0, 1.0 / ((double)d->N * d->s), 1.0 / ((double)d->N * d->s), f->s_lo, f->rx_lo,
         f->ry_lo, ts->lx, ts->ly, 1, 0, 0, 1},
        {(cl_uint)side, (cl_uint)side, 1, 1.0 / d->M2, 1.0 / d->M2, f->s_w, f->rx_w, f->ry_w, ts->coef, ts->coef, 2, 0, 1,
         0},
    };
    cl_uint nl = (cl_uint)n;
    cl_mem dir[2] = {f->dir_hi, f->dir_lo};
    for (int p = 0; p < 3; ++p) {
        size_t rxn = part[p].r1 ? (part[p].nx + 7) & ~7u : part[p].nx; /* blocked for flow_combine_r1 */
        ramps(f, (int)part[p].nx, (int)part[p].nx, part[p].lattice ? J : -1, part[p].k0x, 0, t, part[p].r1, f->host_rx);
        ramps(f, (int)part[p].ny, (int)part[p].ny, part[p].lattice ? J : -1, part[p].k0y, 1, t, 0, f->host_ry);
        if ((st = write(ctx, part[p].rx, 0, sizeof(float) * 2 * 2 * n * rxn, f->host_rx,
                        "clEnqueueWriteBuffer (flow ramps)")) ||
            (st = write(ctx, part[p].ry, 0, sizeof(float) * 2 * 2 * n * part[p].ny, f->host_ry,
                        "clEnqueueWriteBuffer (flow ramps)")))
            return st;
        cl_ulong cells = (cl_ulong)part[p].nx * part[p].ny,
                 blocks = turb__flow_block_cells((int)part[p].ny, (int)part[p].nx);
        size_t g[2] = {part[p].nx, part[p].ny}, g8[2] = {(part[p].nx + 7) / 8, part[p].ny};
        if (p == 0 && !part[p].r1)
            st = TURB_LAUNCH(q, f->k_combine_r2, 2, g8, TURB_ARG(part[p].ny), TURB_ARG(part[p].nx), TURB_ARG(nl),
                             TURB_ARG(part[p].scr), TURB_ARG(blocks), TURB_ARG(f->lay[0]), TURB_ARG(part[p].rx),
                             TURB_ARG(part[p].ry), TURB_ARG(part[p].ox), TURB_ARG(part[p].oy));
        else if (part[p].r1)
            st = TURB_LAUNCH(q, f->k_combine_r1, 2, g8, TURB_ARG(part[p].ny), TURB_ARG(part[p].nx), TURB_ARG(nl),
                             TURB_ARG(part[p].scr), TURB_ARG(blocks), TURB_ARG(f->lay[p ? 1 : 0]), TURB_ARG(part[p].rx),
                             TURB_ARG(part[p].ry), TURB_ARG(part[p].ox), TURB_ARG(part[p].oy), TURB_ARG(dir[p]));
        else
            st = TURB_LAUNCH(q, f->k_combine, 2, g, TURB_ARG(part[p].ny), TURB_ARG(part[p].nx), TURB_ARG(nl),
                             TURB_ARG(part[p].scr), TURB_ARG(cells), TURB_ARG(f->lay[p ? 1 : 0]), TURB_ARG(part[p].rx),
                             TURB_ARG(part[p].ry), TURB_ARG(part[p].ox), TURB_ARG(part[p].oy),
                             TURB_ARG(part[p].stride), TURB_ARG(part[p].offx), TURB_ARG(part[p].offy));
        if (st != TURB_OK) return st;
    }
    return turb__flow_alias_fill(ts, seed, t);
}

turb_status turb__flow_layers_get(const void *state, int n, turb_flow_layer *out)
{
    const turb__two_scale *ts = state;
    const turb__flow *f = ts->flow;
    if (!f) return turb__fail(TURB_ERR_INVALID_ARG, "plan: created without opts.wind, it has no frozen-flow layers");
    if (n < f->n) return turb__fail(TURB_ERR_INVALID_ARG, "n = %d: the plan has %d layers", n, f->n);
    for (int j = 0; j < f->n; ++j) {
        out[j].layer = f->layers.L[j];
        out[j].epoch_frames = f->T[TURB_FLOW_FINE][j];
        out[j].wrap_limited = f->wrap_limited[TURB_FLOW_FINE][j];
        out[j].epoch_frames_coarse = f->T[TURB_FLOW_COARSE][j];
        out[j].wrap_limited_coarse = f->wrap_limited[TURB_FLOW_COARSE][j];
        out[j].rigid = f->rigid;
        out[j].reach_px = f->rigid ? f->reach : 0;
        out[j].rigid_noises = f->rigid ? f->rigid_rank : 0;
        out[j].alias_pairs = f->alias ? f->alias->n_pairs[j] : 0;
        out[j].alias_rest = f->alias && !f->alias->off_axis[j] ? f->alias->rest[j] : -1;
    }
    return TURB_OK;
}
