/* Per-stage wall time of frames (opts.profile or TURB_PROFILE=1). Each stage
 * boundary finishes the queue, which serialises host and device: a diagnostic,
 * not for production runs. */
#ifndef TURB_PROFILE_H
#define TURB_PROFILE_H

#include "core/context.h"

enum { TURB_STAGE_FILTER, TURB_STAGE_WAVES, TURB_STAGE_FFT, TURB_STAGE_CROP, TURB_STAGE_WARP, TURB_STAGE_READ,
       TURB_STAGE_BLUR, TURB_STAGE_SENSOR, TURB_N_STAGES };

typedef struct {
    int on;
    cl_command_queue queue;
    double mark, seconds[TURB_N_STAGES];
    long frames;
} turb__profile;

/* on: the option's value; TURB_PROFILE in the environment overrides it ("0" off). */
void turb__profile_init(turb__profile *p, int on, cl_command_queue queue);
void turb__profile_start(turb__profile *p);
/* Charge the time since the last mark to `stage`. */
void turb__profile_stage(turb__profile *p, int stage);
/* Print ms per frame and stage to stderr (when on and frames were made). */
void turb__profile_print(const turb__profile *p, int H, int W, int My, int Mx);
double turb__now_seconds(void);

#endif
