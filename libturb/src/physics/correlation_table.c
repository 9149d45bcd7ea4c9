/* Tables of b_par, b_perp (Eq. 13) with a measured interpolation error.
 *
 * Interpolant: piecewise cubic Hermite in eta for each of b_par and b_perp, with
 * the exact derivatives at the nodes (they come from the same transform as the
 * values: b_perp' = -(2/N0) \int G s J2(eta s)/(eta s) ds, b_par' = (2/N0) \int G s
 * J1''(eta s) ds). Why Hermite: the error of a cubic Hermite cell is
 * f''''(.)/24 (x-a)^2 (x-b)^2, whose kernel peaks exactly at the midpoint, so a
 * direct evaluation at each cell midpoint measures the cell's maximum error
 * (up to the variation of f'''' across the cell), which is what we report. It is
 * also local (no global solve) and needs no end conditions.
 *
 * Grid: start from eta = 0, 1/2, 1, 2, 4, ... (b varies on the scale of eta
 * itself beyond eta ~ 1, so cells end up roughly geometric) and bisect any cell
 * whose midpoint error exceeds half the tolerance; the midpoint then becomes a
 * node, so every direct evaluation is used either as a node or as the check of
 * an accepted cell.
 */
#include "physics/physics.h"
#include "core/parallel.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define ETA_MAX_LIMIT 1e5
#define TOL_MIN 1e-10 /* the direct evaluation is good to ~1e-10; below that nothing is measurable */
#define MAX_NODES 2000000

struct turb_correlation_table {
    double rho, eta_max, max_error, c_inf;
    size_t n;        /* nodes */
    double *eta;     /* n */
    double *v;       /* n x 4: b_par, b_par', b_perp, b_perp' */
    size_t nb;       /* lookup buckets over [0, eta_max] */
    double bscale;   /* nb / eta_max */
    uint32_t *bucket; /* cell index of the cell containing each bucket's left end */
};

typedef struct {
    double eta, v[4];
} node;

static void eval_node(const turb__corr_model *m, const turb__corr_plan *pl, double eta, node *nd)
{
    nd->eta = eta;
    if (eta == 0) {
        nd->v[0] = 1, nd->v[1] = 0, nd->v[2] = 1, nd->v[3] = 0; /* b even in eta, b(0) = 1 */
        return;
    }
    turb__corr_eval4_plan(m, pl, eta, nd->v);
}

/* Cubic Hermite on [a, b]: values fa, fb and derivatives da, db, at fraction u. */
static inline double hermite(double fa, double da, double fb, double db, double h, double u)
{
    double u2 = u * u, u3 = u2 * u;
    return (2 * u3 - 3 * u2 + 1) * fa + (u3 - 2 * u2 + u) * h * da + (-2 * u3 + 3 * u2) * fb +
           (u3 - u2) * h * db;
}

static turb_status check_range(turb_correlation_table **out, double eta_max, double tolerance)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out"))) return st;
    *out = NULL;
    if (!isfinite(eta_max) || !(eta_max > 0 && eta_max <= ETA_MAX_LIMIT))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "eta_max = %g: the table range must be finite and in (0, %g]", eta_max,
                          ETA_MAX_LIMIT);
    if (!isfinite(tolerance) || !(tolerance >= TOL_MIN && tolerance <= 1.0))
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "tolerance = %g: the absolute interpolation tolerance must be in [%g, 1]",
                          tolerance, TOL_MIN);
    return TURB_OK;
}

turb_status turb_correlation_table_create(double rho, const double *profile, int n_profile,
                                          double eta_max, double tolerance,
                                          turb_correlation_table **out)
{
    return turb_correlation_table_create_geom(TURB_GEOMETRY_PAPER, rho, profile, n_profile, eta_max, tolerance,
                                              out);
}

turb_status turb_correlation_table_create_geom(turb_geometry geometry, double rho, const double *profile,
                                               int n_profile, double eta_max, double tolerance,
                                               turb_correlation_table **out)
{
    return turb__correlation_table_create_q(geometry, rho, INFINITY, profile, n_profile, eta_max, tolerance, out);
}

turb_status turb__correlation_table_create_q(turb_geometry geometry, double rho, double q, const double *profile,
                                             int n_profile, double eta_max, double tolerance,
                                             turb_correlation_table **out)
{
    turb_status st;
    if ((st = check_range(out, eta_max, tolerance))) return st;
    turb__corr_model *m;
    st = q == INFINITY ? turb__corr_model_create_ex(rho, profile, n_profile, (int)geometry, 0.0, 1.0, &m)
                       : turb__corr_model_create_rytov(rho, q, profile, n_profile, &m);
    if (st) return st;
    st = turb__correlation_table_of_model(m, rho, eta_max, tolerance, out);
    turb__corr_model_destroy(m);
    return st;
}

