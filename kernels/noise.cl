/* Counter-based Gaussian white noise (the z(p) of the paper's Sec. 5, step 4).
 *
 * Philox4x32-10 (Salmon et al., SC'11): a keyed bijection of a 128-bit
 * counter, so value i of stream s under seed k is a pure function of
 * (k, s, i) — frames can be drawn in any order, on any work-group size, and
 * on another machine, and still be bit-identical.
 *   key     = (seed_lo, seed_hi)
 *   counter = (block_lo, block_hi, stream_lo, stream_hi), block = i / 4
 * Each block gives four uint32 words -> two Box-Muller pairs -> four N(0,1)
 * values. Uniforms use the top 24 bits, u = (w >> 8) * 2^-24 + 2^-25, so they
 * are exact in float32 and lie strictly inside (0, 1) (log(u) is finite). */

#define TURB_PHILOX_M0 0xD2511F53u
#define TURB_PHILOX_M1 0xCD9E8D57u
#define TURB_PHILOX_W0 0x9E3779B9u
#define TURB_PHILOX_W1 0xBB67AE85u

/* One Philox round and key bump. Fully unrolled below: PoCL vectorises the
 * straight-line form across work-items about twice as well as the loop. */
#define TURB_PHILOX_ROUND(c, k)                                                       \
    {                                                                                 \
        uint hi0 = mul_hi(TURB_PHILOX_M0, c.x), lo0 = TURB_PHILOX_M0 * c.x;           \
        uint hi1 = mul_hi(TURB_PHILOX_M1, c.z), lo1 = TURB_PHILOX_M1 * c.z;           \
        c = (uint4)(hi1 ^ c.y ^ k.x, lo1, hi0 ^ c.w ^ k.y, lo0);                      \
    }
#define TURB_PHILOX_BUMP(k) { k.x += TURB_PHILOX_W0; k.y += TURB_PHILOX_W1; }

inline uint4 turb_philox4x32_10(uint4 c, uint2 k)
{
    TURB_PHILOX_ROUND(c, k) TURB_PHILOX_BUMP(k)
    TURB_PHILOX_ROUND(c, k) TURB_PHILOX_BUMP(k)
    TURB_PHILOX_ROUND(c, k) TURB_PHILOX_BUMP(k)
    TURB_PHILOX_ROUND(c, k) TURB_PHILOX_BUMP(k)
    TURB_PHILOX_ROUND(c, k) TURB_PHILOX_BUMP(k)
    TURB_PHILOX_ROUND(c, k) TURB_PHILOX_BUMP(k)
    TURB_PHILOX_ROUND(c, k) TURB_PHILOX_BUMP(k)
    TURB_PHILOX_ROUND(c, k) TURB_PHILOX_BUMP(k)
    TURB_PHILOX_ROUND(c, k) TURB_PHILOX_BUMP(k)
    TURB_PHILOX_ROUND(c, k)
    return c;
}

inline float turb_u24(uint w) { return (float)(w >> 8) * 0x1p-24f + 0x1p-25f; }

/* Eight blocks at once, block0 .. block0+7, one per vector lane: x0..x3 hold
 * the four normals of block block0 + l in lane l (Box-Muller:
 * (sqrt(-2 ln u1) cos 2 pi u2, sqrt(-2 ln u1) sin 2 pi u2) from words (0, 1)
 * and (2, 3), with cospi/sinpi of 2 u2). Written with 8-wide vectors because
 * PoCL runs scalar kernels of this kind unvectorised: 8.7x faster measured. */
#define TURB_PHILOX_ROUND8(c0, c1, c2, c3, k0, k1)                                    \
    {                                                                                 \
        uint8 hi0 = mul_hi((uint8)(TURB_PHILOX_M0), c0), lo0 = (uint8)(TURB_PHILOX_M0) * c0; \
        uint8 hi1 = mul_hi((uint8)(TURB_PHILOX_M1), c2), lo1 = (uint8)(TURB_PHILOX_M1) * c2; \
        c0 = hi1 ^ c1 ^ (uint8)(k0);                                                  \
        c1 = lo1;                                                                     \
        c2 = hi0 ^ c3 ^ (uint8)(k1);                                                  \
        c3 = lo0;                                                                     \
    }

