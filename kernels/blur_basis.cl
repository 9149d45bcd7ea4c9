/* blur = random by a low-rank PSF basis (libturb/src/imaging/blur_basis.c; docs/blur.md
 * "Convolution by a PSF basis"). The pixel's PSF K_x = psi_0 + sum_{b >= 1} c_b(x) psi_b, so
 *   out(x) = sum_b c_b(x) (psi_b * img)(x),   c_0 = 1,
 * each psi_b * img a periodic convolution on an Ny x Nx grid (Ny >= H + M, Nx >= W + M) holding
 * the image and its half-sample mirror (the direct sum's edges, kernels/blur.cl): grid index g
 * holds image index s = g (g < n + M/2) or g - N (above), mirrored into [0, n).
 * Transforms: the FFT layer's unnormalised backward transform Bt only; Bt(a * b) = Bt(a) Bt(b)
 * (the convolution theorem holds for either sign), and a * b = conj(Bt(conj(Bt(a) Bt(b)))) / N.
 * Two real bases ride in one complex grid, psi_b + i psi_b': for a real channel I,
 * (psi_b + i psi_b') * I = psi_b * I + i psi_b' * I, the real and imaginary parts apart. */

/* Periodic half-sample mirror of period 2n (kernels/blur.cl). */
inline int bb_mirror(int i, int n)
{
    int p = 2 * n;
    i %= p;
    if (i < 0) i += p;
    return i < n ? i : p - 1 - i;
}

/* Channel c of the frame on the grid (imaginary part 0). */
__kernel void blur_basis_image(uint W, uint H, uint Nx, uint Ny, uint M, uint C, uint c, __global const float *img,
                               __global float2 *grid)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= (int)Nx || y >= (int)Ny) return;
    int sx = x < (int)(W + M / 2) ? x : x - (int)Nx, sy = y < (int)(H + M / 2) ? y : y - (int)Ny;
    sx = bb_mirror(sx, (int)W), sy = bb_mirror(sy, (int)H);
    grid[(size_t)y * Nx + x] = (float2)(img[((size_t)sy * W + sx) * C + c], 0.0f);
}

/* Bases b0 (real part) and b1 (imaginary part; b1 < 0: none), M x M taps each, tap (v, u) the
 * offset d = (v - M/2, u - M/2), placed at grid index d mod N; 0 elsewhere. */
__kernel void blur_basis_place(uint Nx, uint Ny, uint M, int b0, int b1, __global const float *psi,
                               __global float2 *grid)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= (int)Nx || y >= (int)Ny) return;
    int h = (int)M / 2;
    int u = x < h ? x + h : x - (int)Nx + h, v = y < h ? y + h : y - (int)Ny + h;
    float2 z = (float2)(0.0f, 0.0f);
    if (u >= 0 && u < (int)M && v >= 0 && v < (int)M) {
        size_t t = (size_t)v * M + u, MM = (size_t)M * M;
        z.x = psi[(size_t)b0 * MM + t];
        if (b1 >= 0) z.y = psi[(size_t)b1 * MM + t];
    }
    grid[(size_t)y * Nx + x] = z;
}

/* work = conj(Bt(I_c) Bt(psi pair)): the next backward transform then gives N (psi * I_c)^*. */
__kernel void blur_basis_product(uint n, __global const float2 *spec, __global const float2 *kern,
                                 __global float2 *work)
{
    size_t i = get_global_id(0);
    if (i >= n) return;
    float2 a = spec[i], k = kern[i];
    work[i] = (float2)(a.x * k.x - a.y * k.y, -(a.x * k.y + a.y * k.x));
}

/* lowbias32 and pool_node: kernels/blur_subpixel.cl, built before this file (blur_basis.c). */
/* c_b(x, y) for b >= 1 from the patch coefficients coef[p * NB + b]: pooled = 0, the bilinear
 * blend of the 4 nearest patch centres (kernels/blur.cl blur_random_fixed's weights); pooled = 1,
 * a sum_n w_n coef[node_n] with the lattice, hash and a of kernels/blur_subpixel.cl. */
inline float bb_coef(int x, int y, int b, uint NB, __global const float *coef, int pooled, uint npx, uint npy,
                     float sx, float sy, uint P, uint k0, uint k1, float ox, float oy, float inv_cell, float shrink)
{
    if (b == 0) return 1.0f;
    if (!pooled) {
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
        return w00 * coef[(iy * npx + ix) * NB + b] + w01 * coef[(iy * npx + jx) * NB + b] +
               w10 * coef[(jy * npx + ix) * NB + b] + w11 * coef[(jy * npx + jx) * NB + b];
    }
    float gx = (float)x * inv_cell + ox, gy = (float)y * inv_cell + oy;
    int ix = (int)floor(gx), iy = (int)floor(gy);
    float fx = gx - (float)ix, fy = gy - (float)iy;
    float w00 = (1.0f - fx) * (1.0f - fy), w01 = fx * (1.0f - fy), w10 = (1.0f - fx) * fy, w11 = fx * fy;
    float a = fmin(1.0f, shrink * rsqrt(w00 * w00 + w01 * w01 + w10 * w10 + w11 * w11));
    return a * (w00 * coef[pool_node(k0, k1, ix, iy, P) * NB + b] +
                w01 * coef[pool_node(k0, k1, ix + 1, iy, P) * NB + b] +
                w10 * coef[pool_node(k0, k1, ix, iy + 1, P) * NB + b] +
                w11 * coef[pool_node(k0, k1, ix + 1, iy + 1, P) * NB + b]);
}

/* out(x, y, c) (+)= c_b0 Re(psi_b0 * I_c) + c_b1 Im(...) from work = N (psi * I_c)^* (b1 < 0: none);
 * first = 1 writes instead of adding. */
__kernel void blur_basis_accumulate(uint W, uint H, uint Nx, uint C, uint c, int b0, int b1, int first, float inv_n,
                                    __global const float2 *work, uint NB, __global const float *coef, int pooled,
                                    uint npx, uint npy, float sx, float sy, uint P, uint k0, uint k1, float ox,
                                    float oy, float inv_cell, float shrink, __global float *out)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= (int)W || y >= (int)H) return;
    float2 g = work[(size_t)y * Nx + x];
    float v = bb_coef(x, y, b0, NB, coef, pooled, npx, npy, sx, sy, P, k0, k1, ox, oy, inv_cell, shrink) * g.x;
    if (b1 >= 0)
        v -= bb_coef(x, y, b1, NB, coef, pooled, npx, npy, sx, sy, P, k0, k1, ox, oy, inv_cell, shrink) * g.y;
    v *= inv_n;
    size_t o = ((size_t)y * W + x) * C + c;
    out[o] = first ? v : out[o] + v;
}
