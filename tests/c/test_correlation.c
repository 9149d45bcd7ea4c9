/* Tests of the correlation functions (Eqs. 13-15), their tables and the spectrum.
 * Uses only the public API. main() returns 0 when every check passes.
 *
 * The reference table b_reference.csv is found through the environment variable
 * TURB_REFERENCE_CSV, else at TURB_SOURCE_DIR "/tests/data/b_reference.csv" (a copy of
 * shared/data/b_reference.csv, computed independently of libturb);
 * a missing file is a failure, not a skip. */
#define _POSIX_C_SOURCE 200809L
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef TURB_SOURCE_DIR
#define TURB_SOURCE_DIR "."
#endif

#define PI 3.14159265358979323846

static void test_invalid_arguments(void)
{
    double a, b, e = 1.0, k = 0.1, S;
    double nan = NAN, inf = INFINITY;
    CHECK_INVALID(turb_correlation(-1.0, 4, &a, &b), "eta");
    CHECK_INVALID(turb_correlation(nan, 4, &a, &b), "eta");
    CHECK_INVALID(turb_correlation(inf, 4, &a, &b), "eta");
    CHECK_INVALID(turb_correlation(1.0, 0.0, &a, &b), "rho");
    CHECK_INVALID(turb_correlation(1.0, -3.0, &a, &b), "rho");
    CHECK_INVALID(turb_correlation(1.0, nan, &a, &b), "rho");
    CHECK_INVALID(turb_correlation(1.0, inf, &a, &b), "rho");
    CHECK_INVALID(turb_correlation(1.0, 4, NULL, &b), "b_par");
    CHECK_INVALID(turb_correlation(1.0, 4, &a, NULL), "b_perp");
    /* the message also states the valid range */
    turb_correlation(1.0, -3.0, &a, &b);
    CHECK(strchr(turb_last_error(), '[') != NULL, "rho message gives no range: %s", turb_last_error());

    double etas[3] = {0.0, 2.0, -1.0};
    CHECK_INVALID(turb_correlation_n(4, 3, etas, &a, &b), "eta[2]");
    CHECK_INVALID(turb_correlation_n(4, 1, NULL, &a, &b), "eta");
    CHECK_INVALID(turb_correlation_n(4, 1, &e, NULL, &b), "b_par");
    CHECK_INVALID(turb_correlation_n(0.0, 1, &e, &a, &b), "rho");
    CHECK(turb_correlation_n(4, 0, NULL, NULL, NULL) == TURB_OK, "n = 0 must succeed");

    turb_correlation_table *t = (turb_correlation_table *)&t; /* must be overwritten */
    CHECK_INVALID(turb_correlation_table_create(4, NULL, 0, 10, 1e-7, NULL), "out");
    CHECK_INVALID(turb_correlation_table_create(0.0, NULL, 0, 10, 1e-7, &t), "rho");
    CHECK(t == NULL, "out not cleared on failure");
    CHECK_INVALID(turb_correlation_table_create(4, NULL, 0, 0.0, 1e-7, &t), "eta_max");
    CHECK_INVALID(turb_correlation_table_create(4, NULL, 0, -5.0, 1e-7, &t), "eta_max");
    CHECK_INVALID(turb_correlation_table_create(4, NULL, 0, nan, 1e-7, &t), "eta_max");
    CHECK_INVALID(turb_correlation_table_create(4, NULL, 0, inf, 1e-7, &t), "eta_max");
    CHECK_INVALID(turb_correlation_table_create(4, NULL, 0, 10, 0.0, &t), "tolerance");
    CHECK_INVALID(turb_correlation_table_create(4, NULL, 0, 10, -1e-7, &t), "tolerance");
    CHECK_INVALID(turb_correlation_table_create(4, NULL, 0, 10, nan, &t), "tolerance");
    double prof_ok[3] = {1, 2, 3}, prof_neg[3] = {1, -2, 3}, prof_nan[3] = {1, NAN, 3};
    double prof_zero[3] = {0, 0, 0}, prof_inf[3] = {1, INFINITY, 3};
    CHECK_INVALID(turb_correlation_table_create(4, prof_ok, 1, 10, 1e-7, &t), "n_profile");
    CHECK_INVALID(turb_correlation_table_create(4, prof_ok, 0, 10, 1e-7, &t), "n_profile");
    CHECK_INVALID(turb_correlation_table_create(4, prof_neg, 3, 10, 1e-7, &t), "profile[1]");
    CHECK_INVALID(turb_correlation_table_create(4, prof_nan, 3, 10, 1e-7, &t), "profile[1]");
    CHECK_INVALID(turb_correlation_table_create(4, prof_inf, 3, 10, 1e-7, &t), "profile[1]");
    CHECK_INVALID(turb_correlation_table_create(4, prof_zero, 3, 10, 1e-7, &t), "mean");

    CHECK(turb_correlation_table_create(4, NULL, 0, 10, 1e-6, &t) == TURB_OK, "table: %s",
          turb_last_error());
    double out_hi = 10.5, out_lo = -0.1;
    CHECK_INVALID(turb_correlation_table_eval(t, 1, &out_hi, &a, &b), "eta[0]");
    CHECK_INVALID(turb_correlation_table_eval(t, 1, &out_lo, &a, &b), "eta[0]");
    CHECK_INVALID(turb_correlation_table_eval(t, 1, &nan, &a, &b), "eta[0]");
    CHECK_INVALID(turb_correlation_table_eval(NULL, 1, &e, &a, &b), "table");
    CHECK_INVALID(turb_correlation_table_eval(t, 1, NULL, &a, &b), "eta");
    CHECK_INVALID(turb_correlation_table_eval(t, 1, &e, &a, NULL), "b_perp");
    turb_correlation_table_info info;
    CHECK_INVALID(turb_correlation_table_info_get(t, NULL), "info");
    CHECK_INVALID(turb_correlation_table_info_get(NULL, &info), "table");
    turb_correlation_table_destroy(t);
    turb_correlation_table_destroy(NULL);

    CHECK_INVALID(turb_spectrum(4, 0.0, 1, &k, &S), "f_theta_d_px");
    CHECK_INVALID(turb_spectrum(4, nan, 1, &k, &S), "f_theta_d_px");
    CHECK_INVALID(turb_spectrum(-4, 2.0, 1, &k, &S), "rho");
    double kneg = -0.1;
    CHECK_INVALID(turb_spectrum(4, 2.0, 1, &kneg, &S), "k[0]");
    CHECK_INVALID(turb_spectrum(4, 2.0, 1, &nan, &S), "k[0]");
    CHECK_INVALID(turb_spectrum(4, 2.0, 1, NULL, &S), "k");
    CHECK_INVALID(turb_spectrum(4, 2.0, 1, &k, NULL), "S");
}

