/* Method paper: the recipe of Secs. 5-6 as written -- C(v) of Eqs. 32-33 on
 * the 2U lag grid, a separable Blackman window over the lag domain (Sec. 6),
 * C~ = DFT(C), the 2x2 square root of Eq. 39 with det C~ < 0 clipped, unit
 * variance (steps 7-8). The baseline the other methods are measured against. */
#include <stdlib.h>

#include "synthesis/one_grid.h"
#include "synthesis/spectral.h"

static turb_status build(turb__one_grid *og, const turb__corr_model *model, const turb_correlation_table *tab)
{
    turb__grid_spectrum *sm = &og->sm;
    int Mx = og->Mx, My = og->My;
    size_t cells = (size_t)Mx * My;
    double fthd = og->env.params->f_theta_d_px;
    double *g = calloc(cells * 3 * 2, sizeof(double));
    sm->P = malloc(cells * 3 * sizeof(double));
    double *eta = malloc(sizeof(double) * Mx), *bp = malloc(sizeof(double) * Mx), *bq = malloc(sizeof(double) * Mx);
    if (!g || !sm->P || !eta || !bp || !bq) {
        free(g), free(eta), free(bp), free(bq);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (paper spectrum)");
    }
    turb_status st = TURB_OK;
    /* Step 1 with the Sec. 6 feathering: C(v) times a separable Blackman window
     * spanning the lag domain (1 at v = 0, 0 at |v| = M/2). */
    for (int iy = 0; iy < My && st == TURB_OK; ++iy) {
        int vy = turb__wrap(iy, My);
        double wy = 0.42 + 0.5 * cos(TURB_TWO_PI * vy / My) + 0.08 * cos(2 * TURB_TWO_PI * vy / My);
        for (int ix = 0; ix < Mx; ++ix) {
            int vx = turb__wrap(ix, Mx);
            eta[ix] = sqrt((double)vx * vx + (double)vy * vy) / fthd;
        }
        st = turb_correlation_table_eval(tab, (size_t)Mx, eta, bp, bq);
        for (int ix = 0; ix < Mx && st == TURB_OK; ++ix) {
            int vx = turb__wrap(ix, Mx);
            double wx = 0.42 + 0.5 * cos(TURB_TWO_PI * vx / Mx) + 0.08 * cos(2 * TURB_TWO_PI * vx / Mx);
            double C[3];
            turb__target_cov(bp[ix], bq[ix], vx, vy, C);
            size_t c = (size_t)iy * Mx + ix;
            for (int a = 0; a < 3; ++a) g[(a * cells + c) * 2] = C[a] * wx * wy;
        }
    }
    free(eta), free(bp), free(bq);
    /* Step 2: C~ = DFT of C (real and even, so real). */
    if (st == TURB_OK) st = turb__fft2_double(og->env.ctx, My, Mx, 3, g, TURB_FFT_FORWARD);
    if (st != TURB_OK) {
        free(g);
        return st;
    }
    /* Step 3: K~ = C~^(1/2) (Eq. 39). The realised power is K~^2, which differs
     * from C~ where det C~ < 0 was clipped. Steps 7-8: unit variance. */
    double total = 0;
    for (size_t c = 0; c < cells; ++c) {
        double Ct[3] = {g[(0 * cells + c) * 2], g[(1 * cells + c) * 2], g[(2 * cells + c) * 2]}, F[3];
        turb__sqrt2x2(Ct, F, &sm->clipped);
        double *P = sm->P + 3 * c;
        P[0] = F[0] * F[0] + F[1] * F[1];
        P[1] = F[1] * (F[0] + F[2]);
        P[2] = F[1] * F[1] + F[2] * F[2];
        total += P[0] + P[2];
    }
    free(g);
    double norm = total > 0 ? 2.0 / total : 0;
    for (size_t i = 0; i < 3 * cells; ++i) sm->P[i] *= norm;
    return TURB_OK;
}


static turb_status create(const turb__method_env *env, const turb__corr_model *model, const turb_correlation_table *tab,
                          double design_tol, void **state)
{
    return turb__one_grid_create(env, 1, build, model, tab, state);
}

const turb__method_ops turb__method_paper = {
    .name = "paper",
    .footprint = turb__one_grid_footprint,
    .create = create,
    .measure = turb__one_grid_measure,
    .describe = turb__one_grid_describe,
    .report = turb__one_grid_report,
    .finer = turb__one_grid_finer,
    .upload = turb__one_grid_upload,
    .synthesise_pair = turb__one_grid_synthesise_pair,
    .enqueue_field = turb__one_grid_enqueue_field,
    .release = turb__one_grid_release,
    .flow_layers = NULL, /* no frozen flow */
    .space_time = NULL,
    .synthesise_times = NULL,
};
