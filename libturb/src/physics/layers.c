/* Frozen-flow layers and the space-time correlation (docs/frozen_flow.md).
 *
 * G(s) = \int_0^1 w(xi) H_xi(s/m) / m dxi (correlation.c) is an integral over the path, so
 * cutting [0, 1] into intervals splits G, hence the rank-one spectrum S(k) khat khat^T and
 * b_par, b_perp, exactly: S = sum_j S_j. Each interval is modelled by a correlation model
 * restricted to it (turb__corr_model_create_ex), whose N0 is its part of the path's N0.
 *
 * Frozen flow (Taylor): a layer at xi carries its screen with the transverse wind v.
 * The beam of image direction theta crosses the layer at xi L theta (spherical
 * geometry, docs/geometry.md), so a screen shift u moves the layer's field by the angle
 * u / (xi L): v f / (xi L p) px/s for focal length f and pixel pitch p. The paper's
 * form of Eq. (12) reads separations at the layer as xi (1 - xi) L theta; for it the
 * same argument gives v f / (xi (1 - xi) L p), which keeps its frozen flow consistent
 * with its own spatial correlation. */
#include "physics/physics.h"

#include <stdlib.h>

#define MAX_LAYERS 256

turb_status turb__check_wind(const double *wind, int n_wind)
{
    turb_status st;
    if ((st = turb__check_ptr(wind, "wind"))) return st;
    if (n_wind < 1 || n_wind > 100000)
        return turb__fail(TURB_ERR_INVALID_ARG, "n_wind = %d: the wind profile needs 1 to 100000 samples", n_wind);
    for (int i = 0; i < n_wind; i++) {
        double xi = wind[3 * i], vx = wind[3 * i + 1], vy = wind[3 * i + 2];
        if (!isfinite(xi) || xi < 0 || xi > 1)
            return turb__fail(TURB_ERR_INVALID_ARG, "wind[%d].xi = %g: must be in [0, 1] (distance from the camera / L)",
                              i, xi);
        if (i > 0 && !(xi > wind[3 * (i - 1)]))
            return turb__fail(TURB_ERR_INVALID_ARG, "wind[%d].xi = %g: the samples' xi must increase strictly", i, xi);
        if (!isfinite(vx) || !isfinite(vy) || fabs(vx) > 1e6 || fabs(vy) > 1e6)
            return turb__fail(TURB_ERR_INVALID_ARG, "wind[%d] = (%g, %g) m/s: must be finite, |v| <= 1e6 m/s", i, vx,
                              vy);
    }
    return TURB_OK;
}

void turb__wind_at(const double *wind, int n, double xi, double *vx, double *vy)
{
    if (n == 1 || xi <= wind[0]) {
        *vx = wind[1], *vy = wind[2];
        return;
    }
    if (xi >= wind[3 * (n - 1)]) {
        *vx = wind[3 * (n - 1) + 1], *vy = wind[3 * (n - 1) + 2];
        return;
    }
    int i = 0;
    while (wind[3 * (i + 1)] < xi) i++;
    double f = (xi - wind[3 * i]) / (wind[3 * (i + 1)] - wind[3 * i]);
    *vx = wind[3 * i + 1] + f * (wind[3 * (i + 1) + 1] - wind[3 * i + 1]);
    *vy = wind[3 * i + 2] + f * (wind[3 * (i + 1) + 2] - wind[3 * i + 2]);
}

typedef turb__layer_set layer_set;

void turb__layer_set_free(layer_set *s)
{
    if (!s) return;
    if (s->m)
        for (int j = 0; j < s->n; j++) turb__corr_model_destroy(s->m[j]);
    free(s->m);
    free(s->L);
}

/* Prescribed layers (turb_opts.flow_layers): n_rows rows (xi_a, xi_b, shift_x, shift_y). The rows
 * whose interval lies in the path cover [0, 1] without gaps, in order; rows with xi_a >= 1 follow
 * them (layers beyond this scene's path: not built, their shifts only size the grids' margins). */
