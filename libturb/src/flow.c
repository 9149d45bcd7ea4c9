/* Frozen flow: the layers a plan moves, the life of their screens, the report
 * (docs/frozen_flow.md). */
#define _POSIX_C_SOURCE 200809L
#include "flow.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "two_scale.h"

static int n_layers_of(const turb_opts *o) { return o->n_layers ? o->n_layers : 4; }

/* Layers' shifts -> extra margins 2 |d| T_target on each axis, at most a quarter of
 * the image side (or 64 px for small images): the FFTs' cost grows with it, and a layer fast enough to need
 * more moves its fine scales out of correlation within a few frames anyway (its
 * screens then live shorter, which the report and the theory's envelope say). */
static void extra_from(const turb__layer_set *s, int H, int W, turb__flow_extra *fx)
{
    double mx = 0, my = 0;
    for (int j = 0; j < s->n; ++j) mx = fmax(mx, fabs(s->L[j].shift_x)), my = fmax(my, fabs(s->L[j].shift_y));
    int U = H > W ? H : W;
    double cap = fmax(ceil(TURB_FLOW_MARGIN_SHARE * U), TURB_FLOW_MARGIN_MIN);
    fx->x = (int)fmin(ceil(2 * mx * TURB_FLOW_EPOCH_TARGET), cap);
    fx->y = (int)fmin(ceil(2 * my * TURB_FLOW_EPOCH_TARGET), cap);
    fx->n_layers = s->n;
}

int turb__flow_extra_of(const turb__method_env *env, turb__flow_extra *fx)
{
    const turb_opts *o = env->opts;
    if (!o->wind) return 0;
    turb__layer_set s;
    if (turb__layer_set_build(env->params, (turb_geometry)o->geometry, n_layers_of(o), o->wind, o->n_wind,
                              o->frame_rate, 0, &s) != TURB_OK) {
        /* validated before: cannot fail but for memory; size as without margins */
        fx->x = fx->y = 0, fx->n_layers = n_layers_of(o);
        return 1;
    }
    extra_from(&s, env->H, env->W, fx);
    turb__layer_set_free(&s);
    return 1;
}

turb_status turb__flow_create(const turb__method_env *env, turb__flow **out)
{
    *out = NULL;
    const turb_opts *o = env->opts;
    if (!o->wind) return TURB_OK;
    turb__flow *f = calloc(1, sizeof *f);
    if (!f) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (frozen flow)");
    turb_status st = turb__layer_set_build(env->params, (turb_geometry)o->geometry, n_layers_of(o), o->wind,
                                           o->n_wind, o->frame_rate, 1, &f->layers);
    if (st != TURB_OK) {
        free(f);
        return st;
    }
    f->n = f->layers.n;
    f->boiling = o->boiling, f->frame_rate = o->frame_rate;
    for (int j = 0; j < f->n; ++j)
        for (int k = 0; k < 3; ++k) f->slot_epoch[j][k] = -1;
    *out = f;
    return TURB_OK;
}

void turb__flow_take_spectra(turb__flow *f, int j, double **P_hi, double **P_lo, double **wP)
{
    f->P_hi[j] = *P_hi, f->P_lo[j] = *P_lo, f->wP[j] = *wP;
    *P_hi = *P_lo = *wP = NULL;
}

/* The screens' life T_j [frames]. A screen is shared by frames up to 2T apart, so
 * the lags it must carry reach the image side plus 2 |d| T: T = (slack) / (2 |d|)
 * per grid and axis, where the slack is the grid's period beyond the image and the
 * part's own decay margin (high grid: the design's wrap margin; coarse grid: the
 * lag k2c / k2 its second split makes negligible). boiling > 0 caps T at
 * frame_rate / boiling: then E(T) = 1 / pi ~ e^{-1} at the eddy lifetime. */
