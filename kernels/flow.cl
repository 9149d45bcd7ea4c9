/* Frozen flow (docs/frozen_flow.md): screens of each layer, and per frame pair the sum
 * of the layers' screens moved by their phase ramps. noise.cl is prepended.
 *
 * A frame's spectrum must be Hermitian for its field to be real, and a shift's ramp
 * e^{-i k.d t} is Hermitian-consistent wherever a cell's mirror -k is another cell with
 * the opposite frequency (everywhere but an even grid's Nyquist row and column, whose
 * power the plan sets to 0; the wave lattice is symmetric). So a screen stores, per cell c with
 * mirror cbar, H(c) = F(c) (z(c) + conj z(cbar)) / 2: E|H|^2 = F^2 per cell (E|z|^2 = 2),
 * the power an independent frame's real part carries, and H(cbar) = conj H(c). */

/* z[c] = the four normals of Philox block first + c: two complex normals per cell. */
__kernel void flow_noise(ulong seed, ulong stream, ulong first, uint n, __global float4 *z)
{
    uint c0 = get_global_id(0) * 8;
    if (c0 >= n) return;
    float8 x0, x1, x2, x3;
    turb_gauss4x8(seed, stream, first + c0, &x0, &x1, &x2, &x3);
    float a[8], b[8], c[8], d[8];
    vstore8(x0, 0, a), vstore8(x1, 0, b), vstore8(x2, 0, c), vstore8(x3, 0, d);
    for (uint l = 0; l < 8 && c0 + l < n; ++l) z[c0 + l] = (float4)(a[l], b[l], c[l], d[l]);
}

/* z[c] for rank-one screens: one complex normal per cell, cells 2b and 2b + 1 from
 * the two pairs of block first + b. */
__kernel void flow_noise2(ulong seed, ulong stream, ulong first, uint n, __global float2 *z)
{
    uint b0 = get_global_id(0) * 8;
    if (2 * b0 >= n) return;
    float8 x0, x1, x2, x3;
    turb_gauss4x8(seed, stream, first + b0, &x0, &x1, &x2, &x3);
    float a[8], b[8], c[8], d[8];
    vstore8(x0, 0, a), vstore8(x1, 0, b), vstore8(x2, 0, c), vstore8(x3, 0, d);
    for (uint l = 0; l < 8; ++l) {
        uint k = 2 * (b0 + l);
        if (k < n) z[k] = (float2)(a[l], b[l]);
        if (k + 1 < n) z[k + 1] = (float2)(c[l], d[l]);
    }
}

/* Rank-two pixel-grid screens in blocks of eight cells of a row, so that flow_combine_r2
 * reads each plane of eight cells as one float8: a row holds nxp = 8 ceil(nx / 8) cells
 * (the padding cells stay 0), and cell (ix, iy)'s component q of (X.re, X.im, Y.re, Y.im)
 * is at 4 (iy nxp + ix - l) + 8 q + l, l = ix mod 8, from the slot's base. */
inline void flow_block_store(float2 X, float2 Y, uint nx, uint ix, uint iy, __global float *base)
{
    uint l = ix & 7u;
    __global float *p = base + 4 * ((size_t)iy * ((nx + 7u) & ~7u) + (ix - l)) + l;
    p[0] = X.x, p[8] = X.y, p[16] = Y.x, p[24] = Y.y;
}

/* One screen on an ny x nx grid (lattice = 0: mirror index (n - i) mod n) or wave
 * lattice (lattice = 1: mirror n - 1 - i): (X, Y) = F (z1, z2) of the Hermitian noise,
 * F = (Fxx, Fxy, Fyy) = filt[filt_off + c], written as float4 (X.re, X.im, Y.re, Y.im) at
 * out + 4 (out_off + c), or (blocked = 1, the pixel grid for flow_combine_r2) in blocks of
 * eight cells of a row (flow_block_store). */
