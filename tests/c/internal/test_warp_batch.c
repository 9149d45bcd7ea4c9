/* The scatter of a batch of fields with one search per tile (turb__warp_enqueue_batch,
 * the sub-frames of an exposure) against its reference, the same fields scattered one by
 * one (turb__warp_enqueue, then turb__warp_enqueue_add: out = (out + warp) * scale): the
 * frames must be equal bit for bit. Fields: sub-frames of a smooth moving distortion;
 * fields whose union of boxes reaches more leaves than a tile's list holds (each field then
 * walks its own tree); noise of tens of pixels, where tiles hit the search's bounds and are
 * rendered as halves; 1 and 3 channels, sizes that are not multiples of the tile. Then bad
 * input. Built from the library's sources (the batch is internal). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../check.h"
#include "imaging/warp_internal.h"

enum { MAXN = TURB_WARP_BATCH };
static const double TWO_PI = 6.283185307179586;

static cl_mem upload(turb_context *ctx, const float *h, size_t n)
{
    cl_int err;
    cl_mem b =
        turb__create_buffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, n * sizeof(float), (void *)h, &err);
    return err == CL_SUCCESS ? b : NULL;
}

/* field k of kind: 0 a smooth distortion moving 1.3 px per field, 1 the same shifted by
 * 30 k px (a union of boxes ~90 px wide: more leaves than a list holds), 2 noise of
 * +-40 px plus 3 k px, 3 a contraction of the frame to a tenth of its size about a point
 * that moves 0.7 px per field (more sources reach the middle tiles than a tile keeps) */
static void make_field(int kind, int k, int H, int W, float *f, unsigned *rng)
{
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            double s = 1.3 * k;
            double ex = 2.5 * sin(TWO_PI * (x - s) / 37.0) + 1.1 * cos(TWO_PI * (y + 0.4 * s) / 23.0);
            double ey = 1.7 * cos(TWO_PI * (x - s) / 29.0) * sin(TWO_PI * y / 41.0) + 0.3 * k;
            if (kind == 1) ex += 30.0 * k;
            if (kind == 3) {
                ex = -0.9 * (x - 0.5 * W - 0.7 * k);
                ey = -0.9 * (y - 0.5 * H);
            }
            if (kind == 2) {
                *rng = *rng * 1664525u + 1013904223u;
                ex = 80.0 * ((*rng >> 8) / 16777216.0 - 0.5) + 3 * k;
                *rng = *rng * 1664525u + 1013904223u;
                ey = 80.0 * ((*rng >> 8) / 16777216.0 - 0.5);
            }
            f[2 * (y * W + x)] = (float)ex, f[2 * (y * W + x) + 1] = (float)ey;
        }
}

