/* core/src/segment.c: the convexified Chan-Vese model (Chan, Esedoglu,
 * Nikolova 2006; paper eq. 5.1) on a triangulated surface, and connected
 * components of a vertex mask.
 *
 * Discretisation (surf_int.h), on the unit-area copy of the surface:
 *   TV(u)   = sum_T a_T |grad u|_T       (P1 u, constant gradient per face)
 *   data(u) = mu sum_i m_i u_i r_i,  r_i = (c1 - I_i)^2 - (c2 - I_i)^2
 * With K the linear map u -> (a_T grad u|_T)_T (3 rows per face),
 * TV(u) = sum_T |(K u)_T| and the problem is min_u F(K u) + G(u) with F the
 * sum of face norms and G the data term plus the indicator of [0,1]^n. The
 * primal-dual iteration (Chambolle-Pock 2011) with the diagonal
 * preconditioners of Pock-Chambolle (ICCV 2011, alpha = 1):
 *   p_T <- proj_{|.|<=1}(p_T + sigma_T (K ubar)_T)
 *   u   <- clip_[0,1](u - tau .* (K' p + mu m .* r))
 *   ubar = 2 u - u_prev
 * tau_i = 1 / sum_r |K_ri|, sigma_T = 1 / max_d sum_i |K_(T,d)i| (a common
 * step per face, no larger than each of its rows', keeps the convergence
 * condition ||Sigma^1/2 K T^1/2|| <= 1). Because the relaxed problem is
 * convex and thresholding its minimiser at any level in (0,1) minimises
 * the binary problem (Chan-Esedoglu-Nikolova), u >= 1/2 is the segmentation.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/surface.h"
#include "surf_int.h"

void
sl2_segment_opts_init(sl2_segment_opts *o)
{
    o->mu = 100.0;
    o->max_iter = 3000;
    o->outer_iter = 8;
    o->tol = 1e-4;
    o->threshold = 0.5;
    o->progress = NULL;
    o->progress_user = NULL;
}

static int
cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

sl2_status
sl2_segment_chan_vese(const sl2_mesh *m, const double *image, const sl2_segment_opts *opts,
                      double *u_out, uint8_t *mask_out, sl2_segment_result *res, sl2_error *err)
{
    sl2_segment_opts o;
    sl2_segment_opts_init(&o);
    if (opts) {
        o = *opts;
    }
    if (!(o.mu > 0) || !isfinite(o.mu) || o.max_iter < 1 || o.outer_iter < 1 || !(o.tol > 0) ||
        !(o.threshold > 0 && o.threshold < 1)) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "Chan-Vese options out of range (mu %g > 0, max_iter %d >= 1, outer_iter "
                       "%d >= 1, tol %g > 0, 0 < threshold %g < 1)",
                       o.mu, o.max_iter, o.outer_iter, o.tol, o.threshold);
    }
    size_t n = sl2_mesh_vertex_count(m);
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(image[i])) {
            char w[32];
            snprintf(w, sizeof(w), "vertex %zu", sl2_mesh_input_index(m, i));
            return SL2_ERR(err, SL2_EINVAL, w,
                           "the image is not a finite number at vertex %zu; give every vertex a "
                           "value",
                           sl2_mesh_input_index(m, i));
        }
    }
    sl2i_fem f;
    sl2_status st = sl2i_fem_build(m, &f, err);
    if (st != SL2_OK) {
        return st;
    }
    size_t nf = f.nf;
    double *I = sl2i_malloc_array(n, sizeof(double));
    double *u = sl2i_malloc_array(n, sizeof(double));
    double *ubar = sl2i_malloc_array(n, sizeof(double));
    double *uold = sl2i_malloc_array(n, sizeof(double));
    double *tau = sl2i_calloc(n, sizeof(double));
    double *data = sl2i_malloc_array(n, sizeof(double));
    double *mass = sl2i_malloc_array(n, sizeof(double));
    double *kt = sl2i_malloc_array(n, sizeof(double));
    double *K = sl2i_malloc_array(9 * nf, sizeof(double)); /* a_T g_k per face */
    double *p = sl2i_calloc(3 * nf, sizeof(double));
    double *sigma = sl2i_malloc_array(nf, sizeof(double));
    if (!I || !u || !ubar || !uold || !tau || !data || !mass || !kt || !K || !p || !sigma) {
        st = SL2_ENOMEM_ERR(err, "the Chan-Vese segmentation");
        goto done;
    }
    /* unit area: lengths * s, s = 1/sqrt(area): a_T * s^2, g / s, so K * s */
    double s = 1.0 / sqrt(f.area);
    for (size_t i = 0; i < n; i++) {
        mass[i] = f.mass[i] * s * s;
    }
    for (size_t t = 0; t < nf; t++) {
        double rows[3] = {0, 0, 0};
        for (int q = 0; q < 9; q++) {
            K[9 * t + q] = f.farea[t] * f.g[9 * t + q] * s;
            rows[q % 3] += fabs(K[9 * t + q]);
        }
        double mx = fmax(rows[0], fmax(rows[1], rows[2]));
        sigma[t] = mx > 0 ? 1.0 / mx : 0;
        for (int k = 0; k < 3; k++) {
            tau[f.tri[3 * t + k]] += fabs(K[9 * t + 3 * k]) + fabs(K[9 * t + 3 * k + 1]) +
                                     fabs(K[9 * t + 3 * k + 2]);
        }
    }
    for (size_t i = 0; i < n; i++) {
        tau[i] = tau[i] > 0 ? 1.0 / tau[i] : 0;
    }
    /* standardise the image: (I - median) / (1.4826 MAD), robust to outliers */
    memcpy(I, image, n * sizeof(double));
    qsort(I, n, sizeof(double), cmp_double);
    double med = (n % 2) ? I[n / 2] : 0.5 * (I[n / 2 - 1] + I[n / 2]);
    for (size_t i = 0; i < n; i++) {
        I[i] = fabs(image[i] - med);
    }
    qsort(I, n, sizeof(double), cmp_double);
    double mad = 1.4826 * ((n % 2) ? I[n / 2] : 0.5 * (I[n / 2 - 1] + I[n / 2]));
    if (!(mad > 0)) { /* more than half the values equal: fall back to the spread */
        double lo = INFINITY, hi = -INFINITY;
        for (size_t i = 0; i < n; i++) {
            lo = fmin(lo, image[i]);
            hi = fmax(hi, image[i]);
        }
        mad = (hi - lo) / 2;
    }
    if (!(mad > 0)) {
        st = SL2_ERR(err, SL2_EINVAL, NULL,
                     "the image is constant (%g everywhere); there is nothing to segment", med);
        goto done;
    }
    for (size_t i = 0; i < n; i++) {
        I[i] = (image[i] - med) / mad;
    }
    /* start: c1 = mean above the median, c2 = mean below; u = [I > median] */
    double c1 = 0, c2 = 0, w1 = 0, w2 = 0;
    for (size_t i = 0; i < n; i++) {
        if (I[i] > 0) {
            c1 += mass[i] * I[i];
            w1 += mass[i];
            u[i] = 1;
        } else {
            c2 += mass[i] * I[i];
            w2 += mass[i];
            u[i] = 0;
        }
    }
    c1 = w1 > 0 ? c1 / w1 : 1;
    c2 = w2 > 0 ? c2 / w2 : -1;
    int iters = 0;
    for (int outer = 0; outer < o.outer_iter; outer++) {
        for (size_t i = 0; i < n; i++) {
            double r = (c1 - I[i]) * (c1 - I[i]) - (c2 - I[i]) * (c2 - I[i]);
            data[i] = o.mu * mass[i] * r;
        }
        memcpy(ubar, u, n * sizeof(double));
        for (int it = 0; it < o.max_iter; it++) {
            iters++;
            if (o.progress && iters % 64 == 0 &&
                o.progress(o.progress_user,
                           (outer + (double)it / o.max_iter) / o.outer_iter) != 0) {
                st = SL2_ERR(err, SL2_ECANCELED, NULL,
                             "the segmentation was canceled after %d iterations", iters);
                goto done;
            }
            /* dual step */
            for (size_t t = 0; t < nf; t++) {
                const int32_t *v = f.tri + 3 * t;
                const double *k = K + 9 * t;
                double *pt = p + 3 * t;
                for (int d = 0; d < 3; d++) {
                    pt[d] += sigma[t] * (k[d] * ubar[v[0]] + k[3 + d] * ubar[v[1]] +
                                         k[6 + d] * ubar[v[2]]);
                }
                double len = sqrt(pt[0] * pt[0] + pt[1] * pt[1] + pt[2] * pt[2]);
                if (len > 1) {
                    pt[0] /= len;
                    pt[1] /= len;
                    pt[2] /= len;
                }
            }
            /* primal step */
            memset(kt, 0, n * sizeof(double));
            for (size_t t = 0; t < nf; t++) {
                const int32_t *v = f.tri + 3 * t;
                const double *k = K + 9 * t, *pt = p + 3 * t;
                for (int c = 0; c < 3; c++) {
                    kt[v[c]] += k[3 * c] * pt[0] + k[3 * c + 1] * pt[1] + k[3 * c + 2] * pt[2];
                }
            }
            double change = 0;
            for (size_t i = 0; i < n; i++) {
                double un = u[i] - tau[i] * (kt[i] + data[i]);
                un = un < 0 ? 0 : un > 1 ? 1 : un;
                change = fmax(change, fabs(un - u[i]));
                ubar[i] = 2 * un - u[i];
                u[i] = un;
            }
            if (change < o.tol && it > 10) {
                break;
            }
        }
        /* region means over the thresholded u */
        double n1 = 0, n2 = 0;
        w1 = w2 = 0;
        for (size_t i = 0; i < n; i++) {
            if (u[i] >= o.threshold) {
                n1 += mass[i] * I[i];
                w1 += mass[i];
            } else {
                n2 += mass[i] * I[i];
                w2 += mass[i];
            }
        }
        if (w1 == 0 || w2 == 0) {
            break; /* one region took everything: the means cannot move */
        }
        double d1 = n1 / w1, d2 = n2 / w2;
        bool moved = fabs(d1 - c1) > 1e-6 || fabs(d2 - c2) > 1e-6;
        c1 = d1;
        c2 = d2;
        if (!moved) {
            break;
        }
    }
    if (c1 < c2) { /* keep u = 1 on the region of the larger mean */
        for (size_t i = 0; i < n; i++) {
            u[i] = 1 - u[i];
        }
        double t = c1;
        c1 = c2;
        c2 = t;
    }
    if (res) {
        double tv = 0, dat = 0, ma = 0;
        for (size_t t = 0; t < nf; t++) {
            double gu[3];
            sl2i_fem_grad(&f, t, u, gu);
            tv += f.farea[t] * s * s * sqrt(gu[0] * gu[0] + gu[1] * gu[1] + gu[2] * gu[2]) / s;
        }
        for (size_t i = 0; i < n; i++) {
            double r = (c1 - I[i]) * (c1 - I[i]) - (c2 - I[i]) * (c2 - I[i]);
            dat += o.mu * mass[i] * u[i] * r;
            ma += u[i] >= o.threshold ? mass[i] : 0;
        }
        res->c1 = c1;
        res->c2 = c2;
        res->energy = tv + dat;
        res->iterations = iters;
        res->mask_area = ma;
    }
    for (size_t i = 0; i < n; i++) {
        if (u_out) {
            u_out[i] = u[i];
        }
        if (mask_out) {
            mask_out[i] = u[i] >= o.threshold;
        }
    }
