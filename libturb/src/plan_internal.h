/* The plan's internals, shared by plan.c (synthesis) and render.c (warp). */
#ifndef TURB_PLAN_INTERNAL_H
#define TURB_PLAN_INTERNAL_H

#include "internal.h"

#include <clFFT.h>
#include <pthread.h>

struct turb__warp;

enum { TURB_STAGE_FILTER, TURB_STAGE_WAVES, TURB_STAGE_FFT, TURB_STAGE_CROP, TURB_STAGE_WARP, TURB_STAGE_READ,
       TURB_N_STAGES };

struct turb_plan {
    turb_context *ctx;
    pthread_mutex_t lock; /* per-frame calls on one plan serialise on it */
    turb_params params;
    double *profile; /* owned copy of params.cn2_profile */
    turb_opts opts;
    int H, W, Mx, My;
    double sigma; /* px */

    /* realised covariance (unit variance) on lags |vx| < W, 0 <= vy < H:
     * index (vy * (2W-1) + vx + W-1) * 3 + {xx, xy, yy} */
    float *cov;
    turb_plan_info info;

    /* device */
    cl_mem filt, list_idx, list_filt, ex, ey, wfilt, coef, tx, ty, rc, out, fft_tmp;
    cl_kernel k_filter, k_list, k_coef, k_rows, k_crop;
    int rank_one, n_list;
    clfftPlanHandle fft;
    int have_fft;
    int n_waves, wave_side;
    int64_t cached_pair;
    uint64_t cached_seed;

    /* TURB_PROFILE=1: per-stage wall time, with clFinish between stages
     * (serialises the queue: a diagnostic, not for production runs). */
    int profiling;
    double prof_mark, prof[TURB_N_STAGES];
    long prof_frames;

    struct {
        struct turb__warp *warp;
        int channels;
        cl_mem dev_image, dev_out[2];
        float *host_image; /* what dev_image holds */
        int have_image;
    } render;
};

/* Enqueue the synthesis (when the pair is not cached) and the crop of frame
 * `index` into plan->out; no wait. */
turb_status turb__plan_enqueue_field(turb_plan *plan, uint64_t seed, int64_t index);
/* Profiling: start timing / charge the time since the last mark to a stage. */
void turb__prof_start(turb_plan *plan);
void turb__prof_stage(turb_plan *plan, int stage);
/* Free the render state (render.c). */
void turb__plan_render_release(turb_plan *plan);

#endif