inline float8 turb_u24x8(uint8 w) { return convert_float8(w >> 8) * 0x1p-24f + 0x1p-25f; }

/* One Philox round on eight counters as TURB_PHILOX_ROUND8 (the same words), its
 * products from 32 x 32 -> 64-bit multiplies of the even and the odd lanes: each
 * gives the high and the low word at once (AVX2's vpmuludq), where mul_hi of uint8
 * and the low multiply take two sets. Measured 2x faster on PoCL's CPU device
 * (bench/profile_depth_noise.py); GPUs have mul_hi natively, so every program built
 * for a CPU device gets -DTURB_PHILOX_EVEN_ODD=1 (core/context.c). */
#define TURB_PHILOX_ROUND8_EVEN_ODD(c0, c1, c2, c3, k0, k1)                                              \
    {                                                                                                    \
        ulong4 a0 = as_ulong4(c0), a2 = as_ulong4(c2);                                                   \
        ulong4 e0 = (a0 & 0xffffffffUL) * (ulong4)(TURB_PHILOX_M0), o0 = (a0 >> 32) * (ulong4)(TURB_PHILOX_M0); \
        ulong4 e1 = (a2 & 0xffffffffUL) * (ulong4)(TURB_PHILOX_M1), o1 = (a2 >> 32) * (ulong4)(TURB_PHILOX_M1); \
        uint8 hi0 = as_uint8((e0 >> 32) | (o0 & 0xffffffff00000000UL)), lo0 = as_uint8((e0 & 0xffffffffUL) | (o0 << 32)); \
        uint8 hi1 = as_uint8((e1 >> 32) | (o1 & 0xffffffff00000000UL)), lo1 = as_uint8((e1 & 0xffffffffUL) | (o1 << 32)); \
        c0 = hi1 ^ c1 ^ (uint8)(k0);                                                                     \
        c1 = lo1;                                                                                        \
        c2 = hi0 ^ c3 ^ (uint8)(k1);                                                                     \
        c3 = lo0;                                                                                        \
    }

#ifndef TURB_PHILOX_EVEN_ODD
#define TURB_PHILOX_EVEN_ODD 0
#endif

/* The Philox words of blocks block0 .. block0 + 7 of (seed, stream), lane l block
 * block0 + l: those turb_gauss4x8 transforms. */
inline void turb_philox8(ulong seed, ulong stream, ulong block0, uint8 *w0, uint8 *w1, uint8 *w2, uint8 *w3)
{
    uint lo = (uint)block0;
    uint8 c0 = (uint8)(lo) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7);
    uint8 c1 = (uint8)((uint)(block0 >> 32)) - as_uint8(c0 < (uint8)(lo));
    uint8 c2 = (uint8)((uint)stream), c3 = (uint8)((uint)(stream >> 32));
    uint k0 = (uint)seed, k1 = (uint)(seed >> 32);
    for (int r = 0; r < 10; ++r) {
        if (r) k0 += TURB_PHILOX_W0, k1 += TURB_PHILOX_W1;
#if TURB_PHILOX_EVEN_ODD
        TURB_PHILOX_ROUND8_EVEN_ODD(c0, c1, c2, c3, k0, k1)
#else
        TURB_PHILOX_ROUND8(c0, c1, c2, c3, k0, k1)
#endif
    }
    *w0 = c0, *w1 = c1, *w2 = c2, *w3 = c3;
}

inline void turb_gauss4x8(ulong seed, ulong stream, ulong block0, float8 *x0, float8 *x1, float8 *x2, float8 *x3)
{
    uint8 c0, c1, c2, c3;
    turb_philox8(seed, stream, block0, &c0, &c1, &c2, &c3);
    float8 r1 = sqrt(-2.0f * log(turb_u24x8(c0))), a1 = 2.0f * turb_u24x8(c1);
    float8 r2 = sqrt(-2.0f * log(turb_u24x8(c2))), a2 = 2.0f * turb_u24x8(c3);
    *x0 = r1 * cospi(a1);
    *x1 = r1 * sinpi(a1);
    *x2 = r2 * cospi(a2);
    *x3 = r2 * sinpi(a2);
}

