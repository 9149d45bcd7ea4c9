/* Folded aliases that move with their own phase (docs/frozen_flow.md, "Alias phase groups").
 *
 * The pixel grid's cell k carries the aliases q = k + 2 pi n of the continuous spectrum
 * (two_scale.c's fold). Frozen flow moves the field by d t, so alias n truly moves with
 * e^{-i q.d t} = e^{-i k.d t} e^{-i 2 pi n.d t}; the lumped cell moves all of them with
 * e^{-i k.d t}, exact for whole-pixel shifts only. For a layer whose shift is d = lam (a, b)
 * with (a, b) = (1, 0), (0, 1) or (1, +-1), the aliases on the line a n_x + b n_y = m share
 * the phase 2 pi m lam t: group m. Group 0 is free (the lumped cell's own phase).
 *
 * A pair of groups +-m is drawn from one complex, non-Hermitian white noise of two
 * components per layer position (rigid, as flow_rigid.c: a pure function of (seed, layer,
 * position)), Z its unitary forward transform over the window (E Z Z^H = I per cell), and
 * X(k) = P_m(k)^(1/2) Z(k), P_m the group's cell power (the symmetric square root). Frame t
 * adds to the cell's spectrum
 *   e^{-i k.d t} [e^{-i 2 pi m lam t} X(k) + e^{+i 2 pi m lam t} conj X(-k)],
 * Hermitian in k (the frame stays real), the second term being group -m, since
 * P_{-m}(k) = P_m(-k). Between frames t and t + tau the pair then realises exactly
 *   sum_k [P_m(k) cos(k.l - phi) + P_m(-k) cos(k.l + phi)] = 2 sum_k P_m(k) cos(k.l - phi),
 * l = v - d tau, phi = 2 pi m lam tau: the continuous physics' own phase for those
 * aliases. The lumped rest P_hi - P_m(k) - P_m(-k) keeps the cell's phase; a non-free
 * group left there errs by at most twice its power, which sets how many pairs are split.
 * A wind along neither axis nor a diagonal gives every n its own phase: not split (the
 * report says so, temporal_error measures it). The phase is 2 pi frac(m lam t) in double,
 * and consistent across windows: their origins are integer positions. */
#define _POSIX_C_SOURCE 200809L
#include "synthesis/flow_alias.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/launch.h"
#include "core/parallel.h"
#include "synthesis/alias_fold.h"
#include "synthesis/two_scale.h"

#define POWER_NODES 32 /* midpoint nodes per axis of the cell for the groups' powers */

static int key_of(const turb_layer *L, int key[2], double *lam)
{
    double sx = L->shift_x, sy = L->shift_y;
    if (sx == 0 && sy == 0) return 0;
    if (sy == 0) key[0] = 1, key[1] = 0, *lam = sx;
    else if (sx == 0) key[0] = 0, key[1] = 1, *lam = sy;
    else if (fabs(sx) == fabs(sy)) key[0] = 1, key[1] = sx * sy > 0 ? 1 : -1, *lam = sx;
    else return -1;
    return 1;
}

/* Power (xx, yy) of every group m in [-G, G] over the continuous cell, midpoint rule:
 * sum_cells P ~ the cell's mean of the fold (the plan's P is normalised by 1 / (Mx My)). */
static void group_powers(int na, const int key[2], double (*f_hi)(const void *, double), const void *ctx, int G,
                         double *pw)
{
    memset(pw, 0, sizeof(double) * 2 * (2 * G + 1));
    double h = TURB_TWO_PI / POWER_NODES, w = 1.0 / (POWER_NODES * POWER_NODES);
    for (int iy = 0; iy < POWER_NODES; ++iy)
        for (int ix = 0; ix < POWER_NODES; ++ix) {
            double kx = -TURB_PI + (ix + 0.5) * h, ky = -TURB_PI + (iy + 0.5) * h;
            for (int ny = -na; ny <= na; ++ny)
                for (int nx = -na; nx <= na; ++nx) {
                    int m = key[0] * nx + key[1] * ny;
                    if ((nx == 0 && ny == 0) || m == 0) continue;
                    double qx = kx + TURB_TWO_PI * nx, qy = ky + TURB_TWO_PI * ny, q2 = qx * qx + qy * qy;
                    double g = f_hi(ctx, sqrt(q2)) / q2 * w;
                    pw[2 * (m + G)] += g * qx * qx, pw[2 * (m + G) + 1] += g * qy * qy;
                }
        }
}

