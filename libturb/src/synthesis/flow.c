/* Frozen flow: the layers a plan moves, the life of their screens, the report
 * (docs/frozen_flow.md). */
#define _POSIX_C_SOURCE 200809L
#include "synthesis/flow.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "synthesis/two_scale.h"

static int n_layers_of(const turb_opts *o) { return o->n_layers ? o->n_layers : 4; }

/* The layers of o: derived from the path, or opts.flow_layers' rows as given. */
static turb_status build_layers(const turb__method_env *env, int keep_models, turb__layer_set *s)
{
    const turb_opts *o = env->opts;
    if (o->flow_layers)
        return turb__layer_set_build_rows(env->params, (turb_geometry)o->geometry, o->n_layers, o->flow_layers, o->wind,
                                          o->n_wind, o->frame_rate, keep_models, s);
    return turb__layer_set_build(env->params, (turb_geometry)o->geometry, n_layers_of(o), o->wind, o->n_wind,
                                 o->frame_rate, keep_models, s);
}

/* Layers' shifts -> extra margins 2 |d| T_target per grid and axis, capped (flow.h):
 * the FFTs' and the combine's cost grow with the pixel grid's. A layer fast enough to
 * need more moves its fine scales out of correlation within a few frames anyway; its
 * fine screens then live shorter, which the report and the theory's envelope say. */
static void extra_from(const turb__layer_set *s, int H, int W, int rigid, turb__flow_extra *fx)
{
    double mx = 0, my = 0;
    for (int j = 0; j < s->n; ++j) mx = fmax(mx, fabs(s->L[j].shift_x)), my = fmax(my, fabs(s->L[j].shift_y));
    mx = fmax(mx, s->shift_max_x), my = fmax(my, s->shift_max_y); /* prescribed rows beyond the path */
    int U = H > W ? H : W;
    double cap = fmax(ceil(TURB_FLOW_MARGIN_SHARE_FINE * U), TURB_FLOW_MARGIN_MIN_FINE);
    double cap_c = ceil(TURB_FLOW_MARGIN_SHARE_COARSE * U);
    /* rigid frozen flow: the coarse part still crossfades, and a frame moves it by about
     * pi / (2 T) of its rms against the last (tests/python/test_rigidity.py) */
    if (rigid)
        cap_c = fmax(cap_c, ceil(2 * fmin(fmax(mx, my), TURB_FLOW_RIGID_SHIFT_COARSE) * TURB_FLOW_EPOCH_MIN_COARSE_RIGID));
    fx->x = (int)fmin(ceil(2 * mx * TURB_FLOW_EPOCH_TARGET_FINE), cap);
    fx->y = (int)fmin(ceil(2 * my * TURB_FLOW_EPOCH_TARGET_FINE), cap);
    fx->coarse_x = (int)fmin(ceil(2 * mx * TURB_FLOW_EPOCH_TARGET_COARSE), cap_c);
    fx->coarse_y = (int)fmin(ceil(2 * my * TURB_FLOW_EPOCH_TARGET_COARSE), cap_c);
    fx->n_layers = s->n;
    fx->rigid = rigid;
}

void turb__flow_margins(const turb__flow *f, int H, int W, turb__flow_extra *fx)
{
    extra_from(&f->layers, H, W, !(f->boiling > 0), fx);
}

int turb__flow_extra_of(const turb__method_env *env, turb__flow_extra *fx)
{
    const turb_opts *o = env->opts;
    if (!o->wind) return 0;
    turb__layer_set s;
    if (build_layers(env, 0, &s) != TURB_OK) {
        /* validated before: cannot fail but for memory; size as without margins */
        fx->x = fx->y = fx->coarse_x = fx->coarse_y = 0, fx->n_layers = n_layers_of(o);
        return 1;
    }
    extra_from(&s, env->H, env->W, !(o->boiling > 0), fx);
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
    turb_status st = build_layers(env, 1, &f->layers);
    if (st != TURB_OK) {
        free(f);
        return st;
    }
    f->n = f->layers.n;
    f->boiling = o->boiling, f->frame_rate = o->frame_rate;
    for (int p = 0; p < 2; ++p)
        for (int j = 0; j < f->n; ++j)
            for (int k = 0; k < 3; ++k) f->slot_epoch[p][j][k] = -1;
    *out = f;
    return TURB_OK;
}

