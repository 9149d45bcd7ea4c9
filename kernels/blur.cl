/* Mean short-exposure blur of a rendered frame (libturb/src/imaging/blur.c): the frame,
 * extended by mirror padding onto an My x Mx periodic grid, is multiplied in the
 * Fourier domain by the real, even OTF. Because the OTF is real and even, two
 * real channels ride in one complex grid (re = channel c0, im = channel c0 + 1)
 * and come back apart: F^-1[T F(a + i b)] = T*a + i T*b. Only unnormalised
 * inverse transforms B are used: F(z) = conj(B(conj z)), so blur_pad writes
 * conj z and blur_multiply conjugates before multiplying by T / N. */

/* Periodic half-sample mirror of period 2n: ... b a | a b c ... z | z y ... */
inline int mirror_index(int i, int n)
{
    int p = 2 * n;
    i %= p;
    if (i < 0) i += p;
    return i < n ? i : p - 1 - i;
}

/* Source index of grid position g (image at [0, n), pad at [n, m)): the pad is
 * the mirror of the nearer image edge, so the seam where the two mirrors meet
 * lies (m - n) / 2 from the image on both sides. */
inline int pad_source(int g, int n, int m)
{
    if (g < n) return g;
    int after = g - n, before = m - g;
    return after < before ? mirror_index(n + after, n) : mirror_index(-before, n);
}

/* Channels c0 (real part) and c1 (imaginary part; c1 >= C: none) share one transform. */
__kernel void blur_pad(uint W, uint H, uint Mx, uint My, uint C, uint c0, uint c1, __global const float *img,
                       __global float2 *grid)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= (int)Mx || y >= (int)My) return;
    int sx = pad_source(x, (int)W, (int)Mx), sy = pad_source(y, (int)H, (int)My);
    size_t base = ((size_t)sy * W + sx) * C;
    float re = img[base + c0], im = c1 < C ? img[base + c1] : 0.0f;
    grid[(size_t)y * Mx + x] = (float2)(re, -im);
}

__kernel void blur_multiply(uint n, __global float2 *grid, __global const float *otf)
{
    size_t i = get_global_id(0);
    if (i >= n) return;
    float2 g = grid[i];
    float t = otf[i];
    grid[i] = (float2)(g.x * t, -g.y * t);
}

__kernel void blur_crop(uint W, uint H, uint Mx, uint C, uint c0, uint c1, __global const float2 *grid,
                        __global float *img)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= (int)W || y >= (int)H) return;
    float2 g = grid[(size_t)y * Mx + x];
    size_t base = ((size_t)y * W + x) * C;
    img[base + c0] = g.x;
    if (c1 < C) img[base + c1] = g.y;
}

#ifdef RB_M
/* blur = random (libturb/src/imaging/blur_random.c), built with the support M = RB_M and C = RB_C
 * channels fixed (constant trip counts, no edge tests in the inner loop). Per pixel, the PSF is
 * the bilinear blend (weights a partition of unity) of the PSFs of the 4 nearest patch centres,
 * the centres at (iy sy, ix sx) px; out(x) = sum_u PSF_x(u) img(x - u), u in [-M/2, M/2)^2, tap
 * (v, u) of patch p at psf[(p M + v) M + u] for the offset (v - M/2, u - M/2). The image beyond
 * its edges is the half-sample mirror of blur mean, through a padded copy made first:
 * pad[(yp * (W + M) + xp) * C + c] = img(mirror(yp - M/2), mirror(xp - M/2)), (H + M) x (W + M). */
__kernel void blur_random_pad(uint W, uint H, __global const float *img, __global float *pad)
{
    int xp = get_global_id(0), yp = get_global_id(1);
    if (xp >= (int)W + RB_M || yp >= (int)H + RB_M) return;
    int sx_ = mirror_index(xp - RB_M / 2, (int)W), sy_ = mirror_index(yp - RB_M / 2, (int)H);
    __global const float *s = img + ((size_t)sy_ * W + sx_) * RB_C;
    __global float *d = pad + ((size_t)yp * (W + RB_M) + xp) * RB_C;
    for (int c = 0; c < RB_C; ++c) d[c] = s[c];
}

/* Image index x - (u - M/2) is padded index x - u + M. */
__kernel void blur_random_fixed(uint W, uint H, uint npx, uint npy, float sx, float sy, __global const float *pad,
                                __global const float *psf, __global float *out)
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
    const size_t MM = (size_t)RB_M * RB_M;
    __global const float *p00 = psf + (iy * npx + ix) * MM, *p01 = psf + (iy * npx + jx) * MM,
                         *p10 = psf + (jy * npx + ix) * MM, *p11 = psf + (jy * npx + jx) * MM;
    float acc[RB_C];
    for (int c = 0; c < RB_C; ++c) acc[c] = 0.0f;
    const size_t PW = (size_t)W + RB_M;
    for (int v = 0; v < RB_M; ++v) {
        __global const float *row = pad + ((size_t)(y - v + RB_M) * PW + x + RB_M) * RB_C;
        int t0 = v * RB_M;
        for (int u = 0; u < RB_M; ++u) {
            float k = w00 * p00[t0 + u] + w01 * p01[t0 + u] + w10 * p10[t0 + u] + w11 * p11[t0 + u];
            __global const float *s = row - u * RB_C;
            for (int c = 0; c < RB_C; ++c) acc[c] += k * s[c];
        }
    }
    __global float *o = out + ((size_t)y * W + x) * RB_C;
    for (int c = 0; c < RB_C; ++c) o[c] = acc[c];
}
#endif
