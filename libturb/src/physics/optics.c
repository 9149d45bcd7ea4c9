/* Optics of blur (docs/blur.md): the spherical-wave Fried parameter, the isoplanatic
 * angle, and the optical transfer functions of the atmosphere, the aperture and
 * the pixel, all for the scene of a turb_params.
 *
 * Conventions (as in the rest of the library): xi = distance from the camera / L,
 * Cn^2 constant or a piecewise-linear profile Cn^2(L xi) (turb_params); spatial
 * frequencies nu in cycles per pixel on the sensor. A frequency nu in the image
 * plane probes the pupil at the separation r = lambda f |nu| / pitch (the OTF is
 * the pupil autocorrelation at that shift; Goodman, "Introduction to Fourier
 * Optics", Sec. 6.3).
 *
 * Constants, derived from the Kolmogorov index spectrum Phi_n = A Cn^2 kappa^(-11/3),
 * A = Gamma(8/3) sin(pi/3) / (4 pi^2) = 0.0330054, in the near-field (geometrical
 * optics) phase approximation (Fried 1966; Andrews & Phillips, "Laser Beam
 * Propagation through Random Media", 2nd ed., Ch. 6; Sasiela, "Electromagnetic
 * Wave Propagation in Turbulence", Ch. 2):
 *   D_phi(r) = 8 pi^2 A k^2 \int Cn^2 w dz \int_0^inf kappa^(-8/3) (1 - J0(kappa r)) dkappa
 *            = K_PHI k^2 r^(5/3) \int Cn^2 w dz,
 *   I_KOL = \int_0^inf x^(-8/3) (1 - J0(x)) dx = -2^(-8/3) Gamma(-5/6) / Gamma(11/6) = 1.1183344,
 *   K_PHI = 8 pi^2 A I_KOL = 2.9143808 (Fried's "2.91"),
 *   C_688 = 2 [(24/5) Gamma(6/5)]^(5/6) = 6.8838772 (Fried's "6.88"), and
 *   r0^(-5/3) = (K_PHI / C_688) k^2 \int Cn^2 w dz with K_PHI / C_688 = 0.4233633 ("0.423").
 */
#include "physics/physics.h"

#include <string.h>


#define I_KOL 1.1183344003203788
#define NU_VK (5.0 / 6.0)

/* \int_a^b (alpha + beta t) t^(5/3) dt, 0 <= a <= b. */
static double lin_t53(double ca, double cb, double a, double b)
{
    double beta = b > a ? (cb - ca) / (b - a) : 0, alpha = ca - beta * a;
    return alpha * 0.375 * (pow(b, 8.0 / 3.0) - pow(a, 8.0 / 3.0)) +
           beta * (3.0 / 11.0) * (pow(b, 11.0 / 3.0) - pow(a, 11.0 / 3.0));
}

/* The two path integrals of the piecewise-linear Cn^2(L xi) (exact per segment):
 *   *w_src = \int_0^1 Cn^2 (1 - xi)^(5/3) dxi  (spherical-wave weight (z/L)^(5/3), z = L(1-xi) from the object),
 *   *w_cam = \int_0^1 Cn^2 xi^(5/3) dxi        (anisoplanatic separation theta z, z = L xi from the camera). */
static void path_integrals(const turb_params *p, double *w_src, double *w_cam)
{
    if (!p->cn2_profile) {
        *w_src = *w_cam = 0.375 * p->cn2;
        return;
    }
    int n = p->cn2_profile_len;
    double s = 0, c = 0;
    for (int i = 0; i + 1 < n; ++i) {
        double a = (double)i / (n - 1), b = (double)(i + 1) / (n - 1);
        const double *v = p->cn2_profile;
        c += lin_t53(v[i], v[i + 1], a, b);
        /* in u = 1 - xi the segment is [1-b, 1-a], values v[i+1] at 1-b, v[i] at 1-a */
        s += lin_t53(v[i + 1], v[i], 1 - b, 1 - a);
    }
    *w_src = s, *w_cam = c;
}