/* Group m's cell power on the Mx x My grid (FFT order), unit variance times `share`:
 * the first ring's aliases on the line directly, the rings beyond from its far table. */
typedef struct {
    int Mx, My, r1, m;
    const int *key;
    const turb__alias_far *far;
    double (*f_hi)(const void *, double);
    const void *ctx;
    double norm, *P;
} group_rows;

/* Row iy of group_power (each cell on its own: the rows may run on any thread, the same bits). */
static void group_row(void *arg, int iy)
{
    const group_rows *g = arg;
    int Mx = g->Mx, My = g->My, r1 = g->r1;
    double ky = TURB_TWO_PI * turb__wrap(iy, My) / My;
    for (int ix = 0; ix < Mx; ++ix) {
        double kx = TURB_TWO_PI * turb__wrap(ix, Mx) / Mx, *c = g->P + 3 * ((size_t)iy * Mx + ix);
        c[0] = c[1] = c[2] = 0;
        /* an even grid's Nyquist row and column carry no power under flow (two_scale.c) */
        if ((Mx % 2 == 0 && ix == Mx / 2) || (My % 2 == 0 && iy == My / 2)) continue;
        for (int ny = -r1; ny <= r1; ++ny)
            for (int nx = -r1; nx <= r1; ++nx) {
                if (g->key[0] * nx + g->key[1] * ny != g->m) continue;
                double qx = kx + TURB_TWO_PI * nx, qy = ky + TURB_TWO_PI * ny, q2 = qx * qx + qy * qy;
                double w = g->f_hi(g->ctx, sqrt(q2)) / q2;
                c[0] += w * qx * qx, c[1] += w * qx * qy, c[2] += w * qy * qy;
            }
        turb__alias_far_add(g->far, kx, ky, c);
        c[0] *= g->norm, c[1] *= g->norm, c[2] *= g->norm;
    }
}

static turb_status group_power(int Mx, int My, int na, const int key[2], int m, const turb__s_table *t,
                               double (*f_hi)(const void *, double), const void *ctx, double share, double *P)
{
    turb__alias_far far;
    turb_status st = turb__alias_far_build_line(&far, t, na, key[0], key[1], m);
    if (st != TURB_OK) return st;
    group_rows job = {Mx, My, na < 1 ? na : 1, m, key, &far, f_hi, ctx, share / ((double)Mx * My), P};
    turb__parallel_for(My, group_row, &job);
    turb__alias_far_free(&far);
    return TURB_OK;
}

turb_status turb__flow_alias_prepare(turb__flow *f, int j, int Mx, int My, int n_alias,
                                     double (*f_hi)(const void *ctx, double k), const void *ctx)
{
    if (f->boiling > 0 || n_alias == 0) return TURB_OK;
    int key[2];
    double lam;
    int k = key_of(&f->layers.L[j], key, &lam);
    if (k == 0) return TURB_OK; /* no shift: the cell's phase is exact */
    if (!f->alias) {
        f->alias = calloc(1, sizeof *f->alias);
        if (!f->alias) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (alias phase groups)");
        f->alias->Mx = Mx, f->alias->My = My;
        for (int a = 0; a < TURB_FLOW_MAX_LAYERS; ++a)
            for (int b = 0; b < TURB_FLOW_ALIAS_MAX_PAIRS; ++b) f->alias->slot_epoch[a][b][0] = f->alias->slot_epoch[a][b][1] = -1;
    }
    turb__flow_alias *A = f->alias;
    if (k < 0) { /* every alias its own phase: lumped, measured by temporal_error */
        A->off_axis[j] = 1;
        return TURB_OK;
    }
    int G = (abs(key[0]) + abs(key[1])) * n_alias;
    A->pw[j] = malloc(sizeof(double) * 2 * (2 * G + 1));
    if (!A->pw[j]) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (alias phase groups)");
    group_powers(n_alias, key, f_hi, ctx, G, A->pw[j]);
    A->G[j] = G, A->key[j][0] = key[0], A->key[j][1] = key[1], A->lam[j] = lam;
    return TURB_OK;
}