/* Lane l of four eight-lane vectors. */
inline float4 turb_lane4(float8 x0, float8 x1, float8 x2, float8 x3, uint l)
{
    float a[8], b[8], c[8], d[8];
    vstore8(x0, 0, a), vstore8(x1, 0, b), vstore8(x2, 0, c), vstore8(x3, 0, d);
    return (float4)(a[l], b[l], c[l], d[l]);
}

/* The four normals of one block: lane (block & 7) of the eight-block group, so
 * every kernel sees the same values for a block. 8x the work of one block: for
 * the few blocks drawn one at a time. */
inline float4 turb_gauss4(ulong seed, ulong stream, ulong block)
{
    float8 x0, x1, x2, x3;
    turb_gauss4x8(seed, stream, block & ~(ulong)7, &x0, &x1, &x2, &x3);
    return turb_lane4(x0, x1, x2, x3, (uint)(block & 7));
}

/* The filtered spectra of eight whole cells c0 .. c0 + 7 at once (kernels/synth.cl
 * synth_apply_filter, kernels/depth.cl): ex = Fxx z1 + Fxy z2, ey = Fxy z1 + Fyy z2 with
 * z1 = (y0, y1), z2 = (y2, y3) (real, imaginary) per cell and the filter (Fxx, Fxy,
 * Fyy, -) of each cell at f; written as (re, im) pairs at ex, ey. The filters are read
 * and the spectra stored as 8-float vectors (wider ones change the CPU's calling
 * convention and draw compiler warnings): 0.62 of the cell-by-cell loop's time in the
 * depth pass (PoCL CPU; bench/profile_depth_noise.py). Each element's arithmetic is the
 * cell loop's, the same products and sums, so the bits are too
 * (tests/c/internal/test_depth_pass.c). */
inline void turb_filter_cells8(__global const float *f, float8 y0, float8 y1, float8 y2, float8 y3,
                               __global float *ex, __global float *ey)
{
    float8 f0 = vload8(0, f), f1 = vload8(1, f), f2 = vload8(2, f), f3 = vload8(3, f);
    float8 lo = shuffle2(f0, f1, (uint8)(0, 4, 8, 12, 1, 5, 9, 13)); /* Fxx, Fxy of cells 0..3 */
    float8 hi = shuffle2(f2, f3, (uint8)(0, 4, 8, 12, 1, 5, 9, 13)); /* and of cells 4..7 */
    float8 fxx = shuffle2(lo, hi, (uint8)(0, 1, 2, 3, 8, 9, 10, 11));
    float8 fxy = shuffle2(lo, hi, (uint8)(4, 5, 6, 7, 12, 13, 14, 15));
    float8 fyy = shuffle2(shuffle2(f0, f1, (uint8)(2, 6, 10, 14, 2, 6, 10, 14)),
                          shuffle2(f2, f3, (uint8)(2, 6, 10, 14, 2, 6, 10, 14)), (uint8)(0, 1, 2, 3, 8, 9, 10, 11));
    float8 exr = fxx * y0 + fxy * y2, exi = fxx * y1 + fxy * y3;
    float8 eyr = fxy * y0 + fyy * y2, eyi = fxy * y1 + fyy * y3;
    /* (re, im) interleaved, cells 0..3 then 4..7 */
    const uint8 m0 = (uint8)(0, 8, 1, 9, 2, 10, 3, 11), m1 = (uint8)(4, 12, 5, 13, 6, 14, 7, 15);
    vstore8(shuffle2(exr, exi, m0), 0, ex), vstore8(shuffle2(exr, exi, m1), 1, ex);
    vstore8(shuffle2(eyr, eyi, m0), 0, ey), vstore8(shuffle2(eyr, eyi, m1), 1, ey);
}

