/*
 * libturb — physically consistent turbulence-induced image distortion.
 *
 * Implements Schwartzman, Alterman, Zamir, Schechner, "Turbulence-Induced 2D
 * Correlated Image Distortion", ICCP 2017 (referred to as "the paper"; equation
 * numbers below are the paper's).
 *
 * Conventions
 *   - All physical inputs are SI units (metres, m^-2/3 for Cn^2).
 *   - Every function returns a turb_status; 0 (TURB_OK) is success. On failure a
 *     thread-local message naming the offending parameter and its valid range is
 *     available from turb_last_error().
 *   - Destroy functions accept NULL.
 *
 * Thread safety
 *   - Pure physics functions (turb_gamma, turb_correlation, turb_params_derive,
 *     turb_spectrum) are reentrant and may be called from any thread.
 *   - The last-error message is thread-local.
 *   - A turb_context may be shared between threads; its program cache is
 *     protected by a mutex.
 *   - A turb_plan may be used from several threads: its per-frame calls
 *     (field, render, stream, *_cl) take the plan's mutex and serialise.
 *     Plans on one context run their frames concurrently only as far as the
 *     context's single in-order queue allows.
 */
#ifndef TURB_H
#define TURB_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* TURB_VERSION_MAJOR, _MINOR, _PATCH, _STRING: generated from CMake's project()
 * version (the one version source; cmake/turb_version.h.in). 0.2.0 grew
 * turb_plan_info and turb_opts at their ends; 0.3.0 grows them again and adds
 * turb_context_opts: rebuild callers (the soname, libturb.so.0.3, says so). */
#include "turb_version.h"
#define TURB_VERSION_NUMBER (TURB_VERSION_MAJOR * 10000 + TURB_VERSION_MINOR * 100 + TURB_VERSION_PATCH)

#if defined(_WIN32)
#if defined(TURB_BUILDING_LIBRARY) /* set by CMakeLists.txt for libturb's own sources */
#define TURB_API __declspec(dllexport)
#else
#define TURB_API __declspec(dllimport)
#endif
#else
#define TURB_API __attribute__((visibility("default")))
#endif

/* Status codes. The numeric values are pinned: they never change between
 * releases and new codes are only appended. */
typedef enum turb_status {
    TURB_OK = 0,
    TURB_ERR_INVALID_ARG = 1,     /* an argument is NULL, NaN, Inf or out of range */
    TURB_ERR_NO_MEMORY = 2,       /* host allocation failed */
    TURB_ERR_NO_DEVICE = 3,       /* no OpenCL platform/device matches the request */
    TURB_ERR_OPENCL = 4,          /* an OpenCL call failed */
    TURB_ERR_BUILD = 5,           /* an OpenCL program failed to compile (log in message) */
    TURB_ERR_FFT = 6,             /* the FFT backend (clFFT or FFTW) failed */
    TURB_ERR_NUMERIC = 7,         /* a numerical method did not reach its tolerance */
    TURB_ERR_IO = 8,              /* a file could not be read or written */
    TURB_ERR_TOO_LARGE = 9,       /* the request exceeds device or host limits */
    TURB_ERR_UNSUPPORTED = 10,    /* valid request that this build cannot serve */
    TURB_ERR_INTERNAL = 11        /* a bug in libturb; please report */
} turb_status;
/* The largest status value of this version (codes are 0..TURB_STATUS_MAX). */
#define TURB_STATUS_MAX TURB_ERR_INTERNAL

/* A short, static description of a status code (never NULL). */
TURB_API const char *turb_strerror(turb_status status);
/* The message of the last failed call on this thread ("" if none). */
TURB_API const char *turb_last_error(void);

/* Runtime version: "MAJOR.MINOR.PATCH" and TURB_VERSION_NUMBER. */
TURB_API const char *turb_version_string(void);
TURB_API int turb_version_number(void);

/* Handles, declared once here so that every group below may name them. */
typedef struct turb_context turb_context;
typedef struct turb_plan turb_plan;

/* ========================================================================
 * Context and devices
 * ====================================================================== */
/* ------------------------------------------------------------------------
 * OpenCL context
 * ---------------------------------------------------------------------- */
typedef struct turb_context turb_context;

/* device: NULL or "" = the TURB_DEVICE environment variable if set, else the
 * first CPU device (PoCL's by default), else the first device of any type;
 * "P:D" = platform index P, device index D; otherwise a case-insensitive
 * substring of "platform name / device name". The other options at their
 * defaults (turb_context_opts_default). */
TURB_API turb_status turb_context_create(const char *device, turb_context **out);

/* Context options (turb_context_create_opts), FINUFFT-style: fill them with
 * turb_context_opts_default, then set what you need. A field left at its
 * default takes the environment variable named, read once per process (the
 * one table of them: libturb/src/core/env.c), else the value given. */
typedef struct turb_context_opts {
    const char *device;     /* as turb_context_create's; NULL (default): $TURB_DEVICE, else the first CPU device */
    const char *fft;        /* "auto", "clfft" or "fftw" (see turb_context_set_fft); NULL (default): $TURB_FFT,
                               else "auto" */
    int fftw_threads;       /* threads of each FFTW transform, 1..64; 0 (default): $TURB_FFTW_THREADS, else the
                               online CPUs (the frames do not depend on it) */
    int zero_copy;          /* 1: CPU devices render frames straight into the caller's memory, 0: through a
                               read; -1 (default): $TURB_ZERO_COPY (0 turns it off), else 1. Same bytes */
    int blur_threads;       /* host threads making blur="random" PSFs, 1..64; 0 (default): $TURB_BLUR_THREADS,
                               else the online CPUs (the frames do not depend on it) */
    const char *kernel_dir; /* read kernels/<name>.cl from this folder instead of the embedded copies (kernel
                               development); NULL (default): $TURB_KERNEL_DIR, else the embedded sources */
    /* FFTW's planner is not thread-safe: every FFTW plan creation and
     * destruction of this context holds this lock (FINUFFT's fftw_lock_fun).
     * NULL (default): libturb's own process-wide mutex. Set both to share one
     * lock with the caller's own FFTW planning. */
    void (*fftw_lock)(void *data);
    void (*fftw_unlock)(void *data);
    void *fftw_lock_data;
} turb_context_opts;

/* The defaults above; opts may not be NULL. */
TURB_API void turb_context_opts_default(turb_context_opts *opts);
/* A context with these options (NULL: the defaults). The strings are copied.
 * Errors: TURB_ERR_INVALID_ARG naming the field and its range, and those of
 * turb_context_create and turb_context_set_fft. */
TURB_API turb_status turb_context_create_opts(const turb_context_opts *opts, turb_context **out);
TURB_API void turb_context_destroy(turb_context *ctx);
/* "platform / device" name of the selected device. */
TURB_API const char *turb_context_device_name(const turb_context *ctx);
/* Number of OpenCL programs built so far (for cache tests). */
TURB_API int turb_context_programs_built(const turb_context *ctx);

/* Interop with the caller's OpenCL objects (e.g. pyopencl). Handles are
 * passed as void* so this header does not need CL/cl.h: a cl_context, the
 * cl_device_id to use in it, and a cl_command_queue on that device. libturb
 * retains them (and releases them in turb_context_destroy) and enqueues all
 * its work on that queue, in order with the caller's. */
TURB_API turb_status turb_context_from_cl(void *cl_context, void *cl_device, void *cl_queue,
                                          turb_context **out);
/* The context's OpenCL handles (not retained for the caller). Any may be NULL. */
TURB_API turb_status turb_context_get_cl(const turb_context *ctx, void **cl_context, void **cl_device,
                                         void **cl_queue);

/* List devices as "P:D platform / device (type)" lines into buf. */
TURB_API turb_status turb_list_devices(char *buf, size_t buf_size);

/* Fill out[0..n) with standard normal float32 values on the device: value i
 * is a pure function of (seed, stream, i) (Philox4x32-10 counter-based
 * generator, Box-Muller transform; see kernels/noise.cl). */
TURB_API turb_status turb_gaussian_noise(turb_context *ctx, uint64_t seed, uint64_t stream, size_t n,
                                         float *out);

/* ==== FFT backend choice (fft.c) ==================================== */
/* Which FFT library serves ctx's frame and plan-time transforms:
 *   "auto"  (default) FFTW on a CPU device when this libturb was built with
 *           -DTURB_WITH_FFTW=ON, clFFT otherwise (GPU devices always clFFT);
 *   "clfft" clFFT on the device (the bits of builds without FFTW);
 *   "fftw"  FFTW on the host, zero copy through the CPU device's memory.
 * Without this call $TURB_FFT (same values) decides, else "auto". The choice is
 * fixed at the context's first plan or at this call, so call it right after
 * turb_context_create; a later call naming another backend fails. Frames
 * differ in their low bits between backends (rounding, and the planner may
 * choose other grid sides from each backend's cost table); each backend is
 * bit-reproducible run to run. A host backend that fails at planning hands the
 * context to clFFT with a one-line notice on stderr.
 * Errors: TURB_ERR_INVALID_ARG (unknown name, or another backend already in
 * use), TURB_ERR_UNSUPPORTED ("fftw" on a build without FFTW or a non-CPU
 * device). Name in use (or that the first plan will use): "clFFT" or "FFTW". */
TURB_API turb_status turb_context_set_fft(turb_context *ctx, const char *backend);
TURB_API const char *turb_context_fft(const turb_context *ctx);

/* ========================================================================
 * Scene parameters
 * ====================================================================== */
/* ------------------------------------------------------------------------
 * Scene parameters
 * ---------------------------------------------------------------------- */