static void test_zero_and_identity(void)
{
    const double rhos[] = {1.0, 4.0, 29.87, 1e4};
    for (int r = 0; r < 4; r++) {
        double a = 0, b = 0;
        CHECK(turb_correlation(0.0, rhos[r], &a, &b) == TURB_OK, "eta = 0");
        CHECK(a == 1.0 && b == 1.0, "b(0) = (%.17g, %.17g) at rho %g, expected exactly 1", a, b,
              rhos[r]);
        /* curl-free field: b_par = d(eta b_perp)/d eta (NOTES). Central differences at
         * steps h and h/2, combined by Richardson extrapolation (error O(h^4)). */
        const double etas[] = {0.5, 3.0, 8.0, 40.0, 300.0};
        double eta_n[25], bp[25], bq[25];
        for (int i = 0; i < 5; i++) {
            double h = 2e-3 * (1.0 + etas[i]);
            const double off[5] = {-h, -0.5 * h, 0.0, 0.5 * h, h};
            for (int j = 0; j < 5; j++) eta_n[5 * i + j] = etas[i] + off[j];
        }
        CHECK(turb_correlation_n(rhos[r], 25, eta_n, bp, bq) == TURB_OK, "%s", turb_last_error());
        for (int i = 0; i < 5; i++) {
            const double *e = eta_n + 5 * i, *q = bq + 5 * i;
            double d1 = (e[4] * q[4] - e[0] * q[0]) / (e[4] - e[0]);
            double d2 = (e[3] * q[3] - e[1] * q[1]) / (e[3] - e[1]);
            double d = (4 * d2 - d1) / 3;
            CHECK(fabs(d - bp[5 * i + 2]) < 1e-7,
                  "curl-free identity at rho %g eta %g: d(eta b_perp)/deta = %.12f, b_par = %.12f",
                  rhos[r], etas[i], d, bp[5 * i + 2]);
            CHECK(fabs(bp[5 * i + 2]) <= 1.0 && fabs(bq[5 * i + 2]) <= 1.0, "|b| > 1");
        }
    }
}

static FILE *open_reference(char *path, size_t n)
{
    const char *env = getenv("TURB_REFERENCE_CSV");
    if (env && *env) snprintf(path, n, "%s", env);
    else snprintf(path, n, "%s/tests/data/b_reference.csv", TURB_SOURCE_DIR);
    return fopen(path, "r");
}

