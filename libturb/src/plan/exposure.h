/* Frames with an exposure time (exposure.c, docs/exposure.md): the sub-frames the
 * planner places over [t, t + E] frames, each field's warp of the image summed on
 * the device into the frame, the blur once per frame (by the caller). */
#ifndef TURB_EXPOSURE_H
#define TURB_EXPOSURE_H

#include "core/context.h"

struct turb_plan;

/* Sub-frames per frame are capped: beyond, the report gives the step reached. */
#define TURB_EXPOSURE_MAX_SUBFRAMES 512
/* Exposed frames end before frame 2^40: their sub-frame times keep 2^-12 frame. */
#define TURB_EXPOSURE_MAX_FRAME ((int64_t)1 << 40)
/* Default largest rms change of the displacement between sub-frames [px]. */
#define TURB_EXPOSURE_STEP_DEFAULT 0.5
/* Sub-frames per screen life at least: the crossfade's weights cos, sin(pi u / 2)
 * change over a life T, sampled at T / 8 or finer. */
#define TURB_EXPOSURE_PER_LIFE 8

typedef struct turb__exposure turb__exposure;

/* opts.exposure, opts.exposure_step against the other options. */
turb_status turb__exposure_check_opts(const turb_opts *o);
/* NULL (and TURB_OK) when opts.exposure is 0. Fills the plan's info fields and
 * report text. After the method's upload. */
turb_status turb__exposure_create(struct turb_plan *pl, turb__exposure **out);
void turb__exposure_destroy(turb__exposure *x);
/* 1 when frame t is the instantaneous frame (no exposure, or a still atmosphere). */
int turb__exposure_instant(const turb__exposure *x);
/* Sub-frames K and the exposure E [frames]: the sub-frame times of frame t are t + (k + 1/2) E / K. */
void turb__exposure_subframes(const turb__exposure *x, int *K, double *E);
/* Enqueue the sub-frames' fields and warps of frame `index` summed into `frame`
 * (the mean); no blur, no wait. image, frame: H x W x channels floats. */
turb_status turb__exposure_enqueue(struct turb_plan *pl, uint64_t seed, int64_t index, cl_mem image,
                                   turb_warp_method method, int channels, cl_mem frame);
const char *turb__exposure_report(const turb__exposure *x);

#endif
