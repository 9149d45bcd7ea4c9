/* blur = random, the direct sum's operator by FFT tiles (libturb/src/imaging/blur_tiles.c;
 * docs/blur.md "Convolution by patch tiles"). The direct sum (kernels/blur.cl blur_random_fixed) is
 *   out(x) = sum_u (sum_p w_p(x) psf_p(u)) I(x - u) = sum_p w_p(x) (psf_p * I)(x),
 * the bilinear weights w_p taken at the output pixel (Nagy & O'Leary, SIAM J. Sci. Comput. 19, 1998:
 * piecewise interpolated PSFs). Two layouts of tiles, each a Ty x Tx periodic grid, T >= R + M - 1
 * for the R x R pixels it serves, holding I(mirror(y0 - M/2 + 1 + i), mirror(x0 - M/2 + 1 + j)) (the
 * direct sum's half-sample mirror); with the PSF's tap at offset d placed at d mod T, the circular
 * convolution at j = x - x0 + M/2 - 1 reads tile samples j - d in [x - x0, x - x0 + M - 1], inside
 * the tile: no wrap, the linear convolution exactly.
 * - Per patch: psf_p * I is needed only where w_p(x) != 0, the rectangle that covers the patch
 *   centre's two neighbouring spacings; one tile per patch, times its OTF, back, and the gather
 *   reads the pixel's 4 patches' tiles. Two real channels ride in one complex tile (psf real); a
 *   lone channel (the last of an odd count) rides two patches per tile instead
 *   (blur_tiles_product_pair).
 * - Per cell: a pixel's 4 patches are the corners of its cell (the rectangle between 4 centres);
 *   one tile per cell and channel pair, times each corner's OTF into 4 grids, back (a lone channel:
 *   two corners per complex grid), and the gather reads its own cell's 4 grids.
 * Transforms: the FFT layer's batched forward (e^-i) and backward (e^+i), unnormalised. Two real
 * PSFs in one complex grid, split by Hermitian symmetry: A(k) = (Z(k) + conj Z(-k)) / 2,
 * B(k) = (Z(k) - conj Z(-k)) / 2i. */

/* Periodic half-sample mirror of period 2n (kernels/blur.cl mirror_index). */
inline int bt_mirror(int i, int n)
{
    int p = 2 * n;
    i %= p;
    if (i < 0) i += p;
    return i < n ? i : p - 1 - i;
}

/* PSFs 2q (real part) and 2q + 1 (imaginary part; none past P) on grid q, tap (v, u) = offset
 * (v - M/2, u - M/2) at ((v - M/2) mod Ty, (u - M/2) mod Tx); global (Tx, Ty, ceil(P / 2)). */
__kernel void blur_tiles_psf(uint Tx, uint Ty, uint M, uint P, __global const float *psf, __global float2 *otf)
{
    int x = get_global_id(0), y = get_global_id(1), q = get_global_id(2);
    if (x >= (int)Tx || y >= (int)Ty) return;
    int h = (int)M / 2;
    int u = x < (int)Tx - h ? x + h : x - (int)Tx + h, v = y < (int)Ty - h ? y + h : y - (int)Ty + h;
    float2 z = (float2)(0.0f, 0.0f);
    if (u < (int)M && v < (int)M) {
        size_t MM = (size_t)M * M, t = (size_t)v * M + u;
        uint p0 = 2 * (uint)q, p1 = p0 + 1;
        z.x = psf[p0 * MM + t];
        if (p1 < P) z.y = psf[p1 * MM + t];
    }
    otf[((size_t)q * Ty + y) * Tx + x] = z;
}

/* Tile p of channels c0 (real part) and c1 (imaginary part; c1 >= C: none) from the frame
 * (H x W x C); origin (oy[p / npx], ox[p % npx]) = (y0 - M/2 + 1, x0 - M/2 + 1) (cell tiles: npx the
 * cells per row, pair 0). pair != 0: tile p
 * holds channel c0 of patches 2p (real part) and 2p + 1 (imaginary part; none past P) instead. */