/* Pair +-m of layer j: its power per component (xx, yy) in units of sigma^2. */
static void pair_power(const turb__flow *f, int j, int m, double p[2])
{
    const turb__flow_alias *A = f->alias;
    const double *pw = A->pw[j], share = f->layers.L[j].share;
    int G = A->G[j];
    for (int c = 0; c < 2; ++c) p[c] = share * (pw[2 * (m + G) + c] + pw[2 * (G - m) + c]);
}

static int taken(const turb__flow_alias *A, int j, int m)
{
    for (int p = 0; p < A->n_pairs[j]; ++p)
        if (A->m[j][p] == m) return 1;
    return 0;
}

turb_status turb__flow_alias_split(turb__flow *f, int n_alias, const turb__s_table *const t[],
                                   double (*f_hi)(const void *ctx, double k), const void *const ctx[], double tol)
{
    turb__flow_alias *A = f->alias;
    if (!A) return TURB_OK;
    int Mx = A->Mx, My = A->My;
    size_t cells = (size_t)Mx * My;
    /* The realised covariance of every layer adds up, and a non-free group left in its cell
     * errs by at most twice its power (|cos(a) - cos(b)| <= 2), so the lumped rest of all
     * layers together, sum_j 2 rest_j, is held within tol / 2 (the other half for the
     * spatial error): pairs in decreasing reduction of the larger component's total, over
     * every layer (one budget for the path, so a layer with little alias power takes none). */
    double rest[2] = {0, 0}, layer_rest[TURB_FLOW_MAX_LAYERS][2] = {{0}};
    for (int j = 0; j < f->n; ++j) {
        if (!A->pw[j]) continue;
        for (int m = -A->G[j]; m <= A->G[j]; ++m)
            for (int c = 0; c < 2; ++c) layer_rest[j][c] += f->layers.L[j].share * A->pw[j][2 * (m + A->G[j]) + c];
        rest[0] += layer_rest[j][0], rest[1] += layer_rest[j][1];
    }
    while (2 * fmax(rest[0], rest[1]) > 0.5 * tol) {
        int bj = -1, bm = 0;
        double best = fmax(rest[0], rest[1]), bp[2] = {0, 0}, bsum = 0;
        /* m <= 63: the noise streams hold the group in 6 bits (kernels/flow_alias.cl) */
        for (int j = 0; j < f->n; ++j) {
            if (!A->pw[j] || A->n_pairs[j] >= TURB_FLOW_ALIAS_MAX_PAIRS) continue;
            for (int m = 1; m <= A->G[j] && m <= 63; ++m) {
                double p[2];
                pair_power(f, j, m, p);
                double after = fmax(rest[0] - p[0], rest[1] - p[1]);
                /* ties (a pair that lowers the smaller component only): the larger power */
                if (taken(A, j, m) || after > best || (after == best && p[0] + p[1] <= bsum)) continue;
                best = after, bsum = p[0] + p[1], bj = j, bm = m, bp[0] = p[0], bp[1] = p[1];
            }
        }
        if (bj < 0) break;
        A->m[bj][A->n_pairs[bj]++] = bm;
        for (int c = 0; c < 2; ++c) rest[c] -= bp[c], layer_rest[bj][c] -= bp[c];
    }
    for (int j = 0; j < f->n; ++j)
        if (A->pw[j]) A->rest[j] = fmax(0.0, fmax(layer_rest[j][0], layer_rest[j][1]));
    A->rest_total = fmax(0.0, fmax(rest[0], rest[1])), A->tol = tol;
    /* each pair's cell power, split off the layer's lumped fine power */
    for (int j = 0; j < f->n; ++j)
        for (int p = 0; p < A->n_pairs[j]; ++p) {
            double *P = malloc(sizeof(double) * 3 * cells);
            if (!P) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (alias phase groups)");
            turb_status st = group_power(Mx, My, n_alias, A->key[j], A->m[j][p], t[j], f_hi, ctx[j],
                                         f->layers.L[j].share, P);
            if (st != TURB_OK) {
                free(P);
                return st;
            }
            /* the rest: P_hi - P_m(k) - P_m(-k) (group -m is group m at the mirror cell) */
            double *R = f->P_hi[j];
            for (int iy = 0; iy < My; ++iy)
                for (int ix = 0; ix < Mx; ++ix) {
                    size_t c = (size_t)iy * Mx + ix, b = (size_t)((My - iy) % My) * Mx + (size_t)((Mx - ix) % Mx);
                    for (int a = 0; a < 3; ++a) R[3 * c + a] -= P[3 * c + a] + P[3 * b + a];
                }
            A->P[j][p] = P, A->total++;
        }
    return TURB_OK;
}

