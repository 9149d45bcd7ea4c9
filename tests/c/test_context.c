/* OpenCL layer: device selection, the program cache, the embedded noise
 * kernel against a host Philox4x32-10 + Box-Muller reference, error codes. */
#define _POSIX_C_SOURCE 200809L
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>


/* Host reference of Philox4x32-10, written from the published algorithm. */
static void philox(uint32_t c[4], uint32_t k0, uint32_t k1)
{
    for (int r = 0; r < 10; ++r) {
        if (r) k0 += 0x9E3779B9u, k1 += 0xBB67AE85u;
        uint64_t p0 = (uint64_t)0xD2511F53u * c[0], p1 = (uint64_t)0xCD9E8D57u * c[2];
        uint32_t n0 = (uint32_t)(p1 >> 32) ^ c[1] ^ k0, n1 = (uint32_t)p1;
        uint32_t n2 = (uint32_t)(p0 >> 32) ^ c[3] ^ k1, n3 = (uint32_t)p0;
        c[0] = n0, c[1] = n1, c[2] = n2, c[3] = n3;
    }
}

static double u24(uint32_t w) { return (double)(w >> 8) * 0x1p-24 + 0x1p-25; }

int main(void)
{
    /* Known-answer vectors of Philox4x32-10 (Random123 kat_vectors). */
    uint32_t c0[4] = {0, 0, 0, 0};
    philox(c0, 0, 0);
    CHECK(c0[0] == 0x6627e8d5u && c0[1] == 0xe169c58du && c0[2] == 0xbc57ac4cu && c0[3] == 0x9b00dbd8u,
          "philox KAT zero: %08x %08x %08x %08x", c0[0], c0[1], c0[2], c0[3]);
    uint32_t c1[4] = {0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u};
    philox(c1, 0xa4093822u, 0x299f31d0u);
    CHECK(c1[0] == 0xd16cfe09u && c1[1] == 0x94fdccebu && c1[2] == 0x5001e420u && c1[3] == 0x24126ea1u,
          "philox KAT pi: %08x %08x %08x %08x", c1[0], c1[1], c1[2], c1[3]);

    turb_context *ctx = NULL;
    CHECK(turb_context_create(NULL, NULL) == TURB_ERR_INVALID_ARG, "NULL out");
    CHECK(strstr(turb_last_error(), "out") != NULL, "message names out: %s", turb_last_error());
    CHECK(turb_context_create("no-such-device-xyz", &ctx) == TURB_ERR_NO_DEVICE && ctx == NULL,
          "unknown device name");
    CHECK(strstr(turb_last_error(), "no-such-device-xyz") != NULL, "message: %s", turb_last_error());
    CHECK(turb_context_create("7:7", &ctx) == TURB_ERR_NO_DEVICE, "bad indices");
    turb_context_destroy(NULL);

    turb_status st = turb_context_create("0:0", &ctx);
    CHECK(st == TURB_OK, "context by index: %s", turb_last_error());
    if (st != TURB_OK) return 1;
    printf("device: %s\n", turb_context_device_name(ctx));
    char list[4096];
    CHECK(turb_list_devices(list, sizeof list) == TURB_OK && strstr(list, "0:0 ") == list, "list: %s", list);
    CHECK(turb_list_devices(list, 3) == TURB_ERR_INVALID_ARG, "tiny buffer");

    /* n not a multiple of 4 exercises the tail. */
    const size_t n = 100003;
    float *a = malloc(n * sizeof *a), *b = malloc(n * sizeof *b);
    CHECK(turb_gaussian_noise(ctx, 42, 7, n, a) == TURB_OK, "noise: %s", turb_last_error());
    CHECK(turb_context_programs_built(ctx) == 1, "one program built");
    CHECK(turb_gaussian_noise(ctx, 42, 7, n, b) == TURB_OK, "noise again");
    CHECK(turb_context_programs_built(ctx) == 1, "cache hit: still one program built (%d)",
          turb_context_programs_built(ctx));
    CHECK(memcmp(a, b, n * sizeof *a) == 0, "same (seed, stream) gives identical bits");

    double maxdiff = 0, sum = 0, sum2 = 0;
    for (size_t blk = 0; blk < (n + 3) / 4; ++blk) {
        uint32_t c[4] = {(uint32_t)blk, (uint32_t)(blk >> 32), 7, 0};
        philox(c, 42, 0);
        double r0 = sqrt(-2 * log(u24(c[0]))), t0 = 6.283185307179586 * u24(c[1]);
        double r1 = sqrt(-2 * log(u24(c[2]))), t1 = 6.283185307179586 * u24(c[3]);
        double ref[4] = {r0 * cos(t0), r0 * sin(t0), r1 * cos(t1), r1 * sin(t1)};
        for (int j = 0; j < 4 && 4 * blk + j < n; ++j) {
            double d = fabs(ref[j] - a[4 * blk + j]);
            if (d > maxdiff) maxdiff = d;
        }
    }
    for (size_t i = 0; i < n; ++i) sum += a[i], sum2 += (double)a[i] * a[i];
    CHECK(maxdiff < 2e-5, "device noise vs host reference: max diff %g", maxdiff);
    CHECK(fabs(sum / n) < 5 * 1 / sqrt((double)n), "mean %g", sum / n);
    CHECK(fabs(sum2 / n - 1) < 5 * sqrt(2.0 / n), "variance %g", sum2 / n);

    CHECK(turb_gaussian_noise(ctx, 43, 7, 16, b) == TURB_OK && memcmp(a, b, 16 * sizeof *a) != 0,
          "another seed differs");
    CHECK(turb_gaussian_noise(ctx, 42, 7, 16, NULL) == TURB_ERR_INVALID_ARG, "NULL out");
    CHECK(turb_gaussian_noise(NULL, 42, 7, 16, b) == TURB_ERR_INVALID_ARG, "NULL ctx");

    /* Kernel override folder (turb_context_opts.kernel_dir): a missing folder
     * is a clear I/O error. */
    turb_context_opts ko;
    turb_context_opts_default(&ko);
    ko.kernel_dir = "/nonexistent-turb-kernels";
    turb_context *kctx = NULL;
    CHECK(turb_context_create_opts(&ko, &kctx) == TURB_OK, "context with kernel_dir: %s", turb_last_error());
    CHECK(turb_gaussian_noise(kctx, 42, 7, 16, b) == TURB_ERR_IO, "bad kernel_dir");
    CHECK(strstr(turb_last_error(), "/nonexistent-turb-kernels/noise.cl") != NULL, "msg: %s",
          turb_last_error());
    turb_context_destroy(kctx);
    /* A kernel that does not compile: TURB_ERR_BUILD with the log. */
    char dir[] = "/tmp/turb-badkernel-XXXXXX";
    if (mkdtemp(dir)) {
        char path[256];
        snprintf(path, sizeof path, "%s/noise.cl", dir);
        FILE *f = fopen(path, "w");
        fputs("__kernel void gaussian_noise(ulong s) { this is not C; }\n", f);
        fclose(f);
        ko.kernel_dir = dir;
        CHECK(turb_context_create_opts(&ko, &kctx) == TURB_OK, "context with kernel_dir: %s", turb_last_error());
        CHECK(turb_gaussian_noise(kctx, 42, 7, 16, b) == TURB_ERR_BUILD, "bad kernel source builds?");
        CHECK(strstr(turb_last_error(), "noise.cl") != NULL, "msg: %s", turb_last_error());
        turb_context_destroy(kctx);
        remove(path);
        rmdir(dir);
    }
    /* bad options name the field and its range */
    turb_context_opts bad;
    turb_context_opts_default(&bad);
    bad.fftw_threads = 65;
    CHECK(turb_context_create_opts(&bad, &kctx) == TURB_ERR_INVALID_ARG && kctx == NULL &&
              strstr(turb_last_error(), "fftw_threads = 65") != NULL,
          "fftw_threads 65: %s", turb_last_error());
    turb_context_opts_default(&bad);
    bad.blur_threads = -1;
    CHECK(turb_context_create_opts(&bad, &kctx) == TURB_ERR_INVALID_ARG && strstr(turb_last_error(), "blur_threads"),
          "blur_threads -1: %s", turb_last_error());
    turb_context_opts_default(&bad);
    bad.zero_copy = 2;
    CHECK(turb_context_create_opts(&bad, &kctx) == TURB_ERR_INVALID_ARG && strstr(turb_last_error(), "zero_copy"),
          "zero_copy 2: %s", turb_last_error());
    turb_context_opts_default(&bad);
    bad.fft = "cufft";
    CHECK(turb_context_create_opts(&bad, &kctx) == TURB_ERR_INVALID_ARG && strstr(turb_last_error(), "cufft"),
          "fft cufft: %s", turb_last_error());
    turb_context_opts_default(&bad);
    bad.fftw_lock = (void (*)(void *))abort;
    CHECK(turb_context_create_opts(&bad, &kctx) == TURB_ERR_INVALID_ARG && strstr(turb_last_error(), "fftw_unlock"),
          "lock without unlock: %s", turb_last_error());
    CHECK(turb_context_create_opts(NULL, NULL) == TURB_ERR_INVALID_ARG, "NULL out");
    turb_context_opts_default(NULL); /* defined: nothing */
    CHECK(turb_gaussian_noise(ctx, 42, 7, n, b) == TURB_OK && memcmp(a, b, n * sizeof *a) == 0,
          "embedded source again after override");

    /* wrapping the caller's OpenCL objects */
    void *cc, *cd, *cq;
    CHECK(turb_context_get_cl(ctx, &cc, &cd, &cq) == TURB_OK && cc && cd && cq, "get_cl");
    turb_context *wrapped = NULL;
    CHECK(turb_context_from_cl(cc, cd, cq, &wrapped) == TURB_OK, "from_cl: %s", turb_last_error());
    CHECK(turb_gaussian_noise(wrapped, 42, 7, n, b) == TURB_OK && memcmp(a, b, n * sizeof *a) == 0,
          "the wrapped context draws the same noise");
    turb_context_destroy(wrapped); /* releases only its own references */
    CHECK(turb_gaussian_noise(ctx, 42, 7, 16, b) == TURB_OK, "original context still alive");
    CHECK_INVALID(turb_context_from_cl(NULL, cd, cq, &wrapped), "cl_context");
    CHECK_INVALID(turb_context_from_cl(cc, NULL, cq, &wrapped), "cl_device");
    CHECK_INVALID(turb_context_from_cl(cc, cd, NULL, &wrapped), "cl_queue");
    CHECK_INVALID(turb_context_get_cl(NULL, &cc, &cd, &cq), "ctx");

    CHECK(strcmp(turb_version_string(), TURB_VERSION_STRING) == 0, "version string");
    CHECK(turb_version_number() == TURB_VERSION_NUMBER, "version number");
    CHECK(strcmp(turb_strerror(TURB_OK), "success") == 0, "strerror ok");
    CHECK(TURB_ERR_INVALID_ARG == 1 && TURB_ERR_INTERNAL == 11, "pinned codes");

    free(a);
    free(b);
    turb_context_destroy(ctx);
    if (failures) {
        fprintf(stderr, "%d failure(s)\n", failures);
        return 1;
    }
    printf("test_context: all passed\n");
    return 0;
}
