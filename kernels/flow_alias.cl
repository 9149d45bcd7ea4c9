/* Folded aliases that move with their own phase (libturb/src/synthesis/flow_alias.c,
 * docs/frozen_flow.md "Alias phase groups"). */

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
 * noise with E Z Z^H = I, stored with its mirror cell's as the two Hermitian fields
 * U = X(k) + conj X(-k) and V = i (X(k) - conj X(-k)), so that the pair's term of a frame,
 * g X(k) + conj(g X(-k)) = Re(g) U + Im(g) V, reads one cell (flow_alias_add). U and V are
 * Hermitian (U(-k) = conj U(k), V likewise), so only rows 0 .. ny / 2 are stored; the add
 * writes the other rows' cells as the conjugates. Blocks of eight cells of a row (rows of
 * nxp = 8 ceil(nx / 8) cells, the padding cells 0): cell (ix, iy)'s plane p of
 * (U.x.re, U.x.im, U.y.re, U.y.im, V.x.re, V.x.im, V.y.re, V.y.im) is at
 * 8 (iy nxp + ix - l) + 8 p + l, l = ix mod 8, from the slot's base out + out_off. */
__kernel void flow_alias_screen(uint ny, uint nx, float scale, __global const float2 *za, __global const float2 *zb,
                                __global const float4 *filt, ulong filt_off, __global float *out, ulong out_off)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy > ny / 2) return;
    size_t c = (size_t)iy * nx + ix, cb = (size_t)((ny - iy) % ny) * nx + (nx - ix) % nx;
    float2 Z1 = scale * alias_conj(za[c]), Z2 = scale * alias_conj(zb[c]);
    float2 W1 = scale * alias_conj(za[cb]), W2 = scale * alias_conj(zb[cb]);
    float4 f = filt[filt_off + c], h = filt[filt_off + cb];
    float2 ax = f.x * Z1 + f.y * Z2, ay = f.y * Z1 + f.z * Z2; /* X(k) */
    float2 bx = h.x * W1 + h.y * W2, by = h.y * W1 + h.z * W2; /* X(-k) */
    uint l = ix & 7u;
    __global float *p = out + out_off + 8 * ((size_t)iy * ((nx + 7u) & ~7u) + (ix - l)) + l;
    p[0] = ax.x + bx.x, p[8] = ax.y - bx.y, p[16] = ay.x + by.x, p[24] = ay.y - by.y;
    p[32] = -(ax.y + bx.y), p[40] = ax.x - bx.x, p[48] = -(ay.y + by.y), p[56] = ay.x - by.x;
}

/* n <= 8 complex values into re and im lanes, the rest 0 (a row's last, partial block). */
inline void alias_load8c(__global const float2 *p, uint n, float8 *re, float8 *im)
{
    if (n >= 8) {
        const float8 a = vload8(0, (__global const float *)p), b = vload8(1, (__global const float *)p);
        *re = (float8)(a.even, b.even), *im = (float8)(a.odd, b.odd);
        return;
    }
    float r[8] = {0.0f}, i[8] = {0.0f};
    for (uint k = 0; k < n; ++k) r[k] = p[k].x, i[k] = p[k].y;
    *re = vload8(0, r), *im = vload8(0, i);
}

inline void alias_store8c(float8 re, float8 im, uint n, __global float2 *p)
{
    if (n >= 8) {
        vstore8((float8)(re.s0, im.s0, re.s1, im.s1, re.s2, im.s2, re.s3, im.s3), 0, (__global float *)p);
        vstore8((float8)(re.s4, im.s4, re.s5, im.s5, re.s6, im.s6, re.s7, im.s7), 1, (__global float *)p);
        return;
    }
    float r[8], i[8];
    vstore8(re, 0, r), vstore8(im, 0, i);
    for (uint k = 0; k < n; ++k) p[k] = (float2)(r[k], i[k]);
}

/* s += gr U + gi V over the block's eight cells: s = (x.re, x.im, y.re, y.im). */
inline void alias_acc(__global const float *p, float gr, float gi, float8 *s)
{
    for (uint q = 0; q < 4; ++q) s[q] += gr * vload8(q, p) + gi * vload8(q + 4, p);
}

/* alias_acc of both frames from one slot (g = (g_0, g_1)): each plane read once. */
inline void alias_acc2(__global const float *p, float4 g, float8 *s0, float8 *s1)
{
    for (uint q = 0; q < 4; ++q) {
        const float8 u = vload8(q, p), v = vload8(q + 4, p);
        s0[q] += g.x * u + g.y * v, s1[q] += g.z * u + g.w * v;
    }
}

/* p[l] += (re, im) lane 7 - l for the eight consecutive cells p[0 .. 7] (the mirror cells
 * of a block, in reverse order). */
inline void alias_add8c_rev(float8 re, float8 im, __global float2 *p)
{
    __global float *f = (__global float *)p;
    const float8 a = vload8(0, f), b = vload8(1, f);
    re = re.s76543210, im = im.s76543210;
    vstore8(a + (float8)(re.s0, im.s0, re.s1, im.s1, re.s2, im.s2, re.s3, im.s3), 0, f);
    vstore8(b + (float8)(re.s4, im.s4, re.s5, im.s5, re.s6, im.s6, re.s7, im.s7), 1, f);
}

/* t += R s, R the layer's cell ramp of the frame in lanes (rr, ri). */
inline void alias_ramp(float8 rr, float8 ri, const float8 *s, float8 *t)
{
    t[0] += rr * s[0] - ri * s[1], t[1] += rr * s[1] + ri * s[0];
    t[2] += rr * s[2] - ri * s[3], t[3] += rr * s[3] + ri * s[2];
}