void turb__flow_alias_realised(const turb__flow *f, int j, double lx, double ly, int64_t dt, double *ex_re,
                               double *ex_im, double C[3])
{
    const turb__flow_alias *A = f->alias;
    if (!A || !A->n_pairs[j]) return;
    int Mx = A->Mx, My = A->My;
    for (int ix = 0; ix < Mx; ++ix) {
        double ph = TURB_TWO_PI * turb__wrap(ix, Mx) / Mx * lx;
        ex_re[ix] = cos(ph), ex_im[ix] = sin(ph);
    }
    for (int p = 0; p < A->n_pairs[j]; ++p) {
        /* sum_c P e^{i k.l} = sum_iy e^{i ky ly} sum_ix P e^{i kx lx} */
        double Sr[3] = {0, 0, 0}, Si[3] = {0, 0, 0};
        for (int iy = 0; iy < My; ++iy) {
            double ph = TURB_TWO_PI * turb__wrap(iy, My) / My * ly, cy = cos(ph), sy = sin(ph);
            const double *row = A->P[j][p] + 3 * (size_t)iy * Mx;
            double r[3] = {0, 0, 0}, i[3] = {0, 0, 0};
            for (int ix = 0; ix < Mx; ++ix)
                for (int a = 0; a < 3; ++a) r[a] += row[3 * ix + a] * ex_re[ix], i[a] += row[3 * ix + a] * ex_im[ix];
            for (int a = 0; a < 3; ++a) Sr[a] += cy * r[a] - sy * i[a], Si[a] += cy * i[a] + sy * r[a];
        }
        double cyc = (double)A->m[j][p] * A->lam[j] * (double)dt;
        cyc -= floor(cyc);
        double phi = TURB_TWO_PI * cyc, cp = cos(phi), sp = sin(phi);
        /* 2 Re(e^{-i phi} S) */
        for (int a = 0; a < 3; ++a) C[a] += 2 * (Sr[a] * cp + Si[a] * sp);
    }
}

