/* core/src/eigen_obj.c: life cycle and queries of sl2_eigen (the solver
 * itself is in eigen.c). */
#include <string.h>

#include "eigen_int.h"
#include "util.h"

sl2_status
sl2i_eigen_alloc(size_t n, size_t count, sl2_eigen **out, sl2_error *err)
{
    *out = NULL;
    size_t nc;
    if (n == 0 || count == 0 || sl2i_mul_overflow(n, count, &nc)) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "eigen-system of %zu vertices x %zu pairs is not representable", n, count);
    }
    sl2_eigen *e = sl2i_calloc(1, sizeof(*e));
    if (!e) {
        return SL2_ENOMEM_ERR(err, "an eigen-system");
    }
    e->n = n;
    e->count = count;
    e->inertia_count = -1;
    e->lambda = sl2i_malloc_array(count, sizeof(double));
    e->residual = sl2i_calloc(count, sizeof(double));
    e->phi = sl2i_malloc_array(nc, sizeof(double));
    if (!e->lambda || !e->residual || !e->phi) {
        sl2_eigen_destroy(e);
        return SL2_ENOMEM_ERR(err, "eigenvectors");
    }
    *out = e;
    return SL2_OK;
}

sl2_status
sl2_eigen_from_arrays(size_t n, size_t count, const double *lambda, const double *phi,
                      const double *residuals, sl2_eigen **out, sl2_error *err)
{
    if (!out || !lambda || !phi) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_eigen_from_arrays: NULL argument");
    }
    for (size_t i = 1; i < count; i++) {
        if (!(lambda[i] >= lambda[i - 1])) {
            *out = NULL;
            return SL2_ERR(err, SL2_EFORMAT, NULL,
                           "eigenvalue %zu (%.17g) is below eigenvalue %zu (%.17g); they must be ascending",
                           i, lambda[i], i - 1, lambda[i - 1]);
        }
    }
    sl2_status s = sl2i_eigen_alloc(n, count, out, err);
    if (s != SL2_OK) {
        return s;
    }
    sl2_eigen *e = *out;
    memcpy(e->lambda, lambda, count * sizeof(double));
    memcpy(e->phi, phi, n * count * sizeof(double));
    if (residuals) {
        memcpy(e->residual, residuals, count * sizeof(double));
    }
    return SL2_OK;
}

void
sl2_eigen_destroy(sl2_eigen *e)
{
    if (!e) {
        return;
    }
    sl2i_free(e->lambda);
    sl2i_free(e->phi);
    sl2i_free(e->residual);
    sl2i_free(e);
}

size_t sl2_eigen_size(const sl2_eigen *e) { return e->n; }
size_t sl2_eigen_count(const sl2_eigen *e) { return e->count; }
const double *sl2_eigen_values(const sl2_eigen *e) { return e->lambda; }
const double *sl2_eigen_vectors(const sl2_eigen *e) { return e->phi; }
const double *sl2_eigen_residuals(const sl2_eigen *e) { return e->residual; }

double
sl2_eigen_max_residual(const sl2_eigen *e)
{
    double m = 0.0;
    for (size_t i = 0; i < e->count; i++) {
        if (e->residual[i] > m) {
            m = e->residual[i];
        }
    }
    return m;
}

void
sl2_eigen_timings_get(const sl2_eigen *e, sl2_eigen_timings *t)
{
    *t = e->timings;
}

int sl2_eigen_iterations(const sl2_eigen *e) { return e->iterations; }
int sl2_eigen_solves(const sl2_eigen *e) { return e->solves; }
double sl2_eigen_sigma(const sl2_eigen *e) { return e->sigma; }
bool sl2_eigen_lumped(const sl2_eigen *e) { return e->lumped; }
int64_t sl2_eigen_inertia_count(const sl2_eigen *e) { return e->inertia_count; }
double sl2_eigen_inertia_tau(const sl2_eigen *e) { return e->inertia_tau; }
