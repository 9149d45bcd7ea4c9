/* Joint draw of range planes on the two-scale method (docs/depth.md, "Joint
 * draw"; kernels/depth.cl). A two-scale plan with a joint hook draws, in every
 * cell of its three parts, the mixed noise zeta_p = sum_{q<=p} M_pq(|k|) z_q
 * instead of its own noise z_p; the rest of its frame is unchanged. */
#ifndef TURB_DEPTH_JOINT_H
#define TURB_DEPTH_JOINT_H

#include "synthesis/two_scale.h"

/* Most planes one hook mixes (turb.h's TURB_DEPTH_MAX_PLANES). */
#define TURB_DEPTH_JOINT_MAX 32

/* The white noises of the planes' streams for one frame pair, shared by the
 * planes of a depth plan: drawn once per pair for all of them (kernels/depth.cl,
 * depth_joint_draw), on the high and the coarse grid. */
struct turb__depth_noise {
    int n_streams;     /* P */
    cl_uint groups[2]; /* high, coarse grid: work-items of eight cells */
    cl_uint cells[2];
    cl_mem z[2];       /* n_streams x groups x 32 floats */
    cl_kernel k_draw;
    int drawn;         /* streams 0 .. drawn - 1 hold the noises of (seed, pair) */
    uint64_t seed;
    int64_t pair;
};

struct turb__depth_joint {
    int plane;        /* p: the plan mixes the noises of streams 0 .. p */
    struct turb__depth_noise *noise; /* the depth plan's, shared by its planes (not owned) */
    cl_mem w[3];      /* high grid, coarse grid, waves: (p + 1) x stride weights, entry q of each cell's unit row */
    cl_uint stride[3]; /* the part's cell count rounded up to 8 */
    cl_kernel k_filter, k_waves;
};

/* |k| [rad/px] of every noise block of a two-scale plan, in block order: the
 * high cells (FFT order), the coarse cells, then the waves (n_hi + n_lo + n_w
 * values, caller frees). */
turb_status turb__ts_block_wavenumbers(const turb__two_scale *ts, double **k, size_t *n);

/* Attach the hook to a two-scale plan of independent frames: plane p, the
 * table's n_tab increasing wavenumbers k_tab (k_tab[0] = 0: the
 * origin; the last serves every |k| above it) and row p of M there, mix[i (p + 1) + q]. */
turb_status turb__depth_joint_attach(turb__two_scale *ts, int plane, int n_tab, const double *k_tab,
                                     const double *mix, struct turb__depth_noise *noise);

/* The shared noise buffers for n_streams planes of ts's design (every plane of a
 * depth plan has it); free accepts NULL. */
turb_status turb__depth_noise_create(const turb__two_scale *ts, int n_streams, struct turb__depth_noise **out);
void turb__depth_noise_free(struct turb__depth_noise *z);

/* The noise + filter of the frame pair (both grids and the waves), in place of
 * the plan's own (two_scale_device.c calls it when ts->joint is set). */
turb_status turb__depth_joint_filter(turb__two_scale *ts, uint64_t seed, int64_t pair);

void turb__depth_joint_free(struct turb__depth_joint *j);

#endif
