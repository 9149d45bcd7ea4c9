/* The one list of turb_params' scalar fields, as X-macros: X(name) for each
 * input and each derived value, in the struct's order. The binding
 * (python/src/module.cpp) builds its dict conversions and the Python package its
 * names (turb.params) from it; a name that is not a field of turb_params fails
 * to compile there. Plain macros: includable from C and C++. */
#ifndef TURB_PARAM_NAMES_H
#define TURB_PARAM_NAMES_H

#define TURB_PARAM_INPUTS(X) \
    X(cn2) X(distance) X(focal_length) X(aperture) X(f_number) X(wavelength) X(pixel_pitch) X(height) X(outer_scale)

#define TURB_PARAM_DERIVED(X)                                                                                 \
    X(aperture_m) X(outer_scale_m) X(cn2_path) X(fresnel_number) X(gamma) X(sigma_aa) X(sigma_px) X(theta_d) \
    X(f_theta_d_px) X(rho)

#endif
