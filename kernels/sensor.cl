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

/* log of the Poisson pmf at k for mean lam >= 10, eight lanes, for the first attempt. For k >= 10
 * by Stirling's series of log k! (error < 1/(1260 k^5) < 1e-8), arranged so that nothing of size
 * k log k cancels in float: with d = k - lam (exact: Sterbenz) and x = d / lam,
 *   -lam + k log lam - log k! = -k (log1p(x) - x) - d x - log(2 pi k) / 2 - 1/(12 k) + 1/(360 k^3),
 * log1p(x) - x by its series -x^2/2 + x^3/3 - ... - x^8/8 below |x| = 0.125 (first omitted term
 * < 0.125^9/9 = 8e-10). */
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

/* The tone curve of linear values y (docs/sensor.md): 1 sRGB, 2 gamma, else linear. */
inline float8 sensor_tone(float8 y, int tone, float inv_gamma)
{
    if (tone == 1) {
        y = clamp(y, 0.0f, 1.0f);
        y = select(1.055f * pow(y, 1.0f / 2.4f) - 0.055f, 12.92f * y, y <= 0.0031308f);
    } else if (tone == 2) {
        y = pow(clamp(y, 0.0f, 1.0f), inv_gamma);
    }
    return y;
}

/* The tone curve at every DN 0 .. n - 1, eight per work-item: sensor_apply's expressions. */
__kernel void sensor_tone_table(uint n, float black, float scale, int tone, float inv_gamma, __global float *lut)
{
    uint i0 = (uint)get_global_id(0) * 8u;
    if (i0 >= n) return;
    float8 dn = convert_float8((uint8)(i0) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7));
    float y[8];
    vstore8(sensor_tone((dn - black) * scale, tone, inv_gamma), 0, y);
    for (uint l = 0; l < 8u && i0 + l < n; ++l) lut[i0 + l] = y[l];
}

/* The same log-pmf for the further attempts, with d^2 / lam for d x: the expressions of the
 * scalar form these attempts had before they ran eight lanes wide, kept so that the draws kept
 * their bits. Lanes with k < 0 are not used. */
inline float8 poisson_log_pmf_lanes(float8 k, float8 lam)
{
    float8 kk = fmax(k, 1.0f), d = k - lam, x = d / lam, x2 = x * x;
    float8 series = x2 * (-0.5f + x * (1.0f / 3 + x * (-0.25f + x * (0.2f + x * (-1.0f / 6 + x * (1.0f / 7 + x * -0.125f))))));
    float8 g = select(series, log1p(x) - x, fabs(x) >= 0.125f);
    float8 big = -kk * g - d * d / lam - 0.5f * log(2.0f * M_PI_F * kk) - 1.0f / (12.0f * kk) +
                 1.0f / (360.0f * kk * kk * kk);
    if (!any(k < 10.0f)) return big;
    float8 small = -lam + k * log(lam) - lgamma(fmax(k, 0.0f) + 1.0f);
    return select(big, small, k < 10.0f);
}

/* One attempt of Hoermann's transformed rejection with squeeze (PTRS; W. Hoermann, "The
 * transformed rejection method for generating Poisson random variables", Insurance:
 * Mathematics and Economics 12, 1993), for lam >= 10, eight lanes: the draw, or -1 for reject. */
inline float8 ptrs_try_lanes(float8 lam, float8 slam, float8 U, float8 V)
{
    float8 b = 0.931f + 2.53f * slam, a = -0.059f + 0.02483f * b;
    float8 inv_alpha = 1.1239f + 1.1328f / (b - 3.4f), vr = 0.9277f - 3.6224f / (b - 2.0f);
    U -= 0.5f;
    float8 us = 0.5f - fabs(U);
    float8 k = floor((2.0f * a / us + b) * U + lam + 0.43f);
    int8 accept = (us >= 0.07f) & (V <= vr);
    int8 need = ~accept & ~((k < 0.0f) | ((us < 0.013f) & (V > us)));
    if (any(need))
        accept |= need & (log(V) + log(inv_alpha) - log(a / (us * us) + b) <= poisson_log_pmf_lanes(k, lam));
    return select((float8)(-1.0f), k, accept);
}

/* Further PTRS attempts for the lanes in rej (elements elem), two per round from round 1
 * (words 0, 1 then 2, 3 of block r), until accepted; e receives the draws. */
inline float8 sensor_retry(float8 e, int8 rej, float8 lam, uint8 elem, uint2 key, ulong frame)
{
    float8 lamr = fmax(lam, 10.0f), slam = sqrt(lamr);
    for (uint r = 1; r < SENSOR_MAX_ROUNDS && any(rej); ++r) {
        uint8 q0 = elem, q1 = (uint8)(r);
        uint8 q2 = (uint8)((uint)frame), q3 = (uint8)((uint)(frame >> 32) ^ SENSOR_TAG);
        uint j0 = key.x, j1 = key.y;
        for (int t = 0; t < 10; ++t) {
            if (t) j0 += TURB_PHILOX_W0, j1 += TURB_PHILOX_W1;
            TURB_PHILOX_ROUND8(q0, q1, q2, q3, j0, j1)
        }
        float8 x = ptrs_try_lanes(lamr, slam, turb_u24x8(q0), turb_u24x8(q1));
        e = select(e, x, rej);
        rej &= x < 0.0f;
        if (!any(rej)) break;
        x = ptrs_try_lanes(lamr, slam, turb_u24x8(q2), turb_u24x8(q3));
        e = select(e, x, rej);
        rej &= x < 0.0f;
    }
    /* 63 rejections in a row (acceptance > 0.88 per attempt: probability < 1e-58) */
    return select(e, floor(lam + 0.5f), rej);
}