turb_status turb__check_flow_layers(const double *rows, int n_rows)
{
    turb_status st;
    if ((st = turb__check_ptr(rows, "flow_layers"))) return st;
    if (n_rows < 1 || n_rows > MAX_LAYERS)
        return turb__fail(TURB_ERR_INVALID_ARG, "flow_layers: %d rows, must be in [1, %d]", n_rows, MAX_LAYERS);
    double end = 0.0;
    for (int j = 0; j < n_rows; j++) {
        double a = rows[4 * j], b = rows[4 * j + 1], sx = rows[4 * j + 2], sy = rows[4 * j + 3];
        if (!isfinite(a) || !isfinite(b) || !(a >= 0) || !(b > a) || b > 1e12)
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "flow_layers[%d] = (xi_a %g, xi_b %g): must be finite with 0 <= xi_a < xi_b <= 1e12", j,
                              a, b);
        if (!isfinite(sx) || !isfinite(sy) || fabs(sx) > 1e6 || fabs(sy) > 1e6)
            return turb__fail(TURB_ERR_INVALID_ARG, "flow_layers[%d] shift = (%g, %g) px/frame: must be finite, "
                              "|shift| <= 1e6", j, sx, sy);
        if (end < 1.0) { /* a layer in the path: it starts where the last ended */
            if (a != end)
                return turb__fail(TURB_ERR_INVALID_ARG, "flow_layers[%d].xi_a = %.17g: must be %.17g (the layers in "
                                  "the path cover [0, 1] without gaps, in order)", j, a, end);
            if (b > 1.0)
                return turb__fail(TURB_ERR_INVALID_ARG, "flow_layers[%d].xi_b = %.17g: the last layer in the path must "
                                  "end at xi = 1 exactly", j, b);
            end = b;
        } else if (!(a >= 1.0))
            return turb__fail(TURB_ERR_INVALID_ARG, "flow_layers[%d].xi_a = %g: after the path's layers only layers "
                              "beyond it (xi_a >= 1) may follow", j, a);
    }
    if (end < 1.0)
        return turb__fail(TURB_ERR_INVALID_ARG, "flow_layers: the rows end at xi = %.17g, they must cover [0, 1]", end);
    return TURB_OK;
}

static turb_status build(const turb_params *params, turb_geometry geometry, int n_layers, const double *rows,
                         const double *wind, int n_wind, double frame_rate, int keep_models, layer_set *s);

turb_status turb__layer_set_build(const turb_params *params, turb_geometry geometry, int n_layers,
                                   const double *wind, int n_wind, double frame_rate, int keep_models,
                                   layer_set *s)
{
    return build(params, geometry, n_layers, NULL, wind, n_wind, frame_rate, keep_models, s);
}

turb_status turb__layer_set_build_rows(const turb_params *params, turb_geometry geometry, int n_rows,
                                       const double *rows, const double *wind, int n_wind, double frame_rate,
                                       int keep_models, layer_set *s)
{
    s->n = 0, s->L = NULL, s->m = NULL, s->shift_max_x = s->shift_max_y = 0;
    turb_status st = turb__check_flow_layers(rows, n_rows);
    if (st) return st;
    int n = 0;
    while (n < n_rows && rows[4 * n] < 1.0) n++;
    if ((st = build(params, geometry, n, rows, wind, n_wind, frame_rate, keep_models, s))) return st;
    for (int j = 0; j < n_rows; j++)
        s->shift_max_x = fmax(s->shift_max_x, fabs(rows[4 * j + 2])),
        s->shift_max_y = fmax(s->shift_max_y, fabs(rows[4 * j + 3]));
    return TURB_OK;
}