__kernel void flow_screen(uint ny, uint nx, uint lattice, __global const float4 *z, __global const float4 *filt,
                          ulong filt_off, __global float *out, ulong out_off, uint blocked)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy >= ny) return;
    uint bx = lattice ? nx - 1 - ix : (nx - ix) % nx, by = lattice ? ny - 1 - iy : (ny - iy) % ny;
    size_t c = (size_t)iy * nx + ix;
    float4 a = z[c], b = z[(size_t)by * nx + bx];
    float2 z1 = 0.5f * (float2)(a.x + b.x, a.y - b.y), z2 = 0.5f * (float2)(a.z + b.z, a.w - b.w);
    float4 f = filt[filt_off + c];
    float2 X = f.x * z1 + f.y * z2, Y = f.y * z1 + f.z * z2;
    if (blocked) flow_block_store(X, Y, nx, ix, iy, out + 4 * out_off);
    else vstore4((float4)(X, Y), out_off + c, out);
}

inline float2 flow_cmul(float2 a, float2 b) { return (float2)(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x); }

/* Frames 0 and 1 of a pair on 2x2 float4 screens (the wave lattice; the pixel grid's
 * rank-two screens go through flow_combine_r2), packed as an independent pair's parts: the x grid gets
 * X_0 + i X_1 and the y grid Y_0 + i Y_1 (both frames real, so one inverse transform
 * gives frame 0 in its real part and frame 1 in its imaginary part). Per layer j,
 * lay[j] = (slot A, B, C, w0A, w0B, w1A, w1B, w1C): frame 0 weights screens A, B
 * (epochs e, e+1) and frame 1 screens A, B, C (e .. e+2); its ramp is
 * rx[(2j + f) nx + ix] ry[(2j + f) ny + iy]. Out: ox[stride c + offx], oy[stride c + offy]. */
__kernel void flow_combine(uint ny, uint nx, uint n_layers, __global const float4 *scr, ulong cells,
                           __global const float8 *lay, __global const float2 *rx, __global const float2 *ry,
                           __global float2 *ox, __global float2 *oy, uint stride, uint offx, uint offy)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy >= ny) return;
    size_t c = (size_t)iy * nx + ix;
    float2 X0 = (float2)(0.0f), Y0 = (float2)(0.0f), X1 = (float2)(0.0f), Y1 = (float2)(0.0f);
    for (uint j = 0; j < n_layers; ++j) {
        float8 L = lay[j];
        float4 a = scr[(size_t)L.s0 * cells + c], h0 = L.s3 * a, h1 = L.s5 * a;
        if (L.s4 != 0.0f || L.s6 != 0.0f) {
            float4 b = scr[(size_t)L.s1 * cells + c];
            h0 += L.s4 * b, h1 += L.s6 * b;
        }
        if (L.s7 != 0.0f) h1 += L.s7 * scr[(size_t)L.s2 * cells + c];
        float2 r0 = flow_cmul(rx[(size_t)(2 * j) * nx + ix], ry[(size_t)(2 * j) * ny + iy]);
        float2 r1 = flow_cmul(rx[(size_t)(2 * j + 1) * nx + ix], ry[(size_t)(2 * j + 1) * ny + iy]);
        X0 += flow_cmul(r0, h0.xy), Y0 += flow_cmul(r0, h0.zw);
        X1 += flow_cmul(r1, h1.xy), Y1 += flow_cmul(r1, h1.zw);
    }
    ox[stride * c + offx] = (float2)(X0.x - X1.y, X0.y + X1.x);
    oy[stride * c + offy] = (float2)(Y0.x - Y1.y, Y0.y + Y1.x);
}

/* Rank one (no alias folded: P = p khat khat^T): a screen is the scalar
 * q(c) = f(c) (z(c) + conj z(cbar)) / 2, f = sigma p^(1/2), Hermitian like z; the field's
 * direction is the even unit vector e(c) = +-khat(c) (sign fixed so that e(cbar) = e(c)),
 * applied in flow_combine_r1, so (X, Y) = e q keeps X(cbar) = conj X(c).
 *
 * Rank-one screens are stored in blocks of eight cells of a row, so that flow_combine_r1
 * reads a block's re and im parts as two float8 without shuffles: a row holds
 * nxp = 8 ceil(nx / 8) cells (the padding cells are never read), and cell (ix, iy)'s re
 * part is at 2 (iy nxp + ix - l) + l, l = ix mod 8, from the slot's base, its im part 8
 * floats further. */
inline void flow_block_store_r1(float2 v, uint nx, uint ix, uint iy, __global float *base)
{
    uint l = ix & 7u;
    __global float *p = base + 2 * ((size_t)iy * ((nx + 7u) & ~7u) + (ix - l)) + l;
    p[0] = v.x, p[8] = v.y;
}

