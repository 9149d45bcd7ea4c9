/* Scene parameters: validation and the derived quantities of Eqs. 1, 2, 9, 11. */
#include "physics/physics.h"

#include <string.h>

void turb_params_default(turb_params *p)
{
    if (!p) return;
    memset(p, 0, sizeof *p);
    p->wavelength = 550e-9;
}

/* Path mean of Cn^2 weighted by Q(xi) = (1-xi)^(5/3), the weight of Eq. (13).
 * Using it in Eq. (1) is an approximation: it is exact for the geometric
 * (large-q) part of gamma, whose path weight is Q, while the diffraction part
 * of gamma weights the path differently; the error is small when q >> 1. */
static double q_weighted_mean(const double *cn2, int n)
{
    /* Composite Simpson on a fine grid over the piecewise-linear profile. */
    const int m = 4096;
    double num = 0, den = 0;
    for (int i = 0; i <= m; ++i) {
        double xi = (double)i / m;
        double w = (i == 0 || i == m) ? 1 : (i % 2 ? 4 : 2);
        double t = xi * (n - 1);
        int j = (int)t;
        if (j >= n - 1) j = n - 2;
        double f = t - j;
        double c = (1 - f) * cn2[j] + f * cn2[j + 1];
        double q = pow(1 - xi, 5.0 / 3.0);
        num += w * c * q;
        den += w * q;
    }
    return num / den;
}

turb_status turb_params_derive(turb_params *p)
{
    turb_status st;
    if ((st = turb__check_ptr(p, "params")) != TURB_OK) return st;
    if ((st = turb__check_positive(p->distance, "distance (path length L, m)")) != TURB_OK) return st;
    if ((st = turb__check_positive(p->focal_length, "focal_length (m)")) != TURB_OK) return st;
    if ((st = turb__check_positive(p->wavelength, "wavelength (m)")) != TURB_OK) return st;
    if ((st = turb__check_positive(p->pixel_pitch, "pixel_pitch (m)")) != TURB_OK) return st;
    if ((st = turb__check_nonnegative(p->aperture, "aperture (m)")) != TURB_OK) return st;
    if ((st = turb__check_nonnegative(p->f_number, "f_number")) != TURB_OK) return st;
    if ((st = turb__check_nonnegative(p->height, "height (m)")) != TURB_OK) return st;
    if ((st = turb__check_nonnegative(p->outer_scale, "outer_scale (m)")) != TURB_OK) return st;
    if ((st = turb__check_nonnegative(p->cn2, "cn2 (m^-2/3)")) != TURB_OK) return st;

    if (p->aperture > 0 && p->f_number > 0)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "aperture = %g and f_number = %g: give one of them (the other 0)", p->aperture,
                          p->f_number);
    if (p->aperture == 0 && p->f_number == 0)
        return turb__fail(TURB_ERR_INVALID_ARG, "aperture and f_number are both 0: give one of them (> 0)");
    if (p->outer_scale > 0 && p->height > 0)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "height = %g and outer_scale = %g: give one of them (the other 0)", p->height,
                          p->outer_scale);
    if (p->outer_scale == 0 && p->height == 0)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "height and outer_scale are both 0: give one of them (> 0; L0 = 0.4 h)");

    double cn2_path = p->cn2;
    if (p->cn2_profile || p->cn2_profile_len) {
        if (!p->cn2_profile)
            return turb__fail(TURB_ERR_INVALID_ARG, "cn2_profile: NULL with cn2_profile_len = %d",
                              p->cn2_profile_len);
        if (p->cn2_profile_len < 2)
            return turb__fail(TURB_ERR_INVALID_ARG, "cn2_profile_len = %d: must be >= 2",
                              p->cn2_profile_len);
        if (p->cn2 != 0)
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "cn2 = %g with a cn2_profile: set cn2 = 0 when a profile is given", p->cn2);
        for (int i = 0; i < p->cn2_profile_len; ++i)
            if (!isfinite(p->cn2_profile[i]) || p->cn2_profile[i] < 0)
                return turb__fail(TURB_ERR_INVALID_ARG, "cn2_profile[%d] = %g: must be finite and >= 0", i,
                                  p->cn2_profile[i]);
        cn2_path = q_weighted_mean(p->cn2_profile, p->cn2_profile_len);
        if (!(cn2_path > 0))
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "cn2_profile: its Q-weighted mean is 0 (all samples where Q(xi) > 0 are 0); "
                              "use cn2 = 0 for no turbulence");
    }

    double D = p->aperture > 0 ? p->aperture : p->focal_length / p->f_number;
    double L0 = p->outer_scale > 0 ? p->outer_scale : 0.4 * p->height; /* L0 = 0.4 h (Sec. 3.1) */
    double L = p->distance;
    p->aperture_m = D;
    p->outer_scale_m = L0;
    p->cn2_path = cn2_path;
    p->fresnel_number = D / sqrt(p->wavelength * L);              /* Eq. 2 */
    p->gamma = turb__gamma_q(p->fresnel_number);                   /* Eq. 3 (corrected) */
    p->sigma_aa = sqrt(p->gamma * cn2_path * L * pow(D, -1.0 / 3.0)); /* Eq. 1 */
    p->sigma_px = p->sigma_aa * p->focal_length / p->pixel_pitch;
    p->theta_d = D / L;                                            /* Eq. 9 */
    p->f_theta_d_px = p->focal_length * p->theta_d / p->pixel_pitch; /* Eq. 17 */
    p->rho = L0 / D;                                               /* Eq. 11 */
    if (!isfinite(p->sigma_px) || !isfinite(p->f_theta_d_px) || !isfinite(p->rho) || !(p->rho > 0) ||
        !(p->f_theta_d_px > 0))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "the inputs give sigma_px = %g (from cn2, distance, aperture, wavelength, focal_length, "
                          "pixel_pitch), f_theta_d_px = %g (= focal_length aperture / (distance pixel_pitch)) and "
                          "rho = %g (= outer_scale / aperture, outer_scale = 0.4 height): each must be finite and "
                          "> 0 (distance = %g, focal_length = %g, aperture = %g, pixel_pitch = %g)",
                          p->sigma_px, p->f_theta_d_px, p->rho, L, p->focal_length, D, p->pixel_pitch);
    return TURB_OK;
}

turb_status turb_params_preset(const char *name, turb_params *p)
{
    turb_status st;
    if ((st = turb__check_ptr(name, "name")) != TURB_OK) return st;
    if ((st = turb__check_ptr(p, "params")) != TURB_OK) return st;
    turb_params q;
    turb_params_default(&q);
    /* Sec. 4.3: lambda 550 nm, 4 um pixels, Cn^2 3.6e-13; Table 1 per figure. */
    q.wavelength = 550e-9;
    q.pixel_pitch = 4e-6;
    q.cn2 = 3.6e-13;
    if (!strcmp(name, "fig10")) {
        q.distance = 2000, q.focal_length = 0.300, q.f_number = 5.6, q.height = 4;
    } else if (!strcmp(name, "fig11")) {
        q.distance = 1300, q.focal_length = 0.380, q.f_number = 5.6, q.height = 4;
    } else if (!strcmp(name, "fig12")) {
        q.distance = 2000, q.focal_length = 0.200, q.f_number = 3.2, q.height = 20;
    } else {
        return turb__fail(TURB_ERR_INVALID_ARG, "preset name = \"%s\": must be one of fig10, fig11, fig12",
                          name);
    }
    if ((st = turb_params_derive(&q)) != TURB_OK) return st;
    *p = q;
    return TURB_OK;
}
