/* The correlation of a pixel's short-exposure sharpness in space and time, to second order in
 * the tilt-removed pupil phase (sharpness_theory.c; docs/blur.md "The breathing field").
 * Host only, no OpenCL. */
#ifndef TURB_SHARPNESS_THEORY_H
#define TURB_SHARPNESS_THEORY_H

#include "physics/physics.h"

/* Pupil samples across: max(16, ceil(D/r0)) (at most r0 apart), at most 24 (the cost goes as
 * the cube of their number: ~0.3 s at fig10's 18); up to D/r0 = 36 they are then at most 1.5 r0
 * apart, where the sharpness weight exp(-(pi^2/2) (rho/r0)^2) at one sample is still above the
 * 1e-5 that M keeps. Beyond that the theory is not evaluated. */
#define SHARPNESS_THEORY_PUPIL_MIN 16
#define SHARPNESS_THEORY_PUPIL_MAX 24
#define SHARPNESS_THEORY_MAX_D_OVER_R0 36.0

/* Correlation of the sharpness of two pixel-wide sources (2 x 2 sub-directions each) that are
 * (dx_px, dy_px) apart in the image and (k + 1) dt_s apart in time, k = 0 .. nlags - 1, into corr[k]
 * (one pupil model for all lags), every point of the path moving with the wind of the profile
 * (n_wind samples (xi, vx, vy), turb_opts.wind; NULL: no motion). p: derived params. Kolmogorov
 * phase (the random blur has no outer scale). TURB_ERR_UNSUPPORTED where Cn^2 = 0 or
 * D/r0 > SHARPNESS_THEORY_MAX_D_OVER_R0. */
turb_status turb__sharpness_theory_corr_lags(const turb_params *p, double dx_px, double dy_px, const double *wind,
                                             int n_wind, double dt_s, int nlags, double *corr);

#endif
