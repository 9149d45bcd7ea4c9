/* Field synthesis stages (paper Sec. 5, steps 4-8, drawn directly in the
 * Fourier domain).
 *
 * A plan stores, for every cell k of the periodic FFT grid, the real symmetric
 * 2x2 filter F(k) = P(k)^(1/2), where P(k) is the power the cell carries
 * (pixels^2). The field is e(p) = sum_k F(k) z(k) exp(i k.p) with z(k) two
 * independent complex normals (E|z|^2 = 2). Re e and Im e are two independent
 * real fields with covariance sum_k P(k) cos(k.v): one transform gives frames
 * 2m (real part) and 2m+1 (imaginary part). Drawing z in the Fourier domain
 * is the same distribution as the paper's FFT of real white noise (step 5).
 *
 * Low-frequency "waves" (plane waves at off-grid frequencies, not periodic on
 * the grid) are added directly on the image crop. */

/* noise.cl is prepended by the host. */

/* filt: (Fxx, Fxy, Fyy) per cell; out: x-component grid then y-component grid,
 * interleaved complex. Noise block of cell c is first_block + c (stream = frame
 * pair); one
 * work-item per eight cells. */
__kernel void synth_apply_filter(ulong seed, ulong pair, uint n_cells, __global const float4 *filt,
                           __global float2 *ex, __global float2 *ey, ulong first_block)
{
    uint c0 = get_global_id(0) * 8;
    if (c0 >= n_cells) return;
    float8 x0, x1, x2, x3;
    turb_gauss4x8(seed, pair, first_block + c0, &x0, &x1, &x2, &x3);
    if (c0 + 8 <= n_cells) { /* a whole group of eight cells: the same bits as the loop below */
        turb_filter_cells8((__global const float *)(filt + c0), x0, x1, x2, x3, (__global float *)(ex + c0),
                           (__global float *)(ey + c0));
        return;
    }
    float a[8], b[8], c[8], d[8];
    vstore8(x0, 0, a), vstore8(x1, 0, b), vstore8(x2, 0, c), vstore8(x3, 0, d);
    for (uint l = 0; l < 8 && c0 + l < n_cells; ++l) {
        uint k = c0 + l;
        float4 f = filt[k];
        float2 z1 = (float2)(a[l], b[l]), z2 = (float2)(c[l], d[l]);
        ex[k] = f.x * z1 + f.y * z2;
        ey[k] = f.y * z1 + f.z * z2;
    }
}

/* Rank-one filter (the curl-free field without aliasing): cell c draws one
 * complex normal u and gets (fx u, fy u), f f^T = P. Work-item j fills cells
 * 2j and 2j+1 from noise block j; one work-item per eight blocks. */
__kernel void synth_apply_filter_r1(ulong seed, ulong pair, uint n_cells, __global const float2 *filt,
                              __global float2 *ex, __global float2 *ey)
{
    uint j0 = get_global_id(0) * 8; /* blocks j0 .. j0+7 -> cells 2 j0 .. 2 j0 + 15 */
    if (2 * j0 >= n_cells) return;
    float8 x0, x1, x2, x3;
    turb_gauss4x8(seed, pair, (ulong)j0, &x0, &x1, &x2, &x3);
    float a[8], b[8], c[8], d[8];
    vstore8(x0, 0, a), vstore8(x1, 0, b), vstore8(x2, 0, c), vstore8(x3, 0, d);
    for (uint l = 0; l < 8; ++l) {
        uint k = 2 * (j0 + l);
        if (k >= n_cells) break;
        float2 f = filt[k], u = (float2)(a[l], b[l]);
        ex[k] = f.x * u;
        ey[k] = f.y * u;
        if (k + 1 < n_cells) {
            f = filt[k + 1];
            u = (float2)(c[l], d[l]);
            ex[k + 1] = f.x * u;
            ey[k + 1] = f.y * u;
        }
    }
}

/* The listed rank-two cells (after synth_apply_filter_r1): full 2x2 filter, two
 * complex normals from blocks first_block + i. */