/* Round 0 of element elem: the read noise's normal z (words 0, 1) and the uniforms u, w of the
 * first Poisson attempt (words 2, 3). */
inline float8 sensor_round0(uint8 elem, uint2 key, ulong frame, float8 *u, float8 *w)
{
    uint8 c0 = elem, c1 = (uint8)(0u);
    uint8 c2 = (uint8)((uint)frame), c3 = (uint8)((uint)(frame >> 32) ^ SENSOR_TAG);
    uint k0 = key.x, k1 = key.y;
    for (int r = 0; r < 10; ++r) {
        if (r) k0 += TURB_PHILOX_W0, k1 += TURB_PHILOX_W1;
        TURB_PHILOX_ROUND8(c0, c1, c2, c3, k0, k1)
    }
    *u = turb_u24x8(c2), *w = turb_u24x8(c3);
    return sqrt(-2.0f * log(turb_u24x8(c0))) * cospi(2.0f * turb_u24x8(c1));
}

/* The draw e (electrons) and z to the output value: well, read noise, ADC, tone. */
inline float8 sensor_finish(float8 e, float8 z, float full_well, float read_noise, float inv_gain, float black,
                            float dn_max, float scale, int tone, float inv_gamma, uint tone_levels,
                            __global const float *tone_lut)
{
    e = fmin(e, full_well);
    float8 dn = clamp(floor(black + (e + read_noise * z) * inv_gain + 0.5f), 0.0f, dn_max);
    if (!tone_levels) return sensor_tone((dn - black) * scale, tone, inv_gamma);
    float d[8];
    vstore8(dn, 0, d);
    for (int l = 0; l < 8; ++l) d[l] = tone_lut[min((uint)d[l], tone_levels - 1u)];
    return vload8(0, d);
}

/* One work-item per eight consecutive elements: Philox, Box-Muller, the inversion and the
 * first rejection attempt run eight lanes wide (PoCL runs such scalar kernels unvectorised;
 * see noise.cl). An element whose first attempt is rejected (~12 %, so most work-items have
 * one) is left as it is and its index appended to retry_list; sensor_retry_list draws it, eight
 * listed elements per work-item, with the same counters and expressions. (Retried one lane at a
 * time inside this kernel, they took 60 % of its time; eight wide here, 40 %.) The counters
 * are the elements', so the draws do not depend on this grouping or on the list's order.
 * tone_lut (tone_levels > 0): the tone curve of every DN 0 .. tone_levels - 1, made by
 * sensor_tone_table with the same expressions, read instead of pow per element. */
__kernel void sensor_apply(uint n, ulong seed, ulong frame, float electrons_per_unit, float dark_electrons,
                           float full_well, float read_noise, float inv_gain, float black, float dn_max, float scale,
                           int tone, float inv_gamma, uint tone_levels, __global const float *tone_lut,
                           __global float *img, __global uint *retry_list, volatile __global uint *retry_count)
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
    uint8 elem = (uint8)(i0) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7);
    float8 u, w;
    float8 lam = fmax(vload8(0, v), 0.0f) * electrons_per_unit + dark_electrons;
    float8 z = sensor_round0(elem, key, frame, &u, &w);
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
    float out[8], ev[8];
    vstore8(sensor_finish(e, z, full_well, read_noise, inv_gain, black, dn_max, scale, tone, inv_gamma, tone_levels,
                          tone_lut),
            0, out);
    vstore8(e, 0, ev);
    uint nrej = 0;
    for (uint l = 0; l < m; ++l) nrej += ev[l] < 0.0f;
    if (m == 8u && !nrej) {
        vstore8(vload8(0, out), 0, img + i0);
        return;
    }
    uint slot = nrej ? atomic_add(retry_count, nrej) : 0u;
    for (uint l = 0; l < m; ++l) {
        if (ev[l] < 0.0f)
            retry_list[slot++] = i0 + l;
        else
            img[i0 + l] = out[l];
    }
}

/* The listed elements of sensor_apply, eight per work-item (entries 8 g .. 8 g + 7, then
 * g + the global size, ...): the value still in img, round 0 again for z, the attempts from
 * round 1 on, and the output written in place. */
__kernel void sensor_retry_list(ulong seed, ulong frame, float electrons_per_unit, float dark_electrons,
                                float full_well, float read_noise, float inv_gain, float black, float dn_max,
                                float scale, int tone, float inv_gamma, uint tone_levels,
                                __global const float *tone_lut, __global float *img,
                                __global const uint *retry_list, __global const uint *retry_count)
{
    uint count = *retry_count;
    uint2 key = (uint2)((uint)seed, (uint)(seed >> 32));
    for (uint j0 = (uint)get_global_id(0) * 8u; j0 < count; j0 += (uint)get_global_size(0) * 8u) {
        uint m = min(8u, count - j0);
        uint id[8];
        float v[8];
        for (uint l = 0; l < 8u; ++l) {
            id[l] = retry_list[j0 + (l < m ? l : 0u)];
            v[l] = img[id[l]];
        }
        uint8 elem = vload8(0, id);
        float8 u, w;
        float8 lam = fmax(vload8(0, v), 0.0f) * electrons_per_unit + dark_electrons;
        float8 z = sensor_round0(elem, key, frame, &u, &w);
        float8 e = sensor_retry((float8)(-1.0f), (int8)(-1), lam, elem, key, frame);
        float out[8];
        vstore8(sensor_finish(e, z, full_well, read_noise, inv_gain, black, dn_max, scale, tone, inv_gamma,
                              tone_levels, tone_lut),
                0, out);
        for (uint l = 0; l < m; ++l) img[id[l]] = out[l];
    }
}
