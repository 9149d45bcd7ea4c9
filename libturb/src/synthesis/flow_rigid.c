/* Rigid frozen flow (docs/frozen_flow.md, "Rigid fine part"): under boiling 0 a layer's
 * fine part (the pixel grid) is a fixed field of the layer's own frame, moved by its
 * phase ramp for as long as the video runs.
 *
 * The field is g * n: n the white noise of integer layer positions p, a pure function of
 * (seed, layer, p) (kernels/flow.cl), g the kernel whose spectrum is the layer's filter
 * f = sigma p^(1/2) (rank one, the direction applied in the combine). Frame t sees the
 * layer at p = x - d t. A screen holds a window of M = (Mhx, Mhy) positions on the
 * M-periodic grid, p in cell p mod M, and its spectrum f(k) Z(k), Z the unitary forward
 * transform of the window's noise. Its periodic convolution equals g * n at every view
 * point whose reach R (the design's wrap margin m, where the fine covariance falls below
 * the tolerance) lies inside the window: a periodic copy of the window is then more
 * than M - (W + R) >= R away. So the window of epoch e = floor(t / T) covers the views
 * of the frames e T .. (e + 1) T and R px on both sides: M >= W + 2 R + 1 + |d| T, which
 * the design provides (two_scale.c) and sets T (flow.c). Consecutive windows hold the
 * same noise where they overlap, so what a frame shows does not depend on its epoch but
 * for the kernel's tail beyond R: nothing is crossfaded, and the realised space-time
 * covariance of the fine part is its spatial one moved, C_hi(v - d tau), at every tau
 * (flow_error.c). No lag repeats: positions never recur.
 *
 * Where the pixel grid folds aliases the cell's power P(k) = sum_n S(|q|) qhat qhat^T,
 * q = k + 2 pi n, is a 2x2 matrix of rank two (aliases from other directions), so the
 * field needs two noises: n1 (the rank-one stream) and n2 (its own stream, also a pure
 * function of (seed, layer, p)), drawn as n1 + i n2 so that one inverse transform gives
 * both spectra, Z1 and Z2 apart by Hermitian symmetry. The screen is sigma P^(1/2)
 * (Z1, Z2) with the symmetric square root (turb__sqrt2x2): E[X X^H] = sigma^2 P, as
 * the realised covariance assumes. P^(1/2) is even, real and continuous in k, also
 * across the cell's edge (the fold is 2 pi periodic), so the field is real and its
 * kernel local: near the origin P = p khat khat^T plus a smooth alias part, and p
 * vanishes there (the high part's split). Measured through the window changes, where
 * only the kernel's tail beyond R shows (tests/python/test_rigidity_alias.py). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>

#include "core/launch.h"
#include "synthesis/two_scale.h"

/* Layer positions |p| < 2^56 stay distinct in the stream's 57 bits (kernels/flow.cl). */
/* The stream's layer bits 57..60, and bit 62 for the rank-two grids' second noise. */
_Static_assert(TURB_FLOW_MAX_LAYERS <= 16, "the rigid noise streams hold the layer in 4 bits");
#define RIGID_MAX_POS ((double)((int64_t)1 << 55))

void turb__flow_rigid_setup(turb__flow *f, const void *design)
{
    const turb__ts_design *d = design;
    f->rigid = !(f->boiling > 0);
    f->rigid_rank = d->n_alias == 0 ? 1 : 2;
    f->reach = d->margin;
}

/* One axis: the views [-d t, -d t + n) of t in [t0, t1], widened by R; a layer too fast
 * for the window (d T > M - n - 2 R - 1, T = 1) gets the view of t0 alone. */
static int64_t origin(double dsh, int n, int M, int R, double t0, double t1)
{
    if (dsh == 0) return 0;
    double a = -dsh * t0, b = -dsh * t1, lo = fmin(a, b), hi = fmax(a, b);
    if (hi - lo > M - n - 2 * R - 1) lo = a;
    return (int64_t)floor(lo) - R;
}

void turb__flow_rigid_window(const turb__flow *f, const void *design, int H, int W, int j, int64_t e, int64_t A[2])
{
    const turb__ts_design *d = design;
    int64_t T = f->T[TURB_FLOW_FINE][j];
    double t0 = (double)e * (double)T, t1 = (double)(e + 1) * (double)T;
    const turb_layer *L = &f->layers.L[j];
    A[0] = origin(L->shift_x, W, d->Mhx, f->reach, t0, t1);
    A[1] = origin(L->shift_y, H, d->Mhy, f->reach, t0, t1);
}

turb_status turb__flow_rigid_screen(turb__two_scale *ts, uint64_t seed, int j, int64_t e, int slot)
{
    turb__flow *f = ts->flow;
    cl_command_queue q = ts->env.ctx->queue;
    const turb__ts_design *d = &ts->d;
    int64_t A[2];
    turb__flow_rigid_window(f, d, ts->env.H, ts->env.W, j, e, A);
    if (fabs((double)A[0]) > RIGID_MAX_POS || fabs((double)A[1]) > RIGID_MAX_POS)
        return turb__fail(TURB_ERR_INVALID_ARG, "frame %.17g: beyond the rigid frozen flow's layer positions (2^55 px)",
                          (double)e * (double)f->T[TURB_FLOW_FINE][j]);
    cl_uint Mx = (cl_uint)d->Mhx, My = (cl_uint)d->Mhy;
    int two = f->rigid_rank == 2; /* screens in blocks of eight cells of a row (kernels/flow.cl) */
    cl_ulong sd = seed, tag = ((cl_ulong)1 << 63) | ((cl_ulong)j << 57), foff = (cl_ulong)j * Mx * My,
             ooff = (cl_ulong)(3 * j + slot) * turb__flow_block_cells(d->Mhy, d->Mhx);
    cl_long ax = A[0], ay = A[1];
    cl_float scale = (cl_float)(1.0 / sqrt((double)Mx * My));
    size_t gn[2] = {Mx, My / 32 + 2}, g2[2] = {Mx, My};
    /* the second noise's stream: bit 62, free above the layer's bits 57..60 (j < 16) */
    cl_ulong tag2 = tag | ((cl_ulong)1 << 62);
    turb_status st;
    if (two)
        st = TURB_LAUNCH(q, f->k_rigid_noise2, 2, gn, TURB_ARG(sd), TURB_ARG(tag), TURB_ARG(tag2), TURB_ARG(ax),
                         TURB_ARG(ay), TURB_ARG(Mx), TURB_ARG(My), TURB_ARG(f->z));
    else
        st = TURB_LAUNCH(q, f->k_rigid_noise, 2, gn, TURB_ARG(sd), TURB_ARG(tag), TURB_ARG(ax), TURB_ARG(ay),
                         TURB_ARG(Mx), TURB_ARG(My), TURB_ARG(f->z));
    if (st || (st = turb__fft_enqueue_backward(ts->fft_hi, f->z)) ||
        (st = TURB_LAUNCH(q, two ? f->k_rigid_screen2 : f->k_rigid_screen, 2, g2, TURB_ARG(My), TURB_ARG(Mx),
                          TURB_ARG(scale), TURB_ARG(f->z), TURB_ARG(f->f_hi), TURB_ARG(foff), TURB_ARG(f->s_hi),
                          TURB_ARG(ooff))))
        return st;
    f->slot_epoch[TURB_FLOW_FINE][j][slot] = e;
    f->slot_seed[TURB_FLOW_FINE][j][slot] = seed;
    return TURB_OK;
}