turb_status turb_optics_derive(const turb_params *params, turb_optics *out)
{
    turb_status st;
    if ((st = turb__check_ptr(params, "params")) != TURB_OK) return st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    turb_params p = *params;
    if ((st = turb_params_derive(&p)) != TURB_OK) return st;
    double k = 2 * TURB_PI / p.wavelength, L = p.distance, D = p.aperture_m;
    double w_src, w_cam;
    path_integrals(&p, &w_src, &w_cam);
    memset(out, 0, sizeof *out);
    /* Spherical-wave Fried parameter (Fried 1966; Andrews & Phillips 2nd ed., Ch. 6, point
     * source): r0 = [0.423 k^2 \int_0^L Cn^2(z) (z/L)^(5/3) dz]^(-3/5), z from the
     * object; for constant Cn^2, (0.423 k^2 Cn^2 L 3/8)^(-3/5). */
    double r0m53 = (TURB_K_PHI / TURB_C_688) * k * k * L * w_src;
    out->r0 = r0m53 > 0 ? pow(r0m53, -0.6) : INFINITY;
    out->d_over_r0 = D * pow(r0m53, 0.6);
    /* Isoplanatic angle of the point source (Fried 1982's definition: the angle at which
     * the mean-square phase difference between the waves of two sources, at one pupil
     * point, is 1 rad^2). Rays from two object points theta L apart that meet at one pupil
     * point are theta z apart at the distance z from the camera (both converge on the
     * pupil), so D(theta) = 2.91 k^2 theta^(5/3) \int_0^L Cn^2(z) z^(5/3) dz and
     *   theta0 = [2.91 k^2 \int_0^L Cn^2(z) z^(5/3) dz]^(-3/5), z from the camera,
     * = (2.91 k^2 Cn^2 L^(8/3) 3/8)^(-3/5) for constant Cn^2. The form with an extra
     * (1 - z/L)^(5/3) weights the path twice (that factor is the same separation written
     * with z from the object); see docs/blur.md. */
    double t0m53 = TURB_K_PHI * k * k * pow(L, 8.0 / 3.0) * w_cam;
    out->theta0 = t0m53 > 0 ? pow(t0m53, -0.6) : INFINITY;
    out->theta0_px = out->theta0 * p.focal_length / p.pixel_pitch;
    out->lambda_over_r0_px = p.wavelength / out->r0 * p.focal_length / p.pixel_pitch;
    /* Diffraction cut-off: r = D at nu_c = D pitch / (lambda f). */
    out->cutoff = D * p.pixel_pitch / (p.wavelength * p.focal_length);
    /* Fried's one-axis Z-tilt variance for his alpha = 1 (near field), in px:
     * sigma^2 = C_688 / (4 pi^2) lambda^2 D^(-1/3) r0^(-5/3) (= 0.174 lambda^2 D^(-1/3) r0^(-5/3)),
     * the variance whose Gaussian jitter turns his short exposure into the long one. */
    double sf2 = TURB_C_688 / (4 * TURB_PI * TURB_PI) * p.wavelength * p.wavelength * pow(D, -1.0 / 3.0) * r0m53;
    out->sigma_fried_px = sqrt(sf2) * p.focal_length / p.pixel_pitch;
    out->sigma_px = p.sigma_px;
    return TURB_OK;
}

/* g(x) = 3/5 - x^nu K_nu(x) / (2^nu Gamma(nu + 1)), nu = 5/6: the von Karman phase
 * structure function with kappa0 = 1/L0 is D(r) = (C_688 / I_KOL) r0^(-5/3) kappa0^(-5/3) g(kappa0 r),
 * from \int_0^inf kappa (kappa^2 + kappa0^2)^(-11/6) (1 - J0(kappa r)) dkappa
 *   = (3/5) kappa0^(-5/3) - (r / (2 kappa0))^(5/6) K_{5/6}(kappa0 r) / Gamma(11/6)
 * (Gradshteyn & Ryzhik 6.565.4). g(x) -> I_KOL x^(5/3) as x -> 0 (the Kolmogorov limit).
 * For x <= 2 the series of K_nu = pi / (2 sin nu pi) (I_-nu - I_nu) with the cancelling
 * k = 0 term removed analytically; above, K_nu(x) = \int_0^inf exp(-x cosh t) cosh(nu t) dt
 * by the trapezoidal rule (exponentially convergent for this analytic integrand). */