static turb_status build(const turb_params *params, turb_geometry geometry, int n_layers, const double *rows,
                         const double *wind, int n_wind, double frame_rate, int keep_models, layer_set *s)
{
    turb_status st;
    s->n = 0, s->L = NULL, s->m = NULL, s->shift_max_x = s->shift_max_y = 0;
    if ((st = turb__check_ptr(params, "params"))) return st;
    if (geometry != TURB_GEOMETRY_SPHERICAL && geometry != TURB_GEOMETRY_PAPER)
        return turb__fail(TURB_ERR_INVALID_ARG, "geometry = %d: must be TURB_GEOMETRY_SPHERICAL (0) or TURB_GEOMETRY_PAPER (1)",
                          (int)geometry);
    if (n_layers < 1 || n_layers > MAX_LAYERS)
        return turb__fail(TURB_ERR_INVALID_ARG, "n_layers = %d: must be in [1, %d]", n_layers, MAX_LAYERS);
    if (!isfinite(frame_rate) || !(frame_rate > 0 && frame_rate <= 1e9))
        return turb__fail(TURB_ERR_INVALID_ARG, "frame_rate = %g Hz: must be in (0, 1e9]", frame_rate);
    if ((st = turb__check_wind(wind, n_wind))) return st;
    s->p = *params;
    if ((st = turb_params_derive(&s->p))) return st;
    const turb_params *p = &s->p;
    turb__corr_model *full;
    if ((st = turb__corr_model_create_ex(p->rho, p->cn2_profile, p->cn2_profile_len, (int)geometry, 0.0, 1.0, &full)))
        return st;
    s->L = calloc((size_t)n_layers, sizeof *s->L);
    s->m = calloc((size_t)n_layers, sizeof *s->m);
    if (!s->L || !s->m) {
        turb__corr_model_destroy(full);
        turb__layer_set_free(s);
        return turb__fail(TURB_ERR_NO_MEMORY, "layers: out of memory");
    }
    s->n = n_layers;
    /* boundaries: equal parts of W = \int_0^1 w, by bisection on the exact \int_0^x w */
    double W = turb__corr_w_integral(full, 0.0, 1.0), N0 = turb__corr_norm(full);
    double xa = 0.0;
    for (int j = 0; j < n_layers && st == TURB_OK; j++) {
        double xb = 1.0;
        if (rows) xa = rows[4 * j], xb = rows[4 * j + 1];
        else if (j < n_layers - 1) {
            double target = W * (j + 1) / n_layers, lo = xa, hi = 1.0;
            for (int it = 0; it < 80; it++) {
                double mid = 0.5 * (lo + hi);
                if (turb__corr_w_integral(full, 0.0, mid) < target) lo = mid;
                else hi = mid;
            }
            xb = 0.5 * (lo + hi);
        }
        turb_layer *Lj = &s->L[j];
        Lj->xi_a = xa, Lj->xi_b = xb;
        /* variance-weighted centre: \int xi w IH_xi / \int w IH_xi by 6-point Gauss-Legendre
         * on 8 sub-intervals (the centre is the layer's representative point; the
         * correlation itself does not depend on it) */
        static const double gx[6] = {-0.9324695142031521, -0.6612093864662645, -0.2386191860831969,
                                     0.2386191860831969,  0.6612093864662645,  0.9324695142031521};
        static const double gw[6] = {0.1713244923791704, 0.3607615730481386, 0.4679139345726910,
                                     0.4679139345726910, 0.3607615730481386, 0.1713244923791704};
        double num = 0, den = 0;
        for (int q = 0; q < 8; q++) {
            double a = xa + (xb - xa) * q / 8.0, b = xa + (xb - xa) * (q + 1) / 8.0, h = 0.5 * (b - a);
            for (int i = 0; i < 6; i++) {
                double x = a + h + h * gx[i], v = gw[i] * h * turb__corr_w(full, x) * turb__corr_IH_xi(full, x);
                num += v * x, den += v;
            }
        }
        Lj->xi = den > 0 ? num / den : 0.5 * (xa + xb);
        if ((st = turb__corr_model_create_ex(p->rho, p->cn2_profile, p->cn2_profile_len, (int)geometry, xa, xb,
                                             &s->m[j])))
            break;
        Lj->share = turb__corr_norm(s->m[j]) / N0;
        turb__wind_at(wind, n_wind, Lj->xi, &Lj->vx, &Lj->vy);
        /* px per frame: v f / (L scale(xi) p) / frame_rate */
        double px_per_m = p->focal_length / (p->pixel_pitch * p->distance * turb__geom_layer_scale((int)geometry, Lj->xi)) /
                          frame_rate;
        Lj->shift_x = Lj->vx * px_per_m;
        Lj->shift_y = Lj->vy * px_per_m;
        if (rows) /* prescribed: the shared layer's image motion; the wind stays the profile's at xi */
            Lj->shift_x = rows[4 * j + 2], Lj->shift_y = rows[4 * j + 3];
        if (!keep_models) {
            turb__corr_model_destroy(s->m[j]);
            s->m[j] = NULL;
        }
        xa = xb;
    }
    turb__corr_model_destroy(full);
    if (st != TURB_OK) turb__layer_set_free(s);
    return st;
}

