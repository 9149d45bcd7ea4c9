/* The spatial scales of the short-exposure PSF that the planner derives per scene
 * (docs/blur.md, "Spatial scales"): how far apart two sources must be before the
 * sharpness of their PSFs (energy within lambda / (2 r0) of the centroid)
 * decorrelates, how many independent isoplanatic patches one pixel averages, and how
 * much the sharpness fluctuates across the field. Host only.
 *
 * Decorrelation. A layer at xi (from the camera) is crossed by the pupil's rays of
 * image angle theta over a disc of diameter D (1 - xi) (spherical wave) centred at
 * theta xi L. Two directions theta apart read the layer through discs shifted by
 * theta xi L, i.e. by u = theta t / theta_D of a disc diameter, t = xi / (1 - xi).
 * The phase the two pupils share in that layer is the overlap fraction of the discs,
 *   A(u) = (2/pi) [acos u - u sqrt(1 - u^2)]  (u < 1; 0 beyond),
 * and sharpness is quadratic in the pupil field, so its correlation goes as the square
 * of the shared part. Weighted by the layer's share of the pupil's phase variance,
 * w(xi) ~ Cn^2(xi) (1 - xi)^(5/3) (r0's spherical-wave weight):
 *   c(d) = \int w(xi) A(kappa d t(xi) / (f theta_D))^2 dxi / \int w,   d in px.
 * kappa scales the footprint down to the aberrations that set the sharpness: between
 * the aperture D (weak turbulence: defocus, astigmatism) and r0 (speckle), taken as
 * their geometric mean, D_eff = sqrt(D r0) / K_SCALE, i.e. kappa = K_SCALE sqrt(D/r0).
 * K_SCALE = 1.14 is fitted to one number: the layered reference's half-decorrelation at
 * the long-focal scene (~10 px, D/r0 3.07, f theta_D 25 px; docs/blur.md). The model
 * then predicts fig10 / fig11 / fig12 at 1.21 / 1.72 / 1.11 px against the reference's
 * 1.1 / 1.8 / 0.8 px (tests/python/test_psf_scales.py).
 *
 * Pixel-wide sources average the point sources within the pixel box: their sharpness
 * has the correlation c_pix(d) = <c(|d + a - b|)>_{a,b in the box} / <c(|a - b|)>, and
 * the variance of one point's times n_eff^-1, n_eff = 1 / <c(|a - b|)>_{a,b in the box}
 * (the variance of a mean of correlated values). Box: 6 x 6 samples.
 *
 * Fluctuation. In the speckle regime (D/r0 >> 1) the PSF's intensity has
 * Cov(I(u), I(u')) = I(u) I(u') |mu(u - u')|^2, mu the diffraction-limited amplitude
 * PSF (Goodman, "Speckle Phenomena in Optics", 2007, Ch. 3-4). For s = \int I g,
 * g = exp(-|u|^2 / 2R^2), R = lambda / (2 r0), and a = <I> g smooth on the speckle
 * scale: Var s = \int a^2 du \int |mu|^2 = \int a^2 / \int T_diff, with
 * \int T_diff d^2nu = pi nu_c^2 / 4 (the pupil's area in frequency units), so
 *   CV^2 = \int a^2 / ((\int a)^2 pi nu_c^2 / 4),
 * <I> the mean short-exposure PSF (the inverse Hankel transform of turb_mtf SHORT).
 * Only the scattered part of the field is speckle: its share of the energy is 1 - exp(-s2),
 * s2 = 0.134 (D/r0)^(5/3) the tilt-removed phase variance (Noll 1976). In weak turbulence the
 * sharpness fluctuates as the Strehl ratio 1 - s2_realised does, by O(s2); CV is multiplied by
 * 1 - exp(-s2), which is 1 in the speckle regime and s2 in the weak limit (an interpolation,
 * not derived between: at D/r0 = 3.07 it gives 0.25 against the reference's 0.078). */
#define _DEFAULT_SOURCE 1
#include "physics/psf_scales.h"

#include <math.h>
#include <stdlib.h>

#define K_SCALE 1.14    /* fitted: the long-focal reference's ~10 px half-decorrelation (see above) */
#define N_XI 128        /* midpoint cells of the path */
#define N_BOX 6         /* box samples per axis for the pixel average */

