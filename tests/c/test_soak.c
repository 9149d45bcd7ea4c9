/* Soak: many frames through the streaming (video) path of one plan, 256^2 RGB,
 * exact method. Every 1000 frames the resident memory is read from
 * /proc/self/statm; it must not grow after the first block. The frames'
 * statistics must not drift: the mean squared change of the image (a measure
 * of the distortion) over the first and the last block agree within 5
 * standard errors, and so do the field variances of sampled frames.
 *
 *   TURB_SOAK_FRAMES=10000 test_soak   (default 2000; scripts/test.sh --long
 *                                        runs 10000) */
#define _POSIX_C_SOURCE 200809L
#include "turb.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "check.h"

#define H 256
#define W 256
#define C 3
#define BLOCK 1000

typedef struct {
    const float *image;
    long n;
    double sum[2], sum2[2]; /* per-frame mean squared change: first and last block */
    long cnt[2];
    long total;
    long rss_kb[64];
    int n_rss;
} soak;

static long rss_kb(void)
{
    FILE *f = fopen("/proc/self/statm", "r");
    long size = 0, res = 0;
    if (f) {
        if (fscanf(f, "%ld %ld", &size, &res) != 2) res = 0;
        fclose(f);
    }
    return res * (sysconf(_SC_PAGESIZE) / 1024);
}

static int sink(void *user, int64_t index, const float *frame, int h, int w, int c)
{
    soak *s = user;
    double msd = 0;
    for (size_t i = 0; i < (size_t)h * w * c; ++i) {
        double d = frame[i] - s->image[i];
        msd += d * d;
    }
    msd /= (double)h * w * c;
    int b = index < BLOCK ? 0 : index >= s->total - BLOCK ? 1 : -1;
    if (b >= 0) s->sum[b] += msd, s->sum2[b] += msd * msd, s->cnt[b]++;
    if ((index + 1) % BLOCK == 0 && s->n_rss < 64) s->rss_kb[s->n_rss++] = rss_kb();
    s->n++;
    return 0;
}

int main(void)
{
    const char *env = getenv("TURB_SOAK_FRAMES");
    long frames = env ? atol(env) : 2000;
    if (frames < 2 * BLOCK) frames = 2 * BLOCK;
    turb_context *ctx;
    CHECK(turb_context_create(NULL, &ctx) == TURB_OK, "context: %s", turb_last_error());
    turb_params p;
    turb_params_preset("fig10", &p);
    turb_plan *plan;
    CHECK(turb_plan_create(ctx, &p, H, W, NULL, &plan) == TURB_OK, "plan: %s", turb_last_error());
    float *img = malloc(sizeof(float) * H * W * C);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            for (int c = 0; c < C; ++c) /* bars and a ramp: the warp changes it everywhere */
                img[(y * W + x) * C + c] = (float)(((x / 4 + y / 7 + c) % 2) * 0.7 + 0.3 * x / W);
    soak s;
    memset(&s, 0, sizeof s);
    s.image = img;
    s.total = frames;
    long rss0 = rss_kb();
    /* in chunks, with field checks between them (also exercises stream restarts) */
    float *field = malloc(sizeof(float) * H * W * 2);
    double fvar[2] = {0, 0};
    long fcnt[2] = {0, 0};
    const long chunk = 500;
    for (long start = 0; start < frames; start += chunk) {
        long n = frames - start < chunk ? frames - start : chunk;
        turb_status st = turb_plan_stream(plan, 7, start, n, C, img, TURB_WARP_SCATTER, sink, &s);
        CHECK(st == TURB_OK, "stream %ld: %s", start, turb_last_error());
        if (st != TURB_OK) break;
        for (long i = start; i < start + n; i += 50) {
            int b = i < BLOCK ? 0 : i >= frames - BLOCK ? 1 : -1;
            if (b < 0) continue;
            CHECK(turb_plan_field(plan, 7, i, field) == TURB_OK, "field");
            double v = 0;
            for (int k = 0; k < H * W * 2; ++k) v += (double)field[k] * field[k];
            fvar[b] += v / (H * W * 2), fcnt[b]++;
        }
    }
    CHECK(s.n == frames, "frames delivered %ld of %ld", s.n, frames);
    printf("soak: %ld frames of %dx%dx%d; resident memory (MB) at start %.1f, every %d frames:", frames, H, W, C,
           rss0 / 1024.0, BLOCK);
    for (int i = 0; i < s.n_rss; ++i) printf(" %.1f", s.rss_kb[i] / 1024.0);
    printf("\n");
    if (s.n_rss >= 2) {
        long growth = s.rss_kb[s.n_rss - 1] - s.rss_kb[0];
        CHECK(growth < 4096, "resident memory grew by %ld kB after the first %d frames", growth, BLOCK);
    }
    double m[2], se[2];
    for (int b = 0; b < 2; ++b) {
        m[b] = s.sum[b] / s.cnt[b];
        se[b] = sqrt((s.sum2[b] / s.cnt[b] - m[b] * m[b]) / s.cnt[b]);
    }
    double dse = sqrt(se[0] * se[0] + se[1] * se[1]);
    printf("mean squared change first/last %d frames: %.5f / %.5f (difference %.2f SE)\n", BLOCK, m[0], m[1],
           fabs(m[0] - m[1]) / dse);
    CHECK(fabs(m[0] - m[1]) < 5 * dse, "distortion drifted: %.5f vs %.5f (SE %.5f)", m[0], m[1], dse);
    double sig2 = p.sigma_px * p.sigma_px;
    printf("field variance / sigma^2 first/last: %.4f / %.4f (%ld, %ld fields)\n", fvar[0] / fcnt[0] / sig2,
           fvar[1] / fcnt[1] / sig2, fcnt[0], fcnt[1]);
    /* one 256^2 field's spatial variance scatters by ~10 % (correlated field): generous bound */
    CHECK(fabs(fvar[0] / fcnt[0] - fvar[1] / fcnt[1]) / sig2 < 0.25, "field variance drifted");
    turb_plan_destroy(plan);
    turb_context_destroy(ctx);
    free(img), free(field);
    if (failures) {
        printf("test_soak: %d failure(s)\n", failures);
        return 1;
    }
    printf("test_soak: all passed\n");
    return 0;
}