/* out_off: the slot's first cell, in cells of padded rows (flow_block_store_r1). */
__kernel void flow_screen_r1(uint ny, uint nx, __global const float2 *z, __global const float *filt, ulong filt_off,
                             __global float *out, ulong out_off)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy >= ny) return;
    uint bx = (nx - ix) % nx, by = (ny - iy) % ny;
    size_t c = (size_t)iy * nx + ix;
    float2 a = z[c], b = z[(size_t)by * nx + bx];
    flow_block_store_r1(filt[filt_off + c] * 0.5f * (float2)(a.x + b.x, a.y - b.y), nx, ix, iy, out + 2 * out_off);
}

/* The rank-one direction e of a cell, from its frequency (kx, ky) ~ (wrap(ix) / nx,
 * wrap(iy) / ny), pointing to ky > 0 (or ky = 0, kx > 0); odd = 1: e = khat itself, for
 * screens that are i times a Hermitian one (rigid: the kernel of i khat f(k) is local,
 * while the even e jumps across ky = 0 and reaches far along y). flow_dir8: the eight
 * cells x0 .. x0 + 7 of row iy in float8 lanes; flow_dir1: one cell (a row's last,
 * partial block). The two forms are kept apart because their hypot need not round alike. */
inline void flow_dir8(uint ny, uint nx, uint x0, uint iy, uint odd, float8 *ex, float8 *ey)
{
    int my = iy < (ny + 1) / 2 ? (int)iy : (int)iy - (int)ny;
    int8 mx = convert_int8((uint8)(x0) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7));
    mx = select(mx, mx - (int)nx, mx >= (int8)((int)(nx + 1) / 2));
    float8 kx = convert_float8(mx) / (float)nx, ky = (float8)((float)my / (float)ny);
    float8 k = hypot(kx, ky);
    float8 sgn = (odd || my > 0) ? (float8)(1.0f)
                                 : (my < 0 ? (float8)(-1.0f) : select((float8)(-1.0f), (float8)(1.0f), mx > 0));
    float8 inv = select((float8)(0.0f), sgn / k, k > 0.0f);
    *ex = kx * inv, *ey = ky * inv;
}

inline void flow_dir1(uint ny, uint nx, uint ix, uint iy, uint odd, float *ex, float *ey)
{
    int mx = ix < (nx + 1) / 2 ? (int)ix : (int)ix - (int)nx, my = iy < (ny + 1) / 2 ? (int)iy : (int)iy - (int)ny;
    float kx = (float)mx / (float)nx, ky = (float)my / (float)ny, k = hypot(kx, ky);
    float sgn = (odd || my > 0 || (my == 0 && mx > 0)) ? 1.0f : -1.0f;
    *ex = k > 0 ? sgn * kx / k : 0.0f, *ey = k > 0 ? sgn * ky / k : 0.0f;
}

/* The grid's directions once per plan, in the screens' blocks (flow_block_store_r1): ex in
 * the re place, ey in the im place. One work-item per block of eight cells of a row. */
__kernel void flow_direction_r1(uint ny, uint nx, uint odd, __global float *dir)
{
    uint x0 = get_global_id(0) * 8, iy = get_global_id(1);
    if (x0 >= nx || iy >= ny) return;
    __global float *p = dir + 2 * ((size_t)iy * ((nx + 7u) & ~7u) + x0);
    if (x0 + 8 > nx) {
        for (uint ix = x0; ix < nx; ++ix) {
            float ex, ey;
            flow_dir1(ny, nx, ix, iy, odd, &ex, &ey);
            p[ix - x0] = ex, p[8 + ix - x0] = ey;
        }
        return;
    }
    float8 ex, ey;
    flow_dir8(ny, nx, x0, iy, odd, &ex, &ey);
    vstore8(ex, 0, p), vstore8(ey, 1, p);
}

/* flow_combine for rank-one screens: W = Q_0 + i Q_1 with Q_f = sum_j ramp_f screens_f,
 * then ox = e_x W, oy = e_y W, e the cell's direction from dir (flow_direction_r1; computing
 * it here, a hypot and two divisions per cell, took half of this kernel's time). Screens,
 * directions and the x ramps (rows [layer][frame] of nxp values) in blocks of eight cells of
 * a row (flow_block_store_r1; cells: a padded slot), eight cells of a row per work-item in
 * float8 lanes (re and im apart): PoCL leaves the scalar form of this loop unvectorised. */