/* One initial cell [init[i], init[i+1]] bisected until every accepted cell meets the
 * tolerance. A cell's refinement depends on its two end nodes only, so the cells are
 * refined on their own (in parallel) and their nodes joined left to right: the same
 * nodes as refining the whole range in one pass. */
typedef struct {
    node *out; /* accepted right ends, left to right */
    size_t n;
    double max_err;
    int fail; /* 0, FAIL_NOMEM, FAIL_TOL, FAIL_NODES */
    double fail_mid, fail_err;
} cell_nodes;

enum { FAIL_NOMEM = 1, FAIL_TOL, FAIL_NODES };

typedef struct {
    const turb__corr_model *m;
    const turb__corr_plan *pl;
    const node *init; /* ni evaluated initial nodes */
    double half_tol;
    cell_nodes *cells; /* ni - 1 */
} refine_job;

static void refine_cell(void *arg, int i)
{
    const refine_job *J = arg;
    cell_nodes *c = &J->cells[i];
    size_t cap_out = 64, cap_stack = 64, ns = 0;
    node *stack = malloc(sizeof(node) * cap_stack); /* right ends of pending cells */
    c->out = malloc(sizeof(node) * cap_out);
    if (!stack || !c->out) goto nomem;
    node L = J->init[i];
    stack[ns++] = J->init[i + 1];
    while (ns > 0) {
        node R = stack[ns - 1], M;
        double h = R.eta - L.eta, mid = L.eta + 0.5 * h;
        eval_node(J->m, J->pl, mid, &M);
        double e_par = fabs(hermite(L.v[0], L.v[1], R.v[0], R.v[1], h, 0.5) - M.v[0]);
        double e_perp = fabs(hermite(L.v[2], L.v[3], R.v[2], R.v[3], h, 0.5) - M.v[2]);
        double err = e_par > e_perp ? e_par : e_perp;
        if (err > J->half_tol && h > 1e-9 * (1.0 + mid)) {
            /* split: the midpoint becomes the right end of the left half */
            if (ns == cap_stack) {
                node *p = realloc(stack, sizeof(node) * (cap_stack *= 2));
                if (!p) goto nomem;
                stack = p;
            }
            stack[ns++] = M;
            continue;
        }
        if (err > J->half_tol) {
            c->fail = FAIL_TOL, c->fail_mid = mid, c->fail_err = err;
            break;
        }
        if (err > c->max_err) c->max_err = err;
        /* accept the cell: its right end is the next node */
        if (c->n == cap_out) {
            if (c->n >= MAX_NODES) {
                c->fail = FAIL_NODES;
                break;
            }
            node *p = realloc(c->out, sizeof(node) * (cap_out *= 2));
            if (!p) goto nomem;
            c->out = p;
        }
        c->out[c->n++] = R;
        L = R;
        ns--;
    }
    free(stack);
    return;
nomem:
    free(stack);
    c->fail = FAIL_NOMEM;
}

