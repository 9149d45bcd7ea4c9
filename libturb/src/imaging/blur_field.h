/* blur = random with opts.blur_model = TURB_BLUR_MODEL_FIELD (blur_field.c; docs/blur.md "The
 * breathing field"): K(x, t) = Kbar + c(x, t) psi. blur.c makes the two mirror convolutions (Kbar
 * and psi, its own DCT or padded path); this file designs c and applies it. */
#ifndef TURB_BLUR_FIELD_H
#define TURB_BLUR_FIELD_H

#include "core/context.h"
#include "physics/physics.h"

typedef struct turb__blur_field turb__blur_field;

/* psi's OTF at a frequency where Kbar's is T with the diffraction factor diff: T ln(T / diff)
 * (0 where T = 0), the derivative of exp((1 + e) l) diff at e = 0, l = ln(T / diff) <= 0. */
double turb__blur_field_psi(double T, double diff);
/* The DCT path's band limit (blur.c) widened to the columns where the psi table (the layout of
 * blur.c's dct tables) holds a factor >= cut. */
int turb__blur_field_band(const float *psi, int W, int H, int band_x, double cut);
/* Which model renders blur random for options o (info: the plan's optics and scales): o->blur_model,
 * with TURB_BLUR_MODEL_AUTO resolved (FIELD in the sub-pixel regime where the field's options allow,
 * else PHYSICAL; PHYSICAL where info->blur is not random); into why: pre (the blur's reason), then for
 * blur random "; " and the model's reason. */
turb_blur_model turb__blur_field_choose(const turb_opts *o, const turb_blur_info *info, const char *pre, char *why,
                                        size_t n);
/* The design for derived params p, optics op and the plan's options (wind, n_layers, geometry,
 * boiling) at height x width; fills info->field (and the gain from the band's T and psi), the
 * report sentence into rep. */
turb_status turb__blur_field_create(turb_context *ctx, const turb_params *p, const turb_optics *op,
                                    const turb_opts *o, int height, int width, turb_blur_info *info,
                                    turb__blur_field **out, char *rep, size_t n);
void turb__blur_field_destroy(turb__blur_field *f);

/* ---- the field in time (blur_field_drift.c) ---- */
#define TURB__FIELD_MAX_LAYERS 16
/* The DTFT grid of the kernels' design (> 2 x their 32 px lag table: no aliasing), also the drift's. */
#define TURB__FIELD_DESIGN 128
/* The time lags [frames] c's design matches to the second-order theory (1: exactly, by the drift). */
#define TURB__FIELD_LAGS 4
/* The field grid (gy x gx) and the epoch length T [frames] for drifts (px/frame) of n layers: G >= H + 2R
 * leaves the image no wrap-around covariance, and 2 T |drift| <= G - H - 2R - 1 keeps what left the window
 * from coming back while an epoch lives; the room for the drift is bounded (faster drifts: shorter T). */
void turb__blur_field_grid(int height, int width, int R, int n, int wind, const double (*drift)[2], int *gy, int *gx,
                           int *T);
typedef struct {
    double frac;   /* c's layers drift at frac times the flow layers' shifts */
    int derived;   /* frac was set from the theory (else 1/kappa: the theory does not apply) */
    int clamped;   /* the theory decorrelates faster than frac = 1 gives */
    int redraw;    /* the theory's correlation is below 0.01: c is redrawn every frame (epochs of 1, frac 0) */
    int T;         /* the epoch length [frames] chosen with frac (<= the grid's room); 0: the grid's room */
    double theory_lags[TURB__FIELD_LAGS]; /* the second-order theory 1 .. TURB__FIELD_LAGS frames later (NaN: not
                                             derived); [0] set the drift */
    double design_lags[TURB__FIELD_LAGS]; /* c's design there, drift and crossfade (NaN where T = 0) */
} turb__field_drift;
/* The crossfade's part of c's correlation tau frames apart for epochs of T frames, averaged over the phase. */
double turb__blur_field_crossfade(int T, int tau);
/* With wind: the drift for n layers L with shares share and cut kernels hk ((2R + 1)^2 each, renormalised) at
 * height x width; kappa the fallback 1/kappa. */
turb_status turb__blur_field_drift(turb_context *ctx, const turb_params *p, const turb_opts *o, int n,
                                   const turb_layer *L, const double *share, const double *hk, int R, int height,
                                   int width, double kappa, turb__field_drift *out);
/* With wind and K > 1: c of frame t is the mean of c(t + (k + 1/2) E / K) over the K sub-frames (E frames,
 * the plan's exposure), for the frames and for turb__blur_field_sample. */
turb_status turb__blur_field_set_exposure(turb__blur_field *f, int K, double E);
/* frame (Kbar * I, in place) += c(seed, index) (psi * I). Enqueued, no wait. */
turb_status turb__blur_field_enqueue(turb__blur_field *f, uint64_t seed, int64_t index, cl_mem frame, cl_mem psi,
                                     int channels);
/* The host's c of frame index (height x width, float32): the device's field for tests and the
 * design checks (turb_plan_blur_field). */
turb_status turb__blur_field_sample(turb__blur_field *f, uint64_t seed, int64_t index, float *out);

#endif
