/* Method single_grid: the closed-form spectrum S(|k|) khat khat^T on one
 * (grid_factor U) periodic grid, aliases folded, the cells near k = 0
 * integrated, and the lowest cells refined into ns x ns sub-cell waves
 * synthesised directly on the image (errors 0.008-0.015 at the default 2U
 * grid; the simpler method the two-scale one replaced). */
#include <stdlib.h>

#include "synthesis/one_grid.h"
#include "synthesis/spectral.h"

static turb_status build(turb__one_grid *og, const turb__corr_model *model, const turb_correlation_table *tab)
{
    turb__grid_spectrum *sm = &og->sm;
    int Mx = og->Mx, My = og->My;
    size_t cells = (size_t)Mx * My;
    double fthd = og->env.params->f_theta_d_px;
    double dkx = TURB_TWO_PI / Mx, dky = TURB_TWO_PI / My;
    int R = og->env.opts->refine_cells, ns = og->env.opts->refine_sub;
    double tol = og->env.opts->tolerance;

    /* Aliases: the pixel grid folds S(k + 2 pi n) onto k. Fold every alias
     * whose frequencies carry more than tol/100 of the variance. */
    turb__s_table t;
    double k_far = 200.0 / fthd > 8 * TURB_PI ? 200.0 / fthd : 8 * TURB_PI;
    double k_min = fmin(dkx, dky) / (2.0 * (ns > 0 ? ns : 1)) * 0.05;
    turb_status st = turb__s_table_build(&t, model, fthd, k_min, k_far * 1.5);
    if (st != TURB_OK) return st;
    int n_alias = turb__alias_rings(&t, fthd, tol);
    sm->alias_terms = (2 * n_alias + 1) * (2 * n_alias + 1) - 1;

    sm->P = calloc(cells * 3, sizeof(double));
    if (!sm->P) {
        turb__s_table_free(&t);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (exact spectrum)");
    }
    /* Cells near the origin carry most of the variance per cell (S ~ 1/k):
     * integrate their power instead of sampling S at their centre. */
    const int integrate_radius = 16;
    for (int iy = 0; iy < My; ++iy) {
        int jy = turb__wrap(iy, My);
        for (int ix = 0; ix < Mx; ++ix) {
            int jx = turb__wrap(ix, Mx);
            double *P = sm->P + 3 * ((size_t)iy * Mx + ix);
            int refined = R >= 0 && abs(jx) <= R && abs(jy) <= R;
            for (int ny = -n_alias; ny <= n_alias; ++ny)
                for (int nx = -n_alias; nx <= n_alias; ++nx) {
                    if (refined && nx == 0 && ny == 0) continue; /* drawn as waves */
                    double kx = jx * dkx + TURB_TWO_PI * nx, ky = jy * dky + TURB_TWO_PI * ny;
                    double k2 = kx * kx + ky * ky;
                    if (k2 == 0) continue; /* the k = 0 cell without refinement: no power */
                    if (nx == 0 && ny == 0 && abs(jx) <= integrate_radius && abs(jy) <= integrate_radius) {
                        double Pc[3];
                        turb__cell_power(&t, kx, ky, dkx / 2, dky / 2, 1, Pc);
                        P[0] += Pc[0], P[1] += Pc[1], P[2] += Pc[2];
                    } else {
                        double w = turb__s_table_eval(&t, sqrt(k2)) * dkx * dky / (TURB_TWO_PI * TURB_TWO_PI) / k2;
                        P[0] += w * kx * kx, P[1] += w * kx * ky, P[2] += w * ky * ky;
                    }
                }
        }
    }
    if (n_alias == 0) {
        /* Without aliasing P = S khat khat^T is rank one except in the
         * integrated cells, whose k khat^T spreads over the cell's angles. */
        sm->rank_one = 1;
        int r = integrate_radius;
        int ny = My < 2 * r + 1 ? My : 2 * r + 1, nx = Mx < 2 * r + 1 ? Mx : 2 * r + 1;
        sm->list = malloc(sizeof(unsigned) * (size_t)nx * ny);
        if (!sm->list) {
            turb__s_table_free(&t);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (cell list)");
        }
        for (int iy = 0; iy < My; ++iy)
            for (int ix = 0; ix < Mx; ++ix) {
                size_t c = (size_t)iy * Mx + ix;
                if (abs(turb__wrap(iy, My)) <= r && abs(turb__wrap(ix, Mx)) <= r) {
                    sm->list[sm->n_list++] = (unsigned)c;
                    continue;
                }
                double f[2], *P = sm->P + 3 * c;
                turb__rank_one_factor(P, f);
                P[0] = f[0] * f[0], P[1] = f[0] * f[1], P[2] = f[1] * f[1]; /* what is drawn */
            }
    }
    /* Refined cells: ns x ns sub-cells each, synthesised directly on the image
     * at their centre frequency with their integrated power. */
    if (R >= 0 && ns > 0) {
        int per = (2 * R + 1) * ns;
        sm->wave_side = per;
        sm->n_waves = per * per;
        sm->wk = malloc(sizeof(double) * 2 * sm->n_waves);
        sm->wP = malloc(sizeof(double) * 3 * sm->n_waves);
        if (!sm->wk || !sm->wP) {
            turb__s_table_free(&t);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (waves)");
        }
        double hx = dkx / ns / 2, hy = dky / ns / 2;
        int w = 0;
        for (int a = 0; a < per; ++a)
            for (int b = 0; b < per; ++b, ++w) {
                /* sub-cell centres, symmetric about 0 */
                double kx = (b - (per - 1) / 2.0) * 2 * hx, ky = (a - (per - 1) / 2.0) * 2 * hy;
                sm->wk[2 * w] = kx, sm->wk[2 * w + 1] = ky;
                double *P = sm->wP + 3 * w;
                if (fabs(kx) < hx * 0.5 && fabs(ky) < hy * 0.5) {
                    /* the sub-cell holding k = 0: a random constant shift */
                    double p0 = turb__origin_power(&t, fmin(hx, hy));
                    /* the sliver of a non-square sub-cell beyond the square */
                    double Pe[3] = {0, 0, 0};
                    if (hx != hy) {
                        double Pa[3];
                        double h = fmin(hx, hy), H = fmax(hx, hy);
                        if (hx > hy) {
                            turb__cell_power(&t, (h + H) / 2, 0, (H - h) / 2, hy, 2, Pa);
                        } else {
                            turb__cell_power(&t, 0, (h + H) / 2, hx, (H - h) / 2, 2, Pa);
                        }
                        for (int c = 0; c < 3; ++c) Pe[c] = 2 * Pa[c];
                        Pe[1] = 0;
                    }
                    P[0] = p0 + Pe[0], P[1] = 0, P[2] = p0 + Pe[2];
                } else {
                    turb__cell_power(&t, kx, ky, hx, hy, 2, P);
                }
            }
    }
    turb__s_table_free(&t);
    return TURB_OK;
}


static turb_status create(const turb__method_env *env, const turb__corr_model *model, const turb_correlation_table *tab,
                          double design_tol, void **state)
{
    return turb__one_grid_create(env, 0, build, model, tab, state);
}

const turb__method_ops turb__method_single_grid = {
    .name = "single_grid",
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
