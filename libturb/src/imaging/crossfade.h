/* The epochs' crossfade of screens renewed every T frames, shared by the random blur's phase
 * screens (blur_random_flow.c, blur_random_keyed.c, blur_phase_device.c) and the breathing field
 * (blur_field.c). Epoch e serves the times |t - e T| < T with weight cos(pi (t - e T) / 2T),
 * crossfaded into e + 1 (w_e^2 + w_{e+1}^2 = 1: the variance is the same at every time). */
#ifndef TURB_IMAGING_CROSSFADE_H
#define TURB_IMAGING_CROSSFADE_H

#include <math.h>
#include <stdint.h>

#include "core/errors.h"

/* Epoch e0 = floor((t + u) / T) and the weights w of e0 and e0 + 1 at time t + u; u = 0: the
 * integral frame's values in integer arithmetic, u > 0: an exposure's sub-frame (exposed frames
 * end before 2^40, so t + u keeps its fraction). T = 0: one screen for ever. */
static inline void turb__crossfade_at(int64_t T, int64_t t, double u, int64_t *e0, double w[2])
{
    if (T == 0) {
        *e0 = 0, w[0] = 1, w[1] = 0;
        return;
    }
    double a;
    if (u == 0) {
        *e0 = t / T;
        a = (double)(t - *e0 * T) / (double)T;
    } else {
        double s = (double)t + u;
        *e0 = (int64_t)floor(s / (double)T);
        a = s / (double)T - (double)*e0;
    }
    w[0] = cos(0.5 * TURB_PI * a), w[1] = a > 0 ? sin(0.5 * TURB_PI * a) : 0;
}

#endif
