/* Folded aliases that move with their own phase (docs/frozen_flow.md, "Alias phase
 * groups"): flow_alias.c, kernels/flow_alias.cl. */
#ifndef TURB_FLOW_ALIAS_H
#define TURB_FLOW_ALIAS_H

#include "synthesis/flow.h"
#include "synthesis/spectral.h"

#define TURB_FLOW_ALIAS_MAX_PAIRS 8

typedef struct turb__flow_alias {
    int Mx, My;
    int n_pairs[TURB_FLOW_MAX_LAYERS];
    int key[TURB_FLOW_MAX_LAYERS][2]; /* the layer's shift d = lam (a, b): alias n has phase 2 pi lam (a n_x + b n_y) */
    double lam[TURB_FLOW_MAX_LAYERS];
    int m[TURB_FLOW_MAX_LAYERS][TURB_FLOW_ALIAS_MAX_PAIRS]; /* groups +-m of each pair */
    double rest[TURB_FLOW_MAX_LAYERS]; /* non-free alias power left lumped (larger of xx, yy) */
    double rest_total, tol;            /* the same over all layers, and the plan's tolerance */
    double *pw[TURB_FLOW_MAX_LAYERS];  /* group powers (xx, yy) of m = -G .. G over the cell, unit variance */
    int G[TURB_FLOW_MAX_LAYERS];
    int off_axis[TURB_FLOW_MAX_LAYERS]; /* 1: a wind along neither axis nor a diagonal, all lumped */
    double *P[TURB_FLOW_MAX_LAYERS][TURB_FLOW_ALIAS_MAX_PAIRS]; /* group +m's cell power, cells x 3 */
    int total; /* pairs over all layers */
    /* device */
    cl_mem f, s, za, zb, tab, ph; /* filters, screens [pair][2 slots] (U, V in blocks of eight cells,
                                     kernels/flow_alias.cl), noise, per-pair slots and phases */
    cl_kernel k_noise, k_screen, k_add;
    int64_t slot_epoch[TURB_FLOW_MAX_LAYERS][TURB_FLOW_ALIAS_MAX_PAIRS][2];
    uint64_t slot_seed[TURB_FLOW_MAX_LAYERS][TURB_FLOW_ALIAS_MAX_PAIRS][2];
} turb__flow_alias;

/* The groups' device buffers (filters, two slots of screens, the noise scratch) and their host
 * cell powers, in bytes; 0 when the plan took none. */
void turb__flow_alias_bytes(const turb__flow *f, size_t *device_bytes, size_t *plan_bytes);
/* Layer j: the powers of the fold's groups of equal temporal phase (boiling 0, aliases folded,
 * a wind along an axis or a diagonal). f_hi(ctx, k): the high part's S (1 - w). */
turb_status turb__flow_alias_prepare(turb__flow *f, int j, int Mx, int My, int n_alias,
                                     double (*f_hi)(const void *ctx, double k), const void *ctx);
/* After every layer's turb__flow_alias_prepare: splits as many +-m pairs off the layers'
 * f->P_hi[j] as one budget over the path needs (twice the lumped rest of all layers within
 * tol / 2). t[j], ctx[j]: layer j's S table and f_hi context. */
turb_status turb__flow_alias_split(turb__flow *f, int n_alias, const turb__s_table *const t[],
                                   double (*f_hi)(const void *ctx, double k), const void *const ctx[], double tol);
/* Adds sum over layer j's pairs of 2 sum_c P_m cos(k.l - 2 pi m lam dt) (l = v - d dt) to C. */
void turb__flow_alias_realised(const turb__flow *f, int j, double lx, double ly, int64_t dt, double *ex_re,
                               double *ex_im, double C[3]);
int turb__flow_alias_report(const turb__flow *f, char *r, size_t left);
void turb__flow_alias_free(turb__flow *f);

#endif
