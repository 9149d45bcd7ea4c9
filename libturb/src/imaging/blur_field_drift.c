/* The breathing field in time (docs/blur.md "The breathing field", "Time"): the field grid's room for the
 * drift, the epoch length, and the drift itself, the fraction of the flow layers' shifts at which c one
 * frame later equals the second-order theory's correlation of a pixel's sharpness one frame later
 * (physics/sharpness_theory.c). */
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
    double c = 0;
    for (int j = 0; j < n; ++j) {
        double v = 0, sx = a * L[j].shift_x / N, sy = a * L[j].shift_y / N;
        for (int ky = 0; ky < N; ++ky)
            for (int kx = 0; kx < N; ++kx) {
                int kxs = kx <= N / 2 ? kx : kx - N, kys = ky <= N / 2 ? ky : ky - N;
                v += P[(size_t)j * N * N + ky * N + kx] * cos(2 * TURB_PI * (kxs * sx + kys * sy));
            }
        c += share[j] * v;
    }
    return c;
}

/* The smallest a in (0, 1] with frame_corr_at(a) = target: a scan for the first crossing, then
 * bisection. 1 where no a <= 1 decorrelates that far (*clamped set). */
static double drift_fraction(const double *P, int n, const double *share, const turb_layer *L, double target,
                             int *clamped)
{
    double lo = 0, hi = -1;
    *clamped = 0;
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
    double frac = 1 / kappa, theory = 0, drift[TURB__FIELD_MAX_LAYERS][2];
    int derived = 0, clamped = 0, redraw = 0;
    double c_th = 0;
    turb_status ts = turb__sharpness_theory_corr(p, 0, 0, o->wind, o->n_wind, 1.0 / o->frame_rate, &c_th);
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
        /* the epoch length T depends on the drift through the grid: iterate to its fixed point */
        for (int it = 0; it < 4 && moves; ++it) {
            for (int j = 0; j < n; ++j) drift[j][0] = frac * L[j].shift_x, drift[j][1] = frac * L[j].shift_y;
            int gy, gx, T;
            turb__blur_field_grid(height, width, R, n, 1, (const double (*)[2])drift, &gy, &gx, &T);
            double next = drift_fraction(P, n, share, L, fmin(1, c_th / cos(TURB_PI / (2.0 * T))), &clamped);
            if (next == frac) break;
            frac = next;
        }
        theory = c_th, derived = 1;
    } else if (ts == TURB_ERR_UNSUPPORTED) {
        turb__clear_error(); /* the theory does not apply here: the overlap model's 1/kappa */
        ts = TURB_OK;
    }
    free(P), free(z);
    if (ts != TURB_OK) return ts;
    out->frac = frac, out->theory = theory, out->derived = derived, out->clamped = clamped, out->redraw = redraw;
    return TURB_OK;
}
