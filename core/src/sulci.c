/* core/src/sulci.c: sulci identification by template matching in the
 * optimal embedding (paper section 5), and Dice overlap.
 *
 * 1. sulcal regions of the target: Chan-Vese on its mean curvature
 *    (FreeSurfer sign, so the u = 1 region, the larger mean, is concave),
 *    connected components;
 * 2. d_n(template, target) gives the optimal signs; the direct map sends
 *    every target vertex to its nearest point on the template's embedded
 *    surface (eq. 6.2), and we take the nearest template vertex;
 * 3. each target region receives the template label it overlaps best there.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/surface.h"
#include "sl2/match.h"
#include "surf_int.h"

void
sl2_sulci_opts_init(sl2_sulci_opts *o)
{
    o->n = 20;
    o->n0 = 4;
    o->threads = 0;
    sl2_segment_opts_init(&o->segment);
    o->min_region = 1e-3;
    o->min_overlap = 0.1;
    o->per_vertex = false;
    o->progress = NULL;
    o->progress_user = NULL;
}

static int
i32_cmp(const void *x, const void *y)
{
    int32_t a = *(const int32_t *)x, b = *(const int32_t *)y;
    return (a > b) - (a < b);
}

/* The distinct values of x[0..n) and 0, ascending (0 first): new, count
 * in *k; NULL when out of memory. */
static int32_t *
distinct_values(const int32_t *x, size_t n, size_t *k)
{
    int32_t *v = sl2i_malloc_array(n + 1, sizeof(int32_t));
    if (!v) {
        return NULL;
    }
    v[0] = 0;
    memcpy(v + 1, x, n * sizeof(int32_t));
    qsort(v, n + 1, sizeof(int32_t), i32_cmp);
    size_t m = 1;
    for (size_t i = 1; i <= n; i++) {
        if (v[i] != v[m - 1]) {
            v[m++] = v[i];
        }
    }
    *k = m;
    return v;
}

/* the index of value x in v[0..k) (present) */
static size_t
value_index(const int32_t *v, size_t k, int32_t x)
{
    const int32_t *p = bsearch(&x, v, k, sizeof(int32_t), i32_cmp);
    return (size_t)(p - v);
}

sl2_status
sl2_sulci_assign(size_t n_target, const int32_t *region, const double *area,
                 const int32_t *map_vertex, size_t n_template, const int32_t *tlabel,
                 double min_overlap, int32_t *out, sl2_error *err)
{
    for (size_t i = 0; i < n_target; i++) {
        if (region[i] < 0) {
            return SL2_ERR(err, SL2_EINVAL, NULL, "target region %ld of vertex %zu is negative",
                           (long)region[i], i);
        }
        if (map_vertex[i] < 0 || (size_t)map_vertex[i] >= n_template) {
            return SL2_ERR(err, SL2_EINVAL, NULL,
                           "target vertex %zu maps to template vertex %ld but the template has "
                           "%zu vertices",
                           i, (long)map_vertex[i], n_template);
        }
    }
    for (size_t j = 0; j < n_template; j++) {
        if (tlabel[j] < 0) {
            return SL2_ERR(err, SL2_EINVAL, NULL, "template label %ld of vertex %zu is negative",
                           (long)tlabel[j], j);
        }
    }
    /* the table is over the regions and labels present, whatever their
     * values (a label 100000000 is one column, not 10^8) */
    size_t nreg = 0, nlab = 0, cells = 0;
    int32_t *rv = distinct_values(region, n_target, &nreg);
    int32_t *lv = rv ? distinct_values(tlabel, n_template, &nlab) : NULL;
    if (lv && (sl2i_mul_overflow(nreg, nlab, &cells) || cells > ((size_t)1 << 28))) {
        sl2i_free(rv);
        sl2i_free(lv);
        return SL2_ERR(err, SL2_ELIMIT, NULL,
                       "%zu regions x %zu distinct labels is too large an overlap table (at most 2^28 "
                       "cells); use fewer regions or labels",
                       nreg - 1, nlab - 1);
    }
    double *ov = lv ? sl2i_calloc(cells, sizeof(double)) : NULL;
    double *tot = ov ? sl2i_calloc(nreg, sizeof(double)) : NULL;
    int32_t *best = tot ? sl2i_malloc_array(nreg, sizeof(int32_t)) : NULL;
    size_t *ri = best ? sl2i_malloc_array(n_target ? n_target : 1, sizeof(size_t)) : NULL;
    if (!ri) {
        sl2i_free(rv);
        sl2i_free(lv);
        sl2i_free(ov);
        sl2i_free(tot);
        sl2i_free(best);
        return SL2_ENOMEM_ERR(err, "the region overlap table");
    }
    for (size_t i = 0; i < n_target; i++) {
        double a = area ? area[i] : 1.0;
        ri[i] = value_index(rv, nreg, region[i]);
        size_t l = value_index(lv, nlab, tlabel[map_vertex[i]]);
        ov[ri[i] * nlab + l] += a;
        tot[ri[i]] += a;
    }
    for (size_t r = 0; r < nreg; r++) {
        int32_t b = 0;
        double bv = 0;
        for (size_t l = 1; l < nlab; l++) { /* ascending: ties go to the lower label */
            if (ov[r * nlab + l] > bv) {
                bv = ov[r * nlab + l];
                b = lv[l];
            }
        }
        /* region 0 (rv[0]) is no region: no label */
        best[r] = (rv[r] != 0 && tot[r] > 0 && bv >= min_overlap * tot[r]) ? b : 0;
    }
    for (size_t i = 0; i < n_target; i++) {
        out[i] = best[ri[i]];
    }
    sl2i_free(rv);
    sl2i_free(lv);
    sl2i_free(ov);
    sl2i_free(tot);
    sl2i_free(best);
    sl2i_free(ri);
    return SL2_OK;
}