static void test_reference_csv(void)
{
    char path[4096], line[512];
    FILE *f = open_reference(path, sizeof path);
    CHECK(f != NULL, "reference table %s not found (set TURB_REFERENCE_CSV)", path);
    if (!f) return;
    enum { MAXR = 1000 };
    static double rho[MAXR], eta[MAXR], rp[MAXR], rq[MAXR], a[MAXR], b[MAXR];
    int rows = 0;
    if (!fgets(line, sizeof line, f)) line[0] = 0;
    CHECK(strncmp(line, "rho,eta,b_par,b_perp", 20) == 0, "unexpected header: %s", line);
    while (rows < MAXR && fgets(line, sizeof line, f))
        if (sscanf(line, "%lf,%lf,%lf,%lf", &rho[rows], &eta[rows], &rp[rows], &rq[rows]) == 4) rows++;
    fclose(f);
    CHECK(rows >= 80, "only %d rows read from %s", rows, path);
    /* rows come grouped by rho: one turb_correlation_n per group */
    for (int i0 = 0; i0 < rows;) {
        int i1 = i0;
        while (i1 < rows && rho[i1] == rho[i0]) i1++;
        CHECK(turb_correlation_n(rho[i0], (size_t)(i1 - i0), eta + i0, a + i0, b + i0) == TURB_OK,
              "%s", turb_last_error());
        i0 = i1;
    }
    double worst = 0;
    for (int i = 0; i < rows; i++) {
        double e = fmax(fabs(a[i] - rp[i]), fabs(b[i] - rq[i]));
        if (e > worst) worst = e;
        CHECK(e < 1e-8, "rho %g eta %g: (%.12e, %.12e) vs reference (%.12e, %.12e)", rho[i], eta[i],
              a[i], b[i], rp[i], rq[i]);
    }
    /* the single-point call is the same computation */
    for (int i = 0; i < rows; i += 29) {
        double p, q;
        CHECK(turb_correlation(eta[i], rho[i], &p, &q) == TURB_OK, "%s", turb_last_error());
        CHECK(p == a[i] && q == b[i], "turb_correlation differs from turb_correlation_n at rho %g eta %g",
              rho[i], eta[i]);
    }
    printf("reference csv: %d rows, max abs error %.2e\n", rows, worst);
}

static void test_tables(void)
{
    /* the worked example (Sec. 4.3): rho = 0.4 * 4 m / (0.3 m / 5.6), 1024 px image */
    const double rho = 0.4 * 4.0 / (0.3 / 5.6), eta_max = ceil(sqrt(2.0) * 1024 / 2.009);
    turb_correlation_table *t = NULL;
    CHECK(turb_correlation_table_create(rho, NULL, 0, eta_max, 1e-7, &t) == TURB_OK, "%s",
          turb_last_error());
    if (!t) return;
    turb_correlation_table_info info;
    CHECK(turb_correlation_table_info_get(t, &info) == TURB_OK, "info");
    CHECK(info.rho == rho && info.eta_max == eta_max, "info range");
    CHECK(info.max_error <= 1e-7 && info.max_error > 0, "max_error %g", info.max_error);
    CHECK(info.n_nodes > 10 && info.n_nodes < 5000, "n_nodes %zu", info.n_nodes);
    /* eval agrees with direct evaluation within the reported error. The report is the
     * midpoint error, where the cubic Hermite error kernel peaks; the variation of
     * f'''' across a cell can move the peak by a few per cent, hence the 10 %. */
    enum { N = 400 };
    double eta[N], tp[N], tq[N], dp[N], dq[N];
    unsigned s = 12345;
    for (int i = 0; i < N; i++) {
        s = s * 1103515245u + 12345u;
        double u = (s >> 8) / 16777216.0;
        eta[i] = i < 2 ? (i == 0 ? 0.0 : eta_max) : eta_max * u * u;
    }
    CHECK(turb_correlation_table_eval(t, N, eta, tp, tq) == TURB_OK, "%s", turb_last_error());
    CHECK(turb_correlation_n(rho, N, eta, dp, dq) == TURB_OK, "%s", turb_last_error());
    double worst = 0;
    for (int i = 0; i < N; i++) worst = fmax(worst, fmax(fabs(tp[i] - dp[i]), fabs(tq[i] - dq[i])));
    CHECK(worst <= 1.1 * info.max_error + 1e-9, "table error %g > reported %g", worst, info.max_error);
    CHECK(tp[0] == 1.0 && tq[0] == 1.0, "table b(0) = %.17g %.17g", tp[0], tq[0]);
    printf("worked-example table: %zu nodes, max_error %.2e, measured at random points %.2e, "
           "c_inf %.6f\n",
           info.n_nodes, info.max_error, worst, info.c_inf);
    turb_correlation_table_destroy(t);

    /* a looser tolerance gives fewer nodes and still honours it */
    CHECK(turb_correlation_table_create(4.0, NULL, 0, 100.0, 1e-4, &t) == TURB_OK, "%s",
          turb_last_error());
    if (t) {
        turb_correlation_table_info i2;
        turb_correlation_table_info_get(t, &i2);
        CHECK(i2.max_error <= 1e-4, "max_error %g", i2.max_error);
        turb_correlation_table_destroy(t);
    }
}