typedef struct turb_params {
    /* --- inputs (SI) --- */
    double cn2;            /* refractive-index structure constant [m^-2/3], >= 0 */
    double distance;       /* L: path length camera-object [m], > 0 */
    double focal_length;   /* f [m], > 0 */
    double aperture;       /* D [m]; 0 = derive from f_number (D = f / N) */
    double f_number;       /* N; used when aperture == 0 */
    double wavelength;     /* lambda [m], default 550e-9 */
    double pixel_pitch;    /* [m], > 0 */
    double height;         /* h above ground [m]; used when outer_scale == 0 (L0 = 0.4 h) */
    double outer_scale;    /* L0 [m]; 0 = derive from height */
    /* Optional Cn^2 profile along the path (Eq. 13): n samples of Cn^2(L xi) [m^-2/3]
     * at xi_i = i/(n-1), xi measured from the camera. When set, cn2 must be 0.
     * The pointer must stay valid while the params are used; plans copy it. */
    const double *cn2_profile;
    int cn2_profile_len;

    /* --- derived by turb_params_derive() --- */
    double aperture_m;     /* D actually used [m] */
    double outer_scale_m;  /* L0 actually used [m] */
    double cn2_path;       /* Q-weighted path mean of Cn^2 (= cn2 for a constant path) */
    double fresnel_number; /* q, Eq. 2 */
    double gamma;          /* gamma(q), Eq. 3 (corrected) */
    double sigma_aa;       /* AA standard deviation per axis [rad], Eq. 1 */
    double sigma_px;       /* sigma_aa * f / pixel_pitch [px] */
    double theta_d;        /* D / L [rad], Eq. 9 */
    double f_theta_d_px;   /* f theta_D / pixel_pitch [px]: eta = r / f_theta_d_px (Eq. 17) */
    double rho;            /* L0 / D, Eq. 11 */
} turb_params;

/* Sets every input to a documented default: wavelength 550 nm, everything
 * else 0 (which turb_params_derive rejects until the user sets it). */
TURB_API void turb_params_default(turb_params *p);
/* Validates the inputs and fills the derived fields (Eqs. 1, 2, 3, 9, 11). */
TURB_API turb_status turb_params_derive(turb_params *p);
/* The paper's examples: "fig10" (Sec. 4.3), "fig11", "fig12" (Table 1);
 * filled and derived. */
TURB_API turb_status turb_params_preset(const char *name, turb_params *p);

/* Scalar spectrum S(k) of the curl-free distortion field (unit variance per
 * component), k in rad/px: the 2x2 spectral matrix is S(|k|) k k^T / |k|^2 in
 * the convention C(v) = (2 pi)^-2 \int S(k) khat khat^T exp(i k.v) d^2k.
 * S(k) = (4 pi / N0) (f theta_D / k) G(k f theta_D), with
 * G(s) = \int_0^1 w(xi) H(s/m(xi)) / m(xi) dxi, m = 2 xi (1 - xi) (Eq. 12),
 * N0 = \int G ds. Evaluated for constant Cn^2 with rho and f_theta_d_px. */
TURB_API turb_status turb_spectrum(double rho, double f_theta_d_px, size_t n, const double *k,
                                   double *S);

/* ========================================================================
 * Physics queries (host, double precision; reentrant)
 * ====================================================================== */
/* ------------------------------------------------------------------------
 * Physics (host, double precision)
 * ---------------------------------------------------------------------- */

/* Fresnel number q = D / sqrt(lambda L) (Eq. 2). */
TURB_API turb_status turb_fresnel_number(double aperture, double wavelength, double distance,
                                         double *q);

/* AA variance coefficient gamma(q) of Eq. (3), in its corrected reading
 *   gamma(q) = P [3/8 + (6/17) Re X(q)],  P = sqrt(3)/16 Gamma(1/6) Gamma(8/3) (2/beta)^(1/3),
 * X = zeta^(1/6) 2F1(1/6, 17/6; 23/6; 1 - zeta), zeta = j pi (beta q)^2 / 2.
 * The printed Eq. (3) is 8/3 too large for q >> 1 (see README). Valid for q > 0
 * (q = 0 returns the q -> 0 limit 3P/8); relative error <= 1e-12. */
TURB_API turb_status turb_gamma(double q, double *gamma);

/* Correlation functions b_par(eta), b_perp(eta) of Eq. (15) (constant Cn^2)
 * for normalised separation eta >= 0 and normalised outer scale rho > 0.
 * Absolute error <= 1e-8. This call builds the model from scratch (~25 ms); to
 * evaluate many points use turb_correlation_n or a turb_correlation_table. */
TURB_API turb_status turb_correlation(double eta, double rho, double *b_par, double *b_perp);

/* The same for n points eta[i] sharing one rho (the model is built once). */
TURB_API turb_status turb_correlation_n(double rho, size_t n, const double *eta, double *b_par,
                                        double *b_perp);

/* Correlation table: b_par, b_perp of Eq. (13) for a given rho and optional
 * Cn^2 profile along the path, tabulated on [0, eta_max] with an interpolant
 * whose maximum error (measured against direct evaluation at the midpoints of
 * the table cells) is reported by turb_correlation_table_info(). */
typedef struct turb_correlation_table turb_correlation_table;

/* profile: NULL for constant Cn^2 (Eq. 15), else n_profile >= 2 samples of
 * Cn^2(L xi) at xi_i = i/(n_profile-1), xi = distance from the camera / L
 * (Eq. 13); the samples are linearly interpolated and must be >= 0 with a
 * positive Q-weighted mean. tolerance: requested absolute interpolation
 * error (> 0; 1e-7 is typical). */
TURB_API turb_status turb_correlation_table_create(double rho, const double *profile, int n_profile,
                                                   double eta_max, double tolerance,
                                                   turb_correlation_table **out);
TURB_API void turb_correlation_table_destroy(turb_correlation_table *table);
/* Evaluate the interpolant at n points eta[i] in [0, eta_max] (beyond eta_max
 * the large-eta asymptote b_perp = c/eta, b_par = 0 is NOT used: an error). */
TURB_API turb_status turb_correlation_table_eval(const turb_correlation_table *table, size_t n,
                                                 const double *eta, double *b_par, double *b_perp);
typedef struct turb_correlation_table_info {
    double rho;
    double eta_max;
    size_t n_nodes;          /* table size */
    double max_error;        /* measured max |interpolant - direct| over the table */
    double c_inf;            /* b_perp(eta) -> c_inf / eta for large eta */
} turb_correlation_table_info;
TURB_API turb_status turb_correlation_table_info_get(const turb_correlation_table *table,
                                                     turb_correlation_table_info *info);

/* ========================================================================
 * Path geometry and frozen-flow layers (docs/geometry.md, docs/frozen_flow.md)
 * ====================================================================== */
/* Geometry of the two beams in Eq. (13). SPHERICAL: derived from first principles
 * (docs/geometry.md): Bessel argument M = 2 eta xi / (1 - xi), outer scale read on
 * the footprint D (1 - xi). PAPER: Eq. (12) as printed, M = 2 eta xi (1 - xi), and
 * the functions above without a geometry argument (turb_correlation, tables,
 * turb_spectrum) use it, so their values are unchanged. */
typedef enum turb_geometry { TURB_GEOMETRY_SPHERICAL = 0, TURB_GEOMETRY_PAPER = 1 } turb_geometry;

/* b_par, b_perp at n points eta[i] >= 0 for a geometry, rho, optional Cn^2 profile
 * (as for turb_correlation_table_create). Absolute error <= 1e-8. */
TURB_API turb_status turb_correlation_geom(turb_geometry geometry, double rho, const double *profile,
                                           int n_profile, size_t n, const double *eta, double *b_par,
                                           double *b_perp);
/* turb_correlation_table_create for a geometry. */
TURB_API turb_status turb_correlation_table_create_geom(turb_geometry geometry, double rho,
                                                        const double *profile, int n_profile,
                                                        double eta_max, double tolerance,
                                                        turb_correlation_table **out);
/* turb_spectrum for a geometry. */
TURB_API turb_status turb_spectrum_geom(turb_geometry geometry, double rho, double f_theta_d_px, size_t n,
                                        const double *k, double *S);

/* The spherical geometry's model of the layers near the object (docs/geometry.md, "Limit of
 * the model near the object"), where the footprint D (1 - xi) falls below the Fresnel scale
 * r_F = sqrt(lambda L xi (1 - xi)). GEOMETRIC: geometric optics down to the object (the
 * Z-tilt of each layer's footprint; the default). RYTOV: each layer's phase is filtered by
 * first-order wave optics, cos^2(K^2 r_F^2 / 4 pi), K the layer wavenumber: the factor whose
 * path integral gives Eq. (3)'s gamma(q). Either way sigma is Eq. (1)/(3) and b(0) = 1. */
typedef enum turb_near_object { TURB_NEAR_OBJECT_GEOMETRIC = 0, TURB_NEAR_OBJECT_RYTOV = 1 } turb_near_object;

/* turb_correlation_geom(TURB_GEOMETRY_SPHERICAL, ...) with the Rytov filter at the Fresnel
 * number q = D / sqrt(lambda L) (Eq. 2) in [0.05, 1e6], or q = +inf (geometric optics: the
 * same values bit for bit). Absolute error <= 1e-8. */
TURB_API turb_status turb_correlation_rytov(double rho, double q, const double *profile, int n_profile, size_t n,
                                            const double *eta, double *b_par, double *b_perp);
/* turb_correlation_table_create_geom(TURB_GEOMETRY_SPHERICAL, ...) with the Rytov filter at q. */
TURB_API turb_status turb_correlation_table_create_rytov(double rho, double q, const double *profile,
                                                         int n_profile, double eta_max, double tolerance,
                                                         turb_correlation_table **out);
/* turb_spectrum_geom(TURB_GEOMETRY_SPHERICAL, ...) with the Rytov filter at q. */
TURB_API turb_status turb_spectrum_rytov(double rho, double q, double f_theta_d_px, size_t n, const double *k,
                                         double *S);

