/* The spatial scales of the short-exposure PSF (psf_scales.c; docs/blur.md "Spatial
 * scales"). Host only, no OpenCL. */
#ifndef TURB_PSF_SCALES_H
#define TURB_PSF_SCALES_H

#include <string.h>

#include "physics/physics.h"

/* The scales of derived params p with optics op (turb_optics_derive). */
turb_status turb__psf_scales(const turb_params *p, const turb_optics *op, turb_psf_scales *out);

/* Half-correlation separation, in cells, of the normalised bilinear blend of i.i.d. node values
 * v(x) = sum_i w_i(x) v_i / sqrt(sum_i w_i(x)^2) (w_i the tent weights of the 4 nearest nodes),
 * along an axis, averaged over positions. */
double turb__blend_half_cells(void);
/* Cn^2 at xi: the constant, or the piecewise-linear profile over [0, 1]. */
double turb__cn2_at(const turb_params *p, double xi);

#endif
