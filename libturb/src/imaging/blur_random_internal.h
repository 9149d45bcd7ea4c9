/* Internals of blur = TURB_BLUR_RANDOM shared by blur_random.c (model, plan, device)
 * and blur_random_psf.c (host phase screens and PSFs per frame). */
#ifndef TURB_BLUR_RANDOM_INTERNAL_H
#define TURB_BLUR_RANDOM_INTERNAL_H

#include "imaging/blur_random.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <pthread.h>
#include <unistd.h>

#include "core/launch.h"
#include "imaging/crossfade.h"
#include "synthesis/spectral.h"
#include "physics/psf_scales.h"

#define K_PHI 2.9143807774650979
#define C_688 6.8838771822938116
#define I_KOL 1.1183344003203788

#define RB_LAYERS 4             /* screens shared by the patches (no wind) */
#define RB_MAX_LAYERS 16        /* with wind: the flow's layers (TURB_FLOW_MAX_LAYERS) */
#define RB_MAX_SUPPORT 64       /* PSF side cap [px] (cost: M^2 taps per pixel) */
#define RB_SUPPORT_MASS 0.98    /* the support holds this share of the mean PSF (~1 % per axis, as blur mean's pad) */
#define RB_MAX_FFT 1024         /* pupil-field grid cap */
#define RB_MAX_SCREEN 1024      /* layer screen cap; above, independent patch screens */
#define RB_MAX_PATCHES 289      /* 17 x 17 */
#define RB_MAX_KEYED_PATCHES 576 /* 24 x 24: the physical grid with layer-keyed screens (blur_random_keyed.c) */
#define RB_MIN_SPACING 16.0     /* px */
#define RB_MAX_THREADS 8
#define RB_STREAM_TAG 0x426C7572ull /* "Blur": Philox stream = TAG << 32 ^ frame index */
#define RB_WIND_TAG 0x426C5769ull   /* "BlWi": with wind, stream = TAG << 32 ^ epoch */

typedef struct {
    uint64_t seed, stream, block;
    double v[4];
    int pos;
} rng;

typedef struct {
    int n;
    double *tw; /* cos, sin of -2 pi k / n, k < n/2 */
} fft_table;

/* ------------------------------------------------------------------ state */

/* Phase PSD in cycles/m: Phi(f) = KOL_PSD r0^(-5/3) f^(-11/3), KOL_PSD = 6.88 / (4 pi I) (2 pi)^(-5/3)
 * = 0.0229 (from D(r) = 2 \int Phi (1 - J0(2 pi f r)) d^2f = 6.88 (r / r0)^(5/3); Schmidt's 0.023). */
#define KOL_PSD (C_688 / (4 * TURB_PI * I_KOL) * 0.04674123890012138)

typedef struct {
    int side;            /* screen side (power of 2) */
    double dx;           /* sample spacing [m] */
    double *amp;         /* side x side: sqrt(PSD) df of each Fourier cell (0 at DC) */
    double sh[3][9];     /* subharmonic amplitudes, level p = 1..3, (a, b) = (i % 3 - 1, i / 3 - 1) */
    int used;            /* the footprints lie in [0, used)^2: subharmonics are added there only */
    fft_table tab;
    double r0[2];        /* per real screen (re, im) [m]: layer r0_j */
    int layer[2];        /* which layer each part feeds (-1: unused) */
    double *kern;        /* keyed screens (blur_random_keyed.c): the kernel's spectrum, side x side */
} screen_spec;

/* With wind: one complex screen (two layers) of one epoch, FFT part and its subharmonic
 * coefficients (cr, ci), a pure function of (seed, unit, epoch) (blur_random_flow.c). */
typedef struct {
    int valid;
    uint64_t seed;
    int64_t epoch;
    double *z;           /* side x side complex */
    double sh[3][9][2];
} rb_slot;

typedef struct turb__rb_device turb__rb_device; /* blur_random_device.c */

typedef struct {
    double *work, *col, *phase, *tmp, *scr; /* field grid, FFT column, pupil phase, M x M, own screen (mode B) */
    double *wbuf;                           /* with wind: 12 B (read indices and subharmonic rows) */
} rb_thread;

