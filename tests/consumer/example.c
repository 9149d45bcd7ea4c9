/* A C program using the installed libturb: the paper's worked example (Sec. 4.3)
 * applied to a synthetic 256x256 grey image, 4 frames written as EXR.
 *   cc example.c $(pkg-config --cflags --libs turb) -o example && ./example out_dir */
#include <turb.h>

#include <stdio.h>
#include <stdlib.h>

#define CHECK(call)                                                                      \
    do {                                                                                 \
        turb_status st_ = (call);                                                        \
        if (st_ != TURB_OK) {                                                            \
            fprintf(stderr, "%s failed: %s: %s\n", #call, turb_strerror(st_), turb_last_error()); \
            return 1;                                                                    \
        }                                                                                \
    } while (0)

typedef struct {
    const char *dir;
    int written;
} sink_state;

static int write_frame(void *user, int64_t index, const float *frame, int h, int w, int c)
{
    sink_state *s = user;
    char path[1024];
    snprintf(path, sizeof path, "%s/frame_%04lld.exr", s->dir, (long long)index);
    if (turb_write_exr(path, h, w, c, frame, NULL, TURB_EXR_HALF, TURB_EXR_ZIP) != TURB_OK) return 1;
    s->written++;
    return 0;
}

int main(int argc, char **argv)
{
    const char *dir = argc > 1 ? argv[1] : ".";
    printf("libturb %s\n", turb_version_string());
    turb_params p;
    CHECK(turb_params_preset("fig10", &p));
    printf("sigma = %.3f px, f theta_D = %.3f px, rho = %.2f\n", p.sigma_px, p.f_theta_d_px, p.rho);

    turb_context *ctx;
    CHECK(turb_context_create(NULL, &ctx));
    turb_opts opts;
    turb_opts_default(&opts);
    turb_plan *plan;
    const int H = 256, W = 256;
    CHECK(turb_plan_create(ctx, &p, H, W, &opts, &plan));
    turb_plan_info info;
    CHECK(turb_plan_info_get(plan, &info));
    printf("realised covariance error %.4f\n", info.covariance_error);

    float *image = malloc(sizeof(float) * H * W);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) image[y * W + x] = ((x / 8 + y / 8) % 2) ? 1.0f : 0.0f;
    sink_state s = {dir, 0};
    CHECK(turb_plan_stream(plan, 1234, 0, 4, 1, image, TURB_WARP_SCATTER, write_frame, &s));
    printf("wrote %d frames to %s\n", s.written, dir);
    free(image);
    turb_plan_destroy(plan);
    turb_context_destroy(ctx);
    return s.written == 4 ? 0 : 1;
}
