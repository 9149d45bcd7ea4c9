/* The one-grid synthesis pipeline (one_grid.h): exact realised covariance,
 * device upload, per-frame noise, filter, waves, inverse FFT and crop. */
#define _POSIX_C_SOURCE 200809L
#include "synthesis/one_grid.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/launch.h"
#include "synthesis/spectral.h"

static void grid_sides(const turb__method_env *env, int *My, int *Mx)
{
    int gf = env->opts->grid_factor ? env->opts->grid_factor : 2;
    *Mx = turb__smooth_size(gf * env->W);
    *My = turb__smooth_size(gf * env->H);
    /* A 1-pixel-wide image still needs a 2D grid for the 2D field statistics. */
    if (*Mx < 2) *Mx = 2;
    if (*My < 2) *My = 2;
}

void turb__one_grid_footprint(const turb__method_env *env, int *My, int *Mx, size_t *device_bytes, size_t *plan_bytes)
{
    grid_sides(env, My, Mx);
    size_t cells = (size_t)*Mx * *My;
    *device_bytes = cells * 2 * 2 * sizeof(float) + cells * 4 * sizeof(float);
    *plan_bytes = cells * 3 * 2 * sizeof(double);
}

static void spectrum_free(turb__grid_spectrum *sm)
{
    free(sm->P);
    free(sm->wk);
    free(sm->wP);
    free(sm->list);
    memset(sm, 0, sizeof *sm);
}

turb_status turb__one_grid_create(const turb__method_env *env, int paper, turb__grid_build build,
                                  const turb__corr_model *model, const turb_correlation_table *tab, void **state)
{
    turb__one_grid *g = calloc(1, sizeof *g);
    if (!g) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (plan state)");
    g->env = *env;
    g->paper = paper;
    grid_sides(env, &g->My, &g->Mx);
    turb_status st = build(g, model, tab);
    if (st != TURB_OK) {
        turb__one_grid_release(g);
        return st;
    }
    *state = g;
    return TURB_OK;
}