/* Eight complex values as re and im lanes, read and written as float8 pairs:
 * no call takes a 16-wide vector, which on a target without AVX-512 would
 * pass it in another ABI than the builtins expect (clang's -Wpsabi). */
inline void flow_load8c(__global const float2 *p, float8 *re, float8 *im)
{
    const float8 a = vload8(0, (__global const float *)p), b = vload8(1, (__global const float *)p);
    *re = (float8)(a.even, b.even);
    *im = (float8)(a.odd, b.odd);
}
inline void flow_store8c(float8 re, float8 im, __global float2 *p)
{
    vstore8((float8)(re.s0, im.s0, re.s1, im.s1, re.s2, im.s2, re.s3, im.s3), 0, (__global float *)p);
    vstore8((float8)(re.s4, im.s4, re.s5, im.s5, re.s6, im.s6, re.s7, im.s7), 1, (__global float *)p);
}

__kernel void flow_combine_r1(uint ny, uint nx, uint n_layers, __global const float *scr, ulong cells,
                              __global const float8 *lay, __global const float *rx, __global const float2 *ry,
                              __global float2 *ox, __global float2 *oy, __global const float *dir)
{
    uint x0 = get_global_id(0) * 8, iy = get_global_id(1);
    if (x0 >= nx || iy >= ny) return;
    uint nxp = (nx + 7u) & ~7u;
    size_t c0 = (size_t)iy * nx + x0, b0 = 2 * ((size_t)iy * nxp + x0);
    if (x0 + 8 > nx) { /* the row's last, partial block, one cell at a time */
        for (uint ix = x0; ix < nx; ++ix) {
            size_t c = (size_t)iy * nx + ix, b = b0 + (ix - x0);
            float2 Q0 = (float2)(0.0f), Q1 = (float2)(0.0f);
            for (uint j = 0; j < n_layers; ++j) {
                float8 L = lay[j];
                __global const float *pa = scr + 2 * (size_t)L.s0 * cells + b;
                float2 a = (float2)(pa[0], pa[8]), h0 = L.s3 * a, h1 = L.s5 * a;
                if (L.s4 != 0.0f || L.s6 != 0.0f) {
                    __global const float *pb = scr + 2 * (size_t)L.s1 * cells + b;
                    float2 bb = (float2)(pb[0], pb[8]);
                    h0 += L.s4 * bb, h1 += L.s6 * bb;
                }
                if (L.s7 != 0.0f) {
                    __global const float *pc = scr + 2 * (size_t)L.s2 * cells + b;
                    h1 += L.s7 * (float2)(pc[0], pc[8]);
                }
                __global const float *r0 = rx + 2 * ((size_t)(2 * j) * nxp + x0) + (ix - x0), *r1 = r0 + 2 * nxp;
                Q0 += flow_cmul(flow_cmul((float2)(r0[0], r0[8]), ry[(size_t)(2 * j) * ny + iy]), h0);
                Q1 += flow_cmul(flow_cmul((float2)(r1[0], r1[8]), ry[(size_t)(2 * j + 1) * ny + iy]), h1);
            }
            float ex = dir[b], ey = dir[b + 8];
            float2 W = (float2)(Q0.x - Q1.y, Q0.y + Q1.x);
            ox[c] = ex * W;
            oy[c] = ey * W;
        }
        return;
    }
    float8 q0r = 0.0f, q0i = 0.0f, q1r = 0.0f, q1i = 0.0f;
    for (uint j = 0; j < n_layers; ++j) {
        float8 L = lay[j];
        __global const float *pa = scr + 2 * (size_t)L.s0 * cells + b0;
        float8 ar = vload8(0, pa), ai = vload8(1, pa);
        float8 h0r = L.s3 * ar, h0i = L.s3 * ai, h1r = L.s5 * ar, h1i = L.s5 * ai;
        if (L.s4 != 0.0f || L.s6 != 0.0f) {
            __global const float *pb = scr + 2 * (size_t)L.s1 * cells + b0;
            float8 br = vload8(0, pb), bi = vload8(1, pb);
            h0r += L.s4 * br, h0i += L.s4 * bi, h1r += L.s6 * br, h1i += L.s6 * bi;
        }
        if (L.s7 != 0.0f) {
            __global const float *pc = scr + 2 * (size_t)L.s2 * cells + b0;
            float8 cr = vload8(0, pc), ci = vload8(1, pc);
            h1r += L.s7 * cr, h1i += L.s7 * ci;
        }
        for (uint f = 0; f < 2; ++f) {
            __global const float *pr_ = rx + 2 * ((size_t)(2 * j + f) * nxp + x0);
            float8 r_re = vload8(0, pr_), r_im = vload8(1, pr_);
            float2 y = ry[(size_t)(2 * j + f) * ny + iy];
            float8 rr = r_re * y.x - r_im * y.y, ri = r_re * y.y + r_im * y.x;
            float8 hr = f ? h1r : h0r, hi = f ? h1i : h0i;
            float8 pr = rr * hr - ri * hi, pi = rr * hi + ri * hr;
            if (f) q1r += pr, q1i += pi;
            else q0r += pr, q0i += pi;
        }
    }
    float8 ex = vload8(0, dir + b0), ey = vload8(1, dir + b0);
    float8 wr = q0r - q1i, wi = q0i + q1r;
    flow_store8c(ex * wr, ex * wi, ox + c0);
    flow_store8c(ey * wr, ey * wi, oy + c0);
}

