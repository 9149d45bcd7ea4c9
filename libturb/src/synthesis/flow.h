/* Frozen flow on the two-scale method (docs/frozen_flow.md): the path cut
 * into layers (layers.c), each layer's spectra on the plan's grids, and per frame one
 * sum over the layers' screens in Fourier space -- each screen moved by its layer's
 * phase ramp e^{-i k.d t} and crossfaded with the next screen of its layer -- before
 * the one inverse FFT per grid that independent frames already pay.
 * flow.c: layers, epochs, report; flow_device.c: screens and frames;
 * flow_error.c: the exact realised space-time covariance. */
#ifndef TURB_FLOW_H
#define TURB_FLOW_H

#include "synthesis/method.h"
#include "synthesis/spectral.h"

#define TURB_FLOW_MAX_LAYERS 16
/* Frames t < 2^52: the epoch t / T and the ramp's phase k d t stay exact in double. */
#define TURB_FLOW_MAX_FRAME ((int64_t)1 << 52)
/* The two parts of a layer's screens: the pixel grid (fine scales, short-range
 * covariance) and the coarse part (coarse grid and waves, the long-range tail). Each
 * part has its own screen life, set by its own grid's wrap margin. */
enum { TURB_FLOW_FINE = 0, TURB_FLOW_COARSE = 1 };
/* Screen lives aimed at when sizing the grids' extra wrap margins [frames], and the
 * margins' caps: the pixel grid's costs FFT points and combine work per pixel, so at
 * most a quarter of the image side (64 px at least); the coarse grid's cells are s px
 * wide, so up to four image sides. */
#define TURB_FLOW_EPOCH_TARGET_FINE 32
#define TURB_FLOW_EPOCH_TARGET_COARSE 512
#define TURB_FLOW_MARGIN_SHARE_FINE 0.25
#define TURB_FLOW_MARGIN_MIN_FINE 64
#define TURB_FLOW_MARGIN_SHARE_COARSE 4.0
/* Under rigid frozen flow the coarse part is still crossfaded, and each frame moves it by
 * about pi / (2 T) of its rms against the last. So the coarse grid's cap grows to give
 * layers up to TURB_FLOW_RIGID_SHIFT_COARSE px/frame a coarse life of at least
 * TURB_FLOW_EPOCH_MIN_COARSE_RIGID frames (faster layers: the cap, as before). Measured
 * (tests/python/test_rigidity.py), one layer on 192^2: T = 48 at 8 px/frame left a residual
 * of 0.031 between consecutive frames, T = 128 up to 0.021, T = 192 below 0.01. */
#define TURB_FLOW_EPOCH_MIN_COARSE_RIGID 192
#define TURB_FLOW_RIGID_SHIFT_COARSE 8.0

/* Cells per slot of the pixel and coarse grids' screens: rows padded to whole blocks of
 * eight cells (kernels/flow.cl, flow_block_store, flow_block_store_r1). */
static inline size_t turb__flow_block_cells(int ny, int nx) { return (size_t)ny * (size_t)((nx + 7) & ~7); }

/* Extra wrap margins [px] the grids need for the layers' shifts. */
typedef struct {
    int x, y;               /* pixel grid */
    int coarse_x, coarse_y; /* coarse grid */
    int n_layers;
    int rigid; /* boiling 0: the pixel grid also holds 2 R + 1 px more on each moving axis, R = its margin */
} turb__flow_extra;