/* Frozen-flow layers (docs/frozen_flow.md). The path is cut into n_layers intervals
 * [xi_a, xi_b] of equal \int Cn^2 Q dxi (Eq. 13's weight); G(s), and so the spectrum,
 * splits over them exactly. Each layer is one frozen screen that moves with the wind
 * at its centre xi (the variance-weighted mean of xi over the layer). A layer at
 * distance z = xi L from the camera crosses the image at v f / (z p) px/s
 * (spherical geometry; the paper's geometry maps the layer with xi (1 - xi) L instead
 * of xi L, see turb__geom_layer_scale). */
typedef struct turb_layer {
    double xi_a, xi_b;        /* the layer's interval of the path, xi from the camera */
    double xi;                /* variance-weighted centre */
    double share;             /* share of the variance (shares sum to 1) */
    double vx, vy;            /* wind at xi [m/s], scene plane: x right, y down */
    double shift_x, shift_y;  /* image shift of the layer's field [px per frame] */
} turb_layer;

/* wind: n_wind >= 1 samples (xi_i, vx_i, vy_i) as 3 doubles each, xi_i strictly
 * increasing in [0, 1], linearly interpolated (constant beyond the first and last
 * sample); a single sample is a constant wind. frame_rate [Hz] > 0. n_layers in
 * [1, 256]. params are re-derived. out: n_layers entries. */
TURB_API turb_status turb_layers(const turb_params *params, turb_geometry geometry, int n_layers,
                                 const double *wind, int n_wind, double frame_rate, turb_layer *out);

/* Theoretical space-time correlation of the layered frozen-flow field, in units of
 * sigma^2: B(d, tau) = E[e(p, t) e(p + d, t + tau)^T]
 *   = sum_j share_j C_j(d - shift_j tau) exp(-boiling |tau| / frame_rate),
 * C_j(v) = b_perp,j I - (b_perp,j - b_par,j) vhat vhat^T (Eq. 30) with the layer's own
 * b (normalised to 1 at 0) at eta = |v| / f_theta_D. d = (dx[i], dy[i]) [px],
 * tau[i] [frames] (any real). boiling [1/s] >= 0: the rate at which each layer's
 * screen decorrelates in its own frame (eddy lifetime 1/boiling s; 0 = pure frozen
 * flow). B[4 i + (0, 1, 2, 3)] = Bxx, Bxy, Byx, Byy. */
TURB_API turb_status turb_space_time_correlation(const turb_params *params, turb_geometry geometry,
                                                 int n_layers, const double *wind, int n_wind,
                                                 double frame_rate, double boiling, size_t n,
                                                 const double *dx, const double *dy, const double *tau,
                                                 double *B);


/* A plan's frozen-flow layer: the layer, and the lives of its screens. Screen e of a
 * layer's part is weighted cos(pi (t - e T) / (2 T)) in frames |t - e T| < T, so two
 * screens are active at any frame and the variance is exact. The fine part (the pixel
 * grid: short-range covariance) and the coarse part (coarse grid and waves: the
 * long-range tail) have their own T, each set by its own grid's wrap margin. */
typedef struct turb_flow_layer {
    turb_layer layer;
    int64_t epoch_frames;        /* fine part's T [frames]; 0: one screen for ever (no shift, no boiling) */
    int wrap_limited;            /* 1: the pixel grid's wrap margin, not boiling, set it */
    int64_t epoch_frames_coarse; /* coarse part's T [frames] (0: for ever) */
    int wrap_limited_coarse;     /* 1: the coarse grid's wrap margin set it */
    /* 1: the fine part is rigid (boiling 0): a fixed field of the layer's frame, never
     * crossfaded; epoch_frames is then the frames one window of it serves */
    int rigid;
    int reach_px; /* rigid: the px a window reaches beyond each view (the kernel's reach) */
    /* rigid: white noises per layer position, 1 (rank one) or 2 (the pixel grid folds
     * aliases: a rank-two cell power); 0 when not rigid */
    int rigid_noises;
    /* rigid, aliases folded, a wind along an axis or a diagonal: the pairs of alias groups
     * +-m (the aliases n with phase 2 pi m lam t, d = lam (a, b)) moved with their own
     * phase; 0: none. alias_rest: the alias power still moved with its cell's phase
     * (units of sigma^2; its error on the space-time covariance is at most twice that),
     * -1 where the wind is along neither axis nor a diagonal (all lumped). */
    int alias_pairs;
    double alias_rest;
} turb_flow_layer;

/* The n_layers layers of a plan with opts.wind (n >= that; out[0 .. n_layers-1]).
 * TURB_ERR_INVALID_ARG for a plan without wind. */
TURB_API turb_status turb_plan_flow_layers(const turb_plan *plan, int n, turb_flow_layer *out);

/* Space-time covariance of a frozen-flow plan, in units of sigma^2, at n integer lags
 * (lag_x[i], lag_y[i]) [px] (|lag_x| < width, |lag_y| < height) and frame lags dt[i]
 * (|dt| <= 1e9): the covariance of e(p, t) and e(p + lag, t + dt), averaged over the
 * pixels p and over t. realised: exact, from the spectra the plan's layers use (the
 * field is linear in the noise); theory: sum_j share_j [E_c,j C_j + (E_f,j - E_c,j)
 * C_f,j](lag - shift_j dt) with the layers' b (turb_space_time_correlation), C_f,j the
 * continuous covariance of the layer's fine part (Hankel transforms of its spectrum
 * above the split), and E_f,j, E_c,j the crossfade envelopes of the two parts.
 * Either output may be NULL; 4 values per lag (xx, xy, yx, yy). */
TURB_API turb_status turb_plan_space_time_correlation(const turb_plan *plan, size_t n, const int *lag_x,
                                                      const int *lag_y, const int64_t *dt, double *realised,
                                                      double *theory);

/* ------------------------------------------------------------------------
 * Scenes with depth (docs/depth.md): two image points whose scene points lie at
 * different ranges share the layers of the path.
 * ---------------------------------------------------------------------- */
/* Cross-covariance [px^2] of the distortion at two image points r_px[i] pixels apart
 * whose scene points lie at ranges range1[i], range2[i] [m] from the camera:
 * b_par (along the separation) and b_perp (across it); at r = 0 both are the zero-lag
 * covariance. The turbulent path is the scene's, [0, L] with L = params->distance and its
 * Cn^2 or Cn^2 profile; beyond L the air is still. A layer at z < min(R1, R2, L) has the
 * footprint D (1 - z/R_i) for range R_i and the spherical-wave tilt weight (1 - z/R_i); the
 * geometry is the derived one (TURB_GEOMETRY_SPHERICAL), so R1 = R2 = L gives sigma_px^2
 * times turb_correlation_geom(TURB_GEOMETRY_SPHERICAL, ...). Each range carries Eq. (3)'s
 * diffraction factor gamma(q_R) / gamma(q_L), q_R = D / sqrt(lambda R). Ranges must lie in
 * [1e-6 L, 1e6 L] and r_px in [0, 1e5 f theta_D]. A table is built per distinct range pair
 * (0.1-0.5 s on a 2-core CPU); consecutive points with the same pair (in either order) share it. */
TURB_API turb_status turb_depth_covariance(const turb_params *params, size_t n, const double *r_px,
                                           const double *range1, const double *range2, double *b_par,
                                           double *b_perp);

/* The cross-spectrum of the same two fields [px^2 px^2], k in rad/px: the covariance is
 * (2 pi)^-2 \int S12(|k|) khat khat^T exp(i k.v) d^2k (the convention of turb_spectrum), so
 * b_par, b_perp of turb_depth_covariance are (1/4 pi) \int S12 k [J0 -/+ J2](k r) dk, and
 * equal ranges at L give sigma_px^2 turb_spectrum_geom(TURB_GEOMETRY_SPHERICAL, ...).
 * +Inf at k = 0 (the 1/k singularity of the layers at the camera). */
TURB_API turb_status turb_depth_spectrum(const turb_params *params, size_t n, const double *k,
                                         const double *range1, const double *range2, double *S);

/* ------------------------------------------------------------------------
 * Optics of blur: r0, theta0 and transfer functions (optics.c), and the
 * short-exposure blur of rendered frames (blur.c); docs/blur.md.
 * Frequencies nu are in cycles per pixel on the sensor; a frequency nu probes
 * the pupil at the separation r = lambda f |nu| / pixel_pitch.
 * ---------------------------------------------------------------------- */
typedef struct turb_optics {
    double r0;                /* spherical-wave Fried parameter [m]: [0.423 k^2 \int Cn^2 (z/L)^(5/3) dz]^(-3/5),
                                 z from the object (= L (1 - xi)); +Inf for Cn^2 = 0 */
    double d_over_r0;         /* D / r0 */
    double theta0;            /* isoplanatic angle [rad]: [2.91 k^2 \int Cn^2(z) z^(5/3) dz]^(-3/5), z from the
                                 camera (= L xi); +Inf for Cn^2 = 0 */
    double theta0_px;         /* theta0 f / pixel_pitch [px] */
    double lambda_over_r0_px; /* lambda / r0 in pixels (the long-exposure PSF's width scale) */
    double cutoff;            /* diffraction cut-off D pixel_pitch / (lambda f) [cycles/px] */
    double sigma_fried_px;    /* Fried's one-axis Z-tilt sigma (alpha = 1): sqrt(0.174 lambda^2 D^(-1/3) r0^(-5/3)) f/pitch */
    double sigma_px;          /* the library's one-axis tilt sigma (Eq. 1, = turb_params.sigma_px) */
} turb_optics;

/* Validates and derives params (as turb_params_derive, on a copy) and fills out. Reentrant. */
TURB_API turb_status turb_optics_derive(const turb_params *params, turb_optics *out);

typedef enum turb_mtf_kind {
    TURB_MTF_LONG = 0,        /* long exposure: exp(-D(r)/2) x diffraction */
    TURB_MTF_SHORT = 1,       /* mean tilt-removed: min(1, LE_atm / exp(-2 pi^2 sigma_px^2 nu^2)) x diffraction
                                 (blur + the library's tilt jitter = the long exposure) */
    TURB_MTF_DIFFRACTION = 2, /* clear circular aperture */
    TURB_MTF_PIXEL = 3,       /* 100 % fill square pixel: sinc(nu_x) sinc(nu_y) */
    TURB_MTF_FRIED_NEAR = 4,  /* Fried's short exposure, alpha = 1, x diffraction (for comparison) */
    TURB_MTF_FRIED_FAR = 5    /* the same with alpha = 1/2 */
} turb_mtf_kind;