turb_status turb_layers(const turb_params *params, turb_geometry geometry, int n_layers, const double *wind,
                        int n_wind, double frame_rate, turb_layer *out)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out"))) return st;
    layer_set s;
    if ((st = turb__layer_set_build(params, geometry, n_layers, wind, n_wind, frame_rate, 0, &s))) return st;
    for (int j = 0; j < n_layers; j++) out[j] = s.L[j];
    turb__layer_set_free(&s);
    return TURB_OK;
}

turb_status turb_space_time_correlation(const turb_params *params, turb_geometry geometry, int n_layers,
                                        const double *wind, int n_wind, double frame_rate, double boiling, size_t n,
                                        const double *dx, const double *dy, const double *tau, double *B)
{
    turb_status st;
    if (!isfinite(boiling) || !(boiling >= 0))
        return turb__fail(TURB_ERR_INVALID_ARG, "boiling = %g 1/s: the decorrelation rate must be finite and >= 0",
                          boiling);
    if (n > 0 && ((st = turb__check_ptr(dx, "dx")) || (st = turb__check_ptr(dy, "dy")) ||
                  (st = turb__check_ptr(tau, "tau")) || (st = turb__check_ptr(B, "B"))))
        return st;
    for (size_t i = 0; i < n; i++)
        if (!isfinite(dx[i]) || !isfinite(dy[i]) || !isfinite(tau[i]) || fabs(dx[i]) > 1e12 || fabs(dy[i]) > 1e12 ||
            fabs(tau[i]) > 1e12)
            return turb__fail(TURB_ERR_INVALID_ARG, "(dx, dy, tau)[%zu] = (%g, %g, %g): must be finite, |.| <= 1e12", i,
                              dx[i], dy[i], tau[i]);
    layer_set s;
    if ((st = turb__layer_set_build(params, geometry, n_layers, wind, n_wind, frame_rate, 1, &s))) return st;
    double fthd = s.p.f_theta_d_px;
    for (size_t i = 0; i < n && st == TURB_OK; i++) {
        double b[4] = {0, 0, 0, 0}, decay = exp(-boiling * fabs(tau[i]) / frame_rate);
        for (int j = 0; j < s.n && st == TURB_OK; j++) {
            double vx = dx[i] - s.L[j].shift_x * tau[i], vy = dy[i] - s.L[j].shift_y * tau[i], r = hypot(vx, vy);
            double bp = 1, bq = 1;
            if (r > 0 && (st = turb__corr_eval(s.m[j], r / fthd, &bp, &bq))) break;
            /* Eq. (30): C = b_perp I - (b_perp - b_par) vhat vhat^T */
            double ux = r > 0 ? vx / r : 0, uy = r > 0 ? vy / r : 0, d = bq - bp, sh = s.L[j].share * decay;
            b[0] += sh * (bq - d * ux * ux);
            b[1] += sh * (-d * ux * uy);
            b[3] += sh * (bq - d * uy * uy);
        }
        B[4 * i] = b[0], B[4 * i + 1] = b[1], B[4 * i + 2] = b[1], B[4 * i + 3] = b[3];
    }
    turb__layer_set_free(&s);
    return st;
}