struct turb__blur_random {
    turb_context *ctx;
    turb_blur_random_info info;
    turb_params p;
    turb_optics op;
    int H, W, M, N, B, s, P; /* support, fft grid, pupil box, lag step, patches */
    int lagmax;
    int *lagcols, nlagcols;  /* the field grid's columns holding lags s k, |s k| < B */
    double r0, dx;
    unsigned char *mask;     /* B x B */
    int np;                  /* pupil samples */
    double sx2, sy2;         /* sum X^2, sum Y^2 over the pupil (sample units) */
    double *corr;            /* M x M correction C(k), k wrapped */
    double tail;
    /* screens */
    int nl;                  /* layers (0: independent patch screens) */
    double t[RB_MAX_LAYERS]; /* xi / (1 - xi) per layer */
    int n_screens;
    screen_spec scr[RB_MAX_LAYERS];
    int *off;                /* per patch, per layer: (oy, ox) sample offsets */
    fft_table tabN, tabM;
    double *scrbuf;          /* the layered screens (mode A) */
    int nt;                  /* threads for the patches */
    rb_thread tb[RB_MAX_THREADS];
    float *psf_host;
    cl_mem dev_psf, scratch, pad;
    size_t scratch_bytes, pad_bytes;
    cl_kernel k_pad_c, k_fixed_c; /* built for kc channels */
    int kc;
    char report[768];
    /* with wind (blur_random_flow.c): the screens move with the flow's layers */
    int wind;                    /* 1: opts.wind set and a phase to move */
    int keyed;                   /* with wind, independent patch screens: position-keyed (blur_random_keyed.c) */
    int wl;                      /* the flow's layers (one phase layer each) */
    double scale[RB_MAX_LAYERS]; /* amplitude factor (share_j n_L)^(1/2) against the screens' r0 */
    double d[RB_MAX_LAYERS][2];  /* the layer's own motion per frame (y, x) [pupil samples] */
    double f[RB_MAX_LAYERS];     /* pupil units per metre of the layer's motion (blur_random_flow.c) */
    double vx[RB_MAX_LAYERS], vy[RB_MAX_LAYERS], xi_a[RB_MAX_LAYERS], xi_b[RB_MAX_LAYERS];
    double boiling, frame_rate;
    int64_t T[RB_MAX_LAYERS / 2]; /* per complex screen: frames per epoch (0: one screen for ever) */
    int wrap_limited[RB_MAX_LAYERS / 2];
    rb_slot slot[RB_MAX_LAYERS / 2][2]; /* layered screens: the cached epochs */
    /* spatial layout (blur_subpixel.c): the scales, and for TURB_BLUR_LAYOUT_POOLED the
     * lattice, the mean PSF (M x M, the taps' layout) and its kernel */
    turb_psf_scales scales;
    turb_blur_layout layout;
    double cell, shrink;
    cl_mem dev_mean;
    cl_kernel k_pool_c;
    int kpc;
    /* the PSFs made on the device (blur_random_device.c); NULL: on the host */
    turb__rb_device *dev;
    turb_blur_phases phases_at; /* opts.blur_phases: where the phases are made (blur_random_device.c) */
    float *raw_out; /* set: patch_psf also writes the raw phases there (P x B x B) */
    /* convolution by a PSF basis (blur_basis.c); NULL: the direct sum */
    struct rb_basis *basis;
    /* convolution by per-patch FFT tiles (blur_tiles.c); NULL: none planned */
    struct rb_tiles *tiles;
    /* with an exposure (blur_random_exposure.c): a frame's PSFs are the mean over Kx times
     * index + (k + 1/2) Ex / Kx (Kx = 0: the frame's own time) */
    int Kx;
    double Ex;
    double *psf_sum;
    float *psf_one;
    cl_mem dev_psf_sum;
    cl_kernel k_psf_mean;
    char xreport[256];
};