static void test_profile(void)
{
    /* a profile of constant samples is the constant-Cn^2 case (Eq. 15) */
    const double eta_max = 100.0;
    double prof[7] = {3e-14, 3e-14, 3e-14, 3e-14, 3e-14, 3e-14, 3e-14};
    turb_correlation_table *tc = NULL, *tp = NULL, *tl = NULL;
    CHECK(turb_correlation_table_create(10.0, NULL, 0, eta_max, 1e-8, &tc) == TURB_OK, "%s",
          turb_last_error());
    CHECK(turb_correlation_table_create(10.0, prof, 7, eta_max, 1e-8, &tp) == TURB_OK, "%s",
          turb_last_error());
    /* Cn^2 rising towards the object (xi = 1), where Q = (1-xi)^(5/3) weighs little */
    double lin[5] = {0.0, 1.0, 2.0, 3.0, 4.0};
    CHECK(turb_correlation_table_create(10.0, lin, 5, eta_max, 1e-8, &tl) == TURB_OK, "%s",
          turb_last_error());
    if (!tc || !tp || !tl) goto done;
    /* 0, 1/2, 1, 2, ..., 64 and eta_max start every table's grid, so they are nodes,
     * where the interpolant returns the direct values */
    double eta[9] = {0, 0.5, 1, 2, 4, 8, 16, 64, eta_max}, cp[9], cq[9], pp[9], pq[9], lp[9], lq[9];
    turb_correlation_table_eval(tc, 9, eta, cp, cq);
    turb_correlation_table_eval(tp, 9, eta, pp, pq);
    turb_correlation_table_eval(tl, 9, eta, lp, lq);
    double worst = 0, diff = 0;
    for (int i = 0; i < 9; i++) {
        worst = fmax(worst, fmax(fabs(cp[i] - pp[i]), fabs(cq[i] - pq[i])));
        diff = fmax(diff, fabs(cq[i] - lq[i]));
        CHECK(fabs(lp[i]) <= 1 && fabs(lq[i]) <= 1, "profile |b| > 1 at eta %g", eta[i]);
    }
    CHECK(worst < 1e-10, "constant profile differs from constant Cn^2 by %g", worst);
    CHECK(lp[0] == 1.0 && lq[0] == 1.0, "profile b(0) != 1");
    CHECK(diff > 1e-3, "a rising profile should change b_perp (max change %g)", diff);
    /* the constant case weighs the camera end most (Q = (1-xi)^(5/3)), where the path
     * separation M = 2 eta xi (1-xi) -> 0; Cn^2 = 0 there moves the weight to mid-path,
     * where M is largest, so the field decorrelates faster */
    CHECK(lq[4] < cq[4], "rising profile: b_perp(4) = %g, constant %g", lq[4], cq[4]);
    turb_correlation_table_info ic, il;
    turb_correlation_table_info_get(tc, &ic);
    turb_correlation_table_info_get(tl, &il);
    /* c_inf = 2 G(0)/N0 and G(0) ~ w(0) = Cn^2 at the camera, which is 0 here */
    CHECK(il.c_inf < 1e-12 * ic.c_inf + 1e-12, "c_inf with Cn^2(0) = 0 is %g", il.c_inf);
done:
    turb_correlation_table_destroy(tc);
    turb_correlation_table_destroy(tp);
    turb_correlation_table_destroy(tl);
}

