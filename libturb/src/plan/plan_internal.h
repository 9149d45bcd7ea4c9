/* The plan (plan.c): validated inputs, the chosen synthesis method behind its
 * ops table, the field output buffer, the realised covariance, the render
 * state. Used by plan.c and render.c. */
#ifndef TURB_PLAN_INTERNAL_H
#define TURB_PLAN_INTERNAL_H

#include <pthread.h>

#include "core/context.h"
#include "physics/physics.h"
#include "synthesis/method.h"
#include "core/profile.h"
#include "imaging/render_state.h"

struct turb_plan {
    turb_context *ctx;
    pthread_mutex_t lock; /* per-frame calls on one plan serialise on it */
    /* Lifetime (turb.h, turb_plan_destroy): streams running turb_plan_stream, a
     * destroy waiting for them, and a destroy called from one of their sinks,
     * which the stream carries out when it returns. Guarded by lock. */
    pthread_cond_t streams_idle;
    int streams;
    int closing;
    int free_on_return;
    turb_params params;
    double *profile; /* owned copy of params.cn2_profile */
    double *wind;    /* owned copy of opts.wind */
    double wavelengths[16]; /* owned copy of opts.wavelengths (colour) */
    double flow_layers[4 * 16]; /* owned copy of opts.flow_layers (rows checked: n_layers <= 16) */
    turb_opts opts;
    int H, W;

    const turb__method_ops *ops;
    void *method;
    cl_mem out; /* H x W float2: the field of the frame last enqueued */

    /* realised covariance (unit variance) on lags |vx| < W, 0 <= vy < H:
     * index (vy * (2W-1) + vx + W-1) * 3 + {xx, xy, yy} */
    float *cov;
    turb_plan_info info;
    char report[1536];

    int64_t cached_pair;
    uint64_t cached_seed;
    turb__profile prof;
    turb__render_state render;
    struct turb__blur *blur; /* blur.c: the planner's blur choice and its filter */
    struct turb__sensor *sensor; /* sensor.c: the camera after the blur (NULL: off) */
    struct turb__exposure *exposure; /* exposure.c: sub-frames of opts.exposure (NULL: none) */
};

/* Enqueue the synthesis (when the pair is not cached) and the crop of frame
 * `index` into plan->out; no wait. */
turb_status turb__plan_enqueue_field(turb_plan *plan, uint64_t seed, int64_t index);

/* Frees everything (no stream may be running; plan.c). */
void turb__plan_free(turb_plan *plan);

/* Around a stream's sink call (render.c): marks the plan whose sink runs on this
 * thread, so that turb_plan_destroy from the sink defers the free to the stream;
 * enter returns the mark to restore (sinks may nest across plans). */
const turb_plan *turb__plan_enter_sink(const turb_plan *plan);
void turb__plan_leave_sink(const turb_plan *outer);

#endif
