/* Image warp (turb_warp): error codes, identity, integer and
 * sub-pixel shifts against host references, tiny and odd sizes, huge
 * displacements, reproducibility. */
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


static const turb_warp_method METHODS[2] = {TURB_WARP_SCATTER, TURB_WARP_GATHER};
static const char *NAMES[2] = {"scatter", "gather"};

/* Deterministic pseudo-random floats in [0, 1). */
static float *random_image(size_t n, unsigned seed)
{
    float *a = malloc(n * sizeof *a);
    unsigned s = seed * 2654435761u + 1;
    for (size_t i = 0; i < n; ++i) {
        s = s * 1664525u + 1013904223u;
        a[i] = (float)(s >> 8) * 0x1p-24f;
    }
    return a;
}

static float *constant_field(int h, int w, float dx, float dy)
{
    float *f = malloc((size_t)h * w * 2 * sizeof *f);
    for (size_t i = 0; i < (size_t)h * w; ++i) f[2 * i] = dx, f[2 * i + 1] = dy;
    return f;
}

static int clampi(int v, int lo, int hi) { return v < lo ? lo : v > hi ? hi : v; }

/* Bilinear sample of channel c at (x, y), coordinates clamped (double). */
static double bilinear(const float *img, int h, int w, int ch, int c, double x, double y)
{
    x = fmin(fmax(x, 0), w - 1);
    y = fmin(fmax(y, 0), h - 1);
    int x0 = (int)floor(x), y0 = (int)floor(y);
    double fx = x - x0, fy = y - y0;
    int x1 = clampi(x0 + 1, 0, w - 1), y1 = clampi(y0 + 1, 0, h - 1);
#define P(yy, xx) ((double)img[((size_t)(yy) * w + (xx)) * ch + c])
    return (1 - fx) * (1 - fy) * P(y0, x0) + fx * (1 - fy) * P(y0, x1) + (1 - fx) * fy * P(y1, x0) +
           fx * fy * P(y1, x1);
#undef P
}

static int warp(turb_context *ctx, int h, int w, int ch, const float *img, const float *field, int m, float *out)
{
    turb_status st = turb_warp(ctx, h, w, ch, img, field, METHODS[m], out);
    if (st != TURB_OK) fprintf(stderr, "turb_warp %s %dx%dx%d: %s\n", NAMES[m], h, w, ch, turb_last_error());
    return st == TURB_OK;
}

