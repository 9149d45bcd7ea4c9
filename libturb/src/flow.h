/* Frozen flow on the two-scale method (issue 12, docs/frozen_flow.md): the path cut
 * into layers (layers.c), each layer's spectra on the plan's grids, and per frame one
 * sum over the layers' screens in Fourier space -- each screen moved by its layer's
 * phase ramp e^{-i k.d t} and crossfaded with the next screen of its layer -- before
 * the one inverse FFT per grid that independent frames already pay.
 * flow.c: layers, epochs, report; flow_device.c: screens and frames;
 * flow_error.c: the exact realised space-time covariance. */
#ifndef TURB_FLOW_H
#define TURB_FLOW_H

#include "method.h"

#define TURB_FLOW_MAX_LAYERS 16
/* Frames t < 2^52: the epoch t / T and the ramp's phase k d t stay exact in double. */
#define TURB_FLOW_MAX_FRAME ((int64_t)1 << 52)
/* Screen life aimed at when sizing the grids' extra wrap margin [frames]. */
#define TURB_FLOW_EPOCH_TARGET 32
/* ... with an extra margin of at most this share of the image side (FFT cost). */
#define TURB_FLOW_MARGIN_SHARE 0.25
#define TURB_FLOW_MARGIN_MIN 64

/* Extra wrap margins [px] the grids need for the layers' shifts. */
typedef struct {
    int x, y, n_layers;
} turb__flow_extra;

typedef struct turb__flow {
    turb__layer_set layers; /* with the layers' correlation models (theory) */
    int n;
    double boiling, frame_rate;
    int64_t T[TURB_FLOW_MAX_LAYERS]; /* crossfade period [frames]; 0: one screen for ever */
    int wrap_limited[TURB_FLOW_MAX_LAYERS];
    double *P_hi[TURB_FLOW_MAX_LAYERS], *P_lo[TURB_FLOW_MAX_LAYERS], *wP[TURB_FLOW_MAX_LAYERS];
    /* device (flow_device.c) */
    cl_mem f_hi, f_lo, f_w;    /* per-layer filters sigma P^(1/2), float4 */
    cl_mem s_hi, s_lo, s_w;    /* screens [layer][3 slots][cell], float4 (X, Y complex) */
    cl_mem z;                  /* noise scratch */
    cl_mem lay;                /* per pair [layer][frame]: (slot A, slot B, weight A, weight B) */
    cl_mem rx_hi, ry_hi, rx_lo, ry_lo, rx_w, ry_w; /* per pair ramps [layer][frame][index] */
    cl_kernel k_noise, k_screen, k_combine, k_screen_r1, k_combine_r1, k_noise2;
    int r1_hi; /* the pixel grid's screens are rank one (no alias folded) */
    int64_t slot_epoch[TURB_FLOW_MAX_LAYERS][3];
    uint64_t slot_seed[TURB_FLOW_MAX_LAYERS][3];
    float *host_rx, *host_ry; /* ramp staging */
    char report[512];
} turb__flow;

/* 1 (and *fx) when env's options ask for frozen flow, else 0. */
int turb__flow_extra_of(const turb__method_env *env, turb__flow_extra *fx);
/* The layers of env's options; *out = NULL without wind. */
turb_status turb__flow_create(const turb__method_env *env, turb__flow **out);
void turb__flow_take_spectra(turb__flow *f, int j, double **P_hi, double **P_lo, double **wP);
void turb__flow_free(turb__flow *f);
/* Epoch length of frame t's screens: screen e of layer j is weighted by
 * cos(pi (t - e T) / (2 T)) for |t - e T| < T. */
void turb__flow_weights(const turb__flow *f, int j, int64_t t, int64_t *e0, double *wA, double *wB);
/* The crossfade's covariance weight sum_e w_e(t) w_e(t + tau) averaged over t. */
double turb__flow_envelope(const turb__flow *f, int j, int64_t tau);

#endif
