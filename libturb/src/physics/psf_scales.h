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

/* kappa = K_SCALE sqrt(D / r0): the footprint scale of the sharpness correlation (psf_scales.c). */
double turb__psf_kappa(const turb_optics *op);
/* The box-averaged correlation of pixel-wide sources split over the path's cells: c[i] = w_i
 * <A_i(|d + a - b|)^2>_box for the cell at xi[i] (w normalised over the path; PSF_SCALES_CELLS
 * cells), at the separation d = (dx, dy) px. Summed over the cells it is c_box(d); summed over
 * a cut of the path at 0, the cut's share of a pixel's sharpness variance. */
#define PSF_SCALES_CELLS 128
void turb__psf_cells_box(const turb_params *p, const turb_optics *op, double dx, double dy, double *xi, double *c);
#endif