turb_status turb__one_grid_measure(void *state, const turb_correlation_table *tab, turb_plan_info *info, float **cov)
{
    turb__one_grid *og = state;
    const turb__grid_spectrum *sm = &og->sm;
    int Mx = og->Mx, My = og->My, W = og->env.W, H = og->env.H;
    size_t cells = (size_t)Mx * My;
    double *g = calloc(cells * 3 * 2, sizeof(double));
    size_t nl = (size_t)(2 * W - 1) * H;
    float *cv = malloc(nl * 3 * sizeof(float));
    if (!g || !cv) {
        free(g), free(cv);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (realised covariance)");
    }
    for (size_t c = 0; c < cells; ++c)
        for (int a = 0; a < 3; ++a) g[(a * cells + c) * 2] = sm->P[3 * c + a];
    turb_status st = turb__fft2_double(og->env.ctx, My, Mx, 3, g, TURB_FFT_BACKWARD);
    if (st != TURB_OK) {
        free(g), free(cv);
        return st;
    }
    /* Waves: cos(kx vx + ky vy) = cos cos - sin sin, separable tables. */
    int nw = sm->n_waves;
    double *cx = NULL, *sx = NULL, *cy = NULL, *sy = NULL;
    if (nw) {
        cx = malloc(sizeof(double) * nw * (2 * W - 1));
        sx = malloc(sizeof(double) * nw * (2 * W - 1));
        cy = malloc(sizeof(double) * nw * H);
        sy = malloc(sizeof(double) * nw * H);
        if (!cx || !sx || !cy || !sy) {
            free(g), free(cx), free(sx), free(cy), free(sy), free(cv);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (waves)");
        }
        for (int w = 0; w < nw; ++w) {
            for (int i = 0; i < 2 * W - 1; ++i) {
                double a = sm->wk[2 * w] * (i - (W - 1));
                cx[w * (2 * W - 1) + i] = cos(a), sx[w * (2 * W - 1) + i] = sin(a);
            }
            for (int i = 0; i < H; ++i) {
                double a = sm->wk[2 * w + 1] * i;
                cy[w * H + i] = cos(a), sy[w * H + i] = sin(a);
            }
        }
    }
    double *eta = malloc(sizeof(double) * (2 * W - 1)), *bp = malloc(sizeof(double) * (2 * W - 1)),
           *bq = malloc(sizeof(double) * (2 * W - 1));
    if (!eta || !bp || !bq) st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (targets)");
    double max_err = 0, var_err = 0;
    double fthd = og->env.params->f_theta_d_px;
    for (int vy = 0; vy < H && st == TURB_OK; ++vy) {
        for (int i = 0; i < 2 * W - 1; ++i) {
            int vx = i - (W - 1);
            eta[i] = sqrt((double)vx * vx + (double)vy * vy) / fthd;
        }
        st = turb_correlation_table_eval(tab, (size_t)(2 * W - 1), eta, bp, bq);
        for (int i = 0; i < 2 * W - 1 && st == TURB_OK; ++i) {
            int vx = i - (W - 1);
            size_t c = (size_t)((vy % My + My) % My) * Mx + (size_t)((vx % Mx + Mx) % Mx);
            double C[3] = {g[c * 2], g[(cells + c) * 2], g[(2 * cells + c) * 2]};
            for (int w = 0; w < nw; ++w) {
                double cw = cx[w * (2 * W - 1) + i] * cy[w * H + vy] - sx[w * (2 * W - 1) + i] * sy[w * H + vy];
                C[0] += sm->wP[3 * w] * cw, C[1] += sm->wP[3 * w + 1] * cw, C[2] += sm->wP[3 * w + 2] * cw;
            }
            float *o = cv + 3 * ((size_t)vy * (2 * W - 1) + i);
            o[0] = (float)C[0], o[1] = (float)C[1], o[2] = (float)C[2];
            double Ct[3];
            turb__target_cov(bp[i], bq[i], vx, vy, Ct);
            if (vx == 0 && vy == 0) {
                var_err = fmax(fabs(C[0] - 1), fabs(C[2] - 1));
                max_err = fmax(max_err, var_err);
                continue;
            }
            /* parallel / perpendicular components (Eqs. 24-25) */
            double r = sqrt((double)vx * vx + (double)vy * vy), ux = vx / r, uy = vy / r;
            double cpar = ux * ux * C[0] + 2 * ux * uy * C[1] + uy * uy * C[2];
            double cperp = uy * uy * C[0] - 2 * ux * uy * C[1] + ux * ux * C[2];
            double e = fmax(fabs(cpar - bp[i]), fabs(cperp - bq[i]));
            if (e > max_err) max_err = e;
        }
    }
    free(g), free(cx), free(sx), free(cy), free(sy), free(eta), free(bp), free(bq);
    if (st != TURB_OK) {
        free(cv);
        return st;
    }
    *cov = cv;
    og->measured = 1;
    og->covariance_error = info->covariance_error = max_err;
    og->variance_error = info->variance_error = var_err;
    return TURB_OK;
}

void turb__one_grid_describe(const void *state, turb_plan_info *info)
{
    const turb__one_grid *og = state;
    info->grid_height = og->My, info->grid_width = og->Mx;
    info->clipped_fraction = (double)og->sm.clipped / ((double)og->Mx * og->My);
    info->n_waves = og->sm.n_waves;
    info->alias_terms = og->sm.alias_terms;
    info->wave_lattice_side = og->sm.wave_side;
}

void turb__one_grid_report(const void *state, char *buf, size_t size)
{
    const turb__one_grid *og = state;
    int n = snprintf(buf, size, "method %s on one %dx%d grid (%s)%s", og->paper ? "paper" : "single_grid", og->My,
                     og->Mx,
                     og->paper ? "C(v) of Eqs. 32-33, Blackman feathering, Eq. 39 root"
                               : "closed-form spectrum, refined low cells as direct waves",
                     og->sm.alias_terms ? ", aliases folded" : "");
    if (og->measured && n >= 0 && (size_t)n < size)
        snprintf(buf + n, size - n,
                 "; measured exactly over all lags: covariance error %.3g, variance error %.3g; "
                 "tolerance %.3g is %s",
                 og->covariance_error, og->variance_error, og->env.opts->tolerance,
                 og->covariance_error <= og->env.opts->tolerance ? "met" : "NOT met (this method does not adapt to it)");
}

