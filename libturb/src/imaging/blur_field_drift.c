/* The breathing field in time (docs/blur.md "The breathing field", "Time"): the field grid's room for the
 * drift, and the two parameters of c in time, the drift (the fraction of the flow layers' shifts its
 * layers move at) and the epoch length T (how fast the crossfade renews it), set so that c one frame
 * later equals the second-order theory's correlation of a pixel's sharpness one frame later
 * (physics/sharpness_theory.c) and c 2 .. FIELD_LAGS frames later is as close to the theory's as the
 * epoch lengths the grid allows make it. */
#include "imaging/blur_field.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fft/fft.h"
#include "physics/sharpness_theory.h"

/* With wind, the fewest frames per epoch the field grid is sized for, the most room per axis it gets for
 * that beyond the image (max(FIELD_ROOM_MIN, the image's larger side): faster drifts get shorter epochs,
 * down to one frame, instead of a grid without bound), and the second-order theory's correlation one
 * frame later below which c is redrawn every frame (epochs of one frame, no drift). */
#define FIELD_MIN_EPOCH 8
#define FIELD_ROOM_MIN 256
#define FIELD_REDRAW_CORR 0.01
/* The lags [frames] the design matches, and the epoch lengths tried: 1 .. FIELD_EPOCH_TRY and the grid's
 * room (beyond 16 frames the crossfade keeps more than 0.93 of c's correlation 4 frames later). */
#define FIELD_LAGS TURB__FIELD_LAGS
#define FIELD_EPOCH_TRY 16
#define DESIGN TURB__FIELD_DESIGN

void turb__blur_field_grid(int height, int width, int R, int n, int wind, const double (*drift)[2], int *gy, int *gx,
                           int *T)
{
    double dmax[2] = {0, 0};
    for (int j = 0; j < n && wind; ++j) dmax[0] = fmax(dmax[0], fabs(drift[j][0])), dmax[1] = fmax(dmax[1], fabs(drift[j][1]));
    double room = fmax(FIELD_ROOM_MIN, fmax(height, width));
    *gy = turb__smooth_size(height + 2 * R + 2 + (int)ceil(fmin(2 * FIELD_MIN_EPOCH * dmax[1], room)));
    *gx = turb__smooth_size(width + 2 * R + 2 + (int)ceil(fmin(2 * FIELD_MIN_EPOCH * dmax[0], room)));
    *T = 1 << 30;
    for (int a = 0; a < 2; ++a)
        if (dmax[a] > 0) *T = (int)fmin(*T, floor(((a ? *gy - height : *gx - width) - 2 * R - 1) / (2 * dmax[a])));
    if (*T < 1) *T = 1;
}

/* sum_j share_j rho_j(a shift_j): c's correlation one frame later for drifts a times the layers'
 * shifts, rho_j at a non-integer lag by the Fourier shift on the design grid (P: the kernels'
 * |H_j|^2 / sum |H_j|^2 on DESIGN^2, wrapped). */
static double frame_corr_at(const double *P, int n, const double *share, const turb_layer *L, double a)
{
    int N = DESIGN;
    double c = 0, cx[DESIGN], sx[DESIGN], cy[DESIGN], sy[DESIGN];
    for (int j = 0; j < n; ++j) {
        /* cos(A + B) = cos A cos B - sin A sin B per axis: 4N phases instead of N^2 */
        for (int k = 0; k < N; ++k) {
            int ks = k <= N / 2 ? k : k - N;
            double ax = 2 * TURB_PI * ks * (a * L[j].shift_x / N), ay = 2 * TURB_PI * ks * (a * L[j].shift_y / N);
            cx[k] = cos(ax), sx[k] = sin(ax), cy[k] = cos(ay), sy[k] = sin(ay);
        }
        double v = 0;
        for (int ky = 0; ky < N; ++ky) {
            const double *Pr = P + (size_t)j * N * N + (size_t)ky * N;
            double rc = 0, rs = 0;
            for (int kx = 0; kx < N; ++kx) rc += Pr[kx] * cx[kx], rs += Pr[kx] * sx[kx];
            v += cy[ky] * rc - sy[ky] * rs;
        }
        c += share[j] * v;
    }
    return c;
}

