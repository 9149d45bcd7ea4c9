/* Per-pixel blend of the range planes' fields (docs/depth.md, "Rendering"):
 * alpha(x) = sum_p w_p(x) alpha_p(x), the weights w_p(x) of the pixel's range
 * (linear in log R between the two planes around it, rescaled to sigma(R)),
 * set once per depth map. The sum runs over p in order, each product rounded
 * and then added (FP_CONTRACT off: no fused multiply-add), so it is the same
 * float32 arithmetic as the host's sum over the planes. A zero weight skips its
 * plane, so planes that no pixel uses need no field. */
#pragma OPENCL FP_CONTRACT OFF

__kernel void depth_blend_planes(uint n_pixels, uint n_planes, uint plane_stride, __global const float2 *fields,
                          __global const float *w, __global float2 *out)
{
    uint i = get_global_id(0);
    if (i >= n_pixels) return;
    float2 acc = (float2)(0.0f, 0.0f);
    for (uint p = 0; p < n_planes; ++p) {
        float c = w[(size_t)p * n_pixels + i];
        if (c != 0.0f) acc = acc + c * fields[(size_t)p * plane_stride + i];
    }
    out[i] = acc;
}