/* flow_combine for rank-two pixel-grid screens (aliases folded; blocks of eight cells,
 * flow_block_store), eight cells of a row per work-item in float8 lanes. The pair's
 * output is linear in the screens, ox = X_0 + i X_1 = sum_j sum_s K_s X_s with
 * K_s = w0_s r0 + i w1_s r1 (r_f the layer's ramp for frame f, w_f the screen's weights),
 * and oy likewise: two complex multiplies per active screen and cell, one screen per layer
 * in a rigid pair. Same values as flow_combine's sums to float rounding. */
inline void flow_r2_add(__global const float *p, float w0, float w1, float8 a0r, float8 a0i, float8 a1r, float8 a1i,
                        float8 *xr, float8 *xi, float8 *yr, float8 *yi)
{
    const float8 Xr = vload8(0, p), Xi = vload8(1, p), Yr = vload8(2, p), Yi = vload8(3, p);
    const float8 kr = w0 * a0r - w1 * a1i, ki = w0 * a0i + w1 * a1r;
    *xr += kr * Xr - ki * Xi, *xi += kr * Xi + ki * Xr;
    *yr += kr * Yr - ki * Yi, *yi += kr * Yi + ki * Yr;
}

/* n <= 8 complex values into re and im lanes, the rest 0 (a row's last, partial block). */
inline void flow_load8c_n(__global const float2 *p, uint n, float8 *re, float8 *im)
{
    if (n >= 8) {
        flow_load8c(p, re, im);
        return;
    }
    float r[8] = {0.0f}, i[8] = {0.0f};
    for (uint l = 0; l < n; ++l) r[l] = p[l].x, i[l] = p[l].y;
    *re = vload8(0, r), *im = vload8(0, i);
}

inline void flow_store8c_n(float8 re, float8 im, uint n, __global float2 *p)
{
    if (n >= 8) {
        flow_store8c(re, im, p);
        return;
    }
    float r[8], i[8];
    vstore8(re, 0, r), vstore8(im, 0, i);
    for (uint l = 0; l < n; ++l) p[l] = (float2)(r[l], i[l]);
}

