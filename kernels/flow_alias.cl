/* Folded aliases that move with their own phase (libturb/src/synthesis/flow_alias.c,
 * docs/frozen_flow.md "Alias phase groups"). */

inline float2 alias_cmul(float2 a, float2 b) { return (float2)(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x); }
inline float2 alias_conj(float2 a) { return (float2)(a.x, -a.y); }

/* The complex two-component white noise of a pair of groups on the window A <= p < A + M
 * of layer positions (position p in cell p mod M, as flow_rigid_noise): za = n1 + i n2,
 * zb = n3 + i n4, normal (py & 3) of Philox block (hb + c) 2^56 | (py >> 2) + 2^54 of stream
 * tag | px for c = 0..3, so that a position's values depend on (seed, layer, group, p)
 * only (|py| < 2^55 keeps the block's low 56 bits apart from the group's byte). */
__kernel void flow_alias_noise(ulong seed, ulong tag, ulong hb, long ax, long ay, uint nx, uint ny,
                               __global float2 *za, __global float2 *zb)
{
    uint ix = get_global_id(0), b = get_global_id(1);
    if (ix >= nx) return;
    long rx = ((long)ix - ax) % (long)nx;
    long px = ax + (rx < 0 ? rx + (long)nx : rx);
    long py0 = ((ay >> 5) + (long)b) << 5;
    if (py0 >= ay + (long)ny) return;
    ulong stream = tag | ((ulong)px & (((ulong)1 << 57) - 1));
    ulong low = (ulong)((py0 >> 2) + ((long)1 << 54)) & (((ulong)1 << 56) - 1);
    float v[4][4][8];
    for (uint c = 0; c < 4; ++c) {
        float8 x0, x1, x2, x3;
        turb_gauss4x8(seed, stream, ((hb + c) << 56) | low, &x0, &x1, &x2, &x3);
        vstore8(x0, 0, v[c][0]), vstore8(x1, 0, v[c][1]), vstore8(x2, 0, v[c][2]), vstore8(x3, 0, v[c][3]);
    }
    for (uint l = 0; l < 32; ++l) {
        long py = py0 + (long)l;
        if (py < ay || py >= ay + (long)ny) continue;
        long ry = py % (long)ny;
        size_t i = (size_t)(ry < 0 ? ry + (long)ny : ry) * nx + ix;
        za[i] = (float2)(v[0][l & 3][l >> 2], v[1][l & 3][l >> 2]);
        zb[i] = (float2)(v[2][l & 3][l >> 2], v[3][l & 3][l >> 2]);
    }
}

/* The pair's screen X = P_m^(1/2) Z, Z = scale conj(B n) per component (B the inverse
 * transform: conj(B n) is the forward transform of conj n), a non-Hermitian complex white
 * noise with E Z Z^H = I. out[out_off + c] = (X.re, X.im, Y.re, Y.im). */
__kernel void flow_alias_screen(uint ny, uint nx, float scale, __global const float2 *za, __global const float2 *zb,
                                __global const float4 *filt, ulong filt_off, __global float4 *out, ulong out_off)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy >= ny) return;
    size_t c = (size_t)iy * nx + ix;
    float2 Z1 = scale * alias_conj(za[c]), Z2 = scale * alias_conj(zb[c]);
    float4 f = filt[filt_off + c];
    out[out_off + c] = (float4)(f.x * Z1 + f.y * Z2, f.y * Z1 + f.z * Z2);
}

/* sum over a frame's pairs of one layer: g X(k) + conj(g X(-k)) per component, X = a at the
 * cell, b at its mirror. */
inline float4 alias_term(float2 g, float4 a, float4 b)
{
    return (float4)(alias_cmul(g, a.xy) + alias_conj(alias_cmul(g, b.xy)), alias_cmul(g, a.zw) + alias_conj(alias_cmul(g, b.zw)));
}

/* Adds every pair's groups to the pixel grid's packed spectra after flow_combine: pair q has
 * idx[q] = (slot of frame 0, slot of frame 1, layer, 0), pairs of a layer consecutive, and
 * ph[q] = (g0, g1) = e^{-i 2 pi m lam t} of both frames. Per frame and layer
 * G = R sum_pairs (g X(k) + conj(g X(-k))), R = rx ry the layer's cell ramp: Hermitian in k.
 * The frames are packed as G_0 + i G_1 (flow_combine). A pair whose frames share a window
 * reads its two cells once. */
__kernel void flow_alias_add(uint ny, uint nx, uint n_pairs, __global const float4 *scr, ulong cells,
                             __global const uint4 *idx, __global const float4 *ph, __global const float2 *rx,
                             __global const float2 *ry, __global float2 *ox, __global float2 *oy)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy >= ny) return;
    size_t c = (size_t)iy * nx + ix, cb = (size_t)((ny - iy) % ny) * nx + (nx - ix) % nx;
    float4 T0 = (float4)(0.0f), T1 = (float4)(0.0f), S0 = (float4)(0.0f), S1 = (float4)(0.0f);
    uint j = idx[0].z;
    for (uint q = 0; q < n_pairs; ++q) {
        uint4 I = idx[q];
        if (I.z != j) { /* the previous layer's sums times its ramps */
            float2 R0 = alias_cmul(rx[(size_t)(2 * j) * nx + ix], ry[(size_t)(2 * j) * ny + iy]);
            float2 R1 = alias_cmul(rx[(size_t)(2 * j + 1) * nx + ix], ry[(size_t)(2 * j + 1) * ny + iy]);
            T0 += (float4)(alias_cmul(R0, S0.xy), alias_cmul(R0, S0.zw));
            T1 += (float4)(alias_cmul(R1, S1.xy), alias_cmul(R1, S1.zw));
            S0 = S1 = (float4)(0.0f);
            j = I.z;
        }
        float4 g = ph[q];
        float4 a = scr[(size_t)I.x * cells + c], b = scr[(size_t)I.x * cells + cb];
        S0 += alias_term(g.xy, a, b);
        if (I.y != I.x) a = scr[(size_t)I.y * cells + c], b = scr[(size_t)I.y * cells + cb];
        S1 += alias_term(g.zw, a, b);
    }
    float2 R0 = alias_cmul(rx[(size_t)(2 * j) * nx + ix], ry[(size_t)(2 * j) * ny + iy]);
    float2 R1 = alias_cmul(rx[(size_t)(2 * j + 1) * nx + ix], ry[(size_t)(2 * j + 1) * ny + iy]);
    T0 += (float4)(alias_cmul(R0, S0.xy), alias_cmul(R0, S0.zw));
    T1 += (float4)(alias_cmul(R1, S1.xy), alias_cmul(R1, S1.zw));
    ox[c] += (float2)(T0.x - T1.y, T0.y + T1.x);
    oy[c] += (float2)(T0.z - T1.w, T0.w + T1.z);
}
