/* The plan options' defaults (turb.h): a leaf, used by plan.c and by the
 * modules that resolve options without a plan (blur.c's turb_blur_choose). */
#include "core/context.h"

#include <string.h>

/* The sensor's defaults (docs/sensor.md): off; when enabled, a 10-bit camera whose full well
 * is white. */
void turb_sensor_default(turb_sensor *s)
{
    if (!s) return;
    *s = (turb_sensor){
        .enabled = 0,
        .electrons_per_unit = 10000.0,
        .full_well = 10000.0,
        .gain = 10000.0 / 1023.0,
        .read_noise = 2.0,
        .dark_current = 0.0,
        .exposure_time = 1.0 / 30.0,
        .adc_bits = 10,
        .black_level = 0.0,
        .tone = TURB_TONE_LINEAR,
        .gamma = 2.2,
    };
}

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
    o->geometry = TURB_GEOMETRY_SPHERICAL; /* derived (docs/geometry.md); TURB_GEOMETRY_PAPER = Eq. (12) as printed */
    o->profile = 0;
    o->blur = TURB_BLUR_AUTO;
    o->wind = NULL;
    o->n_wind = 0;
    o->frame_rate = 30.0;
    o->n_layers = 0;
    o->boiling = 0.0;
    o->max_memory = 0; /* no limit beyond the device's and the machine's */
    o->blur_model = TURB_BLUR_MODEL_AUTO; /* blur random: the breathing field in the sub-pixel regime (blur_field.c) */
    turb_sensor_default(&o->sensor); /* off */
}
