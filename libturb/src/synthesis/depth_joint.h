/* Joint draw of range planes on the two-scale method (docs/depth.md, "Joint
 * draw"; kernels/depth.cl). A two-scale plan with a joint hook draws, in every
 * cell of its three parts, the mixed noise zeta_p = sum_{q<=p} M_pq(|k|) z_q
 * instead of its own noise z_p; the rest of its frame is unchanged. */
#ifndef TURB_DEPTH_JOINT_H
#define TURB_DEPTH_JOINT_H

#include "synthesis/two_scale.h"

/* Most planes one hook mixes (turb.h's TURB_DEPTH_MAX_PLANES). */
#define TURB_DEPTH_JOINT_MAX 32

/* The planes of a depth plan, filtered together: one pass over the cells per
 * frame pair draws the P streams once and writes every plane's spectra
 * (kernels/depth.cl, depth_joint_filter_all), on the high and the coarse grid, and
 * one over the waves every plane's coefficients (depth_joint_waves_all).
 * The planes' filters and spectra lie in buffers shared by the planes (each
 * plane's ts->filt, ex, ey, lfilt, lx, ly is a sub-buffer there). */
struct turb__depth_noise {
    int n_streams;       /* P */
    cl_uint groups[2];   /* high, coarse grid: work-items of eight cells */
    cl_uint cells[2];
    cl_mem filt[2];      /* P x filt_stride float4: plane p's filter at p * filt_stride */
    cl_mem w[2];         /* P (P + 1) / 2 x w_stride floats: entry q of row p at (p (p + 1) / 2 + q) * w_stride */
    cl_mem spec[2];      /* 2 P x spec_stride float2: plane p's ex at 2 p spec_stride, its ey at (2 p + 1) spec_stride */
    cl_uint filt_stride[2], w_stride[2], spec_stride[2];
    cl_kernel k_filter;
    /* The waves, all planes in one launch (depth_joint_waves_all): plane p's wave filters
     * and coefficients at p * wave_stride float4s of wfilt and coef (each plane's ts->wfilt
     * and ts->coef a sub-buffer there), entry q of its row p at (p (p + 1) / 2 + q) *
     * ww_stride + (first_wave & 7) + i of w_waves (the weights aligned with the noise blocks). */
    cl_uint n_waves, first_wave, wave_stride, ww_stride;
    cl_mem wfilt, coef, w_waves;
    cl_kernel k_waves;
    /* The pass of (seed, pair) has written every plane's spectra; ready[p]: plane p's
     * are still untransformed. cached[p] is plane p's frame-pair cache (the plan
     * layer's), reset when the pass overwrites that plane's grids. */
    int valid, ready[TURB_DEPTH_JOINT_MAX];
    uint64_t seed;
    int64_t pair;
    int64_t *cached[TURB_DEPTH_JOINT_MAX];
};

struct turb__depth_joint {
    int plane;        /* p: the plan mixes the noises of streams 0 .. p */
    struct turb__depth_noise *noise; /* the depth plan's, shared by its planes (not owned) */
};

/* |k| [rad/px] of every noise block of a two-scale plan, in block order: the
 * high cells (FFT order), the coarse cells, then the waves (n_hi + n_lo + n_w
 * values, caller frees). */
turb_status turb__ts_block_wavenumbers(const turb__two_scale *ts, double **k, size_t *n);

/* Attach the hook to a two-scale plan of independent frames: plane p, the
 * table's n_tab increasing wavenumbers k_tab (k_tab[0] = 0: the
 * origin; the last serves every |k| above it) and row p of M there, mix[i (p + 1) + q].
 * The plan's filters and spectra move into noise's shared buffers. cached: the
 * plan's frame-pair cache, reset when another plane's pass overwrites its grids. */
turb_status turb__depth_joint_attach(turb__two_scale *ts, int plane, int n_tab, const double *k_tab,
                                     const double *mix, struct turb__depth_noise *noise,
                                     int64_t *cached);

/* The shared buffers and the pass for n_streams planes of ts's design (every
 * plane of a depth plan has it); free accepts NULL. */
turb_status turb__depth_noise_create(const turb__two_scale *ts, int n_streams, struct turb__depth_noise **out);
void turb__depth_noise_free(struct turb__depth_noise *z);

/* The noise + filter of the frame pair (both grids and the waves), in place of
 * the plan's own (two_scale_device.c calls it when ts->joint is set): the passes
 * over all planes' cells and waves unless they have already written this plane's
 * spectra and coefficients of (seed, pair). */
turb_status turb__depth_joint_filter(turb__two_scale *ts, uint64_t seed, int64_t pair);

void turb__depth_joint_free(struct turb__depth_joint *j);

#endif