/* Appends the groups to the flow report: whole entries only (" ..." where the rest does not fit). */
int turb__flow_alias_report(const turb__flow *f, char *r, size_t left)
{
    const turb__flow_alias *A = f->alias;
    if (!A || left < 2) return 0;
    int split = 0;
    for (int j = 0; j < f->n; ++j) split |= A->pw[j] != NULL;
    char e[192];
    int n = split ? snprintf(e, sizeof e, "; alias phase groups (lumped rest %.2g of all layers, budget %.2g):",
                             A->rest_total, A->tol / 4)
                  : snprintf(e, sizeof e, "; alias phase groups:");
    if (n <= 0 || (size_t)n >= left) return 0;
    memcpy(r, e, (size_t)n + 1);
    size_t w = (size_t)n;
    for (int j = 0; j < f->n; ++j) {
        n = 0;
        if (A->off_axis[j]) {
            n = snprintf(e, sizeof e, " [layer %d: wind along neither axis nor a diagonal, lumped]", j);
        } else if (A->n_pairs[j]) {
            int top = 0;
            for (int p = 0; p < A->n_pairs[j]; ++p) top = A->m[j][p] > top ? A->m[j][p] : top;
            n = snprintf(e, sizeof e, " [layer %d: %d pairs up to +-%d, lumped rest %.2g]", j, A->n_pairs[j], top,
                         A->rest[j]);
        }
        if (n <= 0) continue;
        if (w + (size_t)n >= left) {
            if (w + 4 < left) memcpy(r + w, " ...", 5), w += 4;
            break;
        }
        memcpy(r + w, e, (size_t)n + 1);
        w += (size_t)n;
    }
    return (int)w;
}

void turb__flow_alias_free(turb__flow *f)
{
    if (!f || !f->alias) return;
    for (int j = 0; j < TURB_FLOW_MAX_LAYERS; ++j)
    {
        for (int p = 0; p < TURB_FLOW_ALIAS_MAX_PAIRS; ++p) free(f->alias->P[j][p]);
        free(f->alias->pw[j]);
    }
    free(f->alias);
    f->alias = NULL;
}

/* ------------------------------------------------------------------ device */

/* Floats of one screen slot: U and V of both components, eight floats per cell of rows
 * 0 .. My / 2 (the others are their conjugates), padded to whole blocks of eight
 * (kernels/flow_alias.cl). */
static size_t slot_floats(const turb__flow_alias *A) { return 8 * turb__flow_block_cells(A->My / 2 + 1, A->Mx); }

static turb_status buffer(turb_context *ctx, cl_mem *b, size_t bytes)
{
    cl_int err;
    *b = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, bytes ? bytes : 16, NULL, &err);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clCreateBuffer (alias phase groups)");
}

void turb__flow_alias_bytes(const turb__flow *f, size_t *device_bytes, size_t *plan_bytes)
{
    const turb__flow_alias *A = f ? f->alias : NULL;
    *device_bytes = *plan_bytes = 0;
    if (!A || !A->total) return;
    size_t cells = (size_t)A->Mx * A->My, f4 = 4 * sizeof(float);
    *device_bytes = (size_t)A->total * (cells * f4 + 2 * slot_floats(A) * sizeof(float)) + 2 * cells * 2 * sizeof(float) +
                    (size_t)A->total * (f4 + 16);
    *plan_bytes = (size_t)A->total * cells * 3 * sizeof(double);
}

turb_status turb__flow_zero(turb_context *ctx, cl_mem m, size_t bytes)
{
    cl_kernel k;
    turb_status st = turb__kernel_create(ctx, "noise.cl+flow.cl", "flow_zero", NULL, &k);
    if (st != TURB_OK) return st;
    cl_ulong n = bytes / sizeof(float);
    size_t g[1] = {n ? (size_t)(n + 3) / 4 : 1};
    st = TURB_LAUNCH(ctx->queue, k, 1, g, TURB_ARG(n), TURB_ARG(m));
    clReleaseKernel(k);
    return st;
}