typedef struct turb__flow {
    turb__layer_set layers; /* with the layers' correlation models (theory) */
    int n;
    double boiling, frame_rate;
    int64_t T[2][TURB_FLOW_MAX_LAYERS]; /* per part: crossfade period [frames]; 0: one screen for ever */
    int wrap_limited[2][TURB_FLOW_MAX_LAYERS];
    double *P_hi[TURB_FLOW_MAX_LAYERS], *P_lo[TURB_FLOW_MAX_LAYERS], *wP[TURB_FLOW_MAX_LAYERS];
    /* device (flow_device.c) */
    cl_mem f_hi, f_lo, f_w;    /* per-layer filters sigma P^(1/2): float4 (Fxx, Fxy, Fyy), or one
                                  float sigma p^(1/2) per cell on rank-one grids */
    cl_mem s_hi, s_lo, s_w;    /* screens [layer][3 slots][cell]: float4 (X, Y complex), or one
                                  complex scalar on rank-one grids; the pixel and coarse grids'
                                  in blocks of eight cells of a row (turb__flow_block_cells) */
    cl_mem dir_hi, dir_lo;     /* rank-one grids: each cell's direction (ex, ey), in the same
                                  blocks (kernels/flow.cl, flow_direction_r1) */
    cl_mem z;                  /* noise scratch */
    cl_mem lay[2];             /* per part and pair [layer]: slots and weights (kernels/flow.cl) */
    cl_mem rx_hi, ry_hi, rx_lo, ry_lo, rx_w, ry_w; /* per pair ramps [layer][frame][index] */
    cl_kernel k_noise, k_screen, k_combine, k_screen_r1, k_combine_r1, k_noise2, k_combine_r2;
    int r1_hi; /* the pixel grid's screens are rank one (no alias folded) */
    /* Rigid fine part (flow_rigid.c): boiling 0. Screen e of layer j is its own frame's
     * white noise on a window of layer positions, filtered (one noise on rank-one grids,
     * two where aliases fold); the window reaches `reach` px beyond every view of frames
     * e T .. (e + 1) T. */
    int rigid, reach;
    int rigid_rank; /* 1: one noise (no alias folded), 2: two */
    cl_kernel k_rigid_noise, k_rigid_screen, k_rigid_noise2, k_rigid_screen2;
    int64_t slot_epoch[2][TURB_FLOW_MAX_LAYERS][3];
    uint64_t slot_seed[2][TURB_FLOW_MAX_LAYERS][3];
    float *host_rx, *host_ry; /* ramp staging */
    /* theory of the fine part (flow_error.c): each layer's S, the split 1 - w_hi on
     * [k_lo, k_hi], the lag beyond which its covariance is taken as 0 */
    turb__s_table fine_S[TURB_FLOW_MAX_LAYERS];
    double fine_k_lo, fine_k_hi, fine_lag_max;
    /* boiling 0: the fold's groups of equal temporal phase moved apart (flow_alias.c); NULL: none */
    struct turb__flow_alias *alias;
    char report[768];
} turb__flow;

/* 1 (and *fx) when env's options ask for frozen flow, else 0 (builds the layers: for the
 * footprint, before there is a flow state). */
int turb__flow_extra_of(const turb__method_env *env, turb__flow_extra *fx);
/* The extra margins of f's layers for an H x W image. */
void turb__flow_margins(const turb__flow *f, int H, int W, turb__flow_extra *fx);
/* The layers of env's options; *out = NULL without wind. */
turb_status turb__flow_create(const turb__method_env *env, turb__flow **out);
void turb__flow_take_spectra(turb__flow *f, int j, double **P_hi, double **P_lo, double **wP);
void turb__flow_free(turb__flow *f);
/* Frame t's screens of layer j's part: screen e is weighted by cos(pi (t - e T) / (2 T))
 * for |t - e T| < T; e0 and e0 + 1 are active, weighted wA, wB. */
void turb__flow_weights(const turb__flow *f, int part, int j, int64_t t, int64_t *e0, double *wA, double *wB);
/* The same at a real time t >= 0 [frames] (an exposure's sub-frames); an integral t
 * gives turb__flow_weights' values bit for bit. */
void turb__flow_weights_at(const turb__flow *f, int part, int j, double t, int64_t *e0, double *wA, double *wB);
/* 1 when the times t[0] <= t[1] can share one transform: every layer's part needs at
 * most the epochs e0 .. e0 + 2 between them (the pair's three screen slots). */
int turb__flow_pairable(const turb__flow *f, const double t[2]);
/* The fine part's theory tables (flow_error.c), after the design. */
turb_status turb__flow_fine_theory(turb__flow *f, const void *design);
/* Rigid fine part (flow_rigid.c): decided after the design (boiling 0),
 * with the windows' life per layer in f->T[TURB_FLOW_FINE]. */
void turb__flow_rigid_setup(turb__flow *f, const void *design);
/* Layer j's window origin (ax, ay) for epoch e: A <= p < A + (Mhx, Mhy) layer positions. */
void turb__flow_rigid_window(const turb__flow *f, const void *design, int H, int W, int j, int64_t e, int64_t A[2]);
/* The crossfade's covariance weight sum_e w_e(t) w_e(t + tau) averaged over t. */
double turb__flow_envelope(const turb__flow *f, int part, int j, int64_t tau);

#endif
