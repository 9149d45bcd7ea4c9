/* The plan options' defaults (turb.h): a leaf, used by plan.c and by the
 * modules that resolve options without a plan (blur.c's turb_blur_choose). */
#include "internal.h"

#include <string.h>

void turb_opts_default(turb_opts *o)
{
    if (!o) return;
    memset(o, 0, sizeof *o);
    o->method = TURB_METHOD_EXACT;
    o->tolerance = 1e-3;
    o->grid_factor = 0;
    o->refine_cells = 1;
    o->refine_sub = 3;
    o->measure_error = 1;
    o->geometry = TURB_GEOMETRY_PAPER; /* the derived TURB_GEOMETRY_SPHERICAL is opt-in for now (README) */
    o->profile = 0;
    o->blur = TURB_BLUR_AUTO;
    o->wind = NULL;
    o->n_wind = 0;
    o->frame_rate = 30.0;
    o->n_layers = 0;
    o->boiling = 0.0;
    turb_sensor_default(&o->sensor); /* off */
}
