/* Per-stage frame timing (profile.h). */
#define _POSIX_C_SOURCE 200809L
#include "core/profile.h"
#include "core/env.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static const char *const STAGE_NAMES[TURB_N_STAGES] = {"noise+filter", "waves", "inverse FFT", "crop",
                                                       "warp", "readback", "blur", "sensor"};

double turb__now_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

void turb__profile_init(turb__profile *p, int on, cl_command_queue queue)
{
    memset(p, 0, sizeof *p);
    int forced = turb__env_get()->profile;
    p->on = forced >= 0 ? forced : on != 0;
    p->queue = queue;
}

void turb__profile_start(turb__profile *p)
{
    if (!p->on) return;
    clFinish(p->queue);
    p->mark = turb__now_seconds();
}

void turb__profile_stage(turb__profile *p, int stage)
{
    if (!p->on) return;
    clFinish(p->queue);
    double t = turb__now_seconds();
    p->seconds[stage] += t - p->mark;
    p->mark = t;
}

void turb__profile_print(const turb__profile *p, int H, int W, int My, int Mx)
{
    if (!p->on || p->frames <= 0) return;
    double total = 0;
    for (int i = 0; i < TURB_N_STAGES; ++i) total += p->seconds[i];
    fprintf(stderr, "libturb profile, %dx%d on a %dx%d grid, %ld frames: ms/frame", H, W, My, Mx, p->frames);
    for (int i = 0; i < TURB_N_STAGES; ++i) fprintf(stderr, " %s %.2f,", STAGE_NAMES[i], 1e3 * p->seconds[i] / p->frames);
    fprintf(stderr, " total %.2f\n", 1e3 * total / p->frames);
}