typedef enum turb_atmosphere {
    TURB_ATM_KOLMOGOROV = 0,  /* D(r) = 6.88 (r/r0)^(5/3) */
    TURB_ATM_VON_KARMAN = 1   /* spectrum (kappa^2 + 1/L0^2)^(-11/6) with the scene's L0 (outer_scale_m, the
                                 paper's convention): D(r) = (6.88/1.1183) r0^(-5/3) L0^(5/3) g(r/L0); LONG only */
} turb_atmosphere;

/* Transfer function `kind` at n frequencies (nu_x[i], nu_y[i]) [cycles/px]; nu_y may be
 * NULL (= 0). All kinds are real and even; all but PIXEL are radial. Frequencies must be
 * finite; SHORT and FRIED_* need TURB_ATM_KOLMOGOROV. Reentrant. */
TURB_API turb_status turb_mtf(const turb_params *params, turb_mtf_kind kind, turb_atmosphere model, size_t n,
                              const double *nu_x, const double *nu_y, double *out);

/* ========================================================================
 * Options, plans and frames
 * ====================================================================== */
/* ------------------------------------------------------------------------
 * Plans: distortion fields for one scene (FINUFFT-style plan / execute / destroy)
 * ---------------------------------------------------------------------- */
typedef enum turb_method {
    /* Two-scale synthesis from the closed-form spectrum S(|k|) khat khat^T of
     * the curl-free field (docs/two_scale.md): high frequencies on the pixel
     * grid (aliasing folded in), the rest on a coarse grid and a direct wave
     * lattice over a much larger domain, interpolated with a cubic B-spline.
     * opts.tolerance picks the configuration; the error reached is measured
     * exactly (info.covariance_error). The default. TURB_METHOD_TWO_SCALE
     * names it for what it is; TURB_METHOD_EXACT is the older name of the same
     * value (its error is measured exactly, not zero). */
    TURB_METHOD_EXACT = 0,
    TURB_METHOD_TWO_SCALE = 0,
    /* The paper's recipe (Secs. 5-6): C(v) of Eqs. 32-33 on the 2U lag grid,
     * Blackman feathering, FFT, the 2x2 square root of Eq. 39 (guarded for
     * det <= 0), normalised to unit variance (step 7). The baseline. */
    TURB_METHOD_PAPER = 1,
    /* The closed-form spectrum on one (grid_factor U) grid, the lowest cells
     * refined into directly synthesised sub-cell waves: errors 0.008-0.015 at
     * the default 2U grid. Kept as the simpler method the two-scale one
     * replaced (benchmarks compare them). */
    TURB_METHOD_SINGLE_GRID = 2
} turb_method;

/* Short-exposure blur applied after the warp (docs/blur.md; the optics block below). */
typedef enum turb_blur {
    TURB_BLUR_NONE = 0,   /* tilt only: the frames of the paper, bit for bit */
    TURB_BLUR_MEAN = 1,   /* the mean short-exposure PSF (spatially invariant), on the device */
    TURB_BLUR_RANDOM = 2, /* per-frame random, spatially varying PSFs (blur_random.c; docs/blur.md) */
    TURB_BLUR_AUTO = 3,   /* the planner chooses (turb_plan_report says why); the default. Never random */
    TURB_BLUR_AUTO_RANDOM = 4 /* as AUTO, and random where the predicted pixel sharpness variance
                                 turb_psf_scales.pixel_sharpness_cv^2 exceeds opts.tolerance (docs/blur.md) */
} turb_blur;

/* Camera sensor after the blur (docs/sensor.md; libturb/src/imaging/sensor.c, kernels/sensor.cl).
 * A rendered value v (linear, 1 = the white of the input image) gives, per pixel and channel,
 *   e  = min(full_well, Poisson(max(v, 0) electrons_per_unit + dark_current exposure_time))
 *   DN = clamp(round(black_level + (e + read_noise z) / gain), 0, 2^adc_bits - 1),  z ~ N(0, 1)
 *   y  = (DN - black_level) gain / electrons_per_unit                (linear, in the input's units)
 * and the frame holds y (TURB_TONE_LINEAR), or the tone curve of clamp(y, 0, 1): sRGB's
 * (IEC 61966-2-1) or y^(1/gamma). The draws are counter-based (Philox keyed by the seed; counter
 * = frame index, pixel and channel), so frame t stays a pure function of (seed, t). */
typedef enum turb_tone {
    TURB_TONE_LINEAR = 0, /* y itself (may leave [0, 1]: read noise below black, clipping above white) */
    TURB_TONE_SRGB = 1,   /* the sRGB transfer function of clamp(y, 0, 1) */
    TURB_TONE_GAMMA = 2   /* clamp(y, 0, 1)^(1 / gamma) */
} turb_tone;

typedef struct turb_sensor {
    int enabled;              /* 0 (the default): no sensor stage, frames bit for bit as before */
    double electrons_per_unit;/* mean photo-electrons at v = 1, > 0 [e-] (default 10000) */
    double full_well;         /* well capacity [e-] >= 1 (default 10000) */
    double gain;              /* conversion gain [e-/DN] > 0 (default 10000/1023: full well = 10-bit white) */
    double read_noise;        /* read noise [e- rms] >= 0 (default 2) */
    double dark_current;      /* [e-/s] >= 0 (default 0) */
    double exposure_time;     /* [s] >= 0, multiplies dark_current only (default 1/30) */
    int adc_bits;             /* 1..24 (default 10); DN are clipped to [0, 2^adc_bits - 1] */
    double black_level;       /* [DN], >= 0 and below 2^adc_bits - 1 (default 0) */
    turb_tone tone;           /* default TURB_TONE_LINEAR */
    double gamma;             /* TURB_TONE_GAMMA: exponent > 0 (default 2.2) */
} turb_sensor;

/* The defaults above (enabled = 0). */
TURB_API void turb_sensor_default(turb_sensor *sensor);
/* TURB_OK if the sensor is valid (only enabled = 0 or 1 is checked while disabled); else
 * TURB_ERR_INVALID_ARG naming the field and its range. turb_plan_create checks the same. */
TURB_API turb_status turb_sensor_check(const turb_sensor *sensor);

/* How blur = TURB_BLUR_RANDOM convolves (docs/blur.md, "Convolution by a PSF basis" and
 * "Convolution by patch tiles"). */
typedef enum turb_blur_convolution {
    TURB_BLUR_CONVOLUTION_AUTO = 0,  /* the cost model: the direct sum, the patch tiles (the same operator,
                                        patch layout) or, with blur_basis_tolerance > 0, the basis */
    TURB_BLUR_CONVOLUTION_BASIS = 1, /* the basis for every frame (blur_basis_tolerance > 0) */
    TURB_BLUR_CONVOLUTION_DIRECT = 2, /* the direct sum for every frame (tolerance ignored) */
    TURB_BLUR_CONVOLUTION_TILES = 3  /* the patch tiles for every frame where the layout is the patch
                                        layout (else the direct sum; tolerance ignored) */
} turb_blur_convolution;

/* Where blur = TURB_BLUR_RANDOM makes the patches' pupil phases (docs/blur.md "Phases on the device"). */
typedef enum turb_blur_phases {
    TURB_BLUR_PHASES_AUTO = 0,  /* kernels where the phase model allows (on a CPU device for screens up to
                                   256^2, where they beat the host's threads, measured); else the host */
    TURB_BLUR_PHASES_HOST = 1,  /* the host's double path, every frame */
    TURB_BLUR_PHASES_DEVICE = 2 /* kernels where the phase model allows (independent patch screens); layered
                                   screens stay on the host */
} turb_blur_phases;

/* What blur = TURB_BLUR_RANDOM renders (docs/blur.md "The breathing field"). */
typedef enum turb_blur_model {
    TURB_BLUR_MODEL_PHYSICAL = 0, /* physical patch PSFs from layered pupil phases */
    TURB_BLUR_MODEL_FIELD = 1,    /* the sub-pixel regime's statistically equivalent per-pixel model: the mean
                                     PSF plus a Gaussian field c(x, t) times its breathing mode psi */
    TURB_BLUR_MODEL_AUTO = 2      /* the default: FIELD where the pixel decorrelation length is <= 2 px and the
                                     options allow it (no boiling, no physical-only option set), else PHYSICAL */
} turb_blur_model;

