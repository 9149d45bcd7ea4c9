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
 * unnormalised. Two real channels ride in one complex tile (psf real); two real PSFs in one complex
 * grid, split by Hermitian symmetry: A(k) = (Z(k) + conj Z(-k)) / 2, B(k) = (Z(k) - conj Z(-k)) / 2i. */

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
 * (H x W x C); origin (oy[p / npx], ox[p % npx]) = (y0 - M/2 + 1, x0 - M/2 + 1). */
__kernel void blur_tiles_image(uint W, uint H, uint C, uint c0, uint c1, uint Tx, uint Ty, uint npx,
                               __global const int *ox, __global const int *oy, __global const float *img,
                               __global float2 *tiles)
{
    int x = get_global_id(0), y = get_global_id(1), p = get_global_id(2);
    if (x >= (int)Tx || y >= (int)Ty) return;
    int sx = bt_mirror(ox[p % npx] + x, (int)W), sy = bt_mirror(oy[p / npx] + y, (int)H);
    size_t s = ((size_t)sy * W + sx) * C;
    tiles[((size_t)p * Ty + y) * Tx + x] = (float2)(img[s + c0], c1 < C ? img[s + c1] : 0.0f);
}

/* tiles[p] *= OTF_p / (Tx Ty), OTF_p split from the packed grid p / 2; global (Tx, Ty, P). */
__kernel void blur_tiles_product(uint Tx, uint Ty, float inv_n, __global const float2 *otf, __global float2 *tiles)
{
    int x = get_global_id(0), y = get_global_id(1), p = get_global_id(2);
    if (x >= (int)Tx || y >= (int)Ty) return;
    int xm = x ? (int)Tx - x : 0, ym = y ? (int)Ty - y : 0;
    size_t g = (size_t)(p / 2) * Ty * Tx;
    float2 a = otf[g + (size_t)y * Tx + x], b = otf[g + (size_t)ym * Tx + xm]; /* Z(k), Z(-k) */
    float2 k = (p & 1) ? (float2)(0.5f * (a.y + b.y), -0.5f * (a.x - b.x)) /* (Z - conj Z(-k)) / 2i */
                       : (float2)(0.5f * (a.x + b.x), 0.5f * (a.y - b.y)); /* (Z + conj Z(-k)) / 2 */
    size_t i = ((size_t)p * Ty + y) * Tx + x;
    float2 t = tiles[i];
    tiles[i] = (float2)(t.x * k.x - t.y * k.y, t.x * k.y + t.y * k.x) * inv_n;
}

/* out(x, y, c0 / c1) = sum over the 4 nearest patch centres of w_p (psf_p * I)(x, y), the weights
 * of blur_random_fixed (kernels/blur.cl) term for term; (psf_p * I) at tile p's sample
 * (y - y0_p + M/2 - 1, x - x0_p + M/2 - 1) = (y - oy, x - ox) with the origins above. */
__kernel void blur_tiles_gather(uint W, uint H, uint C, uint c0, uint c1, uint npx, uint npy, float sx, float sy,
                                uint Tx, uint Ty, uint M, __global const int *ox, __global const int *oy,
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
    float2 v00 = tiles[(iy * npx + ix) * TT + r0 + u0], v01 = tiles[(iy * npx + jx) * TT + r0 + u1],
           v10 = tiles[(jy * npx + ix) * TT + r1 + u0], v11 = tiles[(jy * npx + jx) * TT + r1 + u1];
    float2 v = w00 * v00 + w01 * v01 + w10 * v10 + w11 * v11;
    size_t o = ((size_t)y * W + x) * C;
    out[o + c0] = v.x;
    if (c1 < C) out[o + c1] = v.y;
}