/* The grid's room [frames] for c's layers drifting at a times the layers' shifts. */
static int room_of(int height, int width, int R, int n, const turb_layer *L, double a)
{
    double drift[TURB__FIELD_MAX_LAYERS][2];
    int gy, gx, T;
    for (int j = 0; j < n; ++j) drift[j][0] = a * L[j].shift_x, drift[j][1] = a * L[j].shift_y;
    turb__blur_field_grid(height, width, R, n, 1, (const double (*)[2])drift, &gy, &gx, &T);
    return T;
}

/* The crossfade's part of c's correlation tau frames apart, averaged over the T phases of a frame in its
 * epoch: (1/T) sum_i sum_e w_e(i) w_e(i + tau), w_e(t) = cos(pi (t - e T) / 2T) for |t - e T| < T
 * (blur_field.c's epochs; w_e^2 + w_{e+1}^2 = 1). cos(pi / 2T) at tau = 1, at every phase. */
double turb__blur_field_crossfade(int T, int tau)
{
    double s = 0, h = TURB_PI / (2.0 * T);
    if (tau <= T) {
        /* within an epoch pair w_e w_e + w_{e+1} w_{e+1} = cos(h tau) (T - tau phases); a frame that moves on
         * to the next pair shares epoch e + 1 only, with weights sin(h i) and sin(h (i + tau)) */
        s = (T - tau) * cos(h * tau);
        for (int i = T - tau; i < T; ++i) s += sin(h * i) * sin(h * (i + tau));
        return s / T;
    }
    for (int i = 0; i < T; ++i) /* tau > T: the epochs serving both frames, directly */
        for (int e = 0; e <= (i + tau) / T + 1; ++e) {
            double a = fabs((double)i - (double)e * T), b = fabs((double)(i + tau) - (double)e * T);
            if (a < T && b < T) s += cos(h * a) * cos(h * b);
        }
    return s / T;
}

/* The smallest a in (0, 1] with frame_corr_at(a) = target: a scan for the first crossing, then
 * bisection; 0 for a target of 1 or more. 1 where no a <= 1 decorrelates that far (*clamped set). */
static double drift_fraction(const double *P, int n, const double *share, const turb_layer *L, double target,
                             int *clamped)
{
    double lo = 0, hi = -1;
    *clamped = 0;
    if (!(target < 1)) return 0; /* nothing to decorrelate (the crossfade alone reaches the target) */
    for (int i = 1; i <= 64 && hi < 0; ++i) {
        double a = i / 64.0;
        if (frame_corr_at(P, n, share, L, a) <= target) hi = a;
        else lo = a;
    }
    if (hi < 0) {
        *clamped = 1;
        return 1;
    }
    for (int it = 0; it < 40; ++it) {
        double mid = 0.5 * (lo + hi);
        if (frame_corr_at(P, n, share, L, mid) <= target) hi = mid;
        else lo = mid;
    }
    return 0.5 * (lo + hi);
}