static void run_case(turb_context *ctx, int H, int W, int C, int n, int kind, int overwrite_first)
{
    size_t npix = (size_t)H * W, nimg = npix * C;
    float *img = malloc(nimg * sizeof(float)), *fld = malloc(2 * npix * sizeof(float));
    float *start = malloc(nimg * sizeof(float)), *a = malloc(nimg * sizeof(float)), *b = malloc(nimg * sizeof(float));
    unsigned rng = 12345u + (unsigned)kind;
    for (size_t i = 0; i < nimg; ++i)
        img[i] = (float)((i * 2654435761u) % 1000) / 999.0f;
    for (size_t i = 0; i < nimg; ++i)
        start[i] = (float)((i * 40503u) % 777) / 776.0f;
    turb__warp *w = NULL;
    CHECK(turb__warp_create(ctx, H, W, C, &w) == TURB_OK, "%s", turb_last_error());
    cl_mem bimg = upload(ctx, img, nimg), outa = upload(ctx, start, nimg), outb = upload(ctx, start, nimg);
    cl_mem f[MAXN];
    float scale[MAXN];
    for (int k = 0; k < n; ++k) {
        make_field(kind, k, H, W, fld, &rng);
        f[k] = upload(ctx, fld, 2 * npix);
        scale[k] = k == n - 1 ? 1.0f / (float)n : (k == 2 ? 0.75f : 1.0f);
    }
    for (int k = 0; k < n; ++k) {
        turb_status st = k == 0 && overwrite_first ? turb__warp_enqueue(w, bimg, f[k], TURB_WARP_SCATTER, outa)
                                                   : turb__warp_enqueue_add(w, bimg, f[k], outa, scale[k]);
        CHECK(st == TURB_OK, "one by one, field %d: %s", k, turb_last_error());
    }
    int tiles_a = 0, wild_a = 0, tiles_b = 0, wild_b = 0;
    turb__warp_incomplete(w, &tiles_a, &wild_a); /* the last field's */
    CHECK(turb__warp_enqueue_batch(w, bimg, n, f, outb, overwrite_first, scale) == TURB_OK, "batch: %s",
          turb_last_error());
    turb__warp_incomplete(w, &tiles_b, &wild_b); /* the batch's */
    clEnqueueReadBuffer(ctx->queue, outa, CL_TRUE, 0, nimg * sizeof(float), a, 0, NULL, NULL);
    clEnqueueReadBuffer(ctx->queue, outb, CL_TRUE, 0, nimg * sizeof(float), b, 0, NULL, NULL);
    size_t diff = 0;
    for (size_t i = 0; i < nimg; ++i)
        diff += memcmp(&a[i], &b[i], sizeof(float)) != 0;
    CHECK(diff == 0, "%dx%d C=%d n=%d kind %d overwrite %d: %zu of %zu floats differ from one by one", H, W, C, n, kind,
          overwrite_first, diff, nimg);
    CHECK(tiles_b >= tiles_a && wild_b >= wild_a,
          "the batch counts at least the last field's bounds hit (%d, %d) "
          "against (%d, %d)",
          tiles_b, wild_b, tiles_a, wild_a);
    if (kind == 3) CHECK(tiles_b > 0, "a contraction: some tiles hit the search bounds (the halves are exercised)");
    printf("%dx%d C=%d n=%d kind %d overwrite %d: %zu floats bit for bit; bound hits %d, wild cells %d\n", H, W, C, n,
           kind, overwrite_first, nimg, tiles_b, wild_b);
    for (int k = 0; k < n; ++k)
        clReleaseMemObject(f[k]);
    clReleaseMemObject(bimg), clReleaseMemObject(outa), clReleaseMemObject(outb);
    turb__warp_destroy(w);
    free(img), free(fld), free(start), free(a), free(b);
}

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no device: %s\n", turb_last_error());
        return 1;
    }
    run_case(ctx, 97, 130, 3, 3, 0, 1);
    run_case(ctx, 97, 130, 1, 4, 0, 0);
    run_case(ctx, 64, 75, 3, 1, 0, 1);
    run_case(ctx, 80, 96, 1, 4, 1, 1);
    run_case(ctx, 48, 56, 3, 4, 2, 1);
    run_case(ctx, 64, 72, 3, 3, 3, 1);

    /* the batch size: the largest whose bytes stay within the bound */
    int sizes[][2] = {{64, 64}, {1024, 1024}, {1080, 1920}, {2048, 2048}, {4096, 4096}, {16384, 16384}};
    for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; ++i) {
        int H = sizes[i][0], W = sizes[i][1], n = turb__warp_batch_max(H, W);
        size_t field = (size_t)H * W * 2 * sizeof(float);
        CHECK(n >= 1 && n <= TURB_WARP_BATCH, "%dx%d: batch %d", H, W, n);
        CHECK(n == 1 || (size_t)(n - 1) * field + turb__warp_batch_bytes(H, W, n) <= TURB_WARP_BATCH_BYTES,
              "%dx%d: a batch of %d within the bound", H, W, n);
        CHECK(n == TURB_WARP_BATCH || (size_t)n * field + turb__warp_batch_bytes(H, W, n + 1) > TURB_WARP_BATCH_BYTES,
              "%dx%d: a batch of %d is the largest", H, W, n);
        printf("%dx%d: batches of up to %d fields\n", H, W, n);
    }

    /* bad input: nothing enqueued, a clear error */
    turb__warp *w = NULL;
    CHECK(turb__warp_create(ctx, 16, 16, 1, &w) == TURB_OK, "%s", turb_last_error());
    float z[2 * 256] = {0};
    cl_mem img = upload(ctx, z, 256), fld = upload(ctx, z, 512), out = upload(ctx, z, 256);
    cl_mem fs[MAXN + 1];
    float sc[MAXN + 1];
    for (int k = 0; k <= MAXN; ++k)
        fs[k] = fld, sc[k] = 1.0f;
    CHECK_INVALID(turb__warp_enqueue_batch(w, img, 0, fs, out, 1, sc), "n = 0");
    CHECK_INVALID(turb__warp_enqueue_batch(w, img, MAXN + 1, fs, out, 1, sc), "must be in 1..");
    CHECK_INVALID(turb__warp_enqueue_batch(w, img, 2, NULL, out, 1, sc), "fields");
    CHECK_INVALID(turb__warp_enqueue_batch(w, img, 2, fs, out, 1, NULL), "scale");
    CHECK_INVALID(turb__warp_enqueue_batch(w, NULL, 2, fs, out, 1, sc), "image");
    CHECK_INVALID(turb__warp_enqueue_batch(w, img, 2, fs, NULL, 1, sc), "out");
    fs[1] = NULL;
    CHECK_INVALID(turb__warp_enqueue_batch(w, img, 2, fs, out, 1, sc), "fields[k]");
    CHECK_INVALID(turb__warp_enqueue_batch(NULL, img, 2, fs, out, 1, sc), "w");
    clReleaseMemObject(img), clReleaseMemObject(fld), clReleaseMemObject(out);
    turb__warp_destroy(w);
    turb_context_destroy(ctx);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
