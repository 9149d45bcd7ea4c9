/* Per-context cache of what a plan computes from the scene alone: the correlation
 * table its error is judged against and the correlation model its spectra come from
 * (scene_cache.c). A later plan of the same scene and size reuses them. */
#ifndef TURB_SCENE_CACHE_H
#define TURB_SCENE_CACHE_H

#include "core/context.h"
#include "physics/physics.h"

/* The table and model of (geometry, rho, profile, eta_max, table tolerance), built on a
 * miss (*model only when want_model). Release each with turb__scene_release. */
turb_status turb__scene_get(turb_context *ctx, int geometry, double rho, const double *profile, int n_profile,
                            double eta_max, double tab_tol, int want_model, turb_correlation_table **tab,
                            turb__corr_model **model);
/* The same with the Rytov near-object filter at the Fresnel number q (spherical geometry;
 * q = +inf: none, as turb__scene_get). */
turb_status turb__scene_get_q(turb_context *ctx, int geometry, double rho, double q, const double *profile,
                              int n_profile, double eta_max, double tab_tol, int want_model,
                              turb_correlation_table **tab, turb__corr_model **model);
void turb__scene_release(turb_context *ctx, turb_correlation_table *tab, turb__corr_model *model);

#endif