/* Layer j's cell ramps of frames 0 and 1 over the block: rx[(2j + f) nx + ix] ry[(2j + f) ny + iy]. */
inline void alias_ramps(__global const float2 *rx, __global const float2 *ry, uint nx, uint ny, uint x0, uint iy,
                        uint n, uint j, float8 *r)
{
    for (uint f = 0; f < 2; ++f) {
        float8 ar, ai;
        alias_load8c(rx + (size_t)(2 * j + f) * nx + x0, n, &ar, &ai);
        float2 y = ry[(size_t)(2 * j + f) * ny + iy];
        r[2 * f] = ar * y.x - ai * y.y, r[2 * f + 1] = ar * y.y + ai * y.x;
    }
}

/* Adds every pair's groups to the pixel grid's packed spectra after the main combine, eight
 * cells of a row per work-item in float8 lanes, rows iy = 0 .. ny / 2: pair q has
 * idx[q] = (slot of frame 0, slot of frame 1, layer, 0), pairs of a layer consecutive, and
 * ph[q] = (g0, g1) = e^{-i 2 pi m lam t} of both frames. Per frame and layer
 * G = R sum_pairs (Re(g) U + Im(g) V), R = rx ry the layer's cell ramp: Hermitian in k, as
 * U, V and R are (R(-k) = conj R(k)), so the mirror cell -k of a row whose mirror row is
 * another (0 < iy < ny - iy) gets conj G(k) of both frames: packed as G_0 + i G_1 (as the
 * combine's), that is conj G_0 + i conj G_1. Rows 0 and ny / 2 (even ny) are their own
 * mirror rows and are computed whole. slot = the floats of one slot (8 per stored cell). */
__kernel void flow_alias_add(uint ny, uint nx, uint n_pairs, __global const float *scr, ulong slot,
                             __global const uint4 *idx, __global const float4 *ph, __global const float2 *rx,
                             __global const float2 *ry, __global float2 *ox, __global float2 *oy)
{
    uint x0 = get_global_id(0) * 8, iy = get_global_id(1);
    if (x0 >= nx || iy > ny / 2) return;
    uint n = nx - x0 < 8 ? nx - x0 : 8;
    size_t b0 = 8 * ((size_t)iy * ((nx + 7u) & ~7u) + x0);
    float8 t0[4] = {0.0f, 0.0f, 0.0f, 0.0f}, t1[4] = {0.0f, 0.0f, 0.0f, 0.0f};
    float8 s0[4] = {0.0f, 0.0f, 0.0f, 0.0f}, s1[4] = {0.0f, 0.0f, 0.0f, 0.0f}, r[4];
    uint j = idx[0].z;
    for (uint q = 0; q < n_pairs; ++q) {
        uint4 I = idx[q];
        if (I.z != j) { /* the previous layer's sums times its ramps */
            alias_ramps(rx, ry, nx, ny, x0, iy, n, j, r);
            alias_ramp(r[0], r[1], s0, t0), alias_ramp(r[2], r[3], s1, t1);
            for (uint k = 0; k < 4; ++k) s0[k] = s1[k] = 0.0f;
            j = I.z;
        }
        float4 g = ph[q];
        if (I.x == I.y) { /* both frames in one window */
            alias_acc2(scr + (size_t)I.x * slot + b0, g, s0, s1);
            continue;
        }
        alias_acc(scr + (size_t)I.x * slot + b0, g.x, g.y, s0);
        alias_acc(scr + (size_t)I.y * slot + b0, g.z, g.w, s1);
    }
    alias_ramps(rx, ry, nx, ny, x0, iy, n, j, r);
    alias_ramp(r[0], r[1], s0, t0), alias_ramp(r[2], r[3], s1, t1);
    size_t c0 = (size_t)iy * nx + x0;
    float8 xr = t0[0] - t1[1], xi = t0[1] + t1[0], yr = t0[2] - t1[3], yi = t0[3] + t1[2], re, im;
    alias_load8c(ox + c0, n, &re, &im);
    alias_store8c(re + xr, im + xi, n, ox + c0);
    alias_load8c(oy + c0, n, &re, &im);
    alias_store8c(re + yr, im + yi, n, oy + c0);
    uint my = ny - iy;
    if (iy == 0 || my == iy) return;
    /* the mirror cells (my, (nx - x) mod nx): conj G_0 + i conj G_1 */
    float8 mxr = t0[0] + t1[1], mxi = t1[0] - t0[1], myr = t0[2] + t1[3], myi = t1[2] - t0[3];
    __global float2 *px = ox + (size_t)my * nx, *py = oy + (size_t)my * nx;
    if (x0 > 0 && n == 8) { /* cells nx - x0 - 7 .. nx - x0, consecutive */
        alias_add8c_rev(mxr, mxi, px + (nx - x0 - 7));
        alias_add8c_rev(myr, myi, py + (nx - x0 - 7));
        return;
    }
    float a[8], b[8], c[8], d[8];
    vstore8(mxr, 0, a), vstore8(mxi, 0, b), vstore8(myr, 0, c), vstore8(myi, 0, d);
    for (uint l = 0; l < n; ++l) {
        uint m = x0 + l == 0 ? 0 : nx - x0 - l;
        px[m] += (float2)(a[l], b[l]), py[m] += (float2)(c[l], d[l]);
    }
}