/* Box-Muller with polynomials instead of the built-in log, cospi and sinpi: the
 * depth pass's streams q >= 1 (kernels/depth.cl; docs/depth.md, "Joint draw"), where
 * the built-ins cost half of the normals' time on PoCL's CPU device. Their accuracy
 * over all 2^24 uniforms of turb_u24x8 against double precision is in
 * tests/c/internal/test_noise_poly.c. */

/* ln u for u in (0, 1) a normal float: u = 2^e m, m in [sqrt(1/2), sqrt(2)),
 * ln m = 2 atanh(s) = 2 s (1 + s^2/3 + s^4/5 + s^6/7 + s^8/9), s = (m - 1)/(m + 1),
 * |s| <= 0.1716, so the next term s^10/11 is below 2e-9 relative; ln 2 split in a
 * short head 0.693359375 (exact times e) and a tail (Cephes' logf). */
inline float8 turb_log_unit8(float8 u)
{
    int8 b = as_int8(u);
    int8 e = ((b >> 23) & 0xff) - 127;
    float8 m = as_float8((b & 0x7fffff) | 0x3f800000); /* [1, 2) */
    int8 big = m > (float8)(1.41421356f);
    m = select(m, m * 0.5f, big);
    e = e - big; /* big is -1 where true */
    float8 s = (m - 1.0f) / (m + 1.0f), s2 = s * s;
    float8 p = fma(s2, fma(s2, fma(s2, fma(s2, (float8)(1.0f / 9), (float8)(1.0f / 7)), (float8)(1.0f / 5)),
                           (float8)(1.0f / 3)), (float8)(1.0f));
    float8 fe = convert_float8(e);
    return fma(fe, (float8)(0.693359375f), fma(fe, (float8)(-2.12194440e-4f), 2.0f * s * p));
}

/* cos 2 pi u and sin 2 pi u for u in (0, 1]: 2 pi u = n pi/2 + x with n = rint(4 u)
 * and x = 2 pi (u - n/4) in [-pi/4, pi/4] (u - n/4 is exact: u is a multiple of
 * 2^-25), sin x and cos x by their Taylor series to x^9 and x^10 (the next terms
 * are below 1.7e-9 and 1.1e-10 at |x| = pi/4), then the quadrant n mod 4 swaps
 * them and flips the signs: (c, s), (-s, c), (-c, -s), (s, -c). */
inline void turb_sincos2pi8(float8 u, float8 *c, float8 *s)
{
    float8 n = rint(4.0f * u);
    float8 x = (u - 0.25f * n) * 6.28318530717958648f, x2 = x * x;
    float8 sx = x * fma(x2, fma(x2, fma(x2, fma(x2, (float8)(2.75573192e-6f), (float8)(-1.98412698e-4f)),
                                        (float8)(8.33333333e-3f)), (float8)(-1.66666667e-1f)), (float8)(1.0f));
    float8 cx = fma(x2, fma(x2, fma(x2, fma(x2, fma(x2, (float8)(-2.75573192e-7f), (float8)(2.48015873e-5f)),
                                            (float8)(-1.38888889e-3f)), (float8)(4.16666667e-2f)), (float8)(-0.5f)),
                    (float8)(1.0f));
    int8 q = convert_int8(n);
    int8 swap = (q & 1) != 0;
    int8 flip_c = ((q + 1) & 2) << 30, flip_s = (q & 2) << 30; /* sign bits: n mod 4 in {1, 2}, {2, 3} */
    *c = as_float8(as_int8(select(cx, sx, swap)) ^ flip_c);
    *s = as_float8(as_int8(select(sx, cx, swap)) ^ flip_s);
}

/* turb_u24x8's values (w >> 8 < 2^24 converts exactly either way), by the signed
 * conversion: AVX2 has no unsigned one. */
inline float8 turb_u24x8_signed(uint8 w) { return convert_float8(as_int8(w >> 8)) * 0x1p-24f + 0x1p-25f; }

/* As turb_gauss4x8 (the same Philox blocks and uniforms, by turb_philox8), with
 * turb_log_unit8 and turb_sincos2pi8 in the Box-Muller transform. */
