/* Writes raw float32 fields and rendered frames of the fig10 scene for the
 * reproducibility tests (tests/python/test_reproducibility.py):
 *   frames OUT H W SEED METHOD(0 exact, 1 paper) INDEX...
 * OUT gets, per index, the H x W x 2 field, then the H x W x 3 frame of the
 * image img[y][x][c] = ((x / 5 + y / 3 + c) % 4) / 3 rendered with scatter, then
 * the same with gather. */
#include <turb.h>

#include <stdio.h>
#include <stdlib.h>

int main(int argc, char **argv)
{
    if (argc < 7) {
        fprintf(stderr, "usage: frames OUT H W SEED METHOD INDEX...\n");
        return 2;
    }
    int H = atoi(argv[2]), W = atoi(argv[3]);
    unsigned long long seed = strtoull(argv[4], NULL, 10);
    turb_params p;
    turb_context *ctx;
    turb_plan *plan;
    turb_opts o;
    turb_opts_default(&o);
    o.method = (turb_method)atoi(argv[5]);
    o.measure_error = 0;
    if (turb_params_preset("fig10", &p) || turb_context_create(NULL, &ctx) ||
        turb_plan_create(ctx, &p, H, W, &o, &plan)) {
        fprintf(stderr, "%s\n", turb_last_error());
        return 1;
    }
    float *field = malloc(sizeof(float) * H * W * 2), *img = malloc(sizeof(float) * H * W * 3),
          *out = malloc(sizeof(float) * H * W * 3);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            for (int c = 0; c < 3; ++c) img[(y * W + x) * 3 + c] = (float)((x / 5 + y / 3 + c) % 4) / 3.0f;
    FILE *f = fopen(argv[1], "wb");
    if (!f) return 1;
    for (int a = 6; a < argc; ++a) {
        long long idx = atoll(argv[a]);
        if (turb_plan_field(plan, seed, idx, field)) return 1;
        fwrite(field, sizeof(float), (size_t)H * W * 2, f);
        for (int m = 0; m < 2; ++m) {
            if (turb_plan_render(plan, seed, idx, 3, img, (turb_warp_method)m, out)) return 1;
            fwrite(out, sizeof(float), (size_t)H * W * 3, f);
        }
    }
    fclose(f);
    turb_plan_destroy(plan);
    turb_context_destroy(ctx);
    free(field), free(img), free(out);
    return 0;
}
