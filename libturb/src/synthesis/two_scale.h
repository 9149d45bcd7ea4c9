/* Internals of the two-scale method (method `exact`), shared by its three
 * files: two_scale.c (tiers, design, spectra, ops table), two_scale_error.c
 * (the exact realised covariance) and two_scale_device.c (upload and frames). */
#ifndef TURB_TWO_SCALE_H
#define TURB_TWO_SCALE_H

#include "fft/fft.h"
#include "synthesis/flow.h"
#include "synthesis/method.h"
#include "synthesis/spectral.h"

/* Tolerance tier (docs/two_scale.md, Sec. 6): alpha: erf step of w (flat below
 * beta kc); mc = kc m, the high grid's wrap margin; theta = kc s; F: coarse
 * domain F U; k2c: second split k2 = k2c / (N s - U); lo2: wave lattice period
 * lo2 U; worst: worst measured error / tol over the calibration runs. */
typedef struct {
    double tol, alpha, beta, mc, theta, F, k2c, lo2;
    double worst;
} turb__ts_tier;

typedef struct {
    turb__ts_tier tier;
    double tol, kc, k2;
    int s, margin, Mhy, Mhx, N, M2, J, n_alias, ncy, ncx;
} turb__ts_design;

typedef struct {
    turb__ts_design d;
    turb__s_table t;
    double *P_hi; /* Mhy x Mhx x 3, FFT order, unit variance */
    double *P_lo; /* N x N x 3, prefilter gain divided out */
    double *wk;   /* side lattice frequencies (kx = ky lattice) */
    double *wP;   /* side x side x 3 (row: ky index, column: kx index) */
    int side;
    double corr[5]; /* moment corrections o_x, o_y, c10, c01, c11 */
    int mirror;     /* fold one quadrant of the high grid and mirror it (frozen-flow layers: two_scale.c) */
} turb__ts_model;

typedef struct {
    turb__method_env env;
    turb__ts_model *m; /* host spectra; freed once uploaded */
    struct turb__prefetch *wave_prefetch; /* the tier's wave program building (core/prefetch.h), joined by upload */
    turb__ts_design d;
    int side;
    char report[1024];
    /* device */
    cl_mem filt, ex, ey, lfilt, lx, ly, wfilt, coef, tx, ty, rc, nodes, wx, wy, ix, iy, srows;
    cl_kernel k_filter, k_coef, k_rows, k_nodes, k_field, k_srows;
    turb__fft *fft_hi, *fft_lo;
    turb__flow *flow; /* frozen flow (opts.wind), NULL for independent frames */
    struct turb__depth_joint *joint; /* range planes drawn jointly (depth_joint.h), NULL: own noise */
    int hi_columns; /* > 0: only columns [0, hi_columns) of the pixel grid are read (a depth blend) */
} turb__two_scale;


/* B-spline taps of a lag v from phase a (two_scale_error.c): K[t] for coarse lag return + t. */
int turb__ts_lag_kernel(int a, int v, int s, double K[7]);
turb_status turb__ts_measure(void *state, const turb_correlation_table *tab, turb_plan_info *info, float **cov);
/* Device copies of the model (two_scale_device.c). */
turb_status turb__ts_upload(turb__two_scale *ts);
turb_status turb__ts_synthesise_pair(void *state, uint64_t seed, int64_t pair);
/* Frozen flow: the frames at the real times t[0] <= t[1] [frames] as one pair (parity 0
 * and 1), or t[0] alone (*paired = 0) unless asked for and turb__flow_pairable. */
turb_status turb__ts_synthesise_times(void *state, uint64_t seed, const double t[2], int *paired);
turb_status turb__ts_enqueue_field(void *state, int parity, cl_mem out);
void turb__ts_release_device(turb__two_scale *ts);

/* Frozen flow (flow.c, flow_device.c, flow_error.c). */
void turb__flow_release_device(turb__flow *f);
void turb__flow_set_epochs(turb__flow *f, const turb__ts_design *d, int H, int W);
turb_status turb__flow_upload(turb__two_scale *ts);
/* Rigid fine screen e of layer j into its slot (flow_rigid.c). */
turb_status turb__flow_rigid_screen(turb__two_scale *ts, uint64_t seed, int j, int64_t e, int slot);
/* Frames 2 pair, 2 pair + 1 into ex/ey, lx/ly and the wave coefficients, packed as
 * the independent frames' real and imaginary parts. */
turb_status turb__flow_fill_pair(turb__two_scale *ts, uint64_t seed, int64_t pair);
turb_status turb__flow_fill_times(turb__two_scale *ts, uint64_t seed, const double t[2]);
/* Alias phase groups on the device (flow_alias.c): upload after turb__flow_upload, and the
 * pair's groups added into the pixel grid's spectra after its combine. */
turb_status turb__flow_alias_upload(turb__two_scale *ts);
/* bytes (a multiple of 4) of m set to 0 by a kernel (kernels/flow.cl flow_zero; queued). */
turb_status turb__flow_zero(turb_context *ctx, cl_mem m, size_t bytes);
turb_status turb__flow_alias_fill(turb__two_scale *ts, uint64_t seed, const double t[2]);
void turb__flow_alias_release(turb__flow *f);
turb_status turb__flow_layers_get(const void *state, int n, turb_flow_layer *out);
turb_status turb__flow_space_time(const void *state, size_t n, const int *lag_x, const int *lag_y, const int64_t *dt,
                                  double *realised, double *theory);

#endif