void turb__flow_take_spectra(turb__flow *f, int j, double **P_hi, double **P_lo, double **wP)
{
    f->P_hi[j] = *P_hi, f->P_lo[j] = *P_lo, f->wP[j] = *wP;
    *P_hi = *P_lo = *wP = NULL;
}

/* The screens' lives T [frames] per layer and part. A screen is shared by frames up
 * to 2T apart, so the lags it must carry reach the image side plus 2 |d| T:
 * T = slack / (2 |d|) per axis, where the slack is the grid's period beyond the image
 * less the part's own decay margin (pixel grid: the design's wrap margin; coarse
 * grid: the lag k2c / k2 its second split makes negligible). boiling > 0 caps both at
 * frame_rate / boiling: then E(T) = 1 / pi ~ e^{-1} at the eddy lifetime. */
static int64_t life(double slack_x, double slack_y, const turb_layer *L, double T_boil, int *wrap)
{
    double T = INFINITY, ax = fabs(L->shift_x), ay = fabs(L->shift_y);
    if (ax > 0) T = fmin(T, slack_x / (2 * ax));
    if (ay > 0) T = fmin(T, slack_y / (2 * ay));
    *wrap = T < T_boil;
    T = fmin(T, T_boil);
    return isinf(T) ? 0 : (T < 1 ? 1 : (T > 1e15 ? (int64_t)1e15 : (int64_t)floor(T)));
}

static const char *why(int64_t T, int wrap) { return T == 0 ? "for ever" : (wrap ? "wrap" : "boiling"); }

void turb__flow_set_epochs(turb__flow *f, const turb__ts_design *d, int H, int W)
{
    double slack_hx = d->Mhx - W - d->margin, slack_hy = d->Mhy - H - d->margin;
    double span = (double)d->N * d->s, mid_decay = d->tier.k2c / d->k2;
    double slack_lx = span - W - mid_decay, slack_ly = span - H - mid_decay;
    double T_boil = f->boiling > 0 ? f->frame_rate / f->boiling : INFINITY;
    turb__flow_rigid_setup(f, d);
    char *r = f->report;
    size_t left = sizeof f->report;
    int w = f->rigid ? snprintf(r, left,
                                "; frozen flow: %d layers at %.4g Hz, boiling %.3g 1/s, rigid fine part (reach %d px%s), "
                                "fine windows T, coarse screen lives 2T:",
                                f->n, f->frame_rate, f->boiling, f->reach,
                                f->rigid_rank == 2 ? ", two noises: aliases folded" : "")
                     : snprintf(r, left, "; frozen flow: %d layers at %.4g Hz, boiling %.3g 1/s, screen lives 2T (fine, coarse):",
                                f->n, f->frame_rate, f->boiling);
    r += w, left -= (size_t)w;
    for (int j = 0; j < f->n; ++j) {
        const turb_layer *L = &f->layers.L[j];
        if (f->rigid) /* a window holds the views of T frames and the reach on both sides */
            f->T[TURB_FLOW_FINE][j] = life(2.0 * (d->Mhx - W - 2 * f->reach - 1), 2.0 * (d->Mhy - H - 2 * f->reach - 1), L,
                                           INFINITY, &f->wrap_limited[TURB_FLOW_FINE][j]);
        else
            f->T[TURB_FLOW_FINE][j] = life(slack_hx, slack_hy, L, T_boil, &f->wrap_limited[TURB_FLOW_FINE][j]);
        f->T[TURB_FLOW_COARSE][j] = life(slack_lx, slack_ly, L, T_boil, &f->wrap_limited[TURB_FLOW_COARSE][j]);
        if (left > 1) {
            const int64_t *T = (const int64_t[]){f->T[0][j], f->T[1][j]};
            w = snprintf(r, left, " [xi %.3f, share %.3f, %.3g, %.3g px/frame, T %lld (%s), %lld (%s)]", L->xi, L->share,
                         L->shift_x, L->shift_y, (long long)T[0], why(T[0], f->wrap_limited[0][j]), (long long)T[1],
                         why(T[1], f->wrap_limited[1][j]));
            if (w > 0 && (size_t)w < left) r += w, left -= (size_t)w;
        }
    }
}