/* blur_random_rng.c */
void turb__rb_rng_init(rng *g, uint64_t seed, uint64_t stream, uint32_t unit);
double turb__rb_gauss(rng *g);
/* The four normals of Philox block (c0, c1, c2, c3) under key seed (Box-Muller as turb__rb_gauss). */
void turb__rb_normals4(uint64_t seed, uint32_t c0, uint32_t c1, uint32_t c2, uint32_t c3, double v[4]);
int turb__rb_tab_init(fft_table *t, int n);
void turb__rb_fft2(double *a, int n, const fft_table *t, int sign, double *col);
/* n x n complex, rows < rows then (the listed) columns; see blur_random_rng.c. */
void turb__rb_fft2_part(double *a, int n, const fft_table *t, int sign, double *col, int rows, const int *cols,
                        int ncols);
int turb__rb_pow2_at_least(int n);
/* The layers' whole-sample shift round(d (t + u)) at time t + u, shared by the host and device phases
 * (with wind; their epochs: imaging/crossfade.h). */
int64_t turb__rb_shift(double d, int64_t t, double u);

/* blur_random_psf.c */
/* The PSFs (and, with raw, the pupil phases) of frame (seed, index) at time index + u (u = 0: the
 * frame's own; u > 0 only with wind: an exposure's sub-frame), threads over the patches. */
turb_status turb__rb_frame_psfs(turb__blur_random *r, uint64_t seed, int64_t index, double u, int raw, float *psfs,
                                float *phases);

/* One patch thread's work buffers (blur_random.c allocates them, blur_random_memory.c counts them), once
 * the screens are sized (info.screen_side): the field grid, an FFT column, the pupil phase, an M x M
 * grid, a screen of its own where the patches do not share layered screens; the wind's read buffer
 * (12 B doubles) is not in this count. */
static inline size_t turb__rb_thread_bytes(const turb__blur_random *r)
{
    size_t side = (size_t)r->info.screen_side, N = (size_t)r->N, big = side > N ? side : N;
    int own = (!r->nl || r->keyed) && r->n_screens;
    return sizeof(double) * (2 * N * N + 2 * big + (size_t)r->B * r->B + 2 * (size_t)r->M * r->M +
                             (own ? 2 * side * side : 0));
}

/* blur_random_device.c: the PSFs on the device. create: r->dev, or TURB_ERR_UNSUPPORTED (nothing
 * made, no error set) with the reason in why; psfs: frame (seed, index)'s PSFs into r->dev_psf
 * (queued), and, if not NULL, its phases (raw or not) from the same host pass; describe: the grids for the report. */
turb_status turb__rbd_create(turb__blur_random *r, char *why, size_t why_size);
turb_status turb__rbd_psfs(turb__blur_random *r, uint64_t seed, int64_t index, double u, int raw, float *phases);
void turb__rbd_describe(const turb__rb_device *d, char *buf, size_t n);
/* 1: the phases are made on the device too (blur_phase_device.c), psfs reads them back for the caller. */
int turb__rbd_device_phases(const turb__rb_device *d);
void turb__rbd_destroy(turb__rb_device *d);
/* Bytes of the device PSFs' buffers (their phases' too; 0 for NULL). */
size_t turb__rbd_bytes(const turb__blur_random *r, const turb__rb_device *d);

/* blur_random_exposure.c: a frame's PSFs (the exposure's mean where Kx > 0) into r->dev_psf (device,
 * queued) or psfs (the host's double path); sample: turb__blur_random_sample of an exposed plan. */
turb_status turb__rbx_device(turb__blur_random *r, uint64_t seed, int64_t index);
turb_status turb__rbx_host(turb__blur_random *r, uint64_t seed, int64_t index, float *psfs);
turb_status turb__rbx_sample(turb__blur_random *r, uint64_t seed, int64_t index, int raw, float *psfs, float *phases);
void turb__rbx_free(turb__blur_random *r);

