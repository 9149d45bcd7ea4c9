/* A synthesis method behind one ops table (plan.c dispatches; paper.c,
 * single_grid.c and two_scale*.c implement). A method owns its state: spectra,
 * device buffers, kernels and FFT plans. The plan owns the validated inputs,
 * the field output buffer and the realised covariance the method measured.
 *
 * Order of calls: footprint (memory check), create, [measure], describe, and
 * -- when the measured error misses the tolerance and finer() offers a finer
 * design -- release and create again; then upload, and per frame
 * synthesise_pair (frames 2p and 2p + 1 share one transform) and
 * enqueue_field. release accepts NULL. */
#ifndef TURB_METHOD_H
#define TURB_METHOD_H

#include "core/context.h"
#include "physics/physics.h"
#include "core/profile.h"

typedef struct {
    turb_context *ctx;
    const turb_params *params; /* derived */
    const turb_opts *opts;
    int H, W;
    turb__profile *prof;
} turb__method_env;

typedef struct turb__method_ops {
    const char *name;
    /* The FFT grid sides and the device / plan-time bytes the method needs. */
    void (*footprint)(const turb__method_env *env, int *My, int *Mx, size_t *device_bytes, size_t *plan_bytes);
    /* Design for design_tol and build the spectra (host). */
    turb_status (*create)(const turb__method_env *env, const turb__corr_model *model, const turb_correlation_table *tab,
                          double design_tol, void **state);
    /* The exact realised covariance (unit variance) on lags |vx| < W, 0 <= vy < H:
     * (*cov)[(vy (2W-1) + vx + W-1) 3 + {xx, xy, yy}], allocated for the caller;
     * fills info's covariance_error, variance_error and cross_error. */
    turb_status (*measure)(void *state, const turb_correlation_table *tab, turb_plan_info *info, float **cov);
    /* Every planner choice into info (grids, tier, splits, waves, aliases). */
    void (*describe)(const void *state, turb_plan_info *info);
    /* What was chosen and why, with the measured error once measured. */
    void (*report)(const void *state, char *buf, size_t size);
    /* The next finer design tolerance, 0 if none. */
    double (*finer)(const void *state);
    /* Device buffers, kernels and FFT plans; the host spectra may be freed. */
    turb_status (*upload)(void *state);
    turb_status (*synthesise_pair)(void *state, uint64_t seed, int64_t pair);
    /* Enqueue the crop of frame `parity` of the synthesised pair into out
     * (H x W float2); no wait. */
    turb_status (*enqueue_field)(void *state, int parity, cl_mem out);
    void (*release)(void *state);
    /* Frozen flow (opts.wind; NULL for methods without it). */
    turb_status (*flow_layers)(const void *state, int n, turb_flow_layer *out);
    turb_status (*space_time)(const void *state, size_t n, const int *lag_x, const int *lag_y, const int64_t *dt,
                              double *realised, double *theory);
    /* Frozen flow: frames at the real times t[0] <= t[1] [frames] as one pair (an
     * exposure's sub-frames; NULL for methods without frozen flow). *paired in: 1 to
     * ask for both; out: 0 when only t[0] was made (parity 0: the times need more
     * screens than a pair holds, or the caller asked for one). */
    turb_status (*synthesise_times)(void *state, uint64_t seed, const double t[2], int *paired);
    /* Device / plan-time bytes chosen only while creating (beyond footprint's count, e.g. the
     * alias phase groups the tolerance picks); NULL when there are none. */
    void (*extra_bytes)(const void *state, size_t *device_bytes, size_t *plan_bytes);
} turb__method_ops;

extern const turb__method_ops turb__method_two_scale; /* TURB_METHOD_EXACT */
extern const turb__method_ops turb__method_paper;     /* TURB_METHOD_PAPER */
extern const turb__method_ops turb__method_single_grid;

#endif