static double vk_g(double x)
{
    const double nu = NU_VK;
    if (x <= 2) {
        double pref = TURB_PI / (2 * sin(nu * TURB_PI) * pow(2, nu) * tgamma(nu + 1));
        double q = 0.25 * x * x, s1 = 0, s2 = 0, t1 = 1 / tgamma(1 - nu), t2 = 1 / tgamma(1 + nu);
        for (int j = 0; j < 40; ++j) {
            if (j > 0) {
                t1 *= q / (j * (j - nu));
                s1 += t1;
            }
            s2 += t2;
            t2 *= q / ((j + 1) * (j + 1 + nu));
        }
        return -pref * (pow(2, nu) * s1 - pow(2, -nu) * pow(x, 2 * nu) * s2);
    }
    double h = 0.05, sum = 0.5 * exp(-x);
    for (int i = 1;; ++i) {
        double t = i * h, term = exp(-x * cosh(t)) * cosh(nu * t);
        sum += term;
        if (term < 1e-18 * sum) break;
    }
    double kx = h * sum;
    return 0.6 - pow(x, nu) * kx / (pow(2, nu) * tgamma(nu + 1));
}

/* Half the phase structure function, D_phi(r) / 2, at pupil separation r [m]. */
static double half_dphi(double r, double r0, double L0, turb_atmosphere model)
{
    if (!isfinite(r0) || r == 0) return 0;
    if (model == TURB_ATM_KOLMOGOROV) return 0.5 * TURB_C_688 * pow(r / r0, 5.0 / 3.0); /* D = 6.88 (r/r0)^(5/3) */
    double k0 = 1 / L0;
    return 0.5 * TURB_C_688 / I_KOL * pow(r0 * k0, -5.0 / 3.0) * vk_g(k0 * r);
}

/* Diffraction OTF of a clear circular aperture at x = |nu| / nu_c (Goodman Eq. 6-32):
 * (2/pi) [acos x - x sqrt(1 - x^2)] for x < 1, else 0. */
static double otf_circ(double x)
{
    if (!(x < 1)) return 0; /* also NaN */
    return (2 / TURB_PI) * (acos(x) - x * sqrt(1 - x * x));
}

static double sinc(double t)
{
    if (fabs(t) < 1e-8) return 1 - (TURB_PI * t) * (TURB_PI * t) / 6;
    return sin(TURB_PI * t) / (TURB_PI * t);
}