inline void turb_gauss4x8_poly(ulong seed, ulong stream, ulong block0, float8 *x0, float8 *x1, float8 *x2,
                               float8 *x3)
{
    uint8 c0, c1, c2, c3;
    turb_philox8(seed, stream, block0, &c0, &c1, &c2, &c3);
    float8 r1 = sqrt(-2.0f * turb_log_unit8(turb_u24x8_signed(c0)));
    float8 r2 = sqrt(-2.0f * turb_log_unit8(turb_u24x8_signed(c2)));
    float8 c, s;
    turb_sincos2pi8(turb_u24x8_signed(c1), &c, &s);
    *x0 = r1 * c, *x1 = r1 * s;
    turb_sincos2pi8(turb_u24x8_signed(c3), &c, &s);
    *x2 = r2 * c, *x3 = r2 * s;
}

/* As turb_gauss4, from turb_gauss4x8_poly. */
inline float4 turb_gauss4_poly(ulong seed, ulong stream, ulong block)
{
    float8 x0, x1, x2, x3;
    turb_gauss4x8_poly(seed, stream, block & ~(ulong)7, &x0, &x1, &x2, &x3);
    return turb_lane4(x0, x1, x2, x3, (uint)(block & 7));
}

/* For tests of turb_philox8: the words of blocks 8 g .. 8 g + 7 of (seed, stream) at
 * out[8 g + l] as uint4 (word j of lane l). */
__kernel void noise_philox8_check(ulong seed, ulong stream, ulong block0, __global uint4 *out)
{
    uint g = get_global_id(0);
    uint8 w0, w1, w2, w3;
    turb_philox8(seed, stream, block0 + 8 * (ulong)g, &w0, &w1, &w2, &w3);
    uint a[8], b[8], c[8], d[8];
    vstore8(w0, 0, a), vstore8(w1, 0, b), vstore8(w2, 0, c), vstore8(w3, 0, d);
    for (uint l = 0; l < 8; ++l) out[8 * g + l] = (uint4)(a[l], b[l], c[l], d[l]);
}

/* For tests of the polynomials: for the 24-bit uniforms k = k0 .. k0 + 8 n - 1 of
 * turb_u24x8 (word k << 8), ln u, cos 2 pi u and sin 2 pi u at out[3 (k - k0) + 0, 1, 2]. */
__kernel void noise_poly_check(uint k0, uint n, __global float *out)
{
    uint g = get_global_id(0);
    if (g >= n) return;
    uint8 k = (uint8)(k0 + 8 * g) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7);
    float8 u = turb_u24x8(k << 8), c, s;
    float8 l = turb_log_unit8(u);
    turb_sincos2pi8(u, &c, &s);
    float a[8], b[8], d[8];
    vstore8(l, 0, a), vstore8(c, 0, b), vstore8(s, 0, d);
    for (uint i = 0; i < 8; ++i) {
        size_t j = 3 * ((size_t)8 * g + i);
        out[j] = a[i], out[j + 1] = b[i], out[j + 2] = d[i];
    }
}

/* out[i] for i in [0, n): value i is normal (i % 4) of block i / 4; one
 * work-item per eight blocks. */
__kernel void noise_gaussian(ulong seed, ulong stream, ulong n, __global float *out)
{
    ulong block0 = (ulong)get_global_id(0) * 8;
    if (block0 * 4 >= n) return;
    float8 x0, x1, x2, x3;
    turb_gauss4x8(seed, stream, block0, &x0, &x1, &x2, &x3);
    float a[8], b[8], c[8], d[8];
    vstore8(x0, 0, a), vstore8(x1, 0, b), vstore8(x2, 0, c), vstore8(x3, 0, d);
    for (uint l = 0; l < 8; ++l) {
        ulong i = (block0 + l) * 4;
        float v[4] = {a[l], b[l], c[l], d[l]};
        for (uint m = 0; m < 4; ++m)
            if (i + m < n) out[i + m] = v[m];
    }
}

/* Raw Philox output, for known-answer tests of the generator itself. */
__kernel void noise_philox_raw(__global const uint4 *ctr, __global const uint2 *key, __global uint4 *out)
{
    size_t i = get_global_id(0);
    out[i] = turb_philox4x32_10(ctr[i], key[i]);
}