done:
    sl2i_free(I);
    sl2i_free(u);
    sl2i_free(ubar);
    sl2i_free(uold);
    sl2i_free(tau);
    sl2i_free(data);
    sl2i_free(mass);
    sl2i_free(kt);
    sl2i_free(K);
    sl2i_free(p);
    sl2i_free(sigma);
    sl2i_fem_finish(&f);
    return st;
}

/* ------------------------------------------------------------ components */

typedef struct {
    double area;
    int32_t first; /* lowest vertex */
    int32_t id;
} comp;

static int
cmp_comp(const void *a, const void *b)
{
    const comp *x = a, *y = b;
    if (x->area != y->area) {
        return x->area > y->area ? -1 : 1;
    }
    return x->first < y->first ? -1 : x->first > y->first;
}

sl2_status
sl2_mask_components(const sl2_mesh *m, const uint8_t *mask, double min_area_fraction,
                    int32_t *label, size_t *count, sl2_error *err)
{
    sl2i_fem f;
    sl2_status st = sl2i_fem_build(m, &f, err);
    if (st != SL2_OK) {
        return st;
    }
    size_t n = f.nv;
    int32_t *queue = sl2i_malloc_array(n ? n : 1, sizeof(int32_t));
    comp *cs = sl2i_malloc_array(n ? n : 1, sizeof(comp));
    int32_t *remap = sl2i_malloc_array(n + 1, sizeof(int32_t));
    if (!queue || !cs || !remap) {
        st = SL2_ENOMEM_ERR(err, "the connected components");
        goto done;
    }
    for (size_t i = 0; i < n; i++) {
        label[i] = 0;
    }
    size_t nc = 0;
    for (size_t i = 0; i < n; i++) {
        if (!mask[i] || label[i]) {
            continue;
        }
        int32_t id = (int32_t)(nc + 1);
        size_t head = 0, tail = 0;
        queue[tail++] = (int32_t)i;
        label[i] = id;
        double a = 0;
        while (head < tail) {
            int32_t v = queue[head++];
            a += f.mass[v];
            for (int64_t e = f.adj_ptr[v]; e < f.adj_ptr[v + 1]; e++) {
                int32_t w = f.adj[e];
                if (mask[w] && !label[w]) {
                    label[w] = id;
                    queue[tail++] = w;
                }
            }
        }
        cs[nc].area = a / f.area;
        cs[nc].first = (int32_t)i;
        cs[nc].id = id;
        nc++;
    }
    qsort(cs, nc, sizeof(comp), cmp_comp);
    size_t kept = 0;
    remap[0] = 0;
    for (size_t c = 0; c < nc; c++) {
        remap[cs[c].id] = cs[c].area >= min_area_fraction ? (int32_t)(++kept) : 0;
    }
    for (size_t i = 0; i < n; i++) {
        label[i] = remap[label[i]];
    }
    if (count) {
        *count = kept;
    }
done:
    sl2i_free(queue);
    sl2i_free(cs);
    sl2i_free(remap);
    sl2i_fem_finish(&f);
    return st;
}