__kernel void blur_tiles_image(uint W, uint H, uint C, uint c0, uint c1, uint Tx, uint Ty, uint npx, uint P,
                               uint pair, __global const int *ox, __global const int *oy, __global const float *img,
                               __global float2 *tiles)
{
    int x = get_global_id(0), y = get_global_id(1), p = get_global_id(2);
    if (x >= (int)Tx || y >= (int)Ty) return;
    float2 v;
    if (pair) {
        uint pa = 2 * (uint)p, pb = pa + 1;
        int ax = bt_mirror(ox[pa % npx] + x, (int)W), ay = bt_mirror(oy[pa / npx] + y, (int)H);
        v.x = img[((size_t)ay * W + ax) * C + c0], v.y = 0.0f;
        if (pb < P) {
            int bx = bt_mirror(ox[pb % npx] + x, (int)W), by = bt_mirror(oy[pb / npx] + y, (int)H);
            v.y = img[((size_t)by * W + bx) * C + c0];
        }
    } else {
        int sx = bt_mirror(ox[p % npx] + x, (int)W), sy = bt_mirror(oy[p / npx] + y, (int)H);
        size_t s = ((size_t)sy * W + sx) * C;
        v = (float2)(img[s + c0], c1 < C ? img[s + c1] : 0.0f);
    }
    tiles[((size_t)p * Ty + y) * Tx + x] = v;
}

/* OTF_p at grid index i (its mirror -k at im), split from the packed grid p / 2. */
inline float2 bt_otf(__global const float2 *otf, uint p, size_t TT, size_t i, size_t im)
{
    size_t g = (size_t)(p / 2) * TT;
    float2 a = otf[g + i], b = otf[g + im]; /* Z(k), Z(-k) */
    return (p & 1) ? (float2)(0.5f * (a.y + b.y), -0.5f * (a.x - b.x)) /* (Z - conj Z(-k)) / 2i */
                   : (float2)(0.5f * (a.x + b.x), 0.5f * (a.y - b.y)); /* (Z + conj Z(-k)) / 2 */
}

inline float2 bt_mul(float2 a, float2 b) { return (float2)(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x); }

/* tiles[p] *= OTF_p / (Tx Ty), OTF_p split from the packed grid p / 2; global (Tx, Ty, P). */
__kernel void blur_tiles_product(uint Tx, uint Ty, float inv_n, __global const float2 *otf, __global float2 *tiles)
{
    int x = get_global_id(0), y = get_global_id(1), p = get_global_id(2);
    if (x >= (int)Tx || y >= (int)Ty) return;
    int xm = x ? (int)Tx - x : 0, ym = y ? (int)Ty - y : 0;
    float2 k = bt_otf(otf, (uint)p, (size_t)Tx * Ty, (size_t)y * Tx + x, (size_t)ym * Tx + xm);
    size_t i = ((size_t)p * Ty + y) * Tx + x;
    tiles[i] = bt_mul(tiles[i], k) * inv_n;
}

/* Tile q holding one channel of patches a = 2q (real) and b = 2q + 1 (imaginary; none past P): its
 * spectrum Z splits by Hermitian symmetry into the two real tiles' X_a = (Z + conj Z(-k)) / 2 and
 * X_b = (Z - conj Z(-k)) / 2i, and Y = (X_a K_a + i X_b K_b) / (Tx Ty) transforms back to
 * psf_a * I_a in the real and psf_b * I_b in the imaginary part. Y(k) and Y(-k) both need Z(k) and
 * Z(-k), so the item of the smaller index writes both: Y(-k) = conj(X_a K_a) + i conj(X_b K_b)
 * (real tiles and PSFs). Global (Tx, Ty, ceil(P / 2)). */
__kernel void blur_tiles_product_pair(uint Tx, uint Ty, uint P, float inv_n, __global const float2 *otf,
                                      __global float2 *tiles)
{
    int x = get_global_id(0), y = get_global_id(1), q = get_global_id(2);
    if (x >= (int)Tx || y >= (int)Ty) return;
    int xm = x ? (int)Tx - x : 0, ym = y ? (int)Ty - y : 0;
    size_t TT = (size_t)Tx * Ty, i = (size_t)y * Tx + x, im = (size_t)ym * Tx + xm;
    if (im < i) return;
    __global float2 *g = tiles + (size_t)q * TT;
    float2 z = g[i], zm = g[im];
    float2 xa = (float2)(0.5f * (z.x + zm.x), 0.5f * (z.y - zm.y)), xb = (float2)(0.5f * (z.y + zm.y), -0.5f * (z.x - zm.x));
    uint pa = 2 * (uint)q, pb = pa + 1;
    float2 ya = bt_mul(xa, bt_otf(otf, pa, TT, i, im)) * inv_n;
    float2 yb = pb < P ? bt_mul(xb, bt_otf(otf, pb, TT, i, im)) * inv_n : (float2)(0.0f, 0.0f);
    g[i] = (float2)(ya.x - yb.y, ya.y + yb.x);   /* ya + i yb */
    g[im] = (float2)(ya.x + yb.y, yb.x - ya.y);  /* conj ya + i conj yb */
}

