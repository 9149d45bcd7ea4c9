/* Plan lifetimes (turb.h, turb_plan_destroy) and frame-index ranges:
 *   - turb_plan_destroy from another thread while turb_plan_stream runs stops the
 *     stream after the frame being delivered and returns only once it has returned
 *     (no use after free: run under ASan, many repetitions, a random moment each);
 *   - turb_plan_destroy from inside the sink stops the stream and the stream frees
 *     the plan as it returns (ASan reports a leak or a use after free otherwise);
 *   - a stream whose last frame start + count - 1 would pass INT64_MAX is refused
 *     before any frame, with the range in the message; the last representable
 *     frame range is accepted. */
#define _POSIX_C_SOURCE 200809L
#include "turb.h"
#include "check.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

enum { H = 24, W = 32, C = 2, REPEATS = 40 };

typedef struct {
    atomic_int delivered;
    atomic_int sink_sleep_us;
    turb_plan *destroy_in_sink; /* destroy this plan from inside the sink at frame 2 */
    int64_t last;
} state;

static void sleep_us(int us)
{
    struct timespec t = {us / 1000000, (long)(us % 1000000) * 1000};
    nanosleep(&t, NULL);
}

static int sink(void *user, int64_t index, const float *frame, int h, int w, int c)
{
    state *s = user;
    (void)frame, (void)h, (void)w, (void)c;
    s->last = index;
    atomic_fetch_add(&s->delivered, 1);
    if (s->destroy_in_sink && atomic_load(&s->delivered) == 2) {
        turb_plan_destroy(s->destroy_in_sink);
        s->destroy_in_sink = NULL; /* the plan must not be used after the call */
        return 0;
    }
    int us = atomic_load(&s->sink_sleep_us);
    if (us) sleep_us(us);
    return 0;
}

typedef struct {
    turb_plan *plan;
    const float *img;
    state s;
    turb_status st;
    char msg[512];
} job;

static void *run_stream(void *arg)
{
    job *j = arg;
    j->st = turb_plan_stream(j->plan, 3, 0, 1000000, C, j->img, TURB_WARP_SCATTER, sink, &j->s);
    snprintf(j->msg, sizeof j->msg, "%s", turb_last_error());
    return NULL;
}

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) return 1;
    turb_params p;
    turb_params_preset("fig10", &p);
    turb_opts o;
    turb_opts_default(&o);
    o.geometry = TURB_GEOMETRY_PAPER; /* the tests below were written for Eq. (12) as printed */
    o.blur = TURB_BLUR_NONE;
    o.measure_error = 0;
    float *img = malloc(sizeof(float) * H * W * C);
    for (int i = 0; i < H * W * C; ++i) img[i] = (float)(i % 17) / 16.0f;
    srand(12345);

    /* destroy from another thread while the stream runs, at a random moment */
    for (int r = 0; r < REPEATS; ++r) {
        job j = {.img = img};
        atomic_init(&j.s.delivered, 0);
        atomic_init(&j.s.sink_sleep_us, r % 3 == 0 ? 0 : 200);
        CHECK(turb_plan_create(ctx, &p, H, W, &o, &j.plan) == TURB_OK, "plan: %s", turb_last_error());
        pthread_t t;
        pthread_create(&t, NULL, run_stream, &j);
        while (atomic_load(&j.s.delivered) < 1 + r % 4) sleep_us(50);
        sleep_us(rand() % 500);
        turb_plan_destroy(j.plan); /* must stop the stream, wait for it, then free */
        int after = atomic_load(&j.s.delivered);
        sleep_us(2000);
        CHECK(atomic_load(&j.s.delivered) == after, "repeat %d: frames delivered after turb_plan_destroy returned", r);
        pthread_join(t, NULL);
        CHECK(j.st == TURB_ERR_INVALID_ARG, "repeat %d: stream status %d after destroy, expected INVALID_ARG", r,
              (int)j.st);
        CHECK(strstr(j.msg, "turb_plan_destroy") != NULL, "repeat %d: message \"%s\" does not say why", r, j.msg);
    }

    /* destroy from inside the sink: the stream stops and frees the plan on return */
    {
        turb_plan *plan;
        CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "plan: %s", turb_last_error());
        state s = {.destroy_in_sink = plan};
        atomic_init(&s.delivered, 0);
        atomic_init(&s.sink_sleep_us, 0);
        turb_status st = turb_plan_stream(plan, 3, 0, 50, C, img, TURB_WARP_SCATTER, sink, &s);
        CHECK(st == TURB_ERR_INVALID_ARG, "stream destroyed from its sink: status %d", (int)st);
        CHECK(atomic_load(&s.delivered) == 2, "stream went on after a destroy in its sink: %d frames",
              atomic_load(&s.delivered));
    }

    /* frame ranges whose last index would wrap past INT64_MAX */
    {
        turb_plan *plan;
        CHECK(turb_plan_create(ctx, &p, H, W, &o, &plan) == TURB_OK, "plan: %s", turb_last_error());
        state s = {0};
        atomic_init(&s.delivered, 0);
        atomic_init(&s.sink_sleep_us, 0);
        CHECK_INVALID(turb_plan_stream(plan, 0, INT64_MAX - 1, 3, C, img, TURB_WARP_SCATTER, sink, &s), "INT64_MAX");
        CHECK(strstr(turb_last_error(), "count <= 2") != NULL, "message \"%s\" does not give the range",
              turb_last_error());
        CHECK_INVALID(turb_plan_stream(plan, 0, INT64_MAX, 2, C, img, TURB_WARP_SCATTER, sink, &s), "count");
        CHECK_INVALID(turb_plan_stream(plan, 0, 2, INT64_MAX, C, img, TURB_WARP_SCATTER, sink, &s), "start");
        CHECK(atomic_load(&s.delivered) == 0, "a refused range delivered %d frames", atomic_load(&s.delivered));
        /* the last representable range is accepted and delivered in order */
        CHECK(turb_plan_stream(plan, 0, INT64_MAX - 1, 2, C, img, TURB_WARP_SCATTER, sink, &s) == TURB_OK,
              "stream up to INT64_MAX: %s", turb_last_error());
        CHECK(atomic_load(&s.delivered) == 2 && s.last == INT64_MAX, "delivered %d, last %lld",
              atomic_load(&s.delivered), (long long)s.last);
        turb_plan_destroy(plan);
    }
    turb_plan_destroy(NULL);
    free(img);
    turb_context_destroy(ctx);
    printf("test_lifetime: %d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
