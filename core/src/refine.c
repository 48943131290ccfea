/* core/src/refine.c: spectral refinement of a vertex map (ZoomOut: Melzi,
 * Ren, Rodola, Sharma, Wonka, Ovsjanikov, SIGGRAPH Asia 2019).
 *
 * For a map T: A -> B (a B vertex per A vertex) and the first k
 * eigenfunctions of both unit-area surfaces (Phi_A: nA x k, Phi_B: nB x k,
 * mass-orthonormal), the functional map that pulls functions back from B
 * to A is C = Phi_A' W_A Phi_B[T,:] (k x k; W_A the vertex areas). The map is
 * then re-read from C: T(a) = argmin_b |Phi_B(b) - Phi_A(a) C|, and k grows
 * from k0 to k1 by `step`. Starting from the direct map of the optimal
 * embedding, the growing basis lets eigenfunctions that swapped or mixed
 * (near-repeated eigenvalues) realign, which sign flips alone cannot do.
 *
 * Nearest neighbours by brute force with BLAS-3: |x - y|^2 = |x|^2 + |y|^2 -
 * 2 x.y in blocks of A rows, O(nA nB k) per step.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include <cblas.h>

#include "sl2/surface.h"
#include "surf_int.h"

#define ROWS 256 /* A rows per distance block */

sl2_status
sl2_map_refine_zoomout(const sl2_eigen *ea, const double *wa, const sl2_eigen *eb,
                       const int32_t *init, int k0, int k1, int step, int32_t *out,
                       sl2_error *err)
{
    size_t na = sl2_eigen_size(ea), nb = sl2_eigen_size(eb);
    int kmax = (int)(sl2_eigen_count(ea) < sl2_eigen_count(eb) ? sl2_eigen_count(ea)
                                                                : sl2_eigen_count(eb));
    if (k0 < 1 || k1 < k0 || step < 1 || k1 > kmax) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "refinement sizes k0 %d .. k1 %d step %d must satisfy 1 <= k0 <= k1 <= %d "
                       "(the eigenpairs held by both surfaces) and step >= 1; recompute the "
                       "eigen-systems with a larger -k",
                       k0, k1, step, kmax);
    }
    for (size_t a = 0; a < na; a++) {
        if (init[a] < 0 || (size_t)init[a] >= nb) {
            return SL2_ERR(err, SL2_EINVAL, NULL,
                           "vertex %zu maps to %ld but the target has %zu vertices", a,
                           (long)init[a], nb);
        }
    }
    const double *PA = sl2_eigen_vectors(ea), *PB = sl2_eigen_vectors(eb); /* column-major */
    size_t K = (size_t)k1;
    double *C = sl2i_malloc_array(K * K, sizeof(double));
    double *Q = sl2i_malloc_array(na * K, sizeof(double));  /* row-major na x k */
    double *Yb = sl2i_malloc_array(nb * K, sizeof(double)); /* row-major nb x k */
    double *yn = sl2i_malloc_array(nb, sizeof(double));
    double *G = sl2i_malloc_array((size_t)ROWS * nb, sizeof(double));
    double *Xa = sl2i_malloc_array(na * K, sizeof(double)); /* row-major na x k, W_A applied */
    int32_t *T = sl2i_malloc_array(na, sizeof(int32_t));
    sl2_status st = SL2_OK;
    if (!C || !Q || !Yb || !yn || !G || !Xa || !T) {
        st = SL2_ENOMEM_ERR(err, "the map refinement");
        goto done;
    }
    memcpy(T, init, na * sizeof(int32_t));
    for (int k = k0;; k += step) {
        if (k > k1) {
            k = k1;
        }
        size_t kk = (size_t)k;
        /* C = Phi_A' W_A Phi_B[T,:]  (k x k, row-major C[i*k + j]) */
        memset(C, 0, kk * kk * sizeof(double));
        for (size_t a = 0; a < na; a++) {
            size_t b = (size_t)T[a];
            for (size_t i = 0; i < kk; i++) {
                double x = wa[a] * PA[i * na + a];
                for (size_t j = 0; j < kk; j++) {
                    C[i * kk + j] += x * PB[j * nb + b];
                }
            }
        }
        /* Q = Phi_A C (row-major na x k) */
        for (size_t a = 0; a < na; a++) {
            for (size_t i = 0; i < kk; i++) {
                Xa[a * kk + i] = PA[i * na + a];
            }
        }
        cblas_dgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, (int)na, (int)kk, (int)kk, 1.0, Xa,
                    (int)kk, C, (int)kk, 0.0, Q, (int)kk);
        for (size_t b = 0; b < nb; b++) {
            double s = 0;
            for (size_t j = 0; j < kk; j++) {
                Yb[b * kk + j] = PB[j * nb + b];
                s += PB[j * nb + b] * PB[j * nb + b];
            }
            yn[b] = s;
        }
        /* nearest Phi_B row for every Q row */
        for (size_t a0 = 0; a0 < na; a0 += ROWS) {
            size_t r = na - a0 < ROWS ? na - a0 : ROWS;
            cblas_dgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)r, (int)nb, (int)kk, 1.0,
                        Q + a0 * kk, (int)kk, Yb, (int)kk, 0.0, G, (int)nb);
            for (size_t q = 0; q < r; q++) {
                const double *g = G + q * nb;
                double best = INFINITY;
                int32_t bi = 0;
                for (size_t b = 0; b < nb; b++) {
                    double d = yn[b] - 2 * g[b]; /* |Q_a|^2 is the same for every b */
                    if (d < best) {
                        best = d;
                        bi = (int32_t)b;
                    }
                }
                T[a0 + q] = bi;
            }
        }
        if (k == k1) {
            break;
        }
    }
    memcpy(out, T, na * sizeof(int32_t));
done:
    sl2i_free(C);
    sl2i_free(Q);
    sl2i_free(Yb);
    sl2i_free(yn);
    sl2i_free(G);
    sl2i_free(Xa);
    sl2i_free(T);
    return st;
}