turb_status turb__mtf_eval(const turb_params *p, const turb_optics *o, turb_mtf_kind kind, turb_atmosphere model,
                           double nx, double ny, double *out)
{
    double nu = hypot(nx, ny);
    double r = p->wavelength * p->focal_length * nu / p->pixel_pitch;
    /* nu = 0 is the DC term, 1 for every kind by normalisation: not 0/0 when the cut-off
     * underflows (fuzzing found wavelength = 1e308 m giving a NaN blur) */
    double diff = nu == 0 ? 1 : otf_circ(nu / o->cutoff);
    double s = p->sigma_px;
    switch (kind) {
    case TURB_MTF_DIFFRACTION:
        *out = diff;
        return TURB_OK;
    case TURB_MTF_PIXEL:
        /* 100 % fill square pixel: the Fourier transform of the unit box (Boreman, "Modulation
         * Transfer Function in Optical and Electro-Optical Systems", Ch. 2). */
        *out = sinc(nx) * sinc(ny);
        return TURB_OK;
    case TURB_MTF_LONG:
        /* Long exposure: exp(-D(r)/2) x diffraction (Fried 1966; Goodman, "Statistical
         * Optics", Sec. 8.5), D the wave structure function; in the near-field form used here
         * it equals the phase structure function of the point source. */
        *out = diff > 0 ? exp(-half_dphi(r, o->r0, p->outer_scale_m, model)) * diff : 0;
        return TURB_OK;
    case TURB_MTF_SHORT: {
        /* Mean tilt-removed OTF consistent with the library's tilt: LE = SE x exp(-2 pi^2 s^2 nu^2),
         * the Gaussian jitter of the per-axis sigma s [px] the fields are drawn with. Since the
         * mean OTF of any aberrated uniform pupil is <= the diffraction OTF (Cauchy-Schwarz on
         * the pupil autocorrelation), the atmospheric factor is clamped at 1 (log <= 0): where
         * the jitter removes more than the atmosphere's phase (alpha_eff > 1 near r = D), or
         * where LE underflows, the ratio would otherwise exceed 1 or be 0/0. */
        if (model != TURB_ATM_KOLMOGOROV)
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "model = von Karman with kind = short: the library's tilt sigma (Eq. 1) has no outer "
                              "scale, so the consistent short exposure is defined for Kolmogorov only");
        if (diff <= 0) {
            *out = 0;
            return TURB_OK;
        }
        double l = -half_dphi(r, o->r0, 0, model) + 2 * TURB_PI * TURB_PI * s * s * nu * nu;
        *out = exp(l < 0 ? l : 0) * diff;
        return TURB_OK;
    }
    case TURB_MTF_FRIED_NEAR:
    case TURB_MTF_FRIED_FAR: {
        /* Fried (1966) short exposure: exp{-3.44 (r/r0)^(5/3) [1 - alpha (r/D)^(1/3)]} x diffraction,
         * alpha = 1 (near field), 1/2 (far field); 3.44 = C_688 / 2. */
        if (model != TURB_ATM_KOLMOGOROV)
            return turb__fail(TURB_ERR_INVALID_ARG, "model = von Karman with a Fried short exposure: Kolmogorov only");
        double alpha = kind == TURB_MTF_FRIED_NEAR ? 1.0 : 0.5;
        if (diff <= 0) {
            *out = 0;
            return TURB_OK;
        }
        double l = -half_dphi(r, o->r0, 0, model) * (1 - alpha * cbrt(r / p->aperture_m));
        *out = exp(l) * diff;
        return TURB_OK;
    }
    }
    return turb__fail(TURB_ERR_INVALID_ARG, "kind = %d: must be a turb_mtf_kind (0..5)", (int)kind);
}

turb_status turb_mtf(const turb_params *params, turb_mtf_kind kind, turb_atmosphere model, size_t n,
                     const double *nu_x, const double *nu_y, double *out)
{
    turb_status st;
    if ((st = turb__check_ptr(params, "params")) != TURB_OK) return st;
    if ((int)kind < 0 || (int)kind > TURB_MTF_FRIED_FAR)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "kind = %d: must be TURB_MTF_LONG (0), SHORT (1), DIFFRACTION (2), PIXEL (3), FRIED_NEAR "
                          "(4) or FRIED_FAR (5)",
                          (int)kind);
    if (model != TURB_ATM_KOLMOGOROV && model != TURB_ATM_VON_KARMAN)
        return turb__fail(TURB_ERR_INVALID_ARG, "model = %d: must be TURB_ATM_KOLMOGOROV (0) or TURB_ATM_VON_KARMAN (1)",
                          (int)model);
    if (n == 0) return TURB_OK;
    if ((st = turb__check_ptr(nu_x, "nu_x")) != TURB_OK) return st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(nu_x[i]) || (nu_y && !isfinite(nu_y[i])))
            return turb__fail(TURB_ERR_INVALID_ARG, "nu[%zu] = (%g, %g): frequencies must be finite (cycles/px)", i,
                              nu_x[i], nu_y ? nu_y[i] : 0.0);
    turb_params p = *params;
    if ((st = turb_params_derive(&p)) != TURB_OK) return st;
    turb_optics o;
    if ((st = turb_optics_derive(&p, &o)) != TURB_OK) return st;
    for (size_t i = 0; i < n; ++i)
        if ((st = turb__mtf_eval(&p, &o, kind, model, nu_x[i], nu_y ? nu_y[i] : 0, &out[i])) != TURB_OK) return st;
    return TURB_OK;
}
