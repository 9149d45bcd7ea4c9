/* blur = random, the direct sum's operator by per-patch FFT tiles (libturb/src/imaging/blur_tiles.c;
 * docs/blur.md "Convolution by patch tiles"). The direct sum (kernels/blur.cl blur_random_fixed) is
 *   out(x) = sum_u (sum_p w_p(x) psf_p(u)) I(x - u) = sum_p w_p(x) (psf_p * I)(x),
 * the bilinear weights w_p taken at the output pixel, so each patch's convolution is needed only
 * where w_p(x) != 0: the rectangle [x0_p, x0_p + Rx) x [y0_p, y0_p + Ry) that covers the patch
 * centre's two neighbouring spacings (Nagy & O'Leary, SIAM J. Sci. Comput. 19, 1998: piecewise
 * interpolated PSFs by overlap-add). Tile p is a Ty x Tx periodic grid, T >= R + M - 1, holding
 * I(mirror(y0_p - M/2 + 1 + i), mirror(x0_p - M/2 + 1 + j)) (the direct sum's half-sample mirror);
 * with the PSF's tap at offset d placed at d mod T, the circular convolution at j = x - x0_p + M/2 - 1
 * reads tile samples j - d in [x - x0_p, x - x0_p + M - 1], inside the tile: no wrap, the linear
 * convolution exactly. Transforms: the FFT layer's batched forward (e^-i) and backward (e^+i),
 * unnormalised. Two real channels ride in one complex tile (psf real); a lone channel (the last of an
 * odd count) rides two patches per tile instead (blur_tiles_product_pair); two real PSFs in one
 * complex grid, split by Hermitian symmetry: A(k) = (Z(k) + conj Z(-k)) / 2, B(k) = (Z(k) - conj Z(-k)) / 2i. */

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
 * (H x W x C); origin (oy[p / npx], ox[p % npx]) = (y0 - M/2 + 1, x0 - M/2 + 1). pair != 0: tile p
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
