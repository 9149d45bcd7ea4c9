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

/* log of the Poisson pmf as poisson_log_pmf, eight lanes (lam >= 10 in every lane used). */
inline float8 poisson_log_pmf8(float8 k, float8 lam)
{
    float8 d = k - lam, x = d / lam, x2 = x * x;
    float8 series = x2 * (-0.5f + x * (1.0f / 3 + x * (-0.25f + x * (0.2f + x * (-1.0f / 6 + x * (1.0f / 7 + x * -0.125f))))));
    float8 g = select(series, log1p(x) - x, fabs(x) >= 0.125f);
    float8 kk = fmax(k, 1.0f);
    float8 big = -k * g - d * x - 0.5f * log(2.0f * M_PI_F * kk) - 1.0f / (12.0f * kk) + 1.0f / (360.0f * kk * kk * kk);
    if (!any(k < 10.0f)) return big;
    float8 small = -lam + k * log(lam) - lgamma(k + 1.0f);
    return select(big, small, k < 10.0f);
}

/* One work-item per eight consecutive elements: Philox, Box-Muller, the inversion and the
 * first rejection attempt run eight lanes wide (PoCL runs such scalar kernels unvectorised;
 * see noise.cl); the rare lanes whose first attempt is rejected continue one by one. The
 * counters are the elements', so the draws do not depend on this grouping. */
__kernel void sensor_apply(uint n, ulong seed, ulong frame, float electrons_per_unit, float dark_electrons,
                           float full_well, float read_noise, float inv_gain, float black, float dn_max, float scale,
                           int tone, float inv_gamma, __global float *img)
{
    uint i0 = (uint)get_global_id(0) * 8u;
    if (i0 >= n) return;
    uint m = min(8u, n - i0);
    float v[8];
    if (m == 8u) {
        vstore8(vload8(0, img + i0), 0, v);
    } else {
        for (uint l = 0; l < 8u; ++l) v[l] = l < m ? img[i0 + l] : 0.0f;
    }
    uint2 key = (uint2)((uint)seed, (uint)(seed >> 32));
    uint8 c0 = (uint8)(i0) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7), c1 = (uint8)(0u);
    uint8 c2 = (uint8)((uint)frame), c3 = (uint8)((uint)(frame >> 32) ^ SENSOR_TAG);
    uint k0 = key.x, k1 = key.y;
    for (int r = 0; r < 10; ++r) {
        if (r) k0 += TURB_PHILOX_W0, k1 += TURB_PHILOX_W1;
        TURB_PHILOX_ROUND8(c0, c1, c2, c3, k0, k1)
    }
    float8 lam = fmax(vload8(0, v), 0.0f) * electrons_per_unit + dark_electrons;
    float8 z = sqrt(-2.0f * log(turb_u24x8(c0))) * cospi(2.0f * turb_u24x8(c1));
    float8 u = turb_u24x8(c2), w = turb_u24x8(c3);
    /* lam < 10: inversion with u, all lanes together until none goes on */
    float8 p = exp(-fmin(lam, 10.0f)), F = p, ks = (float8)(0.0f);
    int8 small = lam < 10.0f;
    for (int j = 0; j < 100; ++j) {
        int8 go = small & (u > F);
        if (!any(go)) break;
        float8 k1f = ks + 1.0f, p1 = p * lam / k1f;
        ks = select(ks, k1f, go);
        p = select(p, p1, go);
        F = select(F, F + p1, go);
    }
    float8 e = ks;
    int8 large = ~small;
    if (any(large)) {
        /* lam >= 10: the first PTRS attempt with (u, w); the log-pmf only where the squeeze
         * neither accepts nor rejects */
        float8 lamr = fmax(lam, 10.0f), slam = sqrt(lamr);
        float8 b = 0.931f + 2.53f * slam, a = -0.059f + 0.02483f * b;
        float8 inv_alpha = 1.1239f + 1.1328f / (b - 3.4f), vr = 0.9277f - 3.6224f / (b - 2.0f);
        float8 U = u - 0.5f, us = 0.5f - fabs(U);
        float8 kr = floor((2.0f * a / us + b) * U + lamr + 0.43f);
        int8 accept = large & (us >= 0.07f) & (w <= vr);
        int8 need = large & ~accept & ~((kr < 0.0f) | ((us < 0.013f) & (w > us)));
        if (any(need))
            accept |= need & (log(w) + log(inv_alpha) - log(a / (us * us) + b) <=
                              poisson_log_pmf8(fmax(kr, 0.0f), lamr));
        e = select(e, select((float8)(-1.0f), kr, accept), large);
    }
    e = select(e, (float8)(full_well), lam > 2.0f * full_well + 100.0f);
    float ev[8], lv[8];
    vstore8(e, 0, ev), vstore8(lam, 0, lv);
    for (uint l = 0; l < m; ++l) {
        if (ev[l] >= 0.0f) continue;
        /* rejected: further attempts, two per round, one lane at a time */
        float ll = lv[l], sl = sqrt(ll), x = -1.0f;
        for (uint r = 1; x < 0.0f && r < SENSOR_MAX_ROUNDS; ++r) {
            uint4 q = sensor_block(key, i0 + l, r, frame);
            x = ptrs_try(ll, sl, turb_u24(q.x), turb_u24(q.y));
            if (x < 0.0f) x = ptrs_try(ll, sl, turb_u24(q.z), turb_u24(q.w));
        }
        /* 63 rejections in a row (acceptance > 0.88 per attempt: probability < 1e-58) */
        ev[l] = x < 0.0f ? floor(ll + 0.5f) : x;
    }
    e = fmin(vload8(0, ev), full_well);
    float8 dn = clamp(floor(black + (e + read_noise * z) * inv_gain + 0.5f), 0.0f, dn_max);
    float8 y = (dn - black) * scale;
    if (tone == 1) {
        y = clamp(y, 0.0f, 1.0f);
        y = select(1.055f * pow(y, 1.0f / 2.4f) - 0.055f, 12.92f * y, y <= 0.0031308f);
    } else if (tone == 2) {
        y = pow(clamp(y, 0.0f, 1.0f), inv_gamma);
    }
    if (m == 8u) {
        vstore8(y, 0, img + i0);
    } else {
        float out[8];
        vstore8(y, 0, out);
        for (uint l = 0; l < m; ++l) img[i0 + l] = out[l];
    }
}