turb_status turb__flow_alias_upload(turb__two_scale *ts)
{
    turb__flow_alias *A = ts->flow->alias;
    if (!A || !A->total) return TURB_OK;
    turb_context *ctx = ts->env.ctx;
    size_t cells = (size_t)A->Mx * A->My, f4 = 4 * sizeof(float);
    turb_status st;
    size_t sb = 2 * A->total * slot_floats(A) * sizeof(float);
    if ((st = buffer(ctx, &A->f, A->total * cells * f4)) || (st = buffer(ctx, &A->s, sb)) ||
        (st = buffer(ctx, &A->za, cells * 2 * sizeof(float))) || (st = buffer(ctx, &A->zb, cells * 2 * sizeof(float))) ||
        (st = buffer(ctx, &A->tab, A->total * 4 * sizeof(cl_uint))) || (st = buffer(ctx, &A->ph, A->total * f4)))
        return st;
    /* the blocks' padding cells are read by flow_alias_add and never written */
    if ((st = turb__flow_zero(ctx, A->s, sb)) != TURB_OK) return st;
    int q = 0;
    for (int j = 0; j < ts->flow->n; ++j)
        for (int p = 0; p < A->n_pairs[j]; ++p, ++q) {
            float *h = turb__filters_2x2(A->P[j][p], cells, ts->env.params->sigma_px);
            if (!h) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (alias phase filters)");
            cl_int err = clEnqueueWriteBuffer(ctx->queue, A->f, CL_TRUE, q * cells * f4, cells * f4, h, 0, NULL, NULL);
            free(h);
            if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueWriteBuffer (alias phase filters)");
        }
    const char *src = "noise.cl+flow_alias.cl";
    if ((st = turb__kernel_create(ctx, src, "flow_alias_noise", NULL, &A->k_noise)) ||
        (st = turb__kernel_create(ctx, src, "flow_alias_screen", NULL, &A->k_screen)) ||
        (st = turb__kernel_create(ctx, src, "flow_alias_add", NULL, &A->k_add)))
        return st;
    return TURB_OK;
}

void turb__flow_alias_release(turb__flow *f)
{
    turb__flow_alias *A = f->alias;
    if (!A) return;
    cl_mem b[] = {A->f, A->s, A->za, A->zb, A->tab, A->ph};
    for (size_t i = 0; i < sizeof b / sizeof *b; ++i)
        if (b[i]) clReleaseMemObject(b[i]);
    cl_kernel k[] = {A->k_noise, A->k_screen, A->k_add};
    for (size_t i = 0; i < sizeof k / sizeof *k; ++i)
        if (k[i]) clReleaseKernel(k[i]);
    A->f = A->s = A->za = A->zb = A->tab = A->ph = NULL;
    A->k_noise = A->k_screen = A->k_add = NULL;
}

/* Pair p (global index q) of layer j, window e into slot e mod 2: the rigid window of the
 * layer's fine part (flow_rigid.c), its complex noise (four normals per position on the
 * stream 2^63 | 2^61 | j 2^57 | px, blocks tagged by the group), two inverse transforms. */
static turb_status screen(turb__two_scale *ts, uint64_t seed, int j, int p, int q, int64_t e)
{
    turb__flow *f = ts->flow;
    turb__flow_alias *A = f->alias;
    cl_command_queue cq = ts->env.ctx->queue;
    int64_t W0[2];
    turb__flow_rigid_window(f, &ts->d, ts->env.H, ts->env.W, j, e, W0);
    if (fabs((double)W0[0]) > (double)((int64_t)1 << 55) || fabs((double)W0[1]) > (double)((int64_t)1 << 55))
        return turb__fail(TURB_ERR_INVALID_ARG, "frame %.17g: beyond the rigid frozen flow's layer positions (2^55 px)",
                          (double)e * (double)f->T[TURB_FLOW_FINE][j]);
    int slot = (int)(e % 2);
    cl_uint Mx = (cl_uint)A->Mx, My = (cl_uint)A->My;
    cl_ulong sd = seed, tag = ((cl_ulong)1 << 63) | ((cl_ulong)1 << 61) | ((cl_ulong)j << 57);
    cl_ulong hb = (cl_ulong)(4 * (A->m[j][p] - 1) + 1), cells = (cl_ulong)Mx * My;
    cl_ulong foff = (cl_ulong)q * cells, ooff = (cl_ulong)(2 * q + slot) * slot_floats(A);
    cl_long ax = W0[0], ay = W0[1];
    /* Z = conj(B n) / sqrt(2 Mx My): n = n1 + i n2 has E|n|^2 = 2 */
    cl_float scale = (cl_float)(1.0 / sqrt(2.0 * Mx * My));
    size_t gn[2] = {Mx, My / 32 + 2}, g2[2] = {Mx, My / 2 + 1};
    turb_status st;
    if ((st = TURB_LAUNCH(cq, A->k_noise, 2, gn, TURB_ARG(sd), TURB_ARG(tag), TURB_ARG(hb), TURB_ARG(ax), TURB_ARG(ay),
                          TURB_ARG(Mx), TURB_ARG(My), TURB_ARG(A->za), TURB_ARG(A->zb))) ||
        (st = turb__fft_enqueue_backward(ts->fft_hi, A->za)) || (st = turb__fft_enqueue_backward(ts->fft_hi, A->zb)) ||
        (st = TURB_LAUNCH(cq, A->k_screen, 2, g2, TURB_ARG(My), TURB_ARG(Mx), TURB_ARG(scale), TURB_ARG(A->za),
                          TURB_ARG(A->zb), TURB_ARG(A->f), TURB_ARG(foff), TURB_ARG(A->s), TURB_ARG(ooff))))
        return st;
    A->slot_epoch[j][p][slot] = e, A->slot_seed[j][p][slot] = seed;
    return TURB_OK;
}

