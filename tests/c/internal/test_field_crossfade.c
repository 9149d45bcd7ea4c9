/* The breathing field's crossfade factor (imaging/blur_field_drift.c, turb__blur_field_crossfade: the
 * phase-averaged sum_e w_e(t) w_e(t + tau), its closed form for tau <= T) against the weights taken
 * frame by frame as the renderer takes them (blur_field.c's epoch_of: e = floor(t / T), a = t / T - e,
 * cos(pi a / 2) for epoch e and sin(pi a / 2) for e + 1), summed over the epochs two frames share,
 * averaged over T consecutive start frames; and the identities: 1 at tau = 0, cos(pi / 2T) at tau = 1
 * for every phase, 0 from tau = 2T on (no epoch serves both frames). */
#define _DEFAULT_SOURCE 1 /* M_PI */
#include <math.h>

#include "../check.h"
#include "imaging/blur_field.h"

/* the weight of epoch e at frame t, as epoch_of gives it */
static double weight(int T, long t, long e)
{
    long f = (long)floor((double)t / T);
    double a = (double)t / T - f;
    return e == f ? cos(0.5 * M_PI * a) : e == f + 1 ? sin(0.5 * M_PI * a) : 0;
}

int main(void)
{
    double worst = 0;
    for (int T = 1; T <= 40; ++T)
        for (int tau = 0; tau <= 3 * T + 2; ++tau) {
            double s = 0;
            for (long t = 1000L * T; t < 1001L * T; ++t) /* T consecutive frames: every phase once */
                for (long e = t / T - 1; e <= (t + tau) / T + 1; ++e) s += weight(T, t, e) * weight(T, t + tau, e);
            s /= T;
            double x = tau ? turb__blur_field_crossfade(T, tau) : 1;
            worst = fmax(worst, fabs(x - s));
            CHECK(fabs(x - s) < 1e-12, "T %d tau %d: %.15g against the frames' %.15g", T, tau, x, s);
            if (tau >= 2 * T) CHECK(fabs(x) < 1e-15, "T %d tau %d: %g beyond the epochs' reach", T, tau, x);
        }
    for (int T = 1; T <= 40; ++T) {
        double c = cos(M_PI / (2.0 * T));
        for (long t = 0; t < T; ++t) { /* lag 1 at each phase alone */
            double s = 0;
            for (long e = t / T - 1; e <= (t + 1) / T + 1; ++e) s += weight(T, t, e) * weight(T, t + 1, e);
            CHECK(fabs(s - c) < 1e-14, "T %d phase %ld: lag 1 %.15g against cos(pi / 2T) %.15g", T, t, s, c);
        }
    }
    printf("crossfade factor: largest departure from the frames' weights %.2e (T 1..40, lags 0..3T + 2)\n", worst);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
