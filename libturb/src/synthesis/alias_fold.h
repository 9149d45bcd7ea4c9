/* The alias fold of the pixel grid beyond its first ring, tabulated once per
 * spectrum over the continuous cell [-pi, pi]^2 (alias_fold.c). */
#ifndef TURB_ALIAS_FOLD_H
#define TURB_ALIAS_FOLD_H

#include "core/context.h"
#include "synthesis/spectral.h"

typedef struct {
    int n;         /* nodes per axis (0: no table, n_alias < 2) */
    double h, k0;  /* node spacing and first node [rad/px] */
    double *F;     /* n x n x 3 (xx, xy, yy), row = ky */
} turb__alias_far;

/* Tabulates sum_{2 <= max(|n_x|, |n_y|) <= n_alias} S(|q|) qhat qhat^T, q = k + 2 pi n,
 * (nothing for n_alias < 2). */
turb_status turb__alias_far_build(turb__alias_far *a, const turb__s_table *t, int n_alias);
/* turb__alias_far_build, reusing a table this context built from the same S table
 * (exact match: the same bits); ctx NULL: always built. */
turb_status turb__alias_far_build_cached(turb_context *ctx, turb__alias_far *a, const turb__s_table *t, int n_alias);
/* The context's copies of fold products (alias_fold.c): data of `bytes` made from S table
 * t and key (key[0] names the kind; 0 is the far table). get: 1 and a copy in out on an
 * exact match, else 0. put: keeps a copy (or nothing, when short of memory). */
#define TURB_FOLD_KEY 8
int turb__fold_cache_get(turb_context *ctx, const turb__s_table *t, const double key[TURB_FOLD_KEY], double *out,
                         size_t bytes);
void turb__fold_cache_put(turb_context *ctx, const turb__s_table *t, const double key[TURB_FOLD_KEY],
                          const double *data, size_t bytes);
/* The same sum restricted to the aliases of one temporal phase group, the n on the line
 * ax n_x + by n_y = m (docs/frozen_flow.md, "Alias phase groups"). The interpolation is
 * linear in the table, so the groups' tables add up to the whole one's up to rounding. */
turb_status turb__alias_far_build_line(turb__alias_far *a, const turb__s_table *t, int n_alias, int ax, int by, int m);
/* Adds the interpolated far sum at (kx, ky), |kx|, |ky| <= pi, to P. */
void turb__alias_far_add(const turb__alias_far *a, double kx, double ky, double P[3]);
void turb__alias_far_free(turb__alias_far *a);

#endif
