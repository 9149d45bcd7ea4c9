/* Benchmark of the correlation tables and single calls (Eqs. 13-15).
 * Prints times and the errors reached; asserts nothing.
 *
 *   bench_tables [repeats]
 *
 * Per rho: turb_correlation_table_create at tolerance 1e-7 over the worked
 * example's range (eta_max = ceil(sqrt(2) 1024 / 2.009) = 721), its node count,
 * reported max_error and the error measured at 200 random points against
 * turb_correlation_n; the cost of turb_correlation (one call builds the model) and
 * of turb_correlation_n per point; table evaluation throughput; and the spectrum at
 * the distinct |k| of a 2048 x 2048 FFT grid. */
#define _POSIX_C_SOURCE 200809L
#include "turb.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "bench_common.h"

int main(int argc, char **argv)
{
    int reps = argc > 1 ? atoi(argv[1]) : 3;
    if (reps < 1) reps = 1;
    const double rhos[] = {4.0, 0.4 * 4.0 / (0.3 / 5.6), 1000.0};
    const double eta_max = ceil(sqrt(2.0) * 1024 / 2.009), tol = 1e-7;
    printf("eta_max %.0f, tolerance %g, best of %d\n", eta_max, tol, reps);
    printf("%8s %10s %7s %10s %10s %9s %10s %10s %10s\n", "rho", "table_ms", "nodes", "max_err",
           "rand_err", "c_inf", "single_ms", "n_us/pt", "eval_ns");
    for (int r = 0; r < 3; r++) {
        double rho = rhos[r], t_tab = 1e30, t_one = 1e30;
        turb_correlation_table *t = NULL;
        for (int i = 0; i < reps; i++) {
            turb_correlation_table_destroy(t);
            t = NULL;
            double t0 = bench_now();
            if (turb_correlation_table_create(rho, NULL, 0, eta_max, tol, &t) != TURB_OK) {
                printf("table failed: %s\n", turb_last_error());
                return 0;
            }
            t_tab = fmin(t_tab, bench_now() - t0);
        }
        turb_correlation_table_info info;
        turb_correlation_table_info_get(t, &info);
        enum { NR = 200 };
        double eta[NR], tp[NR], tq[NR], dp[NR], dq[NR];
        srand(1);
        for (int i = 0; i < NR; i++) {
            double u = rand() / (double)RAND_MAX;
            eta[i] = eta_max * u * u;
        }
        double t0 = bench_now();
        turb_correlation_n(rho, NR, eta, dp, dq);
        double t_n = (bench_now() - t0) / NR;
        turb_correlation_table_eval(t, NR, eta, tp, tq);
        double err = 0;
        for (int i = 0; i < NR; i++) err = fmax(err, fmax(fabs(tp[i] - dp[i]), fabs(tq[i] - dq[i])));
        for (int i = 0; i < reps; i++) {
            double a, b;
            t0 = bench_now();
            turb_correlation(10.0, rho, &a, &b);
            t_one = fmin(t_one, bench_now() - t0);
        }
        /* table evaluation throughput */
        enum { NE = 1 << 20 };
        double *e = malloc(sizeof(double) * NE), *a = malloc(sizeof(double) * NE),
               *b = malloc(sizeof(double) * NE);
        for (int i = 0; i < NE; i++) e[i] = eta_max * (i * 0.6180339887498949 - floor(i * 0.6180339887498949));
        t0 = bench_now();
        turb_correlation_table_eval(t, NE, e, a, b);
        double t_ev = (bench_now() - t0) / NE;
        free(e), free(a), free(b);
        printf("%8.2f %10.1f %7zu %10.2e %10.2e %9.4f %10.1f %10.1f %10.1f\n", rho, 1e3 * t_tab,
               info.n_nodes, info.max_error, err, info.c_inf, 1e3 * t_one, 1e6 * t_n, 1e9 * t_ev);
        turb_correlation_table_destroy(t);
    }
    /* spectrum at the distinct |k| of a 2048^2 FFT grid (k = 2 pi |(i, j)| / 2048) */
    {
        const int M = 2048, h = M / 2;
        size_t n = 0;
        double *k2 = malloc(sizeof(double) * (size_t)(h + 1) * (h + 2) / 2);
        for (int i = 0; i <= h; i++)
            for (int j = 0; j <= i; j++) k2[n++] = (double)i * i + (double)j * j;
        qsort(k2, n, sizeof(double), bench_cmp_double);
        size_t u = 0;
        for (size_t i = 0; i < n; i++)
            if (u == 0 || k2[i] != k2[u - 1]) k2[u++] = k2[i];
        for (size_t i = 0; i < u; i++) k2[i] = 2 * 3.14159265358979323846 / M * sqrt(k2[i]);
        double *S = malloc(sizeof(double) * u);
        double t0 = bench_now();
        turb_spectrum(0.4 * 4.0 / (0.3 / 5.6), 2.009, u, k2, S);
        printf("spectrum: %zu distinct |k| on a %d^2 grid in %.1f ms (model included)\n", u, M,
               1e3 * (bench_now() - t0));
        free(S);
        free(k2);
    }
    return 0;
}