double turb__one_grid_finer(const void *state) { return 0; }

static turb_status buffer(turb_context *ctx, cl_mem *b, cl_mem_flags fl, size_t bytes, void *host, const char *what)
{
    cl_int err;
    *b = turb__create_buffer(ctx->context, fl | (host ? CL_MEM_COPY_HOST_PTR : 0), bytes, host, &err);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, what);
}

turb_status turb__one_grid_upload(void *state)
{
    turb__one_grid *og = state;
    const turb__grid_spectrum *sm = &og->sm;
    turb_context *ctx = og->env.ctx;
    size_t cells = (size_t)og->Mx * og->My;
    double s = og->env.params->sigma_px;
    double pmax = 0;
    for (size_t c = 0; c < cells; ++c) pmax = fmax(pmax, sm->P[3 * c] + sm->P[3 * c + 2]);
    /* Keep float32 normal: filter values below 1e-12 of the largest carry
     * < 1e-24 of the power and would only produce denormals in the FFT. */
    double cut = 1e-12 * sqrt(pmax);
    int per = sm->rank_one ? 2 : 4;
    turb_status st = TURB_OK;
    float *f = calloc(cells * per, sizeof(float));
    if (!f) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (filter)");
    for (size_t c = 0; c < cells; ++c) {
        double F[3];
        if (sm->rank_one) {
            turb__rank_one_factor(sm->P + 3 * c, F);
            for (int a = 0; a < 2; ++a) f[2 * c + a] = fabs(F[a]) < cut ? 0.0f : (float)(s * F[a]);
        } else {
            turb__sqrt2x2(sm->P + 3 * c, F, NULL);
            for (int a = 0; a < 3; ++a) f[4 * c + a] = fabs(F[a]) < cut ? 0.0f : (float)(s * F[a]);
        }
    }
    if (sm->rank_one) {
        /* the listed cells are written by synth_apply_filter_list after synth_apply_filter_r1 */
        size_t nl = sm->n_list > 0 ? (size_t)sm->n_list : 1;
        float *lf = calloc(nl * 4, sizeof(float));
        if (!lf) {
            free(f);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (filter)");
        }
        for (int i = 0; i < sm->n_list; ++i) {
            size_t c = sm->list[i];
            double F[3];
            turb__sqrt2x2(sm->P + 3 * c, F, NULL);
            for (int a = 0; a < 3; ++a) lf[4 * i + a] = fabs(F[a]) < cut ? 0.0f : (float)(s * F[a]);
            f[2 * c] = f[2 * c + 1] = 0;
        }
        unsigned zero = 0;
        st = buffer(ctx, &og->list_idx, CL_MEM_READ_ONLY, nl * sizeof(unsigned), sm->n_list ? sm->list : &zero,
                    "clCreateBuffer (listed cells)");
        if (st == TURB_OK)
            st = buffer(ctx, &og->list_filt, CL_MEM_READ_ONLY, nl * 4 * sizeof(float), lf,
                        "clCreateBuffer (listed cells)");
        free(lf);
        if (st != TURB_OK) {
            free(f);
            return st;
        }
    }
    st = buffer(ctx, &og->filt, CL_MEM_READ_ONLY, cells * per * sizeof(float), f, "clCreateBuffer (filter)");
    free(f);
    if (st == TURB_OK) st = buffer(ctx, &og->ex, CL_MEM_READ_WRITE, cells * 2 * sizeof(float), NULL, "clCreateBuffer (field x)");
    if (st == TURB_OK) st = buffer(ctx, &og->ey, CL_MEM_READ_WRITE, cells * 2 * sizeof(float), NULL, "clCreateBuffer (field y)");
    if (st != TURB_OK) return st;
    int nw = sm->n_waves;
    size_t nwb = nw > 0 ? (size_t)nw : 1;
    int W = og->env.W, H = og->env.H;
    float *wf = calloc(nwb * 4, sizeof(float));
    float *tx = calloc(nwb * W * 2, sizeof(float)), *ty = calloc(nwb * H * 2, sizeof(float));
    if (!wf || !tx || !ty) {
        free(wf), free(tx), free(ty);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (waves)");
    }
    int side = sm->wave_side;
    for (int w = 0; w < nw; ++w) {
        double F[3];
        turb__sqrt2x2(sm->wP + 3 * w, F, NULL);
        for (int a = 0; a < 3; ++a) wf[4 * w + a] = (float)(s * F[a]);
    }
    /* the lattice's distinct kx (columns b) and ky (rows a) */
    for (int b = 0; b < side; ++b)
        for (int x = 0; x < W; ++x) {
            double ph = sm->wk[2 * b] * x;
            tx[2 * ((size_t)b * W + x)] = (float)cos(ph), tx[2 * ((size_t)b * W + x) + 1] = (float)sin(ph);
        }
    for (int a = 0; a < side; ++a)
        for (int y = 0; y < H; ++y) {
            double ph = sm->wk[2 * (a * side) + 1] * y;
            ty[2 * ((size_t)y * side + a)] = (float)cos(ph), ty[2 * ((size_t)y * side + a) + 1] = (float)sin(ph);
        }
    st = buffer(ctx, &og->wfilt, CL_MEM_READ_ONLY, nwb * 4 * sizeof(float), wf, "clCreateBuffer (waves)");
    if (st == TURB_OK) st = buffer(ctx, &og->tx, CL_MEM_READ_ONLY, nwb * W * 2 * sizeof(float), tx, "clCreateBuffer (waves)");
    if (st == TURB_OK) st = buffer(ctx, &og->ty, CL_MEM_READ_ONLY, nwb * H * 2 * sizeof(float), ty, "clCreateBuffer (waves)");
    free(wf), free(tx), free(ty);
    if (st == TURB_OK)
        st = buffer(ctx, &og->coef, CL_MEM_READ_WRITE, nwb * 4 * sizeof(float), NULL, "clCreateBuffer (wave coefficients)");
    if (st == TURB_OK)
        st = buffer(ctx, &og->rc, CL_MEM_READ_WRITE, nwb * H * 4 * sizeof(float), NULL, "clCreateBuffer (wave coefficients)");
    if (st != TURB_OK) return st;

    const char *src = "noise.cl+synth.cl";
    if (sm->rank_one) {
        if ((st = turb__kernel_create(ctx, src, "synth_apply_filter_r1", NULL, &og->k_filter)) != TURB_OK) return st;
        if ((st = turb__kernel_create(ctx, src, "synth_apply_filter_list", NULL, &og->k_list)) != TURB_OK) return st;
    } else if ((st = turb__kernel_create(ctx, src, "synth_apply_filter", NULL, &og->k_filter)) != TURB_OK) {
        return st;
    }
    if ((st = turb__kernel_create(ctx, src, "synth_wave_coefficients", NULL, &og->k_coef)) != TURB_OK) return st;
    char wave_opts[64];
    snprintf(wave_opts, sizeof wave_opts, "-DTURB_WAVE_SIDE=%d", side);
    if ((st = turb__kernel_create(ctx, src, "synth_wave_rows", wave_opts, &og->k_rows)) != TURB_OK) return st;
    if ((st = turb__kernel_create(ctx, src, "synth_crop_field", wave_opts, &og->k_crop)) != TURB_OK) return st;
    return turb__fft_create(ctx, og->My, og->Mx, &og->fft);
}

