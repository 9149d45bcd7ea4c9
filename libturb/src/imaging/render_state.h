/* A plan's render state (render_state.c): the warp for one channel count, the
 * image on the device and two frame buffers. Knows nothing of the plan. */
#ifndef TURB_RENDER_STATE_H
#define TURB_RENDER_STATE_H

#include "core/context.h"

struct turb__warp;

typedef struct {
    struct turb__warp *warp;
    int channels;
    cl_mem dev_image, dev_out[2];
    float *host_image; /* what dev_image holds */
    int have_image;
    unsigned long generation; /* counts changes of the buffers or the image on the device */
} turb__render_state;

/* Warp state and frame buffers for this channel count, all or nothing: on a
 * failure everything made so far is released, so the next call starts over. */
turb_status turb__render_state_ensure(turb__render_state *r, turb_context *ctx, int H, int W, int channels);
/* ensure, then the image on the device: re-uploaded only when the caller passes
 * different contents (compared on the host; scanned for NaN/Inf then). */
turb_status turb__render_state_prepare(turb__render_state *r, turb_context *ctx, int H, int W, int channels,
                                       const float *image);
void turb__render_state_release(turb__render_state *r);

#endif