/* out(x, y, c0 / c1) = sum over the 4 nearest patch centres of w_p (psf_p * I)(x, y), the weights
 * of blur_random_fixed (kernels/blur.cl) term for term; (psf_p * I) at tile p's sample
 * (y - y0_p + M/2 - 1, x - x0_p + M/2 - 1) = (y - oy, x - ox) with the origins above (pair: channel
 * c0 of patch p in part p & 1 of tile p / 2, c1 none). */
inline float2 bt_tile(__global const float2 *tiles, uint pair, int p, size_t TT, size_t at)
{
    if (!pair) return tiles[p * TT + at];
    float2 v = tiles[(p >> 1) * TT + at];
    return (float2)((p & 1) ? v.y : v.x, 0.0f);
}

__kernel void blur_tiles_gather(uint W, uint H, uint C, uint c0, uint c1, uint npx, uint npy, float sx, float sy,
                                uint Tx, uint Ty, uint M, uint pair, __global const int *ox, __global const int *oy,
                                __global const float2 *tiles, __global float *out)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= (int)W || y >= (int)H) return;
    int ix = 0, iy = 0, jx = 0, jy = 0;
    float fx = 0.0f, fy = 0.0f;
    if (npx > 1) {
        float t = (float)x / sx;
        ix = min((int)t, (int)npx - 2), jx = ix + 1, fx = clamp(t - (float)ix, 0.0f, 1.0f);
    }
    if (npy > 1) {
        float t = (float)y / sy;
        iy = min((int)t, (int)npy - 2), jy = iy + 1, fy = clamp(t - (float)iy, 0.0f, 1.0f);
    }
    float w00 = (1.0f - fx) * (1.0f - fy), w01 = fx * (1.0f - fy), w10 = (1.0f - fx) * fy, w11 = fx * fy;
    size_t TT = (size_t)Tx * Ty;
    size_t r0 = (size_t)(y - oy[iy]) * Tx, r1 = (size_t)(y - oy[jy]) * Tx;
    int u0 = x - ox[ix], u1 = x - ox[jx];
    float2 v00 = bt_tile(tiles, pair, iy * npx + ix, TT, r0 + u0), v01 = bt_tile(tiles, pair, iy * npx + jx, TT, r0 + u1),
           v10 = bt_tile(tiles, pair, jy * npx + ix, TT, r1 + u0), v11 = bt_tile(tiles, pair, jy * npx + jx, TT, r1 + u1);
    float2 v = w00 * v00 + w01 * v01 + w10 * v10 + w11 * v11;
    size_t o = ((size_t)y * W + x) * C;
    out[o + c0] = v.x;
    if (c1 < C) out[o + c1] = v.y;
}

/* Cell q's corner patches (iy, ix), (iy, jx), (jy, ix), (jy, jx): the 4 centres blur_random_fixed
 * blends there (one patch along an axis: the same one twice, its second weight 0). */
inline void bt_corners(uint q, uint ncx, uint npx, uint npy, uint p[4])
{
    uint cy = q / ncx, cx = q % ncx, jy = npy > 1 ? cy + 1 : cy, jx = npx > 1 ? cx + 1 : cx;
    p[0] = cy * npx + cx, p[1] = cy * npx + jx, p[2] = jy * npx + cx, p[3] = jy * npx + jx;
}