static void test_errors(turb_context *ctx)
{
    float img[12] = {0}, field[8] = {0}, out[12];
    struct {
        turb_context *ctx;
        int h, w, c;
        const float *img, *field;
        int method;
        float *out;
        const char *name;
    } bad[] = {
        {NULL, 2, 2, 1, img, field, 0, out, "ctx"},
        {ctx, 0, 2, 1, img, field, 0, out, "height"},
        {ctx, -3, 2, 1, img, field, 0, out, "height"},
        {ctx, 16385, 2, 1, img, field, 0, out, "height"},
        {ctx, 2, 0, 1, img, field, 0, out, "width"},
        {ctx, 2, 16385, 1, img, field, 0, out, "width"},
        {ctx, 2, 2, 0, img, field, 0, out, "channels"},
        {ctx, 2, 2, 17, img, field, 0, out, "channels"},
        {ctx, 2, 2, 1, NULL, field, 0, out, "image"},
        {ctx, 2, 2, 1, img, NULL, 0, out, "field"},
        {ctx, 2, 2, 1, img, field, 0, NULL, "out"},
        {ctx, 2, 2, 1, img, field, 2, out, "method"},
        {ctx, 2, 2, 1, img, field, -1, out, "method"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        turb_status st = turb_warp(bad[i].ctx, bad[i].h, bad[i].w, bad[i].c, bad[i].img, bad[i].field,
                                   (turb_warp_method)bad[i].method, bad[i].out);
        CHECK(st == TURB_ERR_INVALID_ARG, "bad %s: status %d", bad[i].name, (int)st);
        CHECK(strstr(turb_last_error(), bad[i].name) != NULL, "message names %s: %s", bad[i].name,
              turb_last_error());
    }
    CHECK(turb_warp(ctx, 2, 2, 17, img, field, 0, out) == TURB_ERR_INVALID_ARG &&
              strstr(turb_last_error(), "1..16") != NULL,
          "channels message gives the range: %s", turb_last_error());
    CHECK(turb_warp(ctx, 0, 2, 1, img, field, 0, out) == TURB_ERR_INVALID_ARG &&
              strstr(turb_last_error(), "1..16384") != NULL,
          "height message gives the range: %s", turb_last_error());

    float bad_img[12] = {0}, bad_field[8] = {0};
    bad_img[7] = NAN;
    CHECK(turb_warp(ctx, 2, 2, 3, bad_img, field, 0, out) == TURB_ERR_INVALID_ARG, "NaN image");
    CHECK(strstr(turb_last_error(), "image[y=1, x=0, c=1]") != NULL, "message: %s", turb_last_error());
    bad_img[7] = INFINITY;
    CHECK(turb_warp(ctx, 2, 2, 3, bad_img, field, 1, out) == TURB_ERR_INVALID_ARG, "Inf image");
    bad_field[5] = -INFINITY;
    CHECK(turb_warp(ctx, 2, 2, 1, img, bad_field, 0, out) == TURB_ERR_INVALID_ARG, "Inf field");
    CHECK(strstr(turb_last_error(), "field[y=1, x=0, 1]") != NULL, "message: %s", turb_last_error());
    bad_field[5] = NAN;
    CHECK(turb_warp(ctx, 2, 2, 1, img, bad_field, 1, out) == TURB_ERR_INVALID_ARG, "NaN field");

}

/* Zero field returns the input bit for bit; an integer shift moves it exactly. */
static void test_identity_and_shifts(turb_context *ctx)
{
    const int sizes[][3] = {{37, 53, 1}, {64, 64, 3}, {17, 5, 4}, {1, 1, 1}, {1, 29, 2}, {31, 1, 3}, {9, 11, 16}};
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; ++s) {
        int h = sizes[s][0], w = sizes[s][1], ch = sizes[s][2];
        size_t n = (size_t)h * w * ch;
        float *img = random_image(n, (unsigned)s), *out = malloc(n * sizeof *out);
        float *zero = constant_field(h, w, 0, 0);
        for (int m = 0; m < 2; ++m) {
            memset(out, 0xff, n * sizeof *out);
            if (warp(ctx, h, w, ch, img, zero, m, out))
                CHECK(memcmp(img, out, n * sizeof *out) == 0, "%s %dx%dx%d: zero field is not the identity",
                      NAMES[m], h, w, ch);
        }
        const int shifts[][2] = {{3, -2}, {-1, 0}, {0, 5}};
        for (size_t k = 0; k < 3; ++k) {
            int sx = shifts[k][0], sy = shifts[k][1];
            float *f = constant_field(h, w, (float)sx, (float)sy);
            for (int m = 0; m < 2; ++m) {
                if (!warp(ctx, h, w, ch, img, f, m, out)) continue;
                int bad = 0, checked = 0;
                /* interior: out(x, y) = img(x - sx, y - sy) exactly */
                for (int y = 0; y < h; ++y)
                    for (int x = 0; x < w; ++x) {
                        int xs = x - sx, ys = y - sy;
                        if (xs < 0 || ys < 0 || xs >= w || ys >= h) continue;
                        ++checked;
                        for (int c = 0; c < ch; ++c)
                            bad += out[((size_t)y * w + x) * ch + c] != img[((size_t)ys * w + xs) * ch + c];
                    }
                CHECK(bad == 0, "%s %dx%dx%d shift (%d, %d): %d of %d interior values differ", NAMES[m], h, w, ch,
                      sx, sy, bad, checked);
                /* Uncovered band (edge policy): the clamped gather, i.e. the edge
                 * replicated. Scatter: where a source lands within 2 px (a band
                 * pixel next to the covered region) the radius-2 hole fill
                 * applies instead; it lies within the image's range. */
                bad = 0;
                for (int y = 0; y < h; ++y)
                    for (int x = 0; x < w; ++x) {
                        int xs = x - sx, ys = y - sy;
                        int outx = xs < 0 ? -xs : xs >= w ? xs - w + 1 : 0;
                        int outy = ys < 0 ? -ys : ys >= h ? ys - h + 1 : 0;
                        if (outx == 0 && outy == 0) continue;
                        int exact = m == 1 || outx >= 2 || outy >= 2;
                        xs = clampi(xs, 0, w - 1), ys = clampi(ys, 0, h - 1);
                        for (int c = 0; c < ch; ++c) {
                            float v = out[((size_t)y * w + x) * ch + c];
                            bad += exact ? v != img[((size_t)ys * w + xs) * ch + c] : !(v >= 0 && v < 1);
                        }
                    }
                CHECK(bad == 0, "%s %dx%dx%d shift (%d, %d): %d values of the uncovered band wrong", NAMES[m], h,
                      w, ch, sx, sy, bad);
            }
            free(f);
        }
        free(img), free(out), free(zero);
    }
}