void turb__flow_weights(const turb__flow *f, int part, int j, int64_t t, int64_t *e0, double *wA, double *wB)
{
    int64_t T = f->T[part][j];
    if (T == 0) {
        *e0 = 0, *wA = 1, *wB = 0;
        return;
    }
    *e0 = t / T;
    if (part == TURB_FLOW_FINE && f->rigid) { /* one window at a time, nothing crossfaded */
        *wA = 1, *wB = 0;
        return;
    }
    double u = (double)(t - *e0 * T) / (double)T;
    *wA = cos(0.5 * TURB_PI * u), *wB = u > 0 ? sin(0.5 * TURB_PI * u) : 0;
}

void turb__flow_weights_at(const turb__flow *f, int part, int j, double t, int64_t *e0, double *wA, double *wB)
{
    int64_t T = f->T[part][j];
    if (t == floor(t) || T == 0) {
        turb__flow_weights(f, part, j, (int64_t)floor(t), e0, wA, wB);
        return;
    }
    *e0 = (int64_t)floor(t / (double)T);
    if (part == TURB_FLOW_FINE && f->rigid) {
        *wA = 1, *wB = 0;
        return;
    }
    double u = (t - (double)(*e0 * T)) / (double)T;
    if (u < 0) u = 0; /* rounding of t / T next to an epoch boundary */
    if (u >= 1) u = nextafter(1.0, 0.0);
    *wA = cos(0.5 * TURB_PI * u), *wB = u > 0 ? sin(0.5 * TURB_PI * u) : 0;
}

int turb__flow_pairable(const turb__flow *f, const double t[2])
{
    if (!(t[0] <= t[1])) return 0;
    for (int pt = 0; pt < 2; ++pt)
        for (int j = 0; j < f->n; ++j) {
            int64_t e0, e1;
            double a, b;
            turb__flow_weights_at(f, pt, j, t[0], &e0, &a, &b);
            turb__flow_weights_at(f, pt, j, t[1], &e1, &a, &b);
            if (e1 - e0 > 1) return 0;
        }
    return 1;
}

static double overlap(const turb__flow *f, int part, int j, int64_t t, int64_t tau)
{
    int64_t a, b;
    double a0, a1, b0, b1, s = 0;
    turb__flow_weights(f, part, j, t, &a, &a0, &a1);
    turb__flow_weights(f, part, j, t + tau, &b, &b0, &b1);
    /* screens a, a+1 at t against b, b+1 at t + tau */
    if (a == b) s += a0 * b0 + a1 * b1;
    if (a + 1 == b) s += a1 * b0;
    if (a == b + 1) s += a0 * b1;
    return s;
}

double turb__flow_envelope(const turb__flow *f, int part, int j, int64_t tau)
{
    int64_t T = f->T[part][j];
    if (tau < 0) tau = -tau;
    if (T == 0 || (part == TURB_FLOW_FINE && f->rigid)) return 1;
    if (tau >= 2 * T) return 0;
    if (T <= 65536) { /* exact: the mean over one period of the weights' phase */
        double s = 0;
        for (int64_t t = 0; t < T; ++t) s += overlap(f, part, j, t, tau);
        return s / (double)T;
    }
    /* continuous limit, O(1/T) from the sum */
    double x = (double)tau / (double)T, c = 0.5 * TURB_PI * x;
    return (1 - 0.5 * x) * cos(c) + sin(c) / TURB_PI;
}

/* Host state only: the device buffers go with turb__flow_release_device (flow_device.c). */
void turb__flow_free(turb__flow *f)
{
    if (!f) return;
    for (int j = 0; j < TURB_FLOW_MAX_LAYERS; ++j) {
        free(f->P_hi[j]), free(f->P_lo[j]), free(f->wP[j]);
        turb__s_table_free(&f->fine_S[j]);
    }
    turb__layer_set_free(&f->layers);
    free(f);
}