void
sl2_dice(size_t n, const int32_t *a, const int32_t *b, const double *area, int max_label,
         double *dice)
{
    if (max_label <= 0) {
        return;
    }
    double *sa = sl2i_calloc((size_t)max_label + 1, sizeof(double));
    double *sb = sl2i_calloc((size_t)max_label + 1, sizeof(double));
    double *sab = sl2i_calloc((size_t)max_label + 1, sizeof(double));
    if (!sa || !sb || !sab) {
        for (int l = 0; l < max_label; l++) {
            dice[l] = NAN;
        }
        sl2i_free(sa);
        sl2i_free(sb);
        sl2i_free(sab);
        return;
    }
    for (size_t i = 0; i < n; i++) {
        double w = area ? area[i] : 1.0;
        if (a[i] > 0 && a[i] <= max_label) {
            sa[a[i]] += w;
        }
        if (b[i] > 0 && b[i] <= max_label) {
            sb[b[i]] += w;
        }
        if (a[i] > 0 && a[i] == b[i] && a[i] <= max_label) {
            sab[a[i]] += w;
        }
    }
    for (int l = 1; l <= max_label; l++) {
        double d = sa[l] + sb[l];
        dice[l - 1] = d > 0 ? 2 * sab[l] / d : -1;
    }
    sl2i_free(sa);
    sl2i_free(sb);
    sl2i_free(sab);
}

sl2_status
sl2_dice_present(size_t n, const int32_t *a, const int32_t *truth, const double *area, int32_t *labels,
                 double *dice, size_t *count, sl2_error *err)
{
    *count = 0;
    size_t k = 0;
    int32_t *v = distinct_values(truth, n, &k); /* 0 among them */
    int32_t *ac = v ? sl2i_malloc_array(n ? n : 1, sizeof(int32_t)) : NULL;
    int32_t *tc = ac ? sl2i_malloc_array(n ? n : 1, sizeof(int32_t)) : NULL;
    if (!tc) {
        sl2i_free(v);
        sl2i_free(ac);
        return SL2_ENOMEM_ERR(err, "the Dice scores");
    }
    size_t first = value_index(v, k, 0) + 1; /* the positive labels: v[first..k) */
    /* both labelings renumbered 1..K over those; any other value is 0 */
    for (size_t i = 0; i < n; i++) {
        tc[i] = truth[i] > 0 ? (int32_t)(value_index(v, k, truth[i]) - first + 1) : 0;
        const int32_t *p = a[i] > 0 ? bsearch(&a[i], v + first, k - first, sizeof(int32_t), i32_cmp) : NULL;
        ac[i] = p ? (int32_t)(p - (v + first)) + 1 : 0;
    }
    size_t K = k - first;
    sl2_dice(n, ac, tc, area, (int)K, dice);
    for (size_t j = 0; j < K; j++) {
        labels[j] = v[first + j];
    }
    *count = K;
    sl2i_free(v);
    sl2i_free(ac);
    sl2i_free(tc);
    return SL2_OK;
}