/* A constant sub-pixel shift: both methods give bilinear interpolation at
 * p - s (clamped at the edges). */
static void test_subpixel(turb_context *ctx)
{
    const int h = 23, w = 41, ch = 3;
    const float sx = 0.3f, sy = -0.65f;
    size_t n = (size_t)h * w * ch;
    float *img = random_image(n, 99), *out = malloc(n * sizeof *out), *f = constant_field(h, w, sx, sy);
    for (int m = 0; m < 2; ++m) {
        if (!warp(ctx, h, w, ch, img, f, m, out)) continue;
        double maxd = 0;
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x)
                for (int c = 0; c < ch; ++c) {
                    double ref = bilinear(img, h, w, ch, c, x - (double)sx, y - (double)sy);
                    maxd = fmax(maxd, fabs(ref - out[((size_t)y * w + x) * ch + c]));
                }
        CHECK(maxd < 1e-6, "%s sub-pixel shift: max diff %g from clamped bilinear", NAMES[m], maxd);
    }
    free(img), free(out), free(f);
}

/* Scatter against a direct host splat (Eq. 40) on a smooth random field, and
 * holes filled. */
static void test_scatter_reference(turb_context *ctx)
{
    const int h = 45, w = 70, ch = 2;
    size_t npix = (size_t)h * w, n = npix * ch;
    float *img = random_image(n, 5), *out = malloc(n * sizeof *out), *f = malloc(npix * 2 * sizeof *f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            f[2 * ((size_t)y * w + x)] = (float)(2.5 * sin(0.11 * x + 0.3) * cos(0.07 * y));
            f[2 * ((size_t)y * w + x) + 1] = (float)(1.7 * cos(0.05 * x - 0.09 * y + 1.0));
        }
    double *acc = calloc(n, sizeof *acc), *wsum = calloc(npix, sizeof *wsum);
    for (int py = 0; py < h; ++py)
        for (int px = 0; px < w; ++px) {
            double qx = px + (double)f[2 * ((size_t)py * w + px)], qy = py + (double)f[2 * ((size_t)py * w + px) + 1];
            int x0 = (int)floor(qx), y0 = (int)floor(qy);
            for (int j = 0; j < 2; ++j)
                for (int i = 0; i < 2; ++i) {
                    int ox = x0 + i, oy = y0 + j;
                    if (ox < 0 || oy < 0 || ox >= w || oy >= h) continue;
                    double wt = (1 - fabs(qx - ox)) * (1 - fabs(qy - oy));
                    wsum[(size_t)oy * w + ox] += wt;
                    for (int c = 0; c < ch; ++c)
                        acc[((size_t)oy * w + ox) * ch + c] += wt * img[((size_t)py * w + px) * ch + c];
                }
        }
    if (warp(ctx, h, w, ch, img, f, 0, out)) {
        double maxd = 0;
        int holes = 0, near = 0;
        for (size_t p = 0; p < npix; ++p) {
            if (fabs(wsum[p] - 1e-3) < 1e-6) { ++near; continue; }
            if (wsum[p] < 1e-3) { ++holes; continue; }
            for (int c = 0; c < ch; ++c) maxd = fmax(maxd, fabs(acc[p * ch + c] / wsum[p] - out[p * ch + c]));
        }
        CHECK(maxd < 1e-5, "scatter vs host splat: max diff %g (%d holes skipped)", maxd, holes);
        for (size_t i = 0; i < n; ++i) CHECK(isfinite(out[i]) && out[i] >= -1e-6 && out[i] <= 1 + 1e-6, "out[%zu] = %g", i, out[i]);
    }
    free(img), free(out), free(f), free(acc), free(wsum);
}

/* Huge displacements: no hang, finite output within the image's range (the
 * 100 px noise field exceeds the scatter's per-tile search bound). */