turb_status turb__flow_alias_fill(turb__two_scale *ts, uint64_t seed, const double t[2])
{
    turb__flow *f = ts->flow;
    turb__flow_alias *A = f->alias;
    if (!A || !A->total) return TURB_OK;
    cl_uint idx[4 * TURB_FLOW_MAX_LAYERS * TURB_FLOW_ALIAS_MAX_PAIRS];
    float ph[4 * TURB_FLOW_MAX_LAYERS * TURB_FLOW_ALIAS_MAX_PAIRS];
    int q = 0;
    turb_status st;
    for (int j = 0; j < f->n; ++j)
        for (int p = 0; p < A->n_pairs[j]; ++p, ++q) {
            for (int fr = 0; fr < 2; ++fr) {
                int64_t e;
                double wa, wb;
                turb__flow_weights_at(f, TURB_FLOW_FINE, j, t[fr], &e, &wa, &wb);
                int s = (int)(e % 2);
                if ((A->slot_epoch[j][p][s] != e || A->slot_seed[j][p][s] != seed) &&
                    (st = screen(ts, seed, j, p, q, e)) != TURB_OK)
                    return st;
                idx[4 * q + fr] = (cl_uint)(2 * q + s);
                /* e^{-i 2 pi m lam t}, the phase in double modulo one cycle */
                double cyc = (double)A->m[j][p] * A->lam[j] * t[fr];
                cyc -= floor(cyc);
                ph[4 * q + 2 * fr] = (float)cos(-TURB_TWO_PI * cyc), ph[4 * q + 2 * fr + 1] = (float)sin(-TURB_TWO_PI * cyc);
            }
            idx[4 * q + 2] = (cl_uint)j, idx[4 * q + 3] = 0;
        }
    cl_int err = clEnqueueWriteBuffer(ts->env.ctx->queue, A->tab, CL_TRUE, 0, sizeof(cl_uint) * 4 * q, idx, 0, NULL, NULL);
    if (err == CL_SUCCESS)
        err = clEnqueueWriteBuffer(ts->env.ctx->queue, A->ph, CL_TRUE, 0, sizeof(float) * 4 * q, ph, 0, NULL, NULL);
    if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueWriteBuffer (alias phase groups)");
    cl_uint Mx = (cl_uint)A->Mx, My = (cl_uint)A->My, nq = (cl_uint)q;
    cl_ulong slot = (cl_ulong)slot_floats(A);
    size_t g[2] = {(Mx + 7) / 8, My / 2 + 1};
    return TURB_LAUNCH(ts->env.ctx->queue, A->k_add, 2, g, TURB_ARG(My), TURB_ARG(Mx), TURB_ARG(nq), TURB_ARG(A->s),
                       TURB_ARG(slot), TURB_ARG(A->tab), TURB_ARG(A->ph), TURB_ARG(f->rx_hi), TURB_ARG(f->ry_hi), TURB_ARG(ts->ex),
                       TURB_ARG(ts->ey));
}
