/* Thread safety as documented in turb.h: plans created and used from several
 * threads at once on one shared context, and one plan shared by several
 * threads (calls serialise). Every frame drawn concurrently must be
 * bit-identical to the same frame drawn serially. */
#define _POSIX_C_SOURCE 200809L
#include "turb.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"

#define NT 4
#define H 40
#define W 56
#define FRAMES 6

static turb_context *ctx;
static turb_params params;
static float serial[FRAMES][H * W * 2];

typedef struct {
    turb_plan *plan; /* shared plan, or NULL: create one */
    int id, bad;
    char msg[256];
} job;

static void *run(void *arg)
{
    job *j = arg;
    turb_plan *plan = j->plan;
    turb_opts o;
    turb_opts_default(&o); /* the default geometry, as the serial plan's (NULL options) */
    o.method = j->id % 2 ? TURB_METHOD_PAPER : TURB_METHOD_EXACT;
    if (!plan && turb_plan_create(ctx, &params, H, W, j->plan ? NULL : &o, &plan) != TURB_OK) {
        snprintf(j->msg, sizeof j->msg, "create: %s", turb_last_error());
        j->bad = 1;
        return NULL;
    }
    float *f = malloc(sizeof(float) * H * W * 2);
    for (int r = 0; r < 3; ++r)
        for (int i = 0; i < FRAMES; ++i) {
            int idx = (i * 5 + j->id + r) % FRAMES; /* different orders per thread */
            if (turb_plan_field(plan, 11, idx, f) != TURB_OK) {
                snprintf(j->msg, sizeof j->msg, "field: %s", turb_last_error());
                j->bad = 1;
            } else if ((j->plan || o.method == TURB_METHOD_EXACT) &&
                       memcmp(f, serial[idx], sizeof serial[idx]) != 0) {
                snprintf(j->msg, sizeof j->msg, "thread %d frame %d differs from the serial one", j->id, idx);
                j->bad = 1;
            }
        }
    free(f);
    if (!j->plan) turb_plan_destroy(plan);
    return NULL;
}

int main(void)
{
    CHECK(turb_context_create(NULL, &ctx) == TURB_OK, "context: %s", turb_last_error());
    turb_params_preset("fig10", &params);
    turb_plan *shared;
    CHECK(turb_plan_create(ctx, &params, H, W, NULL, &shared) == TURB_OK, "plan: %s", turb_last_error());
    for (int i = 0; i < FRAMES; ++i) CHECK(turb_plan_field(shared, 11, i, serial[i]) == TURB_OK, "serial %d", i);

    /* separate plans (exact and paper) created and used concurrently */
    pthread_t th[NT];
    job jobs[NT];
    memset(jobs, 0, sizeof jobs);
    for (int t = 0; t < NT; ++t) {
        jobs[t].id = t;
        pthread_create(&th[t], NULL, run, &jobs[t]);
    }
    for (int t = 0; t < NT; ++t) {
        pthread_join(th[t], NULL);
        CHECK(!jobs[t].bad, "separate plans: %s", jobs[t].msg);
    }
    /* one plan shared by all threads */
    memset(jobs, 0, sizeof jobs);
    for (int t = 0; t < NT; ++t) {
        jobs[t].id = t, jobs[t].plan = shared;
        pthread_create(&th[t], NULL, run, &jobs[t]);
    }
    for (int t = 0; t < NT; ++t) {
        pthread_join(th[t], NULL);
        CHECK(!jobs[t].bad, "shared plan: %s", jobs[t].msg);
    }
    turb_plan_destroy(shared);
    turb_context_destroy(ctx);
    if (failures) {
        printf("test_threads: %d failure(s) of %d checks\n", failures, checks);
        return 1;
    }
    printf("test_threads: all passed (%d checks)\n", checks);
    return 0;
}