turb_status turb__one_grid_synthesise_pair(void *state, uint64_t seed, int64_t pair)
{
    turb__one_grid *og = state;
    const turb__grid_spectrum *sm = &og->sm;
    cl_command_queue q = og->env.ctx->queue;
    turb__profile *prof = og->env.prof;
    turb_status st;
    cl_ulong s = seed, pr = (cl_ulong)pair;
    cl_uint cells = (cl_uint)((size_t)og->Mx * og->My);
    /* rank one: one Philox block (two complex normals) per two cells, then the
     * listed rank-two cells with their own noise blocks. Eight blocks per work-item. */
    size_t blocks = sm->rank_one ? ((size_t)cells + 1) / 2 : cells;
    size_t g1 = (blocks + 7) / 8;
    turb__profile_start(prof);
    if (sm->rank_one) {
        st = TURB_LAUNCH(q, og->k_filter, 1, &g1, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(cells), TURB_ARG(og->filt),
                         TURB_ARG(og->ex), TURB_ARG(og->ey));
    } else {
        cl_ulong first = 0;
        st = TURB_LAUNCH(q, og->k_filter, 1, &g1, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(cells), TURB_ARG(og->filt),
                         TURB_ARG(og->ex), TURB_ARG(og->ey), TURB_ARG(first));
    }
    if (st != TURB_OK) return st;
    if (sm->rank_one && sm->n_list) {
        cl_uint nl = (cl_uint)sm->n_list;
        cl_ulong first = cells;
        size_t gl = nl;
        st = TURB_LAUNCH(q, og->k_list, 1, &gl, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(first), TURB_ARG(nl),
                         TURB_ARG(og->list_idx), TURB_ARG(og->list_filt), TURB_ARG(og->ex), TURB_ARG(og->ey));
        if (st != TURB_OK) return st;
    }
    turb__profile_stage(prof, TURB_STAGE_FILTER);
    if (sm->n_waves) {
        cl_uint nw = (cl_uint)sm->n_waves;
        cl_uint first_wave = cells + (cl_uint)sm->n_list;
        size_t gw = nw;
        st = TURB_LAUNCH(q, og->k_coef, 1, &gw, TURB_ARG(s), TURB_ARG(pr), TURB_ARG(first_wave), TURB_ARG(nw),
                         TURB_ARG(og->wfilt), TURB_ARG(og->coef));
        if (st != TURB_OK) return st;
        cl_uint H = (cl_uint)og->env.H, side = (cl_uint)sm->wave_side;
        size_t g2[2] = {side, H};
        st = TURB_LAUNCH(q, og->k_rows, 2, g2, TURB_ARG(side), TURB_ARG(H), TURB_ARG(og->coef), TURB_ARG(og->ty),
                         TURB_ARG(og->rc));
        if (st != TURB_OK) return st;
        turb__profile_stage(prof, TURB_STAGE_WAVES);
    }
    if ((st = turb__fft_enqueue_backward(og->fft, og->ex)) != TURB_OK) return st;
    if ((st = turb__fft_enqueue_backward(og->fft, og->ey)) != TURB_OK) return st;
    turb__profile_stage(prof, TURB_STAGE_FFT);
    return TURB_OK;
}

