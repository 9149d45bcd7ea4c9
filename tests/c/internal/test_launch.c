/* The checked launch helper (libturb/src/core/launch.h) against a real kernel on the
 * device: a bad argument returns TURB_ERR_OPENCL naming the kernel and the
 * argument's index, a good launch runs, and an empty range is a no-op. Built
 * from the library's sources (the helper is internal, hidden in libturb.so). */
#include <string.h>

#include "../check.h"
#include "core/launch.h"

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no device: %s\n", turb_last_error());
        return 1;
    }
    cl_kernel k;
    CHECK(turb__kernel_create(ctx, "noise.cl", "noise_gaussian", NULL, &k) == TURB_OK, "%s", turb_last_error());
    cl_int err;
    cl_mem buf = turb__create_buffer(ctx->context, CL_MEM_WRITE_ONLY, 64 * sizeof(float), NULL, &err);
    CHECK(err == CL_SUCCESS, "buffer");
    cl_ulong seed = 1, stream = 2, n = 64;
    cl_uint wrong = 64; /* argument 2 is a ulong */
    size_t g = 2;
    turb_status st = TURB_LAUNCH(ctx->queue, k, 1, &g, TURB_ARG(seed), TURB_ARG(stream), TURB_ARG(wrong), TURB_ARG(buf));
    CHECK(st == TURB_ERR_OPENCL, "wrong argument size: status %d", (int)st);
    CHECK(strstr(turb_last_error(), "noise_gaussian") && strstr(turb_last_error(), "argument 2") &&
              strstr(turb_last_error(), "CL_INVALID_ARG_SIZE"),
          "message \"%s\" names the kernel, the argument and the error", turb_last_error());
    st = TURB_LAUNCH(ctx->queue, k, 1, &g, TURB_ARG(seed), TURB_ARG(stream), TURB_ARG(n), TURB_ARG(buf), TURB_ARG(n));
    CHECK(st == TURB_ERR_OPENCL && strstr(turb_last_error(), "argument 4") &&
              strstr(turb_last_error(), "CL_INVALID_ARG_INDEX"),
          "one argument too many: %d \"%s\"", (int)st, turb_last_error());
    st = TURB_LAUNCH(ctx->queue, k, 1, &g, TURB_ARG(seed), TURB_ARG(stream), TURB_ARG(n), TURB_ARG(buf));
    CHECK(st == TURB_OK, "good launch: %s", turb_last_error());
    float host[64], ref[64];
    clEnqueueReadBuffer(ctx->queue, buf, CL_TRUE, 0, sizeof host, host, 0, NULL, NULL);
    /* the public entry point runs the same kernel through the same helper */
    CHECK(turb_gaussian_noise(ctx, seed, stream, 64, ref) == TURB_OK, "%s", turb_last_error());
    CHECK(memcmp(host, ref, sizeof host) == 0, "launch through the helper equals turb_gaussian_noise");
    size_t zero = 0;
    CHECK(TURB_LAUNCH(ctx->queue, k, 1, &zero, TURB_ARG(seed), TURB_ARG(stream), TURB_ARG(n), TURB_ARG(buf)) == TURB_OK,
          "an empty range is a no-op");
    clReleaseMemObject(buf);
    clReleaseKernel(k);
    turb_context_destroy(ctx);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