__kernel void flow_combine_r2(uint ny, uint nx, uint n_layers, __global const float *scr, ulong cells,
                              __global const float8 *lay, __global const float2 *rx, __global const float2 *ry,
                              __global float2 *ox, __global float2 *oy)
{
    uint x0 = get_global_id(0) * 8, iy = get_global_id(1);
    if (x0 >= nx || iy >= ny) return;
    uint n = nx - x0 < 8 ? nx - x0 : 8;
    size_t c0 = (size_t)iy * nx + x0, b0 = 4 * ((size_t)iy * ((nx + 7u) & ~7u) + x0); /* cells: a padded slot */
    float8 xr = 0.0f, xi = 0.0f, yr = 0.0f, yi = 0.0f;
    for (uint j = 0; j < n_layers; ++j) {
        float8 L = lay[j], r0r, r0i, r1r, r1i;
        flow_load8c_n(rx + (size_t)(2 * j) * nx + x0, n, &r0r, &r0i);
        flow_load8c_n(rx + (size_t)(2 * j + 1) * nx + x0, n, &r1r, &r1i);
        float2 y0 = ry[(size_t)(2 * j) * ny + iy], y1 = ry[(size_t)(2 * j + 1) * ny + iy];
        float8 a0r = r0r * y0.x - r0i * y0.y, a0i = r0r * y0.y + r0i * y0.x;
        float8 a1r = r1r * y1.x - r1i * y1.y, a1i = r1r * y1.y + r1i * y1.x;
        flow_r2_add(scr + 4 * (size_t)L.s0 * cells + b0, L.s3, L.s5, a0r, a0i, a1r, a1i, &xr, &xi, &yr, &yi);
        if (L.s4 != 0.0f || L.s6 != 0.0f)
            flow_r2_add(scr + 4 * (size_t)L.s1 * cells + b0, L.s4, L.s6, a0r, a0i, a1r, a1i, &xr, &xi, &yr, &yi);
        if (L.s7 != 0.0f)
            flow_r2_add(scr + 4 * (size_t)L.s2 * cells + b0, 0.0f, L.s7, a0r, a0i, a1r, a1i, &xr, &xi, &yr, &yi);
    }
    flow_store8c_n(xr, xi, n, ox + c0);
    flow_store8c_n(yr, yi, n, oy + c0);
}

/* Rigid frozen flow (docs/frozen_flow.md): a layer's fine part is the filtered white
 * noise n(p) of its own frame, p = (px, py) integer layer positions, n a pure function
 * of (seed, layer, p): the normal (py & 3) of Philox block py >> 2 of stream
 * tag | px (the tag holds the layer). A screen holds the window of positions
 * A <= p < A + M on the M-periodic grid, position p in cell p mod M. One work-item per
 * grid column and 32 consecutive positions along y (eight blocks), aligned to 32 so
 * that a position's value does not depend on the window. z[c] = (n, 0) for the
 * inverse transform that follows (its conjugate is the forward one of a real field). */
__kernel void flow_rigid_noise(ulong seed, ulong tag, long ax, long ay, uint nx, uint ny, __global float2 *z)
{
    uint ix = get_global_id(0), b = get_global_id(1);
    if (ix >= nx) return;
    long rx = ((long)ix - ax) % (long)nx;
    long px = ax + (rx < 0 ? rx + (long)nx : rx);
    long py0 = ((ay >> 5) + (long)b) << 5;
    if (py0 >= ay + (long)ny) return;
    float8 x0, x1, x2, x3;
    turb_gauss4x8(seed, tag | ((ulong)px & (((ulong)1 << 57) - 1)), (ulong)(py0 >> 2), &x0, &x1, &x2, &x3);
    float v[4][8];
    vstore8(x0, 0, v[0]), vstore8(x1, 0, v[1]), vstore8(x2, 0, v[2]), vstore8(x3, 0, v[3]);
    for (uint l = 0; l < 32; ++l) {
        long py = py0 + (long)l;
        if (py < ay || py >= ay + (long)ny) continue;
        long ry = py % (long)ny;
        size_t iy = (size_t)(ry < 0 ? ry + (long)ny : ry);
        z[iy * nx + ix] = (float2)(v[l & 3][l >> 2], 0.0f);
    }
}

/* The rigid screen q(c) = i f(c) Z(c) with Z = conj(B n) / sqrt(nx ny) the unitary
 * forward transform of the window's real noise (B: the inverse transform, unnormalised):
 * Z is Hermitian with E|Z|^2 = 1 per cell, as flow_screen_r1's (z + conj z(cbar)) / 2,
 * and i Z pairs with the odd direction khat (flow_direction_r1, odd = 1) into a Hermitian
 * field whose kernel i khat f is as local as f. Stored as flow_screen_r1's, in blocks of
 * eight cells of a row (flow_block_store_r1). */