__kernel void synth_apply_filter_list(ulong seed, ulong pair, ulong first_block, uint n_list,
                                __global const uint *idx, __global const float4 *filt,
                                __global float2 *ex, __global float2 *ey)
{
    uint i = get_global_id(0);
    if (i >= n_list) return;
    uint c = idx[i];
    float4 f = filt[i];
    float4 g = turb_gauss4(seed, pair, first_block + i);
    float2 z1 = (float2)(g.x, g.y), z2 = (float2)(g.z, g.w);
    ex[c] = f.x * z1 + f.y * z2;
    ey[c] = f.y * z1 + f.z * z2;
}

/* Complex coefficients of the waves: coef[2w] = x component, coef[2w+1] = y.
 * wave = (kx, ky, unused, unused), wfilt = (Fxx, Fxy, Fyy, unused). Noise blocks
 * continue after the grid's cells so they never collide with them. */
__kernel void synth_wave_coefficients(ulong seed, ulong pair, uint first_block, uint n_waves,
                                __global const float4 *wfilt, __global float2 *coef)
{
    uint w = get_global_id(0);
    if (w >= n_waves) return;
    float4 f = wfilt[w];
    float4 g = turb_gauss4(seed, pair, (ulong)first_block + w);
    float2 z1 = (float2)(g.x, g.y), z2 = (float2)(g.z, g.w);
    coef[2 * w] = f.x * z1 + f.y * z2;
    coef[2 * w + 1] = f.y * z1 + f.z * z2;
}

/* The waves lie on an n x n lattice of frequencies, wave w = a n + b having
 * ky = ky_a and kx = kx_b, so sum_w c_w e^{i(kx x + ky y)} = sum_b e^{i kx_b x} r_b(y)
 * with r_b(y) = sum_a c_{a n + b} e^{i ky_a y}: per pixel n complex multiplies
 * instead of n^2, and no transcendental (ty[y][a] = e^{i ky_a y} is a plan-time
 * table). Work-item (b, y) writes r_b(y) for both components: rc[2(y n + b)] (x)
 * and rc[2(y n + b) + 1] (y). */
__kernel void synth_wave_rows(uint n, uint height, __global const float2 *coef, __global const float2 *ty,
                        __global float2 *rc)
{
    uint b = get_global_id(0), y = get_global_id(1);
#ifdef TURB_WAVE_SIDE
    n = TURB_WAVE_SIDE;
#endif
    if (b >= n || y >= height) return;
    float2 sx = (float2)(0.0f), sy = (float2)(0.0f);
    for (uint a = 0; a < n; ++a) {
        float2 e = ty[(size_t)y * n + a];
        float2 cx = coef[2 * (a * n + b)], cy = coef[2 * (a * n + b) + 1];
        sx += (float2)(cx.x * e.x - cx.y * e.y, cx.x * e.y + cx.y * e.x);
        sy += (float2)(cy.x * e.x - cy.y * e.y, cy.x * e.y + cy.y * e.x);
    }
    size_t o = 2 * ((size_t)y * n + b);
    rc[o] = sx;
    rc[o + 1] = sy;
}

/* Crop the top-left H x W of the grid, take the real (parity 0) or imaginary
 * (parity 1) part, add the waves (tx[b][x] = e^{i kx_b x}, n lattice columns),
 * write (dx, dy). */
__kernel void synth_crop_field(uint width, uint height, uint grid_width, uint parity,
                         __global const float2 *ex, __global const float2 *ey, uint n,
                         __global const float2 *tx, __global const float2 *rc, __global float2 *out)
{
    uint x = get_global_id(0), y = get_global_id(1);
    if (x >= width || y >= height) return;
    size_t g = (size_t)y * grid_width + x;
    float2 a = ex[g], b = ey[g];
    float dx = parity ? a.y : a.x, dy = parity ? b.y : b.x;
#ifdef TURB_WAVE_SIDE
    n = TURB_WAVE_SIDE; /* a compile-time trip count lets PoCL unroll and vectorise */
#endif
    __global const float2 *r = rc + 2 * (size_t)y * n;
    for (uint b = 0; b < n; ++b) {
        float2 e = tx[(size_t)b * width + x];
        float2 cx = r[2 * b], cy = r[2 * b + 1];
        /* real or imaginary part of (c)(e) */
        dx += parity ? (cx.x * e.y + cx.y * e.x) : (cx.x * e.x - cx.y * e.y);
        dy += parity ? (cy.x * e.y + cy.y * e.x) : (cy.x * e.x - cy.y * e.y);
    }
    out[(size_t)y * width + x] = (float2)(dx, dy);
}