typedef struct {
    double w[N_XI], t[N_XI]; /* layer weights (sum 1) and t = xi / (1 - xi) */
    double scale;            /* kappa / (f theta_D) [1/px] */
} corr_model;

/* Cn^2 at xi (constant or the piecewise-linear profile over [0, 1]). */
double turb__cn2_at(const turb_params *p, double xi)
{
    if (!p->cn2_profile) return p->cn2;
    int n = p->cn2_profile_len;
    double u = xi * (n - 1);
    int i = (int)u;
    if (i >= n - 1) return p->cn2_profile[n - 1];
    if (i < 0) i = 0;
    return p->cn2_profile[i] + (u - i) * (p->cn2_profile[i + 1] - p->cn2_profile[i]);
}

static double overlap(double u)
{
    u = fabs(u);
    return u >= 1 ? 0 : (2 / M_PI) * (acos(u) - u * sqrt(1 - u * u));
}

/* c(d) of point sources d px apart (header). */
static double c_point(const corr_model *m, double d)
{
    double c = 0;
    for (int i = 0; i < N_XI; ++i) {
        double a = overlap(m->scale * d * m->t[i]);
        c += m->w[i] * a * a;
    }
    return c;
}

/* <c(|d e_x + a - b|)> over pairs of box samples (the difference of two box samples
 * takes the offset (k, l) / N_BOX with multiplicity (N_BOX - |k|)(N_BOX - |l|)). */
static double c_box(const corr_model *m, double d)
{
    double acc = 0, wsum = 0;
    for (int k = -(N_BOX - 1); k < N_BOX; ++k)
        for (int l = -(N_BOX - 1); l < N_BOX; ++l) {
            double wt = (double)(N_BOX - abs(k)) * (N_BOX - abs(l));
            acc += wt * c_point(m, hypot(d + (double)k / N_BOX, (double)l / N_BOX));
            wsum += wt;
        }
    return acc / wsum;
}

/* Where f (decreasing from f(0) = 1) falls to 1/2: bracket by doubling, then bisection. */
static double half_point(const corr_model *m, double norm, int box)
{
    double lo = 0, hi = 0.25;
    for (int i = 0; i < 60 && (box ? c_box(m, hi) : c_point(m, hi)) / norm > 0.5; ++i) lo = hi, hi *= 2;
    for (int i = 0; i < 30; ++i) {
        double mid = 0.5 * (lo + hi);
        if ((box ? c_box(m, mid) : c_point(m, mid)) / norm > 0.5) lo = mid;
        else hi = mid;
    }
    return 0.5 * (lo + hi);
}

/* Speckle CV of point sharpness (header): radial quadrature of the mean PSF and of a = <I> g. */
static double speckle_cv(const turb_params *p, const turb_optics *op)
{
    enum { NNU = 600, NR = 320 };
    double R = 0.5 * op->lambda_over_r0_px, nuc = op->cutoff;
    if (!(R > 0) || !isfinite(R) || !(nuc > 0)) return 0;
    double numax = fmin(nuc, sqrt(0.5)), dnu = numax / NNU, rmax = 6 * R, dr = rmax / NR;
    double T[NNU];
    for (int i = 0; i < NNU; ++i) {
        double nu = (i + 0.5) * dnu;
        if (turb__mtf_eval(p, op, TURB_MTF_SHORT, TURB_ATM_KOLMOGOROV, nu, 0, &T[i]) != TURB_OK) return 0;
    }
    double s1 = 0, s2 = 0;
    for (int j = 0; j < NR; ++j) {
        double r = (j + 0.5) * dr, I = 0;
        for (int i = 0; i < NNU; ++i) {
            double nu = (i + 0.5) * dnu;
            I += T[i] * j0(2 * M_PI * nu * r) * nu;
        }
        I *= 2 * M_PI * dnu;
        double a = I * exp(-r * r / (2 * R * R));
        s1 += 2 * M_PI * r * dr * a, s2 += 2 * M_PI * r * dr * a * a;
    }
    double sig2 = 0.134 * pow(op->d_over_r0, 5.0 / 3.0);
    return s1 > 0 ? sqrt(s2 / (s1 * s1 * M_PI * nuc * nuc / 4)) * -expm1(-sig2) : 0;
}