turb_status turb__correlation_table_of_model(const turb__corr_model *m, double rho, double eta_max, double tolerance,
                                             turb_correlation_table **out)
{
    turb_status st;
    if ((st = check_range(out, eta_max, tolerance))) return st;
    turb__corr_plan *pl = NULL;
    if ((st = turb__corr_plan_create(m, eta_max, &pl))) return st;

    /* initial nodes 0, 1/2, 1, 2, 4, ..., eta_max */
    node init[80];
    int ni = 0;
    init[ni++].eta = 0;
    for (double e = 0.5; e < eta_max && ni < 78; e *= 2) init[ni++].eta = e;
    init[ni++].eta = eta_max;
    for (int i = 0; i < ni; i++) eval_node(m, pl, init[i].eta, &init[i]);
    cell_nodes cells[79] = {{0}};
    refine_job J = {m, pl, init, 0.5 * tolerance, cells};
    turb__parallel_for(ni - 1, refine_cell, &J);

    node *outn = NULL;
    turb_correlation_table *t = NULL;
    size_t n_out = 1;
    double max_err = 0;
    for (int i = 0; i < ni - 1; i++) {
        const cell_nodes *c = &cells[i];
        if (c->fail == FAIL_NOMEM) {
            st = turb__fail(TURB_ERR_NO_MEMORY, "correlation table: out of memory");
        } else if (c->fail == FAIL_TOL) {
            st = turb__fail(TURB_ERR_NUMERIC, "correlation table: tolerance %g not reached near eta = %g (error %g)",
                            tolerance, c->fail_mid, c->fail_err);
        } else if (c->fail == FAIL_NODES || (n_out += c->n) > MAX_NODES) {
            st = turb__fail(TURB_ERR_NUMERIC, "correlation table: more than %d nodes needed for tolerance %g",
                            MAX_NODES, tolerance);
        }
        if (st) goto fail;
        if (c->max_err > max_err) max_err = c->max_err;
    }
    outn = malloc(sizeof(node) * n_out);
    t = calloc(1, sizeof *t);
    if (!outn || !t) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "correlation table: out of memory");
        goto fail;
    }
    outn[0] = init[0];
    for (int i = 0, k = 1; i < ni - 1; k += (int)cells[i].n, i++)
        memcpy(outn + k, cells[i].out, sizeof(node) * cells[i].n);
    t->rho = rho;
    t->eta_max = eta_max;
    t->max_error = max_err;
    t->c_inf = turb__corr_c_inf(m);
    t->n = n_out;
    t->eta = malloc(sizeof(double) * n_out);
    t->v = malloc(sizeof(double) * 4 * n_out);
    t->nb = 4 * n_out;
    t->bucket = malloc(sizeof(uint32_t) * t->nb);
    if (!t->eta || !t->v || !t->bucket) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "correlation table: out of memory");
        goto fail;
    }
    for (size_t i = 0; i < n_out; i++) {
        t->eta[i] = outn[i].eta;
        memcpy(t->v + 4 * i, outn[i].v, sizeof outn[i].v);
    }
    t->bscale = (double)t->nb / eta_max;
    for (size_t b = 0, c = 0; b < t->nb; b++) {
        double e = (double)b / t->bscale;
        while (c + 2 < n_out && t->eta[c + 1] <= e) c++;
        t->bucket[b] = (uint32_t)c;
    }
    for (int i = 0; i < ni - 1; i++) free(cells[i].out);
    free(outn);
    turb__corr_plan_destroy(pl);
    *out = t;
    return TURB_OK;
fail:
    for (int i = 0; i < ni - 1; i++) free(cells[i].out);
    free(outn);
    turb__corr_plan_destroy(pl);
    turb_correlation_table_destroy(t);
    return st;
}

void turb_correlation_table_destroy(turb_correlation_table *t)
{
    if (!t) return;
    free(t->eta);
    free(t->v);
    free(t->bucket);
    free(t);
}

turb_status turb_correlation_table_eval(const turb_correlation_table *t, size_t n, const double *eta,
                                        double *b_par, double *b_perp)
{
    turb_status st;
    if ((st = turb__check_ptr(t, "table"))) return st;
    if (n == 0) return TURB_OK;
    if ((st = turb__check_ptr(eta, "eta")) || (st = turb__check_ptr(b_par, "b_par")) ||
        (st = turb__check_ptr(b_perp, "b_perp")))
        return st;
    for (size_t i = 0; i < n; i++) {
        double e = eta[i];
        if (!(e >= 0 && e <= t->eta_max)) /* also rejects NaN */
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "eta[%zu] = %g: outside the table range [0, %g] (build a table with a "
                              "larger eta_max)",
                              i, e, t->eta_max);
    }
    for (size_t i = 0; i < n; i++) {
        double e = eta[i];
        size_t b = (size_t)(e * t->bscale);
        if (b >= t->nb) b = t->nb - 1;
        size_t c = t->bucket[b];
        while (c + 2 < t->n && t->eta[c + 1] <= e) c++;
        const double *va = t->v + 4 * c, *vb = va + 4;
        double h = t->eta[c + 1] - t->eta[c], u = (e - t->eta[c]) / h;
        b_par[i] = hermite(va[0], va[1], vb[0], vb[1], h, u);
        b_perp[i] = hermite(va[2], va[3], vb[2], vb[3], h, u);
    }
    return TURB_OK;
}

turb_status turb_correlation_table_info_get(const turb_correlation_table *t,
                                            turb_correlation_table_info *info)
{
    turb_status st;
    if ((st = turb__check_ptr(t, "table")) || (st = turb__check_ptr(info, "info"))) return st;
    info->rho = t->rho;
    info->eta_max = t->eta_max;
    info->n_nodes = t->n;
    info->max_error = t->max_error;
    info->c_inf = t->c_inf;
    return TURB_OK;
}