/* Cell tiles (blur_tiles_image with pair = 0 places them): outs[4 q + k] = tiles[q] OTF_{p_k} / (Tx Ty) for cell q's corners p_k: two channels per complex
 * tile (psf real), so the backward transform of each holds psf_k * I_c0 in its real part and
 * psf_k * I_c1 in its imaginary part. lone (tiles[q] real, one channel): outs[2 q + m] =
 * tiles[q] (OTF_{p_2m} + i OTF_{p_2m+1}) / (Tx Ty), whose backward transform holds psf_2m * I in
 * its real part and psf_2m+1 * I in its imaginary part (real tile and PSFs). Global (Tx, Ty, cells). */
__kernel void blur_tiles_cell_product(uint Tx, uint Ty, uint ncx, uint npx, uint npy, uint lone, float inv_n,
                                      __global const float2 *otf, __global const float2 *tiles,
                                      __global float2 *outs)
{
    int x = get_global_id(0), y = get_global_id(1);
    uint q = (uint)get_global_id(2);
    if (x >= (int)Tx || y >= (int)Ty) return;
    int xm = x ? (int)Tx - x : 0, ym = y ? (int)Ty - y : 0;
    size_t TT = (size_t)Tx * Ty, i = (size_t)y * Tx + x, im = (size_t)ym * Tx + xm;
    uint p[4];
    bt_corners(q, ncx, npx, npy, p);
    float2 z = tiles[q * TT + i] * inv_n;
    if (lone) {
        for (int m = 0; m < 2; ++m) {
            float2 ka = bt_otf(otf, p[2 * m], TT, i, im), kb = bt_otf(otf, p[2 * m + 1], TT, i, im);
            outs[(2 * q + m) * TT + i] = bt_mul(z, (float2)(ka.x - kb.y, ka.y + kb.x)); /* z (ka + i kb) */
        }
    } else
        for (int k = 0; k < 4; ++k) outs[(4 * q + k) * TT + i] = bt_mul(z, bt_otf(otf, p[k], TT, i, im));
}

/* Cell tiles: out(x, y, c0 / c1) = sum over the 4 nearest patch centres of w_p (psf_p * I)(x, y), the
 * weights of blur_random_fixed (kernels/blur.cl) term for term, read from the pixel's own cell (iy, ix) at
 * its sample (y - oy[iy], x - ox[ix]) (lone: channel c0 only, corners in part k & 1 of grid k / 2). */
__kernel void blur_tiles_cell_gather(uint W, uint H, uint C, uint c0, uint c1, uint npx, uint npy, float sx,
                                     float sy, uint ncx, uint Tx, uint Ty, uint lone, __global const int *ox,
                                     __global const int *oy, __global const float2 *outs, __global float *out)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= (int)W || y >= (int)H) return;
    int ix = 0, iy = 0;
    float fx = 0.0f, fy = 0.0f;
    if (npx > 1) {
        float t = (float)x / sx;
        ix = min((int)t, (int)npx - 2), fx = clamp(t - (float)ix, 0.0f, 1.0f);
    }
    if (npy > 1) {
        float t = (float)y / sy;
        iy = min((int)t, (int)npy - 2), fy = clamp(t - (float)iy, 0.0f, 1.0f);
    }
    float w00 = (1.0f - fx) * (1.0f - fy), w01 = fx * (1.0f - fy), w10 = (1.0f - fx) * fy, w11 = fx * fy;
    size_t TT = (size_t)Tx * Ty, q = (size_t)iy * ncx + ix, at = (size_t)(y - oy[iy]) * Tx + (x - ox[ix]);
    float2 v00, v01, v10, v11;
    if (lone) {
        float2 a = outs[2 * q * TT + at], b = outs[(2 * q + 1) * TT + at];
        v00 = (float2)(a.x, 0.0f), v01 = (float2)(a.y, 0.0f), v10 = (float2)(b.x, 0.0f), v11 = (float2)(b.y, 0.0f);
    } else
        v00 = outs[4 * q * TT + at], v01 = outs[(4 * q + 1) * TT + at], v10 = outs[(4 * q + 2) * TT + at],
        v11 = outs[(4 * q + 3) * TT + at];
    float2 v = w00 * v00 + w01 * v01 + w10 * v10 + w11 * v11;
    size_t o = ((size_t)y * W + x) * C;
    out[o + c0] = v.x;
    if (c1 < C) out[o + c1] = v.y;
}
