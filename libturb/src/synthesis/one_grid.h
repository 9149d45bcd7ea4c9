/* The pipeline shared by the one-grid methods (paper.c, single_grid.c): a
 * real symmetric 2x2 power P(k) per cell of a periodic My x Mx grid plus an
 * optional lattice of low-frequency waves at off-grid frequencies. The
 * realised covariance is then known exactly,
 *   C(v) = sum_cells P(k) cos(k.v) + sum_waves P_w cos(k_w.v),
 * so the method measures its own error against b_par, b_perp (Eq. 31). */
#ifndef TURB_ONE_GRID_H
#define TURB_ONE_GRID_H

#include "fft/fft.h"
#include "synthesis/method.h"

typedef struct {
    double *P;      /* 3 per cell, unit variance */
    int wave_side;  /* waves lie on a wave_side^2 lattice: w = a side + b, ky from a, kx from b */
    int n_waves;
    double *wk;     /* 2 per wave */
    double *wP;     /* 3 per wave */
    int clipped;
    int alias_terms;
    /* rank_one: every cell not in `list` has P = f f^T (the curl-free field
     * without aliasing), drawn from one complex noise; `list` holds the cells
     * whose integrated power has rank two, drawn with two. */
    int rank_one;
    int n_list;
    unsigned *list;
} turb__grid_spectrum;

typedef struct {
    turb__method_env env;
    int paper; /* which method built the spectrum (reports) */
    int Mx, My;
    turb__grid_spectrum sm;
    int measured;
    double covariance_error, variance_error;
    /* device */
    cl_mem filt, list_idx, list_filt, ex, ey, wfilt, coef, tx, ty, rc;
    cl_kernel k_filter, k_list, k_coef, k_rows, k_crop;
    turb__fft *fft;
} turb__one_grid;

/* Fills og->sm: the method's spectrum on the grid og->My x og->Mx. */
typedef turb_status (*turb__grid_build)(turb__one_grid *og, const turb__corr_model *model,
                                        const turb_correlation_table *tab);
/* The ops table's create for a one-grid method: a state with the grid of side
 * grid_factor x (H, W) (2-3-5-7-smooth, >= 2) and its spectrum from build. */
turb_status turb__one_grid_create(const turb__method_env *env, int paper, turb__grid_build build,
                                  const turb__corr_model *model, const turb_correlation_table *tab, void **state);
void turb__one_grid_footprint(const turb__method_env *env, int *My, int *Mx, size_t *device_bytes, size_t *plan_bytes);
turb_status turb__one_grid_measure(void *state, const turb_correlation_table *tab, turb_plan_info *info, float **cov);
void turb__one_grid_describe(const void *state, turb_plan_info *info);
void turb__one_grid_report(const void *state, char *buf, size_t size);
double turb__one_grid_finer(const void *state);
turb_status turb__one_grid_upload(void *state);
turb_status turb__one_grid_synthesise_pair(void *state, uint64_t seed, int64_t pair);
turb_status turb__one_grid_enqueue_field(void *state, int parity, cl_mem out);
void turb__one_grid_release(void *state);

#endif