static void test_asymptote(void)
{
    /* b_perp -> c/eta, b_par -> 0 (NOTES: c = 5.48, 9.15, 17.43, 36.28) */
    const double rhos[] = {4, 10, 30, 100}, cs[] = {5.48, 9.15, 17.43, 36.28};
    for (int r = 0; r < 4; r++) {
        turb_correlation_table *t = NULL;
        CHECK(turb_correlation_table_create(rhos[r], NULL, 0, 20.0, 1e-6, &t) == TURB_OK, "%s",
              turb_last_error());
        if (!t) continue;
        turb_correlation_table_info info;
        turb_correlation_table_info_get(t, &info);
        turb_correlation_table_destroy(t);
        CHECK(fabs(info.c_inf - cs[r]) < 0.006, "c_inf(%g) = %.5f, NOTES %.2f", rhos[r], info.c_inf,
              cs[r]);
        /* well past the zero crossing of b_par near 8.4 rho */
        double eta[3] = {25.0 * rhos[r], 100.0 * rhos[r], 400.0 * rhos[r]}, bp[3], bq[3];
        CHECK(turb_correlation_n(rhos[r], 3, eta, bp, bq) == TURB_OK, "%s", turb_last_error());
        double e0 = fabs(eta[0] * bq[0] - info.c_inf), e2 = fabs(eta[2] * bq[2] - info.c_inf);
        /* eta b_perp - c decays; b_par = d(eta b_perp)/d eta then decays faster than 1/eta */
        CHECK(e2 < e0 && e2 < 1e-2 * info.c_inf, "rho %g: eta b_perp = %.6f, %.6f vs c %.6f",
              rhos[r], eta[0] * bq[0], eta[2] * bq[2], info.c_inf);
        CHECK(fabs(eta[2] * bp[2]) < 1e-2 * info.c_inf && fabs(bp[2]) < fabs(bp[0]),
              "rho %g: b_par = %g at eta %g", rhos[r], bp[2], eta[2]);
        printf("asymptote rho %g: c_inf %.6f, eta b_perp at %g, %g, %g: %.6f %.6f %.6f\n", rhos[r],
               info.c_inf, eta[0], eta[1], eta[2], eta[0] * bq[0], eta[1] * bq[1], eta[2] * bq[2]);
    }
}

static void test_spectrum(void)
{
    const double rho = 29.87, fthd = 2.009;
    /* k -> 0: S ~ 2 pi c f theta_D / k */
    turb_correlation_table *t = NULL;
    turb_correlation_table_create(rho, NULL, 0, 10.0, 1e-6, &t);
    turb_correlation_table_info info = {0};
    turb_correlation_table_info_get(t, &info);
    turb_correlation_table_destroy(t);
    double k[3] = {0.0, 1e-9, 1e-7}, S[3];
    CHECK(turb_spectrum(rho, fthd, 3, k, S) == TURB_OK, "%s", turb_last_error());
    CHECK(isinf(S[0]) && S[0] > 0, "S(0) = %g, expected +inf", S[0]);
    for (int i = 1; i < 3; i++) {
        double c = S[i] * k[i] / (2 * PI * fthd);
        CHECK(fabs(c / info.c_inf - 1) < 1e-4, "S k / (2 pi fthd) = %.8f at k %g, c_inf %.8f", c,
              k[i], info.c_inf);
    }
    /* unit variance per component: (1/(4 pi)) \int S k dk = 1. S k = (4 pi/N0) fthd G(k fthd):
     * integrate on geometric panels through the knee k ~ 1/(4 rho fthd), then width 0.05 */
    double xg[8] = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                    -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                    0.7966664774136267,  0.9602898564975363};
    double wg[8] = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                    0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                    0.2223810344533745, 0.1012285362903763};
    enum { MAXK = 40000 };
    static double kk[MAXK], SS[MAXK], ww[MAXK];
    int nk = 0;
    double a = 0, total = 0;
    double knee = 1.0 / (4 * rho * fthd);
    while (a < 60.0 && nk + 8 <= MAXK) {
        double b = a == 0 ? knee * 1e-6 : (a < 0.5 ? fmin(1.5 * a, a + 0.05) : a + 0.05);
        for (int j = 0; j < 8; j++, nk++) {
            kk[nk] = 0.5 * (a + b) + 0.5 * (b - a) * xg[j];
            ww[nk] = 0.5 * (b - a) * wg[j];
        }
        a = b;
    }
    CHECK(a >= 60.0, "spectrum quadrature ran out of nodes");
    CHECK(turb_spectrum(rho, fthd, (size_t)nk, kk, SS) == TURB_OK, "%s", turb_last_error());
    for (int j = 0; j < nk; j++) total += ww[j] * SS[j] * kk[j];
    total /= 4 * PI;
    CHECK(fabs(total - 1) < 1e-9, "variance from the spectrum %.12f", total);
    printf("spectrum: variance %.12f\n", total);
}

int main(void)
{
    test_invalid_arguments();
    test_zero_and_identity();
    test_reference_csv();
    test_tables();
    test_profile();
    test_asymptote();
    test_spectrum();
    printf("%d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