typedef struct turb_opts {
    turb_method method;     /* default TURB_METHOD_EXACT */
    double tolerance;       /* target largest covariance error over the image's lags,
                               in units of sigma^2 (default 1e-3); reported, see info */
    int grid_factor;        /* paper, single_grid: FFT grid side / image side, 0 = default (2) */
    int refine_cells;       /* single_grid: refine cells with |j| <= refine_cells (default 1; -1 = none) */
    int refine_sub;         /* single_grid: sub-cells per axis of a refined cell (default 3) */
    int measure_error;      /* compute the realised covariance at plan creation (default 1) */
    /* --- 0.2 --- */
    int profile;            /* 1: per-stage frame times to stderr at turb_plan_destroy (default 0;
                               the environment variable TURB_PROFILE overrides: "0" off, else on) */
    turb_blur blur;         /* short-exposure blur after the warp (default TURB_BLUR_AUTO) */
    /* turb_geometry of the correlation model (docs/geometry.md). Default (0.4)
     * TURB_GEOMETRY_SPHERICAL, the derived two-beam geometry; TURB_GEOMETRY_PAPER is
     * Eq. 12 as printed and gives the frames of versions up to 0.3 bit for bit */
    turb_geometry geometry;
    /* Frozen flow (docs/frozen_flow.md). wind == NULL (the default): independent
     * frames, bit for bit as before. Else n_wind samples (xi, vx, vy) as for turb_layers
     * (m/s in the scene plane, x right, y down; copied at plan creation), and frame t of a
     * seed is the field moved by each layer's wind for t frames at frame_rate. Method exact. */
    const double *wind;
    int n_wind;
    double frame_rate;      /* [Hz] (default 30) */
    int n_layers;           /* layers moved separately, 1..16 (0 = default 4) */
    double boiling;         /* [1/s] >= 0: each layer's screens are crossfaded into fresh ones
                               over 2 frame_rate / boiling frames (eddy lifetime 1 / boiling;
                               0 = pure frozen flow, screens renewed only as the grids' wrap
                               margin requires) */
    /* --- hardening --- */
    size_t max_memory;      /* [bytes] refuse a plan whose estimated host or device memory exceeds
                               this (0, the default: only the device's global memory and the
                               machine's physical memory or ulimit -v limit it). The estimate
                               (turb_plan_info.memory_host / memory_device) counts the method's
                               grids, spectra and filters, the field, the realised covariance,
                               the blur grid and per-frame buffers for 4 channels; on a CPU device
                               the device's buffers count as host memory too. Refusal:
                               TURB_ERR_TOO_LARGE with the estimate and the limit, before the
                               large allocations. */
    /* --- camera sensor and colour (docs/sensor.md, docs/colour.md) --- */
    turb_sensor sensor;     /* camera sensor after the blur (default off: enabled = 0) */
    /* Colour (docs/colour.md): NULL (the default) blurs every channel at params.wavelength,
     * bit for bit as before. Else n_wavelengths (1..16) wavelengths [m] in (0, 1e-3], one per
     * channel: frames then have exactly n_wavelengths channels, and channel c is blurred
     * (mean short-exposure PSF and diffraction) at wavelengths[c]. The tilt is shared by all
     * channels: the field is drawn at params.wavelength (the reference). Copied at plan
     * creation. Blur random does not take wavelengths (TURB_ERR_UNSUPPORTED). */
    const double *wavelengths;
    int n_wavelengths;
    /* Exposure time (docs/exposure.md). 0 (the default): instantaneous frames,
     * bit for bit as before. > 0 needs wind: rendered frame t is the mean of the image
     * warped by the moving atmosphere over [t, t + exposure frame_rate] frames, at
     * sub-frames the planner places (turb_plan_info.exposure_subframes); the blur is
     * applied once per frame; exposed frames end before frame 2^40. turb_plan_field stays
     * the instantaneous field of frame t. */
    double exposure;        /* [s] >= 0 (default 0) */
    double exposure_step;   /* largest rms change of the displacement between sub-frames [px]
                               (from the layers' space-time correlation); 0 = default 0.5,
                               else in [0.01, 1000] */
    /* --- near-object wave optics (docs/geometry.md) --- */
    /* TURB_GEOMETRY_SPHERICAL only: TURB_NEAR_OBJECT_RYTOV filters each layer's phase by
     * first-order wave optics at params' Fresnel number q (turb_correlation_rytov). Default
     * TURB_NEAR_OBJECT_GEOMETRIC: the frames of earlier versions bit for bit. Not with wind. */
    turb_near_object near_object;
    /* --- blur = TURB_BLUR_RANDOM: the convolution (docs/blur.md "Convolution by a PSF basis") --- */
    /* 0 (default): the direct sum, M^2 taps per pixel, bit for bit as before. In (0, 0.5]: a
     * low-rank PSF basis by FFT convolutions wherever the cost model finds it cheaper, with the
     * frame's pixel PSFs' l1 error <= this (so |out - direct| <= it x max|image|); see
     * turb_blur_random_info.basis_*. Ignored by the other blurs. */
    double blur_basis_tolerance;
    /* TURB_BLUR_CONVOLUTION_AUTO (default) lets the cost model pick the direct sum or the patch tiles
     * per plan and, with blur_basis_tolerance > 0, the basis per frame; BASIS takes the basis for every
     * frame, DIRECT the direct sum, TILES the patch tiles (tests, other devices). */
    turb_blur_convolution blur_convolution;
    /* --- frozen flow with depth (docs/depth.md, "Frozen flow with depth") --- */
    /* Advanced. NULL (the default): the layers are derived from the path (turb_layers), bit for
     * bit as before. Else, with wind, opts.n_layers rows of 4 doubles (xi_a, xi_b, shift_x,
     * shift_y): layer j spans [xi_a, xi_b] of this scene's path (xi = z / distance) and moves by
     * (shift_x, shift_y) px/frame instead of v f / (z p F). The rows in the path cover [0, 1]
     * in order without gaps; rows with xi_a >= 1 may follow (layers beyond this scene's range:
     * not built, their shifts size the grids' margins). Layer j keeps its noise streams, so plans
     * of one seed with rows cut from one layer table share their layers' noises. Copied at plan
     * creation. */
    const double *flow_layers;
    /* blur = TURB_BLUR_RANDOM: where the phases are made, TURB_BLUR_PHASES_AUTO (default) by device type. */
    turb_blur_phases blur_phases;
    /* blur = TURB_BLUR_RANDOM: TURB_BLUR_MODEL_AUTO (default), PHYSICAL or the breathing field. */
    turb_blur_model blur_model;
} turb_opts;

TURB_API void turb_opts_default(turb_opts *opts);

typedef struct turb_plan turb_plan;

/* Precomputes everything frames need: spectra on the FFT grid, clFFT plans,
 * device buffers, kernels. height, width in 1..16384 (any size: grids are
 * padded to 2-3-5-7-smooth sizes). params are re-derived; a plan needs
 * sigma_px <= 1e20 px (fields are float32) and f_theta_d_px in [0.01, 1e12] px.
 * opts may be NULL (defaults). */
TURB_API turb_status turb_plan_create(turb_context *ctx, const turb_params *params, int height, int width,
                                      const turb_opts *opts, turb_plan **out);
/* Frees the plan (NULL is a no-op). Lifetime rule: a turb_plan_stream running on
 * the plan in another thread is stopped after the frame its sink is consuming
 * (that stream returns TURB_ERR_INVALID_ARG, "turb_plan_destroy was called during
 * the stream"), and turb_plan_destroy waits for it to return before freeing, so
 * it blocks as long as that sink does. Called from inside the plan's own sink,
 * it returns at once; the stream stops when the sink returns and frees the plan
 * as it returns (the sink must not use the plan after the call). Calls already
 * blocked on the plan's lock meanwhile fail with TURB_ERR_INVALID_ARG; a call
 * that starts after turb_plan_destroy has returned is a use after free. */
TURB_API void turb_plan_destroy(turb_plan *plan);

/* Field of frame `index` (>= 0) under `seed`: out[(y*width + x)*2 + 0] is the
 * displacement along x (columns, right positive), [..+1] along y (rows, down
 * positive), in pixels. A pure function of (seed, index): frames 2m and 2m+1
 * share one transform, so drawing them in order costs one synthesis per pair.
 * Calls on one plan from several threads are safe and serialise (a plan has
 * one set of device buffers); for parallel frames use one plan per thread. */
TURB_API turb_status turb_plan_field(turb_plan *plan, uint64_t seed, int64_t index, float *out);

/* Frozen flow (opts.wind): the field at the real time `time` [frames], 0 <= time < 2^52,
 * as an exposure's sub-frames see it (docs/exposure.md): each layer moved by its shift
 * times `time`, its screens crossfaded at that time. At an integral time it is
 * turb_plan_field's frame to float rounding (one transform per call: frame t alone in
 * the real part). TURB_ERR_INVALID_ARG for a plan without wind. */
TURB_API turb_status turb_plan_field_at(turb_plan *plan, uint64_t seed, double time, float *out);

typedef struct turb_plan_info {
    int height, width;           /* image */
    int grid_height, grid_width; /* FFT grid */
    turb_method method;
    double sigma_px;             /* target std per component [px] */
    double f_theta_d_px, rho;
    double covariance_error;     /* max |C_realised/sigma^2 - b| over lags inside the image
                                    (NaN if measure_error was 0) */
    double variance_error;       /* max |C_aa(0)/sigma^2 - 1| over the two components */
    double clipped_fraction;     /* paper: share of cells whose det C~ < 0 was clipped */
    int n_waves;                 /* exact: directly synthesised low-frequency waves */
    int alias_terms;             /* exact: aliases folded per grid cell (0 = none needed) */
    double create_seconds;       /* wall time of turb_plan_create */
    /* exact (two-scale) only, else 0: */
    int coarse_spacing;          /* coarse node spacing s [px] */
    int coarse_grid;             /* coarse FFT grid side */
    double tier;                 /* the calibrated tolerance tier used (<= opts.tolerance) */
    double cross_error;          /* max |vhat^T C vperp| (0 in the target) over lags and positions */
    /* --- 0.2: every choice the planner made (exact only unless noted, else 0) --- */
    double kc;                   /* low-pass cut between the high and the coarse part [rad/px] */
    double k2;                   /* second split between the coarse grid and the wave lattice [rad/px] */
    int margin;                  /* wrap margin of the high grid [px] (grid = image + margin) */
    int alias_rings;             /* alias rings folded on the pixel grid */
    int wave_lattice_side;       /* exact, single_grid: waves per axis of the direct lattice (0 = none) */
    int wave_lattice_period;     /* period of the wave lattice [px] */
    int coarse_nodes_y, coarse_nodes_x; /* B-spline nodes of the coarse part over the image */
    char fft_backend[32];        /* the FFT library serving the device, e.g. "clFFT" */
    /* --- frozen flow (docs/frozen_flow.md) --- */
    int n_layers;                /* frozen-flow layers (0: independent frames) */
    /* --- hardening --- */
    size_t memory_host;          /* the planner's estimate of the plan's host memory [bytes] (see
                                    turb_opts.max_memory; includes the device's on CPU devices) */
    size_t memory_device;        /* ... and of its device memory [bytes] */
    /* --- exposure time --- */
    int exposure_subframes;      /* sub-frames averaged per rendered frame (0: opts.exposure = 0;
                                    1 with a still atmosphere: the instantaneous frame) */
    double exposure_frames;      /* opts.exposure frame_rate: the exposure in frame intervals */
    double exposure_step_px;     /* the fastest layer's motion between sub-frames [px] */
    double exposure_change_px;   /* rms change of the displacement between sub-frames [px]
                                    (the planner's criterion, <= opts.exposure_step unless capped) */
} turb_plan_info;
TURB_API turb_status turb_plan_info_get(const turb_plan *plan, turb_plan_info *info);

