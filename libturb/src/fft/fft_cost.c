/* The lookup of the backends' measured cost tables (fft_clfft_cost.c,
 * fft_fftw_cost.c): a leaf, so that the tables need not call back into fft.c. */
#include "fft/fft.h"

double turb__fft_cost_lookup(const turb__fft_cost_entry *t, int count, int n)
{
    int lo = 0, hi = count - 1;
    if (n < t[lo].n) return t[lo].cost;
    if (n > t[hi].n) return 1.5;
    while (lo <= hi) {
        int mid = (lo + hi) / 2;
        if (t[mid].n == n) return t[mid].cost;
        if (t[mid].n < n) lo = mid + 1;
        else hi = mid - 1;
    }
    return 2.0;
}