static void test_large(turb_context *ctx)
{
    const int h = 40, w = 57, ch = 1;
    size_t npix = (size_t)h * w;
    float *img = random_image(npix, 7), *out = malloc(npix * sizeof *out), *f = malloc(npix * 2 * sizeof *f);
    const float amps[] = {100.0f, 1e4f, 3e38f};
    for (int a = 0; a < 3; ++a) {
        unsigned s = 12345u + a;
        for (size_t i = 0; i < 2 * npix; ++i) {
            s = s * 1664525u + 1013904223u;
            f[i] = amps[a] * ((float)(s >> 8) * 0x1p-23f - 1.0f); /* noise in [-amp, amp) */
        }
        for (int m = 0; m < 2; ++m) {
            if (!warp(ctx, h, w, ch, img, f, m, out)) continue;
            int bad = 0;
            for (size_t i = 0; i < npix; ++i) bad += !(isfinite(out[i]) && out[i] >= 0 && out[i] <= 1);
            CHECK(bad == 0, "%s noise field of amplitude %g: %d values not finite or out of range", NAMES[m],
                  (double)amps[a], bad);
        }
    }
    /* a constant shift far beyond the frame: every pixel is an edge pixel */
    float *g = constant_field(h, w, 5000.0f, -7000.0f);
    for (int m = 0; m < 2; ++m)
        if (warp(ctx, h, w, ch, img, g, m, out))
            CHECK(out[0] == img[(size_t)(h - 1) * w] && out[npix - 1] == img[(size_t)(h - 1) * w],
                  "%s: shift far out of frame gives the clamped corner", NAMES[m]);
    free(g);

    free(img), free(out), free(f);
}

/* The same call twice gives identical bits, also in place (out == image). */
static void test_reproducible(turb_context *ctx)
{
    const int h = 101, w = 67, ch = 3;
    size_t npix = (size_t)h * w, n = npix * ch;
    float *img = random_image(n, 11), *a = malloc(n * 4), *b = malloc(n * 4), *c = malloc(n * 4);
    float *f = malloc(npix * 8);
    unsigned s = 4242;
    for (size_t i = 0; i < 2 * npix; ++i) { /* rough: many holes and folds */
        s = s * 1664525u + 1013904223u;
        f[i] = 3.0f * ((float)(s >> 8) * 0x1p-23f - 1.0f);
    }
    for (int m = 0; m < 2; ++m) {
        if (!warp(ctx, h, w, ch, img, f, m, a) || !warp(ctx, h, w, ch, img, f, m, b)) continue;
        CHECK(memcmp(a, b, n * 4) == 0, "%s: two calls differ", NAMES[m]);
    }
    /* in place: out == image */
    memcpy(c, img, n * 4);
    if (warp(ctx, h, w, ch, c, f, 0, c) && warp(ctx, h, w, ch, img, f, 0, a))
        CHECK(memcmp(a, c, n * 4) == 0, "in-place warp differs");
    /* page-aligned outputs: rendered in place on CPU devices (zero copy, warp.c),
     * also when out is the image (then read back) */
    size_t nb = (n * 4 + 4095) / 4096 * 4096;
    float *za = aligned_alloc(4096, nb), *zc = aligned_alloc(4096, nb);
    for (int m = 0; m < 2 && za && zc; ++m) {
        if (!warp(ctx, h, w, ch, img, f, m, za) || !warp(ctx, h, w, ch, img, f, m, a)) continue;
        CHECK(memcmp(a, za, n * 4) == 0, "%s: page-aligned output differs", NAMES[m]);
    }
    if (za && zc) {
        memcpy(zc, img, n * 4);
        if (warp(ctx, h, w, ch, zc, f, 0, zc) && warp(ctx, h, w, ch, img, f, 0, a))
            CHECK(memcmp(a, zc, n * 4) == 0, "in-place page-aligned warp differs");
    }
    free(za), free(zc);
    free(img), free(a), free(b), free(c), free(f);
}

int main(void)
{
    turb_context *ctx = NULL;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no OpenCL device: %s\n", turb_last_error());
        return 1;
    }
    printf("device: %s\n", turb_context_device_name(ctx));
    test_errors(ctx);
    test_identity_and_shifts(ctx);
    test_subpixel(ctx);
    test_scatter_reference(ctx);
    test_large(ctx);
    test_reproducible(ctx);
    turb_context_destroy(ctx);
    if (failures) {
        fprintf(stderr, "%d failure(s)\n", failures);
        return 1;
    }
    printf("test_warp: all passed\n");
    return 0;
}