/* What the planner chose and why (grids, splits, predicted and measured
 * error), as one NUL-terminated line of text, truncated to fit buf (size >= 1). */
TURB_API turb_status turb_plan_report(const turb_plan *plan, char *buf, size_t size);

/* Realised covariance (exact, from the spectra the generator uses) at n integer
 * lags v = (lag_x[i], lag_y[i]), |lag_x| < width, |lag_y| < height, as the
 * parallel and perpendicular correlations in units of sigma^2 (Eqs. 24-25).
 * At v = 0 both are the mean of the two components' variances. */
TURB_API turb_status turb_plan_realised_correlation(const turb_plan *plan, size_t n, const int *lag_x,
                                                    const int *lag_y, double *c_par, double *c_perp);
/* turb_plan_realised_correlation under its 0.2 spelling (the library now writes
 * "realised" throughout; this name stays so that earlier callers still link). */
TURB_API turb_status turb_plan_realized_correlation(const turb_plan *plan, size_t n, const int *lag_x,
                                                    const int *lag_y, double *c_par, double *c_perp);

/* ========================================================================
 * Warp
 * ====================================================================== */
/* ------------------------------------------------------------------------
 * Image warp (paper Sec. 7, Eq. 40)
 * ---------------------------------------------------------------------- */
typedef enum turb_warp_method {
    /* Eq. 40: every source pixel p carries its value to p + e(p) and splats it
     * with bilinear weights; out = sum(w v) / sum(w). Evaluated without atomics
     * in a fixed order: bit-reproducible. Output pixels whose total weight is
     * below 1e-3 (holes) are filled by a radius-2 tent over the same sources,
     * else by the gather value (clamped coordinates). */
    TURB_WARP_SCATTER = 0,
    /* Backward map: out(p) = bilinear image sample at p - e(p - e(p)) (one
     * fixed-point step of the inverse map), coordinates clamped to the frame. */
    TURB_WARP_GATHER = 1
} turb_warp_method;

/* Largest |value| of an image that turb_warp, turb_plan_render and
 * turb_plan_stream accept (larger values, NaN and Inf are refused with
 * TURB_ERR_INVALID_ARG before any work). The warp's weighted sums (up to
 * height x width sources per pixel) and the blur's transforms (sums over up to
 * ~2.5e9 grid points) then stay below 1e30, far inside float32 (3.4e38): with
 * 1e37 the mean blur gave NaN frames, with 1e38 the scatter warp Inf. */
#define TURB_IMAGE_MAX 1e20f

/* Warp one image by one distortion field on the context's device.
 * image: height x width x channels float32, interleaved (image[(y*width + x)*channels + c]);
 * field: height x width x 2 float32 as produced by turb_plan_field ([..0] along x,
 * right positive; [..1] along y, down positive; pixels); out: like image (may
 * be the same array as image). height, width in 1..16384; channels in 1..16; field finite,
 * image finite with |value| <= TURB_IMAGE_MAX. The result is a pure function of (image, field, method) on a given
 * device and build. */
TURB_API turb_status turb_warp(turb_context *ctx, int height, int width, int channels, const float *image,
                               const float *field, turb_warp_method method, float *out);

/* Frame `index` of the plan's field applied to image (height x width x
 * channels of the plan, float32 interleaved, finite) with the given warp; out
 * like image. The field stays on the device. The image is uploaded once and
 * kept while the same contents are passed. */
TURB_API turb_status turb_plan_render(turb_plan *plan, uint64_t seed, int64_t index, int channels,
                                      const float *image, turb_warp_method method, float *out);

/* The stages of a frame (training data's components from one realisation: docs/dataset.md). */
typedef enum turb_render_stage {
    TURB_RENDER_WARP = 1,   /* the tilt: the field of (seed, index) applied to the image */
    TURB_RENDER_BLUR = 2,   /* the plan's blur (none, mean or the random PSFs of (seed, index)) */
    TURB_RENDER_SENSOR = 4, /* the plan's sensor with the draws of (seed, index) (no-op when off) */
    TURB_RENDER_ALL = 7     /* = turb_plan_render */
} turb_render_stage;
/* turb_plan_render with only the stages in `stages` (a non-zero OR of turb_render_stage),
 * in the order warp, blur, sensor, each with the same draws as in the full frame: WARP gives
 * the tilt-only frame, BLUR the image blurred without the warp, WARP | BLUR the frame
 * without the sensor. TURB_RENDER_ALL equals turb_plan_render bit for bit. */
TURB_API turb_status turb_plan_render_stages(turb_plan *plan, uint64_t seed, int64_t index, int channels,
                                             const float *image, turb_warp_method method, int stages, float *out);

/* The same into the caller's device buffers (cl_mem handles of the plan's
 * context), without a host round trip: turb_plan_field_cl writes height x width
 * x 2 floats to out; turb_plan_render_cl reads height x width x channels floats
 * from image (not scanned for NaN on the host) and writes as many to out. The
 * buffers' sizes and contexts are checked. Both return when the result is in
 * out (the queue is finished). */
TURB_API turb_status turb_plan_field_cl(turb_plan *plan, uint64_t seed, int64_t index, void *cl_mem_out);
TURB_API turb_status turb_plan_render_cl(turb_plan *plan, uint64_t seed, int64_t index, int channels,
                                         void *cl_mem_image, turb_warp_method method, void *cl_mem_out);

/* Receives frame `index` (height x width x channels float32, valid only during
 * the call). Return 0 to go on; non-zero stops the stream (a turb_status value
 * 1..TURB_STATUS_MAX is returned as is, anything else as TURB_ERR_IO). */
typedef int (*turb_frame_sink)(void *user, int64_t index, const float *frame, int height, int width,
                               int channels);

/* Frames start .. start+count-1 (start >= 0, count >= 1, start + count - 1 <=
 * INT64_MAX: a range whose last index would wrap is refused with
 * TURB_ERR_INVALID_ARG) of the plan applied to image, delivered in order
 * to sink with two frames in flight (the device computes frame i+1 while the
 * sink consumes frame i). Frame i is bit-identical to turb_plan_render(.., i, ..).
 * The plan's lock is released while the sink runs, so the sink (or another
 * thread) may use the plan meanwhile without changing the stream's frames.
 * turb_plan_destroy from another thread or from the sink stops the stream (see
 * turb_plan_destroy). */
TURB_API turb_status turb_plan_stream(turb_plan *plan, uint64_t seed, int64_t start, int64_t count,
                                      int channels, const float *image, turb_warp_method method,
                                      turb_frame_sink sink, void *user);

/* ========================================================================
 * Blur
 * ====================================================================== */
/* The spatial scales of the short-exposure PSF that the planner derives per scene
 * (physics/psf_scales.c, docs/blur.md "Spatial scales"). Sharpness is a PSF's energy
 * within ~lambda / (2 r0) of its centroid. */
typedef struct turb_psf_scales {
    double footprint_px;           /* f theta_D = f D / (L pitch): the aperture's footprint angle [px] */
    double decorrelation_px;       /* separation where the point sources' sharpness correlation is 1/2 [px] */
    double pixel_decorrelation_px; /* the same for pixel-wide sources (the box average of point sources) [px] */
    double n_eff;                  /* independent isoplanatic patches averaged by one pixel (>= 1) */
    double sharpness_cv;           /* predicted coefficient of variation of point sharpness across the field
                                      (fully developed speckle in the mean short-exposure PSF) */
    double pixel_sharpness_cv;     /* the same for a pixel: sharpness_cv / sqrt(n_eff) */
} turb_psf_scales;

/* What a plan's blur does (turb_opts.blur resolved by the planner). */
typedef struct turb_blur_info {
    turb_blur blur;           /* TURB_BLUR_NONE, MEAN or RANDOM */
    turb_blur requested;      /* opts.blur */
    int grid_height, grid_width; /* FFT grid of the blur (0 when none) */
    int pad_y, pad_x;         /* mirror padding per side [px] */
    double max_deviation;     /* max |1 - SE x diffraction| over the sampled band |nu_x|, |nu_y| <= 1/2 */
    double tail_mass;         /* the PSF's mass beyond the padding (what may wrap around), per axis, max */
    turb_optics optics;
    /* blur mean on the DCT path: the largest OTF value of the frequency columns it leaves out
     * (those with every value below 1e-7, beyond the band of the PSF); the frame's rms error
     * from them is at most this times the image's rms (Parseval). 0: none left out */
    double dropped_otf;
    turb_psf_scales scales;   /* the planner's spatial scales of the short-exposure PSF (psf_scales.c) */
    turb_blur_model model;    /* blur random: which model renders it, AUTO resolved (TURB_BLUR_MODEL_FIELD: field below) */
    /* blur random with TURB_BLUR_MODEL_FIELD (blur_field.c): K(x, t) = Kbar + c(x, t) psi,
     * psi's OTF T ln(T / diffraction) (the residual's structure function scaled by 1 + c),
     * c = sum_j sqrt(share_j) g_j(x - drift_j t) */
    struct {
        int layers;              /* layers j of c (the flow's cut of the path) */
        int radius;              /* the layers' kernels' radius [px] */
        int grid_height, grid_width; /* the field's FFT grid */
        double sigma;            /* standard deviation of c */
        double gain;             /* (sum psi g) / (sum Kbar g): a pixel's sharpness changes by gain c */
        double corr[3];          /* design correlation of c at 1, 2, 4 px along x */
        double corr_frame;       /* design correlation of c one frame later, same pixel (without wind
                                    0: c is redrawn) */
        double kernel_mass;      /* the worst layer's kernel energy beyond the radius (left out) */
        int epoch_frames;        /* with wind: frames per epoch T (crossfaded: c never recurs); 0 without */
        double corr_frame_theory; /* with wind: the second-order theory's correlation of a pixel's sharpness one
                                     frame later, which sets the drift (physics/sharpness_theory.c); NaN where the
                                     theory does not apply (the drift is then 1/kappa of the layers' shifts) */
        double drift_fraction;   /* with wind: c's layers drift at this fraction of the flow layers' shifts; 0 without */
        double corr_lags_theory[4]; /* with wind: the second-order theory 1, 2, 3, 4 frames later (NaN where it
                                       does not apply) */
        double corr_lags[4];     /* with wind: c's design there (drift and crossfade; [0] = corr_frame); NaN where
                                    the theory does not set the epoch (nothing moves, c redrawn every frame, or
                                    the theory does not apply) */
    } field;
} turb_blur_info;
TURB_API turb_status turb_plan_blur_info_get(const turb_plan *plan, turb_blur_info *info);
/* The planner's blur choice for a scene without making a plan (no device): fills blur,
 * requested, max_deviation and optics (grid and pad fields 0). opts may be NULL. */