void turb__flow_set_epochs(turb__flow *f, const turb__ts_design *d, int H, int W)
{
    double slack_hx = d->Mhx - W - d->margin, slack_hy = d->Mhy - H - d->margin;
    double span = (double)d->N * d->s, mid_decay = d->tier.k2c / d->k2;
    double slack_lx = span - W - mid_decay, slack_ly = span - H - mid_decay;
    double T_boil = f->boiling > 0 ? f->frame_rate / f->boiling : INFINITY;
    char *r = f->report;
    size_t left = sizeof f->report;
    int w = snprintf(r, left, "; frozen flow: %d layers at %.4g Hz, boiling %.3g 1/s:", f->n, f->frame_rate, f->boiling);
    r += w, left -= (size_t)w;
    for (int j = 0; j < f->n; ++j) {
        const turb_layer *L = &f->layers.L[j];
        double T = INFINITY, ax = fabs(L->shift_x), ay = fabs(L->shift_y);
        if (ax > 0) T = fmin(T, fmin(slack_hx, slack_lx) / (2 * ax));
        if (ay > 0) T = fmin(T, fmin(slack_hy, slack_ly) / (2 * ay));
        f->wrap_limited[j] = T < T_boil;
        T = fmin(T, T_boil);
        f->T[j] = isinf(T) ? 0 : (T < 1 ? 1 : (T > 1e15 ? (int64_t)1e15 : (int64_t)floor(T)));
        if (left > 1) {
            w = snprintf(r, left, " [xi %.3f, share %.3f, %.3g, %.3g px/frame, screen life %s%lld frames%s]", L->xi,
                         L->share, L->shift_x, L->shift_y, f->T[j] ? "2 x " : "", (long long)f->T[j],
                         f->T[j] == 0 ? " (for ever)" : (f->wrap_limited[j] ? " (wrap margin)" : " (boiling)"));
            if (w > 0 && (size_t)w < left) r += w, left -= (size_t)w;
        }
    }
}

void turb__flow_weights(const turb__flow *f, int j, int64_t t, int64_t *e0, double *wA, double *wB)
{
    int64_t T = f->T[j];
    if (T == 0) {
        *e0 = 0, *wA = 1, *wB = 0;
        return;
    }
    *e0 = t / T;
    double u = (double)(t - *e0 * T) / (double)T;
    *wA = cos(0.5 * TURB_PI * u), *wB = u > 0 ? sin(0.5 * TURB_PI * u) : 0;
}

static double overlap(const turb__flow *f, int j, int64_t t, int64_t tau)
{
    int64_t a, b;
    double a0, a1, b0, b1, s = 0;
    turb__flow_weights(f, j, t, &a, &a0, &a1);
    turb__flow_weights(f, j, t + tau, &b, &b0, &b1);
    /* screens a, a+1 at t against b, b+1 at t + tau */
    if (a == b) s += a0 * b0 + a1 * b1;
    if (a + 1 == b) s += a1 * b0;
    if (a == b + 1) s += a0 * b1;
    return s;
}

double turb__flow_envelope(const turb__flow *f, int j, int64_t tau)
{
    int64_t T = f->T[j];
    if (tau < 0) tau = -tau;
    if (T == 0) return 1;
    if (tau >= 2 * T) return 0;
    if (T <= 65536) { /* exact: the mean over one period of the weights' phase */
        double s = 0;
        for (int64_t t = 0; t < T; ++t) s += overlap(f, j, t, tau);
        return s / (double)T;
    }
    /* continuous limit, O(1/T) from the sum */
    double x = (double)tau / (double)T, c = 0.5 * TURB_PI * x;
    return (1 - 0.5 * x) * cos(c) + sin(c) / TURB_PI;
}

void turb__flow_release_device(turb__flow *f);

void turb__flow_free(turb__flow *f)
{
    if (!f) return;
    turb__flow_release_device(f);
    for (int j = 0; j < TURB_FLOW_MAX_LAYERS; ++j) free(f->P_hi[j]), free(f->P_lo[j]), free(f->wP[j]);
    turb__layer_set_free(&f->layers);
    free(f);
}