/* blur_random_flow.c (with wind) */
/* Layers from the flow's cut of the path (turb_layers with o's wind): t_j, shares, motion. */
turb_status turb__rbf_layers(turb__blur_random *r, const turb_opts *o);
/* d_j: each layer's own motion per frame in pupil samples, once dx is known. */
void turb__rbf_motion(turb__blur_random *r);
/* The screens' lives from their sides and the layers' motion; slots for layered screens. */
turb_status turb__rbf_lives(turb__blur_random *r);
/* Time index + u: the layered screens' epochs in the slots (drawn if not there). */
void turb__rbf_frame(turb__blur_random *r, uint64_t seed, int64_t index, double u);
/* Patch pi's raw phase (B x B) at time index + u, with thread t's buffers (scr, col, wbuf). */
void turb__rbf_phase(turb__blur_random *r, rb_thread *t, uint64_t seed, int64_t index, double u, int pi, double *ph);
void turb__rbf_free(turb__blur_random *r);
/* "; screens move with ..." for the report. */
void turb__rbf_report(const turb__blur_random *r, char *buf, size_t n);
/* blur_random_keyed.c (with wind, independent patch screens): the screen side G for a pupil box B;
 * setup turns the screens' periodic amplitudes into the kernel (after blur_random.c fills them);
 * phase adds patch pi's layers at frame index to ph (B x B). */
int turb__rbk_side(int B);
turb_status turb__rbk_setup(turb__blur_random *r);
/* Without wind, where the layered screens would exceed RB_MAX_SCREEN: the RB_LAYERS layers (r->t set)
 * as position-keyed screens shared by the patches, read at each patch's footprint offset. */
turb_status turb__rbk_layers(turb__blur_random *r);
void turb__rbk_phase(turb__blur_random *r, rb_thread *t, uint64_t seed, int64_t index, double u, int pi, double *ph);
/* blur_subpixel.c: TURB_BLUR_LAYOUT_POOLED. setup: the lattice from r->scales and the mean PSF
 * on the device (after the support M is known); launch: the blend of frame (seed, index) from
 * r->pad into out; keys: the frame's hash keys k[2] and lattice offset off[2] (y, x) in [0, 1). */
turb_status turb__rb_pooled_setup(turb__blur_random *r);
turb_status turb__rb_pooled_launch(turb__blur_random *r, uint64_t seed, int64_t index, int channels, cl_mem out);
void turb__rb_pooled_keys(uint64_t seed, int64_t index, uint32_t k[2], double off[2]);
void turb__rb_pooled_release(turb__blur_random *r);
/* The layout's sentence of the report (pooled or patches; design: the patch grid's intended spacing,
 * half the pixel decorrelation length) into out. */
void turb__rb_layout_report(const turb__blur_random *r, double design, char *out, size_t n);
/* blur_basis.c: the convolution by a low-rank PSF basis. setup (after the layout's setup): tol > 0
 * makes the basis state (how: the cost model's choice, or the basis always) and appends to the
 * report (tol <= 0: nothing); launch: frame (seed, index)
 * from r->psf_host into out, *used = 0 where the direct sum must run instead. */
turb_status turb__rb_basis_setup(turb__blur_random *r, double tol, turb_blur_convolution how, char *report,
                                 size_t report_size);
turb_status turb__rb_basis_launch(turb__blur_random *r, uint64_t seed, int64_t index, cl_mem frame, int channels,
                                  cl_mem out, int *used);
void turb__rb_basis_release(turb__blur_random *r);
/* The basis's buffers for `channels` channels (0 where none is planned). */
void turb__rb_basis_bytes(const turb__blur_random *r, int channels, size_t *device, size_t *host);
/* blur_tiles.c: the direct sum's operator by per-patch FFT tiles (patch layout). setup (before the
 * basis's): how AUTO plans them where the cost model finds them cheaper, TILES always (DIRECT,
 * BASIS: nothing), appending to the report; launch: frame from r->dev_psf into out, *used = 0
 * where they do not run for this channel count; cost: the model's flops (INFINITY: not planned);
 * cost_direct: the direct sum's. */
turb_status turb__rb_tiles_setup(turb__blur_random *r, turb_blur_convolution how, char *report, size_t report_size);
turb_status turb__rb_tiles_launch(turb__blur_random *r, cl_mem frame, int channels, cl_mem out, int *used);
double turb__rb_tiles_cost(const turb__blur_random *r, int C);
double turb__rb_cost_direct(const turb__blur_random *r, int C);
void turb__rb_tiles_release(turb__blur_random *r);
/* Device bytes of the tiles' buffers (0 where none are planned). */
size_t turb__rb_tiles_bytes(const turb__blur_random *r);

#endif
