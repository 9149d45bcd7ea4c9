/* Exposure time (libturb/src/exposure.c, docs/exposure.md): a frame is the mean of
 * its sub-frames' warped images, summed in place and scaled once by 1/K with the
 * last sub-frame. */
__kernel void exposure_accumulate(__global float *acc, __global const float *sub, const uint n, const float scale)
{
    const uint i = (uint)get_global_id(0);
    if (i < n) acc[i] = (acc[i] + sub[i]) * scale;
}
