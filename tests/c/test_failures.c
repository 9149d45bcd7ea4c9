/* Error paths by failure injection (TURB_FAIL_INJECT, see internal.h): the n-th
 * device buffer allocation, or the n-th FFT planning (a clFFT bake or an FFTW
 * plan), fails, for every n that the whole workload reaches (context, exact
 * and paper plans, field, render, stream). Each run is a forked child so that the injection counter
 * starts from zero; the child checks that
 *   - the failing call returns the right code with a message naming the call,
 *   - the same call retried (the injection is spent) succeeds: nothing was
 *     left half-initialised,
 *   - everything is destroyed; under the ASan build LeakSanitizer then reports
 *     any allocation the error path forgot, which fails the child.
 * The parent stops when a child no longer meets an injected failure. */
#define _POSIX_C_SOURCE 200809L
#include "turb.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

enum { CHILD_NO_FAILURE = 0, CHILD_HIT = 10, CHILD_BAD = 20 };

static int hit; /* the injected failure was met (and handled) */

/* The FFT backend serving c ("" before the context exists). */
static const char *fft_of(const turb_context *c) { return c ? turb_context_fft(c) : ""; }

/* Run one call; if it fails, it must fail as `site` does and succeed on retry.
 * An injected "fft" failure in the host (FFTW) backend's planning is not an
 * error: the context falls back to clFFT and the call succeeds (fft.c); the
 * child sees the backend change. */
#define TRY(site, call)                                                                                       \
    do {                                                                                                      \
        const char *be_ = fft_of(ctx);                                                                        \
        turb_status st_ = (call);                                                                             \
        if (st_ == TURB_OK && *be_ && strcmp(be_, fft_of(ctx)) != 0) {                                       \
            if (hit || strcmp(site, "fft") || strcmp(be_, "FFTW") || strcmp(fft_of(ctx), "clFFT")) {          \
                fprintf(stderr, "child %s: %s: FFT backend %s -> %s\n", site, #call, be_, fft_of(ctx));       \
                _exit(CHILD_BAD);                                                                             \
            }                                                                                                 \
            hit = 1;                                                                                          \
        }                                                                                                     \
        if (st_ != TURB_OK) {                                                                                 \
            const char *m_ = turb_last_error();                                                               \
            int ok_ = !strcmp(site, "buffer")                                                                 \
                          ? ((st_ == TURB_ERR_OPENCL || st_ == TURB_ERR_TOO_LARGE) &&                        \
                             (strstr(m_, "clCreateBuffer") || strstr(m_, "device memory") ||                  \
                              strstr(m_, "ALLOCATION")))                                                      \
                          : (st_ == TURB_ERR_FFT && strstr(m_, "clFFT"));                                    \
            if (!ok_ || hit) {                                                                                \
                fprintf(stderr, "child %s: %s -> %d (%s)%s\n", site, #call, (int)st_, m_,                     \
                        hit ? " after the injection was spent" : "");                                         \
                _exit(CHILD_BAD);                                                                             \
            }                                                                                                 \
            hit = 1;                                                                                          \
            st_ = (call);                                                                                     \
            if (st_ != TURB_OK) {                                                                             \
                fprintf(stderr, "child %s: retry of %s failed: %s\n", site, #call, turb_last_error());        \
                _exit(CHILD_BAD);                                                                             \
            }                                                                                                 \
        }                                                                                                     \
    } while (0)

static int sink_count;
static int count_sink(void *user, int64_t index, const float *frame, int h, int w, int c)
{
    (void)user, (void)index, (void)frame, (void)h, (void)w, (void)c;
    ++sink_count;
    return 0;
}

static int all_finite(const float *a, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

static void workload(const char *site)
{
    turb_context *ctx = NULL;
    TRY(site, turb_context_create(NULL, &ctx));
    turb_params p;
    turb_params_preset("fig10", &p);
    const int H = 24, W = 40, C = 3;
    float *field = malloc(sizeof(float) * H * W * 2), *img = malloc(sizeof(float) * H * W * C),
          *out = malloc(sizeof(float) * H * W * C);
    for (int i = 0; i < H * W * C; ++i) img[i] = (float)(i % 17) / 16.0f;
    for (int m = 0; m < 2; ++m) {
        turb_opts o;
        turb_opts_default(&o);
        o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
        o.method = m ? TURB_METHOD_PAPER : TURB_METHOD_EXACT;
        turb_plan *plan = NULL;
        TRY(site, turb_plan_create(ctx, &p, H, W, &o, &plan));
        TRY(site, turb_plan_field(plan, 1, 3, field));
        TRY(site, turb_plan_render(plan, 1, 4, C, img, TURB_WARP_SCATTER, out));
        TRY(site, turb_plan_render(plan, 1, 5, C, img, TURB_WARP_GATHER, out));
        sink_count = 0;
        TRY(site, turb_plan_stream(plan, 1, 0, 3, C, img, TURB_WARP_SCATTER, count_sink, NULL));
        if (!all_finite(field, (size_t)H * W * 2) || !all_finite(out, (size_t)H * W * C) || sink_count < 3) {
            fprintf(stderr, "child %s: non-finite output or short stream (%d)\n", site, sink_count);
            _exit(CHILD_BAD);
        }
        turb_plan_destroy(plan);
    }
    TRY(site, turb_warp(ctx, H, W, C, img, field, TURB_WARP_SCATTER, out));
    free(field), free(img), free(out);
    turb_context_destroy(ctx);
}

int main(void)
{
    const char *sites[] = {"buffer", "fft"};
    int failures = 0;
    for (int s = 0; s < 2; ++s) {
        int n = 1, hits = 0;
        for (; n < 400; ++n) {
            fflush(NULL);
            pid_t pid = fork();
            if (pid < 0) {
                perror("fork");
                return 1;
            }
            if (pid == 0) {
                char spec[64];
                snprintf(spec, sizeof spec, "%s:%d", sites[s], n);
                setenv("TURB_FAIL_INJECT", spec, 1);
                hit = 0;
                workload(sites[s]);
                exit(hit ? CHILD_HIT : CHILD_NO_FAILURE); /* exit(): LeakSanitizer runs */
            }
            int status = 0;
            waitpid(pid, &status, 0);
            if (WIFSIGNALED(status)) {
                fprintf(stderr, "FAIL %s:%d: child killed by signal %d\n", sites[s], n, WTERMSIG(status));
                ++failures;
                continue;
            }
            int code = WEXITSTATUS(status);
            if (code == CHILD_NO_FAILURE) break;
            if (code == CHILD_HIT) {
                ++hits;
                continue;
            }
            fprintf(stderr, "FAIL %s:%d: child exit code %d\n", sites[s], n, code);
            ++failures;
        }
        printf("%s: %d injection points reached, all handled (%d failures)\n", sites[s], hits, failures);
        if (hits == 0) {
            fprintf(stderr, "FAIL %s: no injection point reached (is TURB_FAIL_INJECT wired?)\n", sites[s]);
            ++failures;
        }
    }
    if (failures) {
        printf("test_failures: %d failure(s)\n", failures);
        return 1;
    }
    printf("test_failures: all passed\n");
    return 0;
}
