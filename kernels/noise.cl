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

inline void turb_gauss4x8(ulong seed, ulong stream, ulong block0, float8 *x0, float8 *x1, float8 *x2, float8 *x3)
{
    uint lo = (uint)block0;
    uint8 c0 = (uint8)(lo) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7);
    /* carry into the high word where the low word wrapped (true is -1) */
    uint8 c1 = (uint8)((uint)(block0 >> 32)) - as_uint8(c0 < (uint8)(lo));
    uint8 c2 = (uint8)((uint)stream), c3 = (uint8)((uint)(stream >> 32));
    uint k0 = (uint)seed, k1 = (uint)(seed >> 32);
    for (int r = 0; r < 10; ++r) {
        if (r) k0 += TURB_PHILOX_W0, k1 += TURB_PHILOX_W1;
        TURB_PHILOX_ROUND8(c0, c1, c2, c3, k0, k1)
    }
    float8 r1 = sqrt(-2.0f * log(turb_u24x8(c0))), a1 = 2.0f * turb_u24x8(c1);
    float8 r2 = sqrt(-2.0f * log(turb_u24x8(c2))), a2 = 2.0f * turb_u24x8(c3);
    *x0 = r1 * cospi(a1);
    *x1 = r1 * sinpi(a1);
    *x2 = r2 * cospi(a2);
    *x3 = r2 * sinpi(a2);
}

/* The four normals of one block: lane (block & 7) of the eight-block group, so
 * every kernel sees the same values for a block. 8x the work of one block: for
 * the few blocks drawn one at a time. */
inline float4 turb_gauss4(ulong seed, ulong stream, ulong block)
{
    float8 x0, x1, x2, x3;
    turb_gauss4x8(seed, stream, block & ~(ulong)7, &x0, &x1, &x2, &x3);
    float a[8], b[8], c[8], d[8];
    vstore8(x0, 0, a), vstore8(x1, 0, b), vstore8(x2, 0, c), vstore8(x3, 0, d);
    uint l = (uint)(block & 7);
    return (float4)(a[l], b[l], c[l], d[l]);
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
