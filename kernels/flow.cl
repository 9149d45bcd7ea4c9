/* Frozen flow (docs/frozen_flow.md): screens of each layer, and per frame pair the sum
 * of the layers' screens moved by their phase ramps. noise.cl is prepended.
 *
 * A frame's spectrum must be Hermitian for its field to be real, and a shift's ramp
 * e^{-i k.d t} is Hermitian-consistent on grids where every cell's mirror -k is a
 * cell (odd sides; the wave lattice is symmetric). So a screen stores, per cell c with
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

/* One screen on an ny x nx grid (lattice = 0: mirror index (n - i) mod n) or wave
 * lattice (lattice = 1: mirror n - 1 - i): out[out_off + c] = (X.re, X.im, Y.re, Y.im)
 * with (X, Y) = F (z1, z2) of the Hermitian noise, F = (Fxx, Fxy, Fyy) = filt[filt_off + c]. */
__kernel void flow_screen(uint ny, uint nx, uint lattice, __global const float4 *z, __global const float4 *filt,
                          ulong filt_off, __global float4 *out, ulong out_off)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy >= ny) return;
    uint bx = lattice ? nx - 1 - ix : (nx - ix) % nx, by = lattice ? ny - 1 - iy : (ny - iy) % ny;
    size_t c = (size_t)iy * nx + ix;
    float4 a = z[c], b = z[(size_t)by * nx + bx];
    float2 z1 = 0.5f * (float2)(a.x + b.x, a.y - b.y), z2 = 0.5f * (float2)(a.z + b.z, a.w - b.w);
    float4 f = filt[filt_off + c];
    float2 X = f.x * z1 + f.y * z2, Y = f.y * z1 + f.z * z2;
    out[out_off + c] = (float4)(X, Y);
}

inline float2 flow_cmul(float2 a, float2 b) { return (float2)(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x); }

/* Frames 0 and 1 of a pair, packed as an independent pair's parts: the x grid gets
 * X_0 + i X_1 and the y grid Y_0 + i Y_1 (both frames real, so one inverse transform
 * gives frame 0 in its real part and frame 1 in its imaginary part). Per layer j and
 * frame f: lay[2j + f] = (slot A, slot B, wA, wB), the crossfaded screens, and the
 * ramp rx[(2j + f) nx + ix] ry[(2j + f) ny + iy]. Out: ox[stride c + offx],
 * oy[stride c + offy]. */
__kernel void flow_combine(uint ny, uint nx, uint n_layers, __global const float4 *scr, ulong cells,
                           __global const float4 *lay, __global const float2 *rx, __global const float2 *ry,
                           __global float2 *ox, __global float2 *oy, uint stride, uint offx, uint offy)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= nx || iy >= ny) return;
    size_t c = (size_t)iy * nx + ix;
    float2 X[2] = {(float2)(0.0f), (float2)(0.0f)}, Y[2] = {(float2)(0.0f), (float2)(0.0f)};
    for (uint j = 0; j < n_layers; ++j)
        for (uint f = 0; f < 2; ++f) {
            float4 L = lay[2 * j + f];
            float4 h = L.z * scr[(size_t)L.x * cells + c];
            if (L.w != 0.0f) h += L.w * scr[(size_t)L.y * cells + c];
            float2 r = flow_cmul(rx[(size_t)(2 * j + f) * nx + ix], ry[(size_t)(2 * j + f) * ny + iy]);
            X[f] += flow_cmul(r, h.xy);
            Y[f] += flow_cmul(r, h.zw);
        }
    ox[stride * c + offx] = (float2)(X[0].x - X[1].y, X[0].y + X[1].x);
    oy[stride * c + offy] = (float2)(Y[0].x - Y[1].y, Y[0].y + Y[1].x);
}
