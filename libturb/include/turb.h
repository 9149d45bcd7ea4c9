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
 */
#ifndef TURB_H
#define TURB_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define TURB_VERSION_MAJOR 0
#define TURB_VERSION_MINOR 1
#define TURB_VERSION_PATCH 0
#define TURB_VERSION_NUMBER (TURB_VERSION_MAJOR * 10000 + TURB_VERSION_MINOR * 100 + TURB_VERSION_PATCH)
#define TURB_VERSION_STRING "0.1.0"

#if defined(_WIN32)
#define TURB_API __declspec(dllexport)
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
    TURB_ERR_FFT = 6,             /* clFFT returned an error */
    TURB_ERR_NUMERIC = 7,         /* a numerical method did not reach its tolerance */
    TURB_ERR_IO = 8,              /* a file could not be read or written */
    TURB_ERR_TOO_LARGE = 9,       /* the request exceeds device or host limits */
    TURB_ERR_UNSUPPORTED = 10,    /* valid request that this build cannot serve */
    TURB_ERR_INTERNAL = 11        /* a bug in libturb; please report */
} turb_status;

/* A short, static description of a status code (never NULL). */
TURB_API const char *turb_strerror(turb_status status);
/* The message of the last failed call on this thread ("" if none). */
TURB_API const char *turb_last_error(void);

/* Runtime version: "MAJOR.MINOR.PATCH" and TURB_VERSION_NUMBER. */
TURB_API const char *turb_version_string(void);
TURB_API int turb_version_number(void);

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
 * Absolute error <= 1e-8. This call evaluates from scratch (~ms); to evaluate
 * many points use a turb_correlation_table. */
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

/* ------------------------------------------------------------------------
 * OpenCL context
 * ---------------------------------------------------------------------- */
typedef struct turb_context turb_context;

/* device: NULL or "" = the TURB_DEVICE environment variable if set, else the
 * first CPU device (PoCL's by default), else the first device of any type;
 * "P:D" = platform index P, device index D; otherwise a case-insensitive
 * substring of "platform name / device name". */
TURB_API turb_status turb_context_create(const char *device, turb_context **out);
TURB_API void turb_context_destroy(turb_context *ctx);
/* "platform / device" name of the selected device. */
TURB_API const char *turb_context_device_name(const turb_context *ctx);
/* Number of OpenCL programs built so far (for cache tests). */
TURB_API int turb_context_programs_built(const turb_context *ctx);

/* List devices as "P:D platform / device (type)" lines into buf. */
TURB_API turb_status turb_list_devices(char *buf, size_t buf_size);

/* Fill out[0..n) with standard normal float32 values on the device: value i
 * is a pure function of (seed, stream, i) (Philox4x32-10 counter-based
 * generator, Box-Muller transform; see kernels/noise.cl). */
TURB_API turb_status turb_gaussian_noise(turb_context *ctx, uint64_t seed, uint64_t stream, size_t n,
                                         float *out);

#ifdef __cplusplus
}
#endif
#endif /* TURB_H */
