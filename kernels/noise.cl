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

/* Box-Muller: (sqrt(-2 ln u1) cos 2 pi u2, sqrt(-2 ln u1) sin 2 pi u2), with
 * cospi/sinpi of 2 u2 (exact argument reduction, and cheaper than sincos here). */
inline float2 turb_box_muller(uint w1, uint w2)
{
    float r = sqrt(-2.0f * log(turb_u24(w1)));
    float a = 2.0f * turb_u24(w2);
    return (float2)(r * cospi(a), r * sinpi(a));
}

/* Four standard normals of block `block` of stream `stream` under `seed`. */
inline float4 turb_gauss4(ulong seed, ulong stream, ulong block)
{
    uint4 ctr = (uint4)((uint)block, (uint)(block >> 32), (uint)stream, (uint)(stream >> 32));
    uint4 w = turb_philox4x32_10(ctr, (uint2)((uint)seed, (uint)(seed >> 32)));
    float2 a = turb_box_muller(w.x, w.y);
    float2 b = turb_box_muller(w.z, w.w);
    return (float4)(a.x, a.y, b.x, b.y);
}

/* out[i] for i in [0, n): one work-item per block of four values. */
__kernel void gaussian_noise(ulong seed, ulong stream, ulong n, __global float *out)
{
    ulong block = get_global_id(0);
    ulong i = block * 4;
    if (i >= n) return;
    float4 g = turb_gauss4(seed, stream, block);
    if (i + 4 <= n) {
        vstore4(g, 0, out + i);
    } else {
        float v[4] = {g.x, g.y, g.z, g.w};
        for (ulong j = 0; i + j < n; ++j) out[i + j] = v[j];
    }
}

/* Raw Philox output, for known-answer tests of the generator itself. */
__kernel void philox_raw(__global const uint4 *ctr, __global const uint2 *key, __global uint4 *out)
{
    size_t i = get_global_id(0);
    out[i] = turb_philox4x32_10(ctr[i], key[i]);
}