turb_status turb__one_grid_enqueue_field(void *state, int parity, cl_mem out)
{
    turb__one_grid *og = state;
    cl_uint W = (cl_uint)og->env.W, H = (cl_uint)og->env.H, Mx = (cl_uint)og->Mx, par = (cl_uint)parity;
    cl_uint nw = (cl_uint)og->sm.wave_side;
    size_t g2[2] = {W, H};
    return TURB_LAUNCH(og->env.ctx->queue, og->k_crop, 2, g2, TURB_ARG(W), TURB_ARG(H), TURB_ARG(Mx), TURB_ARG(par),
                       TURB_ARG(og->ex), TURB_ARG(og->ey), TURB_ARG(nw), TURB_ARG(og->tx), TURB_ARG(og->rc),
                       TURB_ARG(out));
}

void turb__one_grid_release(void *state)
{
    turb__one_grid *og = state;
    if (!og) return;
    turb__fft_destroy(og->fft);
    cl_mem bufs[] = {og->filt, og->list_idx, og->list_filt, og->ex, og->ey, og->wfilt, og->coef, og->tx, og->ty, og->rc};
    for (size_t i = 0; i < sizeof bufs / sizeof *bufs; ++i)
        if (bufs[i]) clReleaseMemObject(bufs[i]);
    cl_kernel ks[] = {og->k_filter, og->k_list, og->k_coef, og->k_rows, og->k_crop};
    for (size_t i = 0; i < sizeof ks / sizeof *ks; ++i)
        if (ks[i]) clReleaseKernel(ks[i]);
    spectrum_free(&og->sm);
    free(og);
}