sl2_status
sl2_sulci_identify(const sl2_mesh *tmpl, const sl2_embed *tmpl_embed, const int32_t *tlabel,
                   const sl2_mesh *target, const sl2_embed *target_embed,
                   const sl2_sulci_opts *opts, int32_t *out, sl2_sulci_result *res,
                   sl2_error *err)
{
    sl2_sulci_opts o;
    sl2_sulci_opts_init(&o);
    if (opts) {
        o = *opts;
    }
    size_t nt = sl2_mesh_vertex_count(target), nm = sl2_mesh_vertex_count(tmpl);
    if (sl2_embed_vertex_count(target_embed) != nt || sl2_embed_vertex_count(tmpl_embed) != nm) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "an embedding does not belong to its mesh (%zu/%zu and %zu/%zu vertices)",
                       sl2_embed_vertex_count(tmpl_embed), nm, sl2_embed_vertex_count(target_embed),
                       nt);
    }
    bool any = false;
    for (size_t j = 0; j < nm; j++) {
        if (tlabel[j] < 0) {
            return SL2_ERR(err, SL2_EINVAL, NULL,
                           "template label %ld of vertex %zu is negative; use 0 for none",
                           (long)tlabel[j], sl2_mesh_input_index(tmpl, j));
        }
        any = any || tlabel[j] > 0;
    }
    if (!any) {
        return SL2_ERR(err, SL2_EINVAL, "labels",
                       "every template label is 0, so there is no template region to transfer; "
                       "label the template's sulci 1, 2, ... (0 = none)");
    }
    sl2_sulci_result r;
    memset(&r, 0, sizeof(r));
    double *H = sl2i_malloc_array(nt, sizeof(double));
    double *area = sl2i_malloc_array(nt, sizeof(double));
    uint8_t *mask = sl2i_malloc_array(nt, 1);
    int32_t *region = sl2i_malloc_array(nt, sizeof(int32_t));
    int32_t *tri = sl2i_malloc_array(nt, sizeof(int32_t));
    double *bary = sl2i_malloc_array(3 * nt, sizeof(double));
    int32_t *near = sl2i_malloc_array(nt, sizeof(int32_t));
    sl2_status st = SL2_OK;
    if (!H || !area || !mask || !region || !tri || !bary || !near) {
        st = SL2_ENOMEM_ERR(err, "the sulci identification");
        goto done;
    }
    /* 1. sulcal regions of the target */
    if (!o.segment.progress) {
        o.segment.progress = o.progress;
        o.segment.progress_user = o.progress_user;
    }
    double t0 = sl2i_now();
    if ((st = sl2_mean_curvature(target, H, err)) != SL2_OK ||
        (st = sl2_segment_chan_vese(target, H, &o.segment, NULL, mask, NULL, err)) != SL2_OK ||
        (st = sl2_mask_components(target, mask, o.min_region, region, &r.regions, err)) !=
            SL2_OK ||
        (st = sl2_vertex_areas(target, area, err)) != SL2_OK) {
        goto done;
    }
    r.segment_s = sl2i_now() - t0;
    /* 2. optimal signs and the direct map target -> template */
    sl2_distance_opts dop;
    sl2_distance_opts_init(&dop);
    dop.n = o.n;
    dop.n0 = o.n0 < o.n ? o.n0 : o.n;
    dop.threads = o.threads;
    dop.progress = o.progress;
    dop.progress_user = o.progress_user;
    sl2_distance_result dr;
    if ((st = sl2_distance(tmpl_embed, target_embed, &dop, &dr, err)) != SL2_OK) {
        goto done;
    }
    r.distance = dr.distance;
    r.signs = dr.signs;
    r.search_s = dr.search_s + dr.build_s;
    t0 = sl2i_now();
    /* flipping the target by gamma relative to the template is the same
     * isometry as flipping the template by gamma relative to the target */
    if ((st = sl2_map(target_embed, tmpl_embed, o.n, dr.signs, o.threads, tri, bary, near, NULL,
                      err)) != SL2_OK) {
        goto done;
    }
    r.map_s = sl2i_now() - t0;
    /* 3. labels */
    if (o.per_vertex) {
        for (size_t i = 0; i < nt; i++) {
            out[i] = region[i] ? tlabel[near[i]] : 0;
        }
    } else if ((st = sl2_sulci_assign(nt, region, area, near, nm, tlabel, o.min_overlap, out,
                                      err)) != SL2_OK) {
        goto done;
    }
    {
        /* count labelled regions */
        int32_t *seen = sl2i_calloc(r.regions + 1, sizeof(int32_t));
        if (seen) {
            for (size_t i = 0; i < nt; i++) {
                if (region[i] && out[i] && !seen[region[i]]) {
                    seen[region[i]] = 1;
                    r.labelled++;
                }
            }
            sl2i_free(seen);
        }
    }
    if (res) {
        *res = r;
    }
done:
    sl2i_free(H);
    sl2i_free(area);
    sl2i_free(mask);
    sl2i_free(region);
    sl2i_free(tri);
    sl2i_free(bary);
    sl2i_free(near);
    return st;
}