TURB_API turb_status turb_blur_choose(const turb_params *params, const turb_opts *opts, turb_blur_info *info);

/* ------------------------------------------------------------------------
 * blur = TURB_BLUR_RANDOM (blur_random.c; docs/blur.md): per frame, random
 * tilt-removed pupil phases per isoplanatic patch from layered Kolmogorov
 * screens of the scene's Cn^2 path, their PSFs, and a spatially varying
 * convolution that interpolates them bilinearly between patch centres.
 * ---------------------------------------------------------------------- */
typedef enum turb_blur_layout {
    TURB_BLUR_LAYOUT_PATCHES = 0, /* bilinear blend of the 4 nearest patch centres' PSFs (layered screens: the
                                     patches' own angular correlation) */
    TURB_BLUR_LAYOUT_POOLED = 1   /* the patch PSFs are a pool of independent draws; each node of a finer cell
                                     lattice takes one by a hash of (seed, frame, node), blended so that the
                                     sharpness decorrelates over the scale psf_scales.c predicts */
} turb_blur_layout;
typedef struct turb_blur_random_info {
    int patches_y, patches_x;   /* patch grid; centres at (iy spacing_y, ix spacing_x) px */
    double spacing_y, spacing_x;/* px between neighbouring patch centres */
    int support;                /* PSF side M [px], taps u in [-M/2, M/2) per axis */
    double support_mass;        /* the mean PSF's mass beyond the M x M support (folded back in) */
    int pupil_grid;             /* side B of the pupil's sample box: phases and the pupil mask are B x B */
    int fft_grid;               /* side of the pupil-field FFT grid [samples], >= B + the largest lag used */
    double pupil_samples;       /* pupil diameter D / pupil_dx [samples] */
    double pupil_dx;            /* pupil sample spacing [m] = lambda f / (pitch M oversample) */
    int oversample;             /* pupil lags per image frequency step 1/M */
    int layers;                 /* phase-screen layers shared by the patches; 0: each patch its own screen
                                   (patches independent: the screens would not fit, theta0 << spacing) */
    int screen_side;            /* largest screen side [samples] */
    double correction_max;      /* max |C - 1| of the fixed correction OTF where the target SE > 1e-3 */
    turb_blur_layout layout;    /* how the patch PSFs are laid over the pixels (psf_scales.c) */
    double cell_spacing;        /* TURB_BLUR_LAYOUT_POOLED: px between the cells' nodes */
    double pixel_shrink;        /* TURB_BLUR_LAYOUT_POOLED: 1 / sqrt(n_eff), the pixel average's scale of a
                                   patch PSF's deviation from the mean PSF */
    double basis_tolerance;     /* opts.blur_basis_tolerance (0: the direct sum always) */
    int basis_max;              /* the cost model's most basis PSFs for 3 channels (-1: direct sum always) */
    int basis_functions;        /* the last frame's basis PSFs B beyond the average one; -1: that frame (or,
                                   before any, every frame) took the direct sum */
    double basis_error;         /* the last frame's bound: max over patches of the l1 residual */
    int basis_grid_y, basis_grid_x; /* the convolutions' FFT grid */
    int tiles_grid_y, tiles_grid_x; /* the patch tiles' FFT grid (0: no tiles planned) */
    turb_blur_convolution convolution;      /* the plan's choice for 3 channels: DIRECT, TILES or BASIS */
    turb_blur_convolution last_convolution; /* the last frame's: DIRECT, TILES or BASIS */
    int exposure_times;         /* with opts.exposure: the PSF times whose mean is a frame's PSFs (0: the
                                   frame's own time; docs/exposure.md) */
    double exposure_phase_step; /* the point phase's rms change between those times [rad] */
} turb_blur_random_info;
/* TURB_ERR_INVALID_ARG unless the plan's blur is TURB_BLUR_RANDOM. */
TURB_API turb_status turb_plan_blur_random_info_get(const turb_plan *plan, turb_blur_random_info *info);
/* The random blur of frame `index` under `seed` (a pure function of both, the ones turb_plan_render
 * uses: made on the device where the report says so): psfs (patches_y x patches_x x M x M, each summing to 1, tap (v, u) at [v M + u] is the
 * offset (v - M/2, u - M/2)), phases (patches x B x B [rad], B = pupil_grid, 0 outside the pupil; raw = 0: piston
 * and Z-tilt removed, what the PSFs use; raw = 1: before removal) and pupil (B x B, 1 inside, else 0).
 * Any output may be NULL. */
TURB_API turb_status turb_plan_blur_random_sample(turb_plan *plan, uint64_t seed, int64_t index, int raw,
                                                  float *psfs, float *phases, float *pupil);
/* blur random with opts.blur_model = TURB_BLUR_MODEL_FIELD: the breathing field c of frame `index`
 * under `seed` (height x width float32, a pure function of both; the frame's pixel PSF is
 * Kbar + c psi, turb_blur_info.field). TURB_ERR_INVALID_ARG for other plans. */
TURB_API turb_status turb_plan_blur_field(turb_plan *plan, uint64_t seed, int64_t index, float *out);
/* The host's double-precision PSFs of frame `index` under `seed` (patches x M x M, laid out as
 * turb_plan_blur_random_sample's): the reference that the render's float32 PSFs, made on the device
 * from the same phases, are tested against (docs/blur.md "blur = random"). */
TURB_API turb_status turb_plan_blur_random_reference_psfs(turb_plan *plan, uint64_t seed, int64_t index,
                                                          float *psfs);
/* The host's double-precision pupil phases of frame `index` under `seed` (laid out as
 * turb_plan_blur_random_sample's, raw as there): the reference of the phases the device makes
 * where the plan report says "phases on the device" (docs/blur.md "Phases on the device"). */
TURB_API turb_status turb_plan_blur_random_reference_phases(turb_plan *plan, uint64_t seed, int64_t index, int raw,
                                                            float *phases);

/* ========================================================================
 * I/O: OpenEXR
 * ====================================================================== */
/* ------------------------------------------------------------------------
 * OpenEXR output (single-part scanline files, through OpenEXRCore)
 * ---------------------------------------------------------------------- */
#define TURB_HAVE_EXR 1

/* Pixel type of the channels in the file; data in memory is always float32. */
typedef enum turb_exr_pixel { TURB_EXR_FLOAT = 0, TURB_EXR_HALF = 1 } turb_exr_pixel;
/* Lossless compression methods (scanlines per chunk: NONE, RLE, ZIPS 1; ZIP 16; PIZ 32). */
typedef enum turb_exr_compression {
    TURB_EXR_NONE = 0,
    TURB_EXR_ZIP = 1,
    TURB_EXR_PIZ = 2,
    TURB_EXR_ZIPS = 3,
    TURB_EXR_RLE = 4
} turb_exr_compression;

/* Write a height x width image with n_channels interleaved float32 channels,
 * data[(y*width + x)*n_channels + c], row y = 0 at the top, to path as a
 * single-part scanline OpenEXR file (data window = display window =
 * (0,0)-(width-1,height-1), INCREASING_Y).
 *   height, width: 1..65536;  n_channels: 1..64.
 *   channel_names: n_channels distinct, non-empty names of at most 63 bytes
 *     (e.g. {"R","G","B"} or {"dx","dy"}); NULL = "Y" for 1 channel,
 *     "R","G","B" for 3, "R","G","B","A" for 4 (other counts need names).
 *     Names longer than 31 bytes switch on the EXR "long names" flag.
 *   pixel_type: TURB_EXR_FLOAT stores the values bit-exactly;
 *     TURB_EXR_HALF rounds each value to the nearest half (ties to even):
 *     |x| >= 65520 becomes +-Inf, tiny values round on the subnormal grid
 *     (steps of 2^-24, |x| <= 2^-25 gives +-0), NaN stays NaN.
 *   NaN and +-Inf in data are allowed and stored as they are.
 * The file is written to a uniquely named temporary file in the folder of
 * path (".<name>.turbtmp.XXXXXXXXXXXX"), flushed to disk (fsync) and renamed
 * onto path only when complete, so readers never see a partial file and an
 * existing file at path is replaced atomically (a symlink at path is
 * replaced, not followed; the new file gets mode 0666 & ~umask). On any
 * failure (bad argument, unwritable folder, full disk, ...) path is left as
 * it was -- no file is created, an existing one is untouched -- and no
 * temporary file is left behind.
 * Errors: TURB_ERR_INVALID_ARG (message names the parameter and its range),
 * TURB_ERR_IO (message has the path and the system / OpenEXR error; also
 * when path is a folder or ends in '/'), TURB_ERR_NO_MEMORY. Reentrant:
 * concurrent calls (also to the same path; the last rename wins) are safe. */