__kernel void flow_rigid_screen_r1(uint ny, uint nx, float scale, __global const float2 *z, __global const float *filt,
                                   ulong filt_off, __global float *out, ulong out_off)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy >= ny) return;
    size_t c = (size_t)iy * nx + ix;
    float2 a = z[c];
    flow_block_store_r1((filt[filt_off + c] * scale) * (float2)(a.y, a.x), nx, ix, iy, out + 2 * out_off);
}

/* Rank two (aliases folded, flow_rigid.c): two white noises of the same positions,
 * n1 from stream tag1 | px (the rank-one noise) and n2 from tag2 | px, as z[c] = (n1, n2),
 * so that one inverse transform carries both. */
__kernel void flow_rigid_noise2(ulong seed, ulong tag1, ulong tag2, long ax, long ay, uint nx, uint ny,
                                __global float2 *z)
{
    uint ix = get_global_id(0), b = get_global_id(1);
    if (ix >= nx) return;
    long rx = ((long)ix - ax) % (long)nx;
    long px = ax + (rx < 0 ? rx + (long)nx : rx);
    long py0 = ((ay >> 5) + (long)b) << 5;
    if (py0 >= ay + (long)ny) return;
    ulong pos = (ulong)px & (((ulong)1 << 57) - 1);
    float8 x0, x1, x2, x3, y0, y1, y2, y3;
    turb_gauss4x8(seed, tag1 | pos, (ulong)(py0 >> 2), &x0, &x1, &x2, &x3);
    turb_gauss4x8(seed, tag2 | pos, (ulong)(py0 >> 2), &y0, &y1, &y2, &y3);
    float v[4][8], w[4][8];
    vstore8(x0, 0, v[0]), vstore8(x1, 0, v[1]), vstore8(x2, 0, v[2]), vstore8(x3, 0, v[3]);
    vstore8(y0, 0, w[0]), vstore8(y1, 0, w[1]), vstore8(y2, 0, w[2]), vstore8(y3, 0, w[3]);
    for (uint l = 0; l < 32; ++l) {
        long py = py0 + (long)l;
        if (py < ay || py >= ay + (long)ny) continue;
        long ry = py % (long)ny;
        size_t iy = (size_t)(ry < 0 ? ry + (long)ny : ry);
        z[iy * nx + ix] = (float2)(v[l & 3][l >> 2], w[l & 3][l >> 2]);
    }
}

/* The rank-two rigid screen (X, Y) = sigma P^(1/2) (Z1, Z2), filt = (Fxx, Fxy, Fyy) the
 * symmetric square root. a = B(n1 + i n2) at the cell and b at its mirror; B n1 =
 * (a + conj b) / 2 and B n2 = (a - conj b) / (2i) are Hermitian, and Z = conj(B n) /
 * sqrt(nx ny) the unitary forward transforms, E|Z|^2 = 1 per cell. P^(1/2) is real and
 * even, so X and Y are Hermitian: a real field, used with flow_combine_r2 (blocks of eight
 * cells of a row from the slot's base out + 4 out_off, flow_block_store). */
__kernel void flow_rigid_screen2(uint ny, uint nx, float scale, __global const float2 *z, __global const float4 *filt,
                                 ulong filt_off, __global float *out, ulong out_off)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy >= ny) return;
    uint bx = (nx - ix) % nx, by = (ny - iy) % ny;
    size_t c = (size_t)iy * nx + ix;
    float2 a = z[c], b = z[(size_t)by * nx + bx];
    float h = 0.5f * scale;
    float2 Z1 = h * (float2)(a.x + b.x, b.y - a.y), Z2 = h * (float2)(a.y + b.y, a.x - b.x);
    float4 f = filt[filt_off + c];
    flow_block_store(f.x * Z1 + f.y * Z2, f.y * Z1 + f.z * Z2, nx, ix, iy, out + 4 * out_off);
}

/* n floats of a screen buffer set to 0 at plan time (PoCL's clEnqueueFillBuffer runs a 4-byte
 * pattern loop on one thread: 0.2-0.5 s for a 1024^2 plan's 377 MiB of slots); four floats per
 * work-item, ceil(n / 4) items. */
__kernel void flow_zero(ulong n, __global float *p)
{
    size_t b = 4 * (size_t)get_global_id(0);
    if (b + 4 <= n) vstore4((float4)(0.0f), b / 4, p);
    else
        for (size_t k = b; k < n; ++k) p[k] = 0.0f;
}
