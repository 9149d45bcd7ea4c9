/* Short-exposure blur of rendered frames (blur.c): the planner's choice and the
 * per-frame Fourier-domain filter. Declarations shared with plan.c / render.c. */
#ifndef TURB_BLUR_H
#define TURB_BLUR_H

#include "core/context.h"
#include "physics/physics.h"

typedef struct turb__blur turb__blur;

/* opts->blur is a valid choice; no device work. */
turb_status turb__blur_check_opts(const turb_opts *o);
/* Resolve opts->blur (auto: from the OTF's deviation against opts->tolerance), tabulate
 * the OTF on the padded grid, build kernels and the FFT plan. Always returns a state
 * (also for none: it carries the optics and the report) or fails with nothing made. */
turb_status turb__blur_create(turb_context *ctx, const turb_params *params, int height, int width, const turb_opts *o,
                              turb__blur **out);
void turb__blur_destroy(turb__blur *b);
/* Blur `frame` (height x width x channels float32 on the device) in place; enqueued,
 * no wait (blur random: its PSFs for (seed, index) are made on the host first). A no-op
 * for blur none (and b == NULL). */
turb_status turb__blur_enqueue(turb__blur *b, uint64_t seed, int64_t index, cl_mem frame, int channels);
/* The random blur's state (NULL unless the plan's blur is random). */
struct turb__blur_random *turb__blur_random_of(const turb__blur *b);
/* The breathing field (blur random with TURB_BLUR_MODEL_FIELD; blur_field.h), NULL for other plans. */
struct turb__blur_field *turb__blur_field_of(const turb__blur *b);
/* The bytes the blur holds on the device and the host (plan_memory.c), with what its first frame
 * of `channels` channels adds: the mean blur's grid and OTF (or the DCT path's tables), the
 * breathing field's grids, the random blur's buffers (blur_random_memory.c); 0 for none. */
void turb__blur_bytes(const turb__blur *b, int channels, size_t *device, size_t *host);
/* A caller's output buffer must be readable by kernels when the plan blurs. */
turb_status turb__blur_check_buffer(const turb__blur *b, void *mem, const char *name);
/* "; optics: ...; blur ..." to append to the plan report ("" for NULL). */
const char *turb__blur_report(const turb__blur *b);
const turb_blur_info *turb__blur_info(const turb__blur *b);

#endif
