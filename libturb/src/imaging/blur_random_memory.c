/* What blur = TURB_BLUR_RANDOM holds, for the planner's memory estimate (plan/plan_memory.c): the
 * sizes of the buffers blur_random*.c, blur_tiles.c, blur_basis.c and blur_subpixel.c allocate, read
 * off the plan's own dimensions, and the two per-frame buffers the first frame of `channels`
 * channels allocates (the convolution's scratch frame and its padded input, blur_random.c).
 * Not counted: the FFT libraries' own plans and work space, and the kernels' builds (the
 * plan's TURB_MEMORY_BUILD and the test's fixed overhead, tests/python/test_memory.py). */
#include "imaging/blur_random_internal.h"

void turb__blur_random_bytes(const turb__blur_random *r, int channels, size_t *device, size_t *host)
{
    *device = *host = 0;
    if (!r) return;
    size_t B = (size_t)r->B, M = (size_t)r->M, N = (size_t)r->N, P = (size_t)r->P, C = (size_t)channels;
    size_t MM = M * M, px = (size_t)r->H * r->W, h = 0, d = 0;
    size_t maxside = (size_t)r->info.screen_side;
    for (int i = 0; i < r->n_screens; ++i) {
        size_t side = (size_t)r->scr[i].side;
        h += sizeof(double) * (side * side + side);                /* amplitudes, twiddles */
        if (r->scr[i].kern) h += sizeof(double) * side * side;     /* keyed screens' kernel */
        if (r->wind && r->nl) h += 2 * sizeof(double) * 2 * side * side; /* two epochs' slots */
    }
    h += (size_t)r->nt * (turb__rb_thread_bytes(r) + (r->wind || r->keyed ? sizeof(double) * 12 * B : 0));
    if (r->nl && !r->wind && !r->keyed) h += sizeof(double) * 2 * (size_t)r->n_screens * maxside * maxside;
    h += sizeof(float) * P * MM + sizeof(double) * MM + B * B + sizeof(int) * (2 * P * (size_t)(r->nl ? r->nl : 1) + M) +
         sizeof(double) * (N + M);                                 /* PSFs, correction, pupil, offsets, twiddles */
    if (r->Kx) h += (sizeof(double) + sizeof(float)) * P * MM, d += sizeof(float) * P * MM; /* exposure's sum */
    d += sizeof(float) * P * MM;                                   /* the PSFs the convolution reads */
    d += sizeof(float) * px * C + sizeof(float) * ((size_t)r->H + M) * ((size_t)r->W + M) * C; /* scratch, pad */
    if (r->layout == TURB_BLUR_LAYOUT_POOLED) d += sizeof(float) * MM;
    d += turb__rbd_bytes(r, r->dev) + turb__rb_tiles_bytes(r);
    size_t bd, bh;
    turb__rb_basis_bytes(r, channels, &bd, &bh);
    *device = d + bd, *host = h + bh;
}