TURB_API turb_status turb_write_exr(const char *path, int height, int width, int n_channels,
                                    const float *data, const char *const *channel_names,
                                    turb_exr_pixel pixel_type, turb_exr_compression compression);

/* Read a single-part scanline OpenEXR file whose channels are all HALF or
 * FLOAT with 1x1 sampling (any compression OpenEXR supports; files from
 * turb_write_exr or other writers). The data window is returned (its origin
 * is dropped): *height x *width pixels (each 1..65536), *n_channels (1..64)
 * interleaved float32 channels in *data, laid out as for turb_write_exr;
 * half values are converted exactly. *data is allocated by libturb: free it
 * with turb_free().
 * Channel order: the order of the file's channel list, which EXR sorts by
 * name (byte-wise: "A" < "B" < "G" < "R" < "dx" < "dy"), EXCEPT that a file
 * whose channels are exactly {R,G,B} or {R,G,B,A} is returned as R,G,B(,A),
 * so turb_write_exr's default names round-trip in their order. Files with
 * other names written in another order come back sorted: match by name.
 * names_out: if not NULL, names_out[i] receives the NUL-terminated name of
 * returned channel i for i < min(*n_channels, max_channels) (max_channels
 * >= 0; names are at most 63 bytes); compare *n_channels with max_channels
 * to detect a truncated list. NULL: names are not returned.
 * On failure *data = NULL and *height = *width = *n_channels = 0.
 * Errors: TURB_ERR_INVALID_ARG, TURB_ERR_IO (cannot open, not a regular
 * file, not an EXR, truncated or corrupt), TURB_ERR_UNSUPPORTED (multi-part,
 * tiled, deep, UINT or subsampled channels, names > 63 bytes, > 64 channels,
 * a compression this OpenEXR cannot decode: DWAA/DWAB with OpenEXR 3.1),
 * TURB_ERR_TOO_LARGE (data window larger than 65536 in a dimension),
 * TURB_ERR_NO_MEMORY. Reentrant. */
TURB_API turb_status turb_read_exr(const char *path, int *height, int *width, int *n_channels,
                                   float **data, char (*names_out)[64], int max_channels);

/* Free memory allocated by libturb (e.g. turb_read_exr's *data); NULL is a no-op. */
TURB_API void turb_free(void *p);

/* ------------------------------------------------------------------------
 * OpenEXR output with a chosen number of encoding threads (docs/performance.md, "To disk")
 * ---------------------------------------------------------------------- */
/* turb_write_exr with the scanline chunks (16 rows for ZIP, 32 for PIZ, 1 for
 * NONE/ZIPS/RLE) packed and compressed by `threads` threads and written in
 * order by the calling thread: the file is the same byte for byte for every
 * thread count, and every guarantee of turb_write_exr holds (temporary file,
 * fsync, rename; no file on failure; reentrant). threads: 1..256, or 0 = the
 * environment variable TURB_EXR_THREADS when it is an integer in 1..256, else
 * the number of online CPUs (this is what turb_write_exr uses). At most one
 * thread per chunk is used; a thread that cannot be started leaves its share
 * to the others. Extra errors: TURB_ERR_INVALID_ARG for threads outside 0..256. */
TURB_API turb_status turb_write_exr_threads(const char *path, int height, int width, int n_channels,
                                            const float *data, const char *const *channel_names,
                                            turb_exr_pixel pixel_type, turb_exr_compression compression,
                                            int threads);

/* ------------------------------------------------------------------------
 * Range planes drawn jointly (docs/depth.md, "Joint draw"). A depth plan holds
 * P two-scale plans of the scene moved to the planes' ranges R_0 < ... < R_{P-1}
 * (TURB_GEOMETRY_SPHERICAL, one grid design) and draws their fields jointly:
 * every Fourier cell of plane p takes the mixed noise sum_{q<=p} M_pq(|k|) z_q,
 * M the Cholesky factor of the planes' coherence S_pq / sqrt(S_pp S_qq) from
 * turb_depth_spectrum (tabulated once per plan), so that two planes' fields
 * have the two-range cross-spectrum S_pq and each plane is marginally its flat
 * field (plane 0 bit for bit the flat plan at R_0 with the same seed). Frame t
 * is a pure function of (seed, t). The planes' noises are the Philox streams
 * of seeds seed + q * 0x9E3779B97F4A7C15 (mod 2^64).
 * ---------------------------------------------------------------------- */
#define TURB_DEPTH_MAX_PLANES 32
typedef struct turb_depth_plan turb_depth_plan;

/* params: the scene at L = params->distance (constant cn2; a profile is
 * TURB_ERR_UNSUPPORTED). ranges: n_planes (1..TURB_DEPTH_MAX_PLANES) increasing
 * ranges [m] in [1e-6 L, L]. opts: NULL for the defaults with the spherical
 * geometry, else method TURB_METHOD_EXACT, geometry TURB_GEOMETRY_SPHERICAL and
 * no wind; blur is always none (the planes give fields). A plane whose plan
 * steps to a finer tier takes every plane there. */
TURB_API turb_status turb_depth_plan_create(turb_context *ctx, const turb_params *params, int height, int width,
                                            const turb_opts *opts, int n_planes, const double *ranges,
                                            turb_depth_plan **out);
TURB_API void turb_depth_plan_destroy(turb_depth_plan *plan);
/* The planes' fields of frame index: out holds n_planes x height x width x 2 floats [px]. */
TURB_API turb_status turb_depth_plan_fields(turb_depth_plan *plan, uint64_t seed, int64_t index, float *out);
TURB_API int turb_depth_plan_n_planes(const turb_depth_plan *plan);
/* Plane p's plan (owned by the depth plan), for turb_plan_info_get, turb_plan_report and
 * turb_plan_realised_correlation. */
TURB_API turb_status turb_depth_plan_plane(const turb_depth_plan *plan, int p, const turb_plan **plane);
/* The coherence of planes p and q the plan realises at wavenumbers k [rad/px]
 * (its table, interpolated as the device does; the target is
 * S_pq / sqrt(S_pp S_qq) of turb_depth_spectrum). */
TURB_API turb_status turb_depth_plan_coherence(const turb_depth_plan *plan, int p, int q, size_t n, const double *k,
                                               double *out);
/* The per-pixel blend on the device (docs/depth.md, "Rendering"): the field at
 * pixel i is sum_p weights[p * height * width + i] * field_p(i), summed over p in
 * order in float32 (each product rounded, then added). weights: n_planes x height x
 * width floats, finite, |w| <= 1e6, uploaded once (a later call replaces them);
 * planes whose weights are all zero are not synthesised. Calls on one depth plan
 * serialise on its lock. */
TURB_API turb_status turb_depth_plan_set_weights(turb_depth_plan *plan, const float *weights);
/* The blended field of frame index: out holds height x width x 2 floats [px].
 * TURB_ERR_INVALID_ARG before turb_depth_plan_set_weights. */
TURB_API turb_status turb_depth_plan_field(turb_depth_plan *plan, uint64_t seed, int64_t index, float *out);
/* Frame index of image (height x width x channels floats, as turb_plan_render)
 * warped by the blended field, which never leaves the device: the planes' fields,
 * one blend pass and the warp. */
TURB_API turb_status turb_depth_plan_render(turb_depth_plan *plan, uint64_t seed, int64_t index, int channels,
                                            const float *image, turb_warp_method method, float *out);

/* ------------------------------------------------------------------------
 * The per-pixel blend of range planes' fields on the device for two-scale
 * plans built apart (docs/depth.md, "Cost" and "Frozen flow with depth"): frozen
 * flow with depth builds one flow plan per range plane (turb_opts.flow_layers)
 * and blends them here; a depth plan blends its joint planes the same way. The
 * field at pixel i is sum_p weights[p * height * width + i] * field_p(i), summed
 * over p in order in float32 (each product rounded, then added), field_p the
 * frame of planes[p] that turb_plan_field gives, bit for bit. Each frame pair's
 * blend is one pass over the planes' synthesised grids; frame 2m + 1 reuses it.
 * ---------------------------------------------------------------------- */
typedef struct turb_depth_blend turb_depth_blend;
/* planes: n_planes (1..TURB_DEPTH_MAX_PLANES) distinct plans of one context, size and
 * grid design (turb_plan_info's grid and coarse sizes), method TURB_METHOD_EXACT,
 * no exposure. They are borrowed: each must outlive every call on the blend
 * (destroying the blend after them is fine). A call on the blend takes each used
 * plane's lock; it synthesises through the plane's own frame-pair cache. */
TURB_API turb_status turb_depth_blend_create(int n_planes, turb_plan *const *planes, turb_depth_blend **out);
TURB_API void turb_depth_blend_destroy(turb_depth_blend *blend);
TURB_API int turb_depth_blend_n_planes(const turb_depth_blend *blend);
/* weights: n_planes x height x width floats, finite, |w| <= 1e6, uploaded once (a
 * later call replaces them); planes whose weights are all zero are not synthesised. */
TURB_API turb_status turb_depth_blend_set_weights(turb_depth_blend *blend, const float *weights);
/* The blended field of frame index: out holds height x width x 2 floats [px].
 * TURB_ERR_INVALID_ARG before turb_depth_blend_set_weights. */
TURB_API turb_status turb_depth_blend_field(turb_depth_blend *blend, uint64_t seed, int64_t index, float *out);
/* Frame index of image (height x width x channels floats, as turb_plan_render)
 * warped by the blended field, which never leaves the device. */
TURB_API turb_status turb_depth_blend_render(turb_depth_blend *blend, uint64_t seed, int64_t index, int channels,
                                             const float *image, turb_warp_method method, float *out);

#ifdef __cplusplus
}
#endif
#endif /* TURB_H */