/* ------------------------------------------------ two-scale synthesis
 * (docs/two_scale.md). The field is high + interpolated low:
 *   high: the pixel grid (synth_apply_filter + FFT), cropped to the image;
 *   low:  complex coefficients on coarse nodes every s px (the coarse FFT grid
 *         plus the direct wave lattice), interpolated with the cubic B-spline.
 * Both parts are complex: real part -> frame 2m, imaginary part -> 2m+1. */

/* Coefficients of the crop's coarse nodes: node (iy, ix) is coarse point
 * (iy - 1, ix - 1), i.e. grid cell ((iy-1) mod N, (ix-1) mod N), plus the waves
 * sum_b e^{i kx_b (ix-1) s} r_b(iy) (synth_wave_rows over the crop rows). Out:
 * (x.re, x.im, y.re, y.im) per node. */
__kernel void synth_coarse_nodes(uint ncx, uint ncy, uint N, __global const float2 *lx, __global const float2 *ly,
                           uint n, __global const float2 *tx, __global const float2 *rc, __global float4 *nodes)
{
    uint ix = get_global_id(0), iy = get_global_id(1);
    if (ix >= ncx || iy >= ncy) return;
#ifdef TURB_WAVE_SIDE
    n = TURB_WAVE_SIDE;
#endif
    uint gx = (ix + N - 1) % N, gy = (iy + N - 1) % N;
    float2 sx = lx[(size_t)gy * N + gx], sy = ly[(size_t)gy * N + gx];
    __global const float2 *r = rc + 2 * (size_t)iy * n;
    for (uint b = 0; b < n; ++b) {
        float2 e = tx[(size_t)b * ncx + ix], cx = r[2 * b], cy = r[2 * b + 1];
        sx += (float2)(cx.x * e.x - cx.y * e.y, cx.x * e.y + cx.y * e.x);
        sy += (float2)(cy.x * e.x - cy.y * e.y, cy.x * e.y + cy.y * e.x);
    }
    nodes[(size_t)iy * ncx + ix] = (float4)(sx.x, sx.y, sy.x, sy.y);
}

/* The cubic B-spline of the coarse nodes, separably. Pass 1 (per frame):
 * rows[r][x] = sum_c wx[x][c] node(r, ix0[x] + c), the real (parity 0) or
 * imaginary (1) part, for every crop row r. */
__kernel void synth_spline_rows(uint width, uint ncy, uint ncx, uint parity, __global const float4 *nodes,
                          __global const float4 *wx, __global const int *ix0, __global float2 *rows)
{
    uint x = get_global_id(0), r = get_global_id(1);
    if (x >= width || r >= ncy) return;
    float4 u = wx[x];
    __global const float4 *p = nodes + (size_t)r * ncx + ix0[x];
    float4 q0 = p[0], q1 = p[1], q2 = p[2], q3 = p[3];
    float2 a = parity ? (float2)(q0.y, q0.w) : (float2)(q0.x, q0.z);
    float2 b = parity ? (float2)(q1.y, q1.w) : (float2)(q1.x, q1.z);
    float2 c = parity ? (float2)(q2.y, q2.w) : (float2)(q2.x, q2.z);
    float2 d = parity ? (float2)(q3.y, q3.w) : (float2)(q3.x, q3.z);
    rows[(size_t)r * width + x] = u.x * a + u.y * b + u.z * c + u.w * d;
}

/* Pass 2: frame = high grid crop (real or imaginary part) + sum_r wy[y][r]
 * rows[iy0[y] + r][x]; consecutive x read consecutive memory. */
__kernel void synth_two_scale_field(uint width, uint height, uint grid_width, uint parity, __global const float2 *ex,
                              __global const float2 *ey, __global const float2 *rows, __global const float4 *wy,
                              __global const int *iy0, __global float2 *out)
{
    uint x = get_global_id(0), y = get_global_id(1);
    if (x >= width || y >= height) return;
    size_t g = (size_t)y * grid_width + x;
    float2 a = ex[g], b = ey[g];
    float2 hi = parity ? (float2)(a.y, b.y) : (float2)(a.x, b.x);
    float4 v = wy[y];
    __global const float2 *p = rows + (size_t)iy0[y] * width + x;
    out[(size_t)y * width + x] = hi + v.x * p[0] + v.y * p[width] + v.z * p[2 * width] + v.w * p[3 * width];
}