turb_status turb__psf_scales(const turb_params *p, const turb_optics *op, turb_psf_scales *out)
{
    memset(out, 0, sizeof *out);
    double D = p->focal_length / p->f_number;
    out->footprint_px = D / p->distance * p->focal_length / p->pixel_pitch;
    out->n_eff = 1;
    if (!isfinite(op->r0) || !(op->d_over_r0 > 0)) { /* Cn^2 = 0: one fixed PSF, nothing decorrelates */
        out->decorrelation_px = out->pixel_decorrelation_px = INFINITY;
        return TURB_OK;
    }
    corr_model m;
    double ws = 0;
    for (int i = 0; i < N_XI; ++i) {
        double xi = (i + 0.5) / N_XI;
        m.w[i] = turb__cn2_at(p, xi) * pow(1 - xi, 5.0 / 3.0), m.t[i] = xi / (1 - xi);
        ws += m.w[i];
    }
    if (!(ws > 0)) return turb__fail(TURB_ERR_INTERNAL, "psf scales: the path carries no Cn^2");
    for (int i = 0; i < N_XI; ++i) m.w[i] /= ws;
    m.scale = K_SCALE * sqrt(op->d_over_r0) / out->footprint_px;
    out->decorrelation_px = half_point(&m, 1, 0);
    double c0 = c_box(&m, 0);
    out->n_eff = c0 > 0 ? fmax(1, 1 / c0) : 1;
    out->pixel_decorrelation_px = half_point(&m, c0, 1);
    out->sharpness_cv = speckle_cv(p, op);
    out->pixel_sharpness_cv = out->sharpness_cv / sqrt(out->n_eff);
    return TURB_OK;
}

double turb__psf_kappa(const turb_optics *op) { return K_SCALE * sqrt(op->d_over_r0); }

void turb__psf_cells_box(const turb_params *p, const turb_optics *op, double dx, double dy, double *xi, double *c)
{
    /* c_box split over the path's cells (weights normalised over the path) */
    double D = p->focal_length / p->f_number, fp = D / p->distance * p->focal_length / p->pixel_pitch;
    double scale = K_SCALE * sqrt(op->d_over_r0) / fp, ws = 0, wsum = 0, w[N_XI];
    for (int i = 0; i < N_XI; ++i) {
        xi[i] = (i + 0.5) / N_XI, c[i] = 0;
        w[i] = turb__cn2_at(p, xi[i]) * pow(1 - xi[i], 5.0 / 3.0), ws += w[i];
    }
    for (int k = -(N_BOX - 1); k < N_BOX; ++k)
        for (int l = -(N_BOX - 1); l < N_BOX; ++l) {
            double wt = (double)(N_BOX - abs(k)) * (N_BOX - abs(l)), r = hypot(dx + (double)k / N_BOX, dy + (double)l / N_BOX);
            for (int i = 0; i < N_XI; ++i) {
                double a = overlap(scale * r * xi[i] / (1 - xi[i]));
                c[i] += wt * a * a;
            }
            wsum += wt;
        }
    for (int i = 0; i < N_XI; ++i) c[i] = ws > 0 ? c[i] * w[i] / ws / wsum : 0;
}

double turb__blend_half_cells(void)
{
    /* The normalised bilinear blend of i.i.d. node values v_i (psf_scales.h): along one axis,
     * with the tent weights w_b(x), the correlation at separation d (in cells), averaged over
     * positions x in [0, 1): < sum_b w_b(x) w_b(x+d) / sqrt(sum w_b(x)^2 sum w_b(x+d)^2) >_x.
     * The other axis' weights cancel. Its half point, by bisection. */
    double lo = 0, hi = 2;
    for (int it = 0; it < 50; ++it) {
        double d = 0.5 * (lo + hi), acc = 0;
        enum { NX = 2000 };
        for (int i = 0; i < NX; ++i) {
            double x = (i + 0.5) / NX, y = x + d, fy = y - floor(y);
            long by = (long)floor(y);
            /* nodes 0 and 1 for x; by and by + 1 for y */
            double wx0 = 1 - x, wx1 = x, wy0 = 1 - fy, wy1 = fy, num = 0;
            if (by == 0) num = wx0 * wy0 + wx1 * wy1;
            else if (by == 1) num = wx1 * wy0;
            acc += num / sqrt((wx0 * wx0 + wx1 * wx1) * (wy0 * wy0 + wy1 * wy1));
        }
        if (acc / NX > 0.5) lo = d;
        else hi = d;
    }
    return 0.5 * (lo + hi);
}
