/* Camera sensor after the blur (libturb/src/sensor.c; docs/sensor.md). noise.cl is prepended.
 *
 * Per element i = (y W + x) C + c of a frame (pixel and channel), with rendered value v:
 *   lambda = max(v, 0) electrons_per_unit + dark_current exposure_time
 *   e      = min(full_well, Poisson(lambda))                    shot noise, saturation of the well
 *   DN     = clamp(floor(black + (e + read_noise z) / gain + 1/2), 0, 2^bits - 1)   read noise, ADC
 *   out    = tone((DN - black) scale),  scale = gain / electrons_per_unit
 * The uniforms come from Philox4x32-10 keyed by the seed with counter
 * (i, round, frame_lo, frame_hi ^ SENSOR_TAG): a pure function of (seed, frame, pixel, channel),
 * in a counter space no other stage uses (their fourth word is a stream's high word, 0 in practice).
 * Round 0 gives z (Box-Muller of words 0, 1) and the first Poisson draw (words 2, 3); each further
 * round gives two more attempts of the rejection sampler. */
#define SENSOR_TAG 0x53454E53u /* "SENS" */
#define SENSOR_MAX_ROUNDS 32

inline uint4 sensor_block(uint2 key, uint elem, uint round, ulong frame)
{
    return turb_philox4x32_10((uint4)(elem, round, (uint)frame, (uint)(frame >> 32) ^ SENSOR_TAG), key);
}

/* log(1 + x) - x, without the cancellation of the two terms for small |x|. */
inline float log1pmx(float x)
{
    if (fabs(x) >= 0.125f) return log1p(x) - x;
    float x2 = x * x;
    /* -x^2/2 + x^3/3 - ... - x^8/8: the first omitted term is < 0.125^9/9 = 8e-10 */
    return x2 * (-0.5f + x * (1.0f / 3 + x * (-0.25f + x * (0.2f + x * (-1.0f / 6 + x * (1.0f / 7 + x * -0.125f))))));
}

/* log of the Poisson pmf at k for mean lam >= 10. For k >= 10 by Stirling's series of log k!
 * (error < 1/(1260 k^5) < 1e-8), arranged so that nothing of size k log k cancels in float:
 * with d = k - lam (exact: Sterbenz), -lam + k log lam - log k! =
 *   -k log1pmx(d / lam) - d^2 / lam - log(2 pi k) / 2 - 1/(12 k) + 1/(360 k^3). */
inline float poisson_log_pmf(float k, float lam)
{
    if (k < 10.0f) return -lam + k * log(lam) - lgamma(k + 1.0f);
    float d = k - lam;
    return -k * log1pmx(d / lam) - d * d / lam - 0.5f * log(2.0f * M_PI_F * k) - 1.0f / (12.0f * k) +
           1.0f / (360.0f * k * k * k);
}

/* Poisson(lam) for lam < 10 by inversion of the cdf with one uniform (sequential search,
 * float cdf: exact up to the 2^-24 resolution of u). */
inline float poisson_inversion(float lam, float u)
{
    float p = exp(-lam), F = p, k = 0.0f;
    while (u > F && k < 100.0f) {
        k += 1.0f;
        p *= lam / k;
        F += p;
    }
    return k;
}

/* One attempt of Hoermann's transformed rejection with squeeze (PTRS; W. Hoermann, "The
 * transformed rejection method for generating Poisson random variables", Insurance:
 * Mathematics and Economics 12, 1993), for lam >= 10. Returns the draw, or -1 for reject. */
inline float ptrs_try(float lam, float slam, float U, float V)
{
    float b = 0.931f + 2.53f * slam, a = -0.059f + 0.02483f * b;
    float inv_alpha = 1.1239f + 1.1328f / (b - 3.4f), vr = 0.9277f - 3.6224f / (b - 2.0f);
    U -= 0.5f;
    float us = 0.5f - fabs(U);
    float k = floor((2.0f * a / us + b) * U + lam + 0.43f);
    if (us >= 0.07f && V <= vr) return k;
    if (k < 0.0f || (us < 0.013f && V > us)) return -1.0f;
    if (log(V) + log(inv_alpha) - log(a / (us * us) + b) <= poisson_log_pmf(k, lam)) return k;
    return -1.0f;
}

__kernel void sensor_apply(uint n, ulong seed, ulong frame, float electrons_per_unit, float dark_electrons,
                           float full_well, float read_noise, float inv_gain, float black, float dn_max, float scale,
                           int tone, float inv_gamma, __global float *img)
{
    uint i = (uint)get_global_id(0);
    if (i >= n) return;
    uint2 key = (uint2)((uint)seed, (uint)(seed >> 32));
    uint4 w = sensor_block(key, i, 0u, frame);
    float lam = fmax(img[i], 0.0f) * electrons_per_unit + dark_electrons;
    float e;
    if (lam > 2.0f * full_well + 100.0f) {
        /* saturated: by Chernoff, P(Poisson(lam) < full_well) <= e^-lam (e lam / full_well)^full_well
         * < e^-90 here */
        e = full_well;
    } else if (lam < 10.0f) {
        e = poisson_inversion(lam, turb_u24(w.z));
    } else {
        float slam = sqrt(lam);
        e = ptrs_try(lam, slam, turb_u24(w.z), turb_u24(w.w));
        for (uint r = 1; e < 0.0f && r < SENSOR_MAX_ROUNDS; ++r) {
            uint4 v = sensor_block(key, i, r, frame);
            e = ptrs_try(lam, slam, turb_u24(v.x), turb_u24(v.y));
            if (e < 0.0f) e = ptrs_try(lam, slam, turb_u24(v.z), turb_u24(v.w));
        }
        /* 63 rejections in a row (acceptance > 0.88 per attempt: probability < 1e-58) */
        if (e < 0.0f) e = floor(lam + 0.5f);
    }
    e = fmin(e, full_well);
    float z = sqrt(-2.0f * log(turb_u24(w.x))) * cospi(2.0f * turb_u24(w.y));
    float dn = clamp(floor(black + (e + read_noise * z) * inv_gain + 0.5f), 0.0f, dn_max);
    float y = (dn - black) * scale;
    if (tone == 1) {
        y = clamp(y, 0.0f, 1.0f);
        y = y <= 0.0031308f ? 12.92f * y : 1.055f * pow(y, 1.0f / 2.4f) - 0.055f;
    } else if (tone == 2) {
        y = pow(clamp(y, 0.0f, 1.0f), inv_gamma);
    }
    img[i] = y;
}