turb_status turb__blur_field_drift(turb_context *ctx, const turb_params *p, const turb_opts *o, int n,
                                   const turb_layer *L, const double *share, const double *hk, int R, int height,
                                   int width, double kappa, turb__field_drift *out)
{
    int side = 2 * R + 1;
    double frac = 1 / kappa;
    int derived = 0, clamped = 0, redraw = 0, room = 1, epoch = 0;
    double c_th = 0, th[FIELD_LAGS], design[FIELD_LAGS];
    for (int k = 0; k < FIELD_LAGS; ++k) th[k] = design[k] = NAN;
    turb_status ts = turb__sharpness_theory_corr_lags(p, 0, 0, o->wind, o->n_wind, 1.0 / o->frame_rate, FIELD_LAGS, th);
    if (ts == TURB_OK) c_th = th[0];
    else
        for (int k = 0; k < FIELD_LAGS; ++k) th[k] = NAN;
    double *P = ts == TURB_OK ? calloc((size_t)DESIGN * DESIGN * n, sizeof(double)) : NULL;
    double *z = P ? malloc(sizeof(double) * 2 * DESIGN * DESIGN) : NULL;
    if (ts == TURB_OK && !z) ts = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur field drift)");
    /* |H_j|^2 / sum |H_j|^2 of the cut kernels on the design grid */
    for (int j = 0; j < n && ts == TURB_OK; ++j) {
        int N = DESIGN;
        memset(z, 0, sizeof(double) * 2 * N * N);
        for (int y = -R; y <= R; ++y)
            for (int x = -R; x <= R; ++x) z[2 * (((y + N) % N) * N + (x + N) % N)] = hk[(size_t)j * side * side + (y + R) * side + x + R];
        if ((ts = turb__fft2_double(ctx, N, N, 1, z, TURB_FFT_FORWARD)) != TURB_OK) break;
        double sum = 0, *Pj = P + (size_t)j * N * N;
        for (int i = 0; i < N * N; ++i) Pj[i] = z[2 * i] * z[2 * i] + z[2 * i + 1] * z[2 * i + 1], sum += Pj[i];
        for (int i = 0; i < N * N; ++i) Pj[i] /= sum;
    }
    if (ts == TURB_OK) {
        int moves = 0;
        for (int j = 0; j < n; ++j) moves |= L[j].shift_x != 0 || L[j].shift_y != 0;
        redraw = c_th < FIELD_REDRAW_CORR; /* decorrelated within a frame: epochs of one frame, no drift */
        if (redraw) moves = 0;
        frac = moves ? drift_fraction(P, n, share, L, c_th, &clamped) : 0; /* nothing moves: no drift */
        /* the grid's room for the drift without crossfade, the most any epoch length below needs: a crossfade
         * decorrelates too, so the drift that matches lag 1 with it is smaller (the first crossing of a higher
         * target comes first), and so is its grid's room requirement */
        if (moves) room = room_of(height, width, R, n, L, frac);
        derived = 1;
        /* The epoch: c tau frames later has the correlation rho(a tau) X(tau, T), rho the drift's (exact on
         * the design grid) and X the crossfade's. For T = the room and every shorter T up to FIELD_EPOCH_TRY the
         * drift a is solved at lag 1, crossfade included, and the T whose largest departure from the theory over
         * lags 1 .. FIELD_LAGS is smallest is kept (ties: the longer, fewer draws). */
        double best = INFINITY;
        for (int T = room; T >= 1 && moves; T = T == room ? (int)fmin(room - 1, FIELD_EPOCH_TRY) : T - 1) {
            int cl = 0;
            double a = drift_fraction(P, n, share, L, fmin(1, c_th / cos(TURB_PI / (2.0 * T))), &cl), d = 0, v[FIELD_LAGS];
            if (T > room_of(height, width, R, n, L, a)) continue; /* not expected (above); the grid must hold the epoch */
            for (int k = 0; k < FIELD_LAGS; ++k) {
                v[k] = frame_corr_at(P, n, share, L, a * (k + 1)) * turb__blur_field_crossfade(T, k + 1);
                d = fmax(d, fabs(v[k] - th[k]));
            }
            if (d < best) {
                best = d, epoch = T, frac = a, clamped = cl;
                memcpy(design, v, sizeof v);
            }
        }
    } else if (ts == TURB_ERR_UNSUPPORTED) {
        turb__clear_error(); /* the theory does not apply here: the overlap model's 1/kappa */
        ts = TURB_OK;
    }
    free(P), free(z);
    if (ts != TURB_OK) return ts;
    out->frac = frac, out->derived = derived, out->clamped = clamped, out->redraw = redraw;
    out->T = epoch;
    memcpy(out->theory_lags, th, sizeof th), memcpy(out->design_lags, design, sizeof design);
    return TURB_OK;
}
