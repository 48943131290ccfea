/* fold.c: the sign-free (folded) lower bound of d_n; see sl2/match.h.
 *
 * Folding maps a point x of R^n to |x| (coordinate-wise absolute value).
 * It is 1-Lipschitz and |x - s.y| >= ||x| - |y|| for every sign vector s,
 * so the distance from |x| to the folded surface |S| bounds the distance
 * from x to every sign-flipped copy s.S from below, and so do
 *   - the distance from |x| to a box that contains |T| for every triangle
 *     T (|T| is not flat, but lies in the box of the folded coordinate
 *     ranges: [min |t_i|, max |t_i|] over the vertices, or [0, max |t_i|]
 *     when T crosses 0 in coordinate i), and
 *   - dist(c, |S|) - ||x| - c| for any point c (Lipschitz).
 * The directed mean over the vertices of a is then bounded below by
 * sum over clusters C of max(0, W_C dist(c_C, boxes of b) - E_C), with W_C
 * the weight of the cluster and E_C = sum_{v in C} w_v ||v| - c_C|. A bound
 * valid for every sign vector of both directions bounds d_n from below
 * (d_n = min_s max(ab(s), ba(s)) >= max(min_s ab(s), min_s ba(s))).
 *
 * Data: the folded vertices sorted by a balanced median split (so that the
 * clusters of depth d are the 2^d segments of the recursion), and a box tree
 * over the folded triangle boxes (median splits of the box centres, one
 * triangle per leaf).
 */
#include "sl2/match.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <zlib.h>

#include "util.h"

struct sl2_fold {
    int dim;
    size_t nv, nf;
    /* vertex side, in split order */
    double *pt; /* nv x dim folded points */
    double *w;  /* nv weights */
    /* cluster summaries of every depth 0..depths-1: offsets into the arrays
     * below; depth d has min(2^d, nv) clusters (segments of size >= 1) */
    int depths;
    size_t *depth_off; /* depths + 1 */
    double *cc;        /* clusters x dim centres */
    double *cw, *ce;   /* weight W and spread E per cluster */
    /* box tree: node i has box[2 dim i ..]: lo (dim floats) then hi (dim),
     * single precision rounded outwards, so every box still contains its
     * folded triangles (one block per node: a visit reads one run); a leaf
     * has right[i] = 0 */
    size_t nodes;
    float *box;
    uint32_t *right; /* index of the right child; the left child is i + 1 */
    uint32_t *count; /* triangles under node i */
};

int
sl2_fold_dim(const sl2_fold *f)
{
    return f ? f->dim : 0;
}

size_t
sl2_fold_bytes(const sl2_fold *f)
{
    if (!f) {
        return 0;
    }
    size_t clusters = f->depth_off[f->depths];
    return sizeof *f + (f->pt ? f->nv * ((size_t)f->dim + 1) * sizeof(double) : 0) +
           (size_t)(f->depths + 1) * sizeof(size_t) +
           clusters * ((size_t)f->dim + 2) * sizeof(double) +
           f->nodes * (2 * (size_t)f->dim * sizeof(float) + 2 * sizeof(uint32_t));
}

void
sl2_fold_destroy(sl2_fold *f)
{
    if (!f) {
        return;
    }
    sl2i_free(f->pt);
    sl2i_free(f->w);
    sl2i_free(f->depth_off);
    sl2i_free(f->cc);
    sl2i_free(f->cw);
    sl2i_free(f->ce);
    sl2i_free(f->box);
    sl2i_free(f->right);
    sl2i_free(f->count);
    sl2i_free(f);
}

/* ------------------------------------------------------------ splitting */

/* Reorder idx[0..count) so that the first half has key <= the second half
 * (quickselect on key[idx[i] * stride + axis]; ties by index, so the order
 * is deterministic). The keys of the axis are gathered into kv (count
 * entries) and move with their indices, so the partition reads them in
 * order instead of one random row per comparison; the comparisons, and so
 * the result, are those of the plain loop. */
static inline bool
kv_less(double ka, uint32_t a, double kb, uint32_t b)
{
    return ka < kb || (ka == kb && a < b);
}

static void
select_half(uint32_t *idx, size_t count, const double *key, size_t stride, int axis, double *kv)
{
    for (size_t i = 0; i < count; i++) {
        kv[i] = key[(size_t)idx[i] * stride + (size_t)axis];
    }
    size_t lo = 0, hi = count, k = count / 2;
    while (hi - lo > 1) {
        size_t pm = lo + (hi - lo - 1) / 2; /* not the last: j < hi - 1 */
        uint32_t piv = idx[pm];
        double pk = kv[pm];
        size_t i = lo, j = hi - 1;
        for (;;) {
            while (kv_less(kv[i], idx[i], pk, piv)) {
                i++;
            }
            while (kv_less(pk, piv, kv[j], idx[j])) {
                j--;
            }
            if (i >= j) {
                break;
            }
            uint32_t t = idx[i];
            idx[i] = idx[j];
            idx[j] = t;
            double tk = kv[i];
            kv[i] = kv[j];
            kv[j] = tk;
            i++;
            j--;
        }
        /* [lo, j] <= piv <= [j + 1, hi) */
        if (k <= j) {
            hi = j + 1;
        } else {
            lo = j + 1;
        }
    }
}

static int
widest_axis(const uint32_t *idx, size_t count, const double *key, size_t stride, int dim)
{
    double mn[SL2_MAX_DIM], mx[SL2_MAX_DIM];
    for (int a = 0; a < dim; a++) {
        mn[a] = INFINITY;
        mx[a] = -INFINITY;
    }
    /* one pass, each key row read once */
    for (size_t i = 0; i < count; i++) {
        const double *k = key + (size_t)idx[i] * stride;
        for (int a = 0; a < dim; a++) {
            mn[a] = k[a] < mn[a] ? k[a] : mn[a];
            mx[a] = k[a] > mx[a] ? k[a] : mx[a];
        }
    }
    int best = 0;
    for (int a = 1; a < dim; a++) {
        if (mx[a] - mn[a] > mx[best] - mn[best]) {
            best = a;
        }
    }
    return best;
}

static void
split_vertices(uint32_t *idx, size_t count, const double *key, int dim, double *kv)
{
    if (count < 2) {
        return;
    }
    select_half(idx, count, key, (size_t)dim, widest_axis(idx, count, key, (size_t)dim, dim), kv);
    split_vertices(idx, count / 2, key, dim, kv);
    split_vertices(idx + count / 2, count - count / 2, key, dim, kv);
}

/* clusters of depth d: the segments of the recursion above */
static size_t
segments(size_t lo, size_t count, int d, size_t *start, size_t *len, size_t at)
{
    if (d == 0 || count < 2) {
        start[at] = lo;
        len[at] = count;
        return at + 1;
    }
    at = segments(lo, count / 2, d - 1, start, len, at);
    return segments(lo + count / 2, count - count / 2, d - 1, start, len, at);
}

/* single precision, rounded so that [lo, hi] still contains [l, h] */
static float
round_down(double x)
{
    float f = (float)x;
    return (double)f > x ? nextafterf(f, -INFINITY) : f;
}

static float
round_up(double x)
{
    float f = (float)x;
    return (double)f < x ? nextafterf(f, INFINITY) : f;
}

/* triangle t's folded box in the first n coordinates: per coordinate
 * [min |x|, max |x|] over its vertices, or [0, max |x|] when it crosses 0;
 * l and h in double, for the centre */
static void
tri_box(const double *p, const int32_t *f, size_t t, int edim, int n, double *l, double *h)
{
    const double *x = p + (size_t)f[3 * t] * (size_t)edim, *y = p + (size_t)f[3 * t + 1] * (size_t)edim,
                 *z = p + (size_t)f[3 * t + 2] * (size_t)edim;
    for (int a = 0; a < n; a++) {
        /* finite coordinates: plain comparisons (fmin/fmax are NaN-aware calls) */
        double mn = x[a] < y[a] ? x[a] : y[a], mx = x[a] < y[a] ? y[a] : x[a];
        mn = z[a] < mn ? z[a] : mn;
        mx = z[a] > mx ? z[a] : mx;
        if (mn <= 0 && mx >= 0) {
            l[a] = 0;
            h[a] = -mn > mx ? -mn : mx;
        } else if (mn > 0) {
            l[a] = mn;
            h[a] = mx;
        } else {
            l[a] = -mx;
            h[a] = -mn;
        }
    }
}

typedef struct box_build {
    int dim;
    const float *tbox;    /* per triangle: its folded box (lo, hi), rounded outwards */
    const double *centre; /* per triangle: the folded box's centre */
    double *kv;           /* select_half's scratch */
    float *box;           /* the nodes, lo and hi each */
    uint32_t *right, *count;
    size_t next;
} box_build;

/* node boxes bottom-up: a leaf's is its triangle's folded box, an inner
 * node's the union of its children's */
static size_t
build_boxes(box_build *b, uint32_t *idx, size_t count)
{
    size_t node = b->next++;
    size_t dim = (size_t)b->dim;
    float *lo = b->box + 2 * node * dim, *hi = lo + dim;
    b->count[node] = (uint32_t)count;
    if (count == 1) {
        b->right[node] = 0;
        memcpy(lo, b->tbox + 2 * (size_t)idx[0] * dim, 2 * dim * sizeof *lo);
        return node;
    }
    select_half(idx, count, b->centre, dim, widest_axis(idx, count, b->centre, dim, (int)dim), b->kv);
    size_t l = build_boxes(b, idx, count / 2);
    size_t r = build_boxes(b, idx + count / 2, count - count / 2);
    b->right[node] = (uint32_t)r;
    const float *bl = b->box + 2 * l * dim, *br = b->box + 2 * r * dim;
    for (size_t a = 0; a < dim; a++) {
        /* finite, never -0: plain comparisons give fminf's and fmaxf's values */
        lo[a] = bl[a] < br[a] ? bl[a] : br[a];
        hi[a] = bl[dim + a] > br[dim + a] ? bl[dim + a] : br[dim + a];
    }
    return node;
}

sl2_status
sl2_fold_build(const sl2_embed *em, int n, sl2_fold **out, sl2_error *err)
{
    if (!out) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_fold_build: NULL output pointer");
    }
    *out = NULL;
    if (!em) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_fold_build: NULL embedding");
    }
    int edim = sl2_embed_dim(em);
    size_t nv = sl2_embed_vertex_count(em), nf = sl2_embed_face_count(em);
    if (n < 1 || n > edim) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "fold dimension %d is outside 1..%d (the embedding's dimension)", n, edim);
    }
    if (nv < 1 || nf < 1 || nv > UINT32_MAX / 2 || nf > UINT32_MAX / 2) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "cannot fold an embedding with %zu vertices and %zu faces", nv, nf);
    }
    const double *p = sl2_embed_points(em), *w = sl2_embed_weights(em);
    const int32_t *f = sl2_embed_faces(em);

    sl2_fold *fo = sl2i_calloc(1, sizeof *fo);
    uint32_t *idx = sl2i_malloc_array((nv > nf ? nv : nf), sizeof *idx);
    /* one scratch array: the folded vertices (split keys), then the
     * triangle boxes' centres */
    double *fp = sl2i_malloc_array((nv > nf ? nv : nf) * n, sizeof *fp), *tc = fp;
    double *kv = sl2i_malloc_array((nv > nf ? nv : nf), sizeof *kv); /* select_half's keys */
    float *tb = NULL;                                                 /* triangle boxes */
    if (!fo || !idx || !fp || !kv) {
        goto nomem;
    }
    fo->dim = n;
    fo->nv = nv;
    fo->nf = nf;

    /* vertices */
    for (size_t v = 0; v < nv; v++) {
        for (int a = 0; a < n; a++) {
            fp[v * n + a] = fabs(p[v * edim + a]);
        }
    }
    for (size_t v = 0; v < nv; v++) {
        idx[v] = (uint32_t)v;
    }
    split_vertices(idx, nv, fp, n, kv);
    fo->pt = sl2i_malloc_array(nv * n, sizeof *fo->pt);
    fo->w = sl2i_malloc_array(nv, sizeof *fo->w);
    if (!fo->pt || !fo->w) {
        goto nomem;
    }
    for (size_t i = 0; i < nv; i++) {
        memcpy(fo->pt + i * n, fp + (size_t)idx[i] * n, sizeof(double) * n);
        fo->w[i] = w[idx[i]];
    }

    /* cluster summaries of depths 0 .. SL2_FOLD_MAX_DEPTH, or until the segments are single
     * vertices */
    int depths = 1;
    while (((size_t)1 << (depths - 1)) < nv && depths <= SL2_FOLD_MAX_DEPTH) {
        depths++;
    }
    fo->depths = depths;
    fo->depth_off = sl2i_malloc_array((depths + 1), sizeof *fo->depth_off);
    if (!fo->depth_off) {
        goto nomem;
    }
    size_t total = 0; /* at most min(2^d, nv) segments at depth d */
    for (int d = 0; d < depths; d++) {
        size_t c = (size_t)1 << d;
        total += c < nv ? c : nv;
    }
    fo->cc = sl2i_malloc_array(total * n, sizeof *fo->cc);
    fo->cw = sl2i_malloc_array(total, sizeof *fo->cw);
    fo->ce = sl2i_malloc_array(total, sizeof *fo->ce);
    size_t *start = sl2i_malloc_array(nv, sizeof *start), *len = sl2i_malloc_array(nv, sizeof *len);
    if (!fo->cc || !fo->cw || !fo->ce || !start || !len) {
        sl2i_free(start);
        sl2i_free(len);
        goto nomem;
    }
    fo->depth_off[0] = 0;
    for (int d = 0; d < depths; d++) {
        size_t off = fo->depth_off[d], c = segments(0, nv, d, start, len, 0);
        fo->depth_off[d + 1] = off + c; /* the segments counted, not the bound */
        for (size_t k = 0; k < c; k++) {
            double *cen = fo->cc + (off + k) * n, W = 0, E = 0;
            for (int a = 0; a < n; a++) {
                cen[a] = 0;
            }
            for (size_t i = start[k]; i < start[k] + len[k]; i++) {
                W += fo->w[i];
                for (int a = 0; a < n; a++) {
                    cen[a] += fo->w[i] * fo->pt[i * n + a];
                }
            }
            for (int a = 0; a < n; a++) {
                cen[a] = W > 0 ? cen[a] / W : fo->pt[start[k] * n + a];
            }
            for (size_t i = start[k]; i < start[k] + len[k]; i++) {
                double s = 0;
                for (int a = 0; a < n; a++) {
                    double g = fo->pt[i * n + a] - cen[a];
                    s += g * g;
                }
                E += fo->w[i] * sqrt(s);
            }
            fo->cw[off + k] = W;
            /* rounding: E is used as a subtrahend, so round it up */
            fo->ce[off + k] = len[k] > 1 ? E * (1 + 1e-12) : 0;
        }
    }
    sl2i_free(start);
    sl2i_free(len);

    /* triangle boxes, once: their centres (split keys) and the leaves' boxes */
    tb = sl2i_malloc_array(nf * 2 * n, sizeof *tb);
    if (!tb) {
        goto nomem;
    }
    for (size_t t = 0; t < nf; t++) {
        double l[SL2_MAX_DIM], h[SL2_MAX_DIM];
        tri_box(p, f, t, edim, n, l, h);
        float *bt = tb + 2 * t * n;
        for (int a = 0; a < n; a++) {
            tc[t * n + a] = 0.5 * (l[a] + h[a]);
            bt[a] = round_down(l[a]);
            bt[n + a] = round_up(h[a]);
        }
    }
    fo->nodes = 2 * nf - 1;
    fo->box = sl2i_malloc_array(fo->nodes * 2 * n, sizeof *fo->box);
    fo->right = sl2i_malloc_array(fo->nodes, sizeof *fo->right);
    fo->count = sl2i_malloc_array(fo->nodes, sizeof *fo->count);
    if (!fo->box || !fo->right || !fo->count) {
        goto nomem;
    }
    for (size_t t = 0; t < nf; t++) {
        idx[t] = (uint32_t)t;
    }
    box_build bb = {n, tb, tc, kv, fo->box, fo->right, fo->count, 0};
    build_boxes(&bb, idx, nf);
    sl2i_free(tb);

    sl2i_free(idx);
    sl2i_free(fp);
    sl2i_free(kv);
    *out = fo;
    return SL2_OK;
nomem:
    sl2i_free(idx);
    sl2i_free(fp);
    sl2i_free(kv);
    sl2i_free(tb);
    sl2_fold_destroy(fo);
    return SL2_ERR(err, SL2_ENOMEM, NULL, "out of memory folding an embedding of %zu vertices", nv);
}

/* ------------------------------------------------------------ bound */

static double
box_d2(const double *q, const float *lo, const float *hi, int dim, double stop)
{
    /* four coordinates at a time (independent lanes the compiler can pair),
     * with the early exit between groups */
    double s = 0;
    int a = 0;
    for (; a + 4 <= dim; a += 4) {
        double g[4];
        for (int j = 0; j < 4; j++) {
            double l = lo[a + j], h = hi[a + j], x = q[a + j];
            double u = l - x, v = x - h;
            g[j] = u > 0 ? u : v > 0 ? v : 0;
        }
        s += (g[0] * g[0] + g[1] * g[1]) + (g[2] * g[2] + g[3] * g[3]);
        if (s >= stop) {
            return s;
        }
    }
    for (; a < dim; a++) {
        double l = lo[a], h = hi[a];
        double g = q[a] < l ? l - q[a] : q[a] > h ? q[a] - h : 0;
        s += g * g;
    }
    return s;
}

/* squared distance from q to the nearest leaf box of b (a lower bound of
 * the squared distance from q to |S_b|). *hint: a leaf to try first (the
 * previous query's answer; consecutive queries are close), updated. */
static double
nearest_box(const sl2_fold *b, const double *q, uint32_t leaf, uint32_t *hint)
{
    int dim = b->dim;
    uint32_t stack[128], found = *hint;
    double sd[128];
    while (b->right[found] != 0 && b->count[found] > leaf) {
        found++; /* down to a leaf: its distance is attained */
    }
    double best = box_d2(q, b->box + 2 * (size_t)found * dim,
                         b->box + (2 * (size_t)found + 1) * dim, dim, INFINITY);
    int top = 0;
    stack[top] = 0;
    sd[top++] = box_d2(q, b->box, b->box + dim, dim, best);
    while (top > 0) {
        top--;
        uint32_t i = stack[top];
        if (sd[top] >= best) {
            continue;
        }
        if (b->right[i] == 0 || b->count[i] <= leaf) {
            best = sd[top];
            found = i;
            continue;
        }
        uint32_t l = i + 1, r = b->right[i];
        const float *bl = b->box + 2 * (size_t)l * dim, *br = b->box + 2 * (size_t)r * dim;
        double dl = box_d2(q, bl, bl + dim, dim, best);
        double dr = box_d2(q, br, br + dim, dim, best);
        /* the nearer child on top; a balanced tree of < 2^64 leaves needs < 128 entries */
        uint32_t first = dl < dr ? r : l, second = dl < dr ? l : r;
        double d1 = dl < dr ? dr : dl, d2 = dl < dr ? dl : dr;
        if (d1 < best) {
            stack[top] = first;
            sd[top++] = d1;
        }
        if (d2 < best) {
            stack[top] = second;
            sd[top++] = d2;
        }
    }
    *hint = found;
    return best;
}

static double
directed(const sl2_fold *a, const sl2_fold *b, int depth, uint32_t leaf, double cutoff)
{
    int dim = a->dim;
    double sum = 0;
    uint32_t hint = 0;
    if ((depth < 0 || depth >= a->depths) && !a->pt) {
        depth = a->depths - 1; /* a packed fold keeps no vertices: its deepest clusters */
    }
    if (depth < 0 || depth >= a->depths) {
        for (size_t i = 0; i < a->nv; i++) {
            sum += a->w[i] * sqrt(nearest_box(b, a->pt + i * dim, leaf, &hint));
            if (sum > cutoff) {
                return sum;
            }
        }
        return sum;
    }
    for (size_t k = a->depth_off[depth]; k < a->depth_off[depth + 1]; k++) {
        double t = a->cw[k] * sqrt(nearest_box(b, a->cc + k * dim, leaf, &hint)) - a->ce[k];
        if (t > 0) {
            sum += t;
        }
        if (sum > cutoff) {
            return sum;
        }
    }
    return sum;
}

double
sl2_fold_bound(const sl2_fold *a, const sl2_fold *b, int depth, int leaf, double cutoff)
{
    if (!a || !b || a->dim != b->dim) {
        return 0;
    }
    uint32_t lf = leaf < 1 ? 1 : (uint32_t)leaf;
    double lb = directed(a, b, depth, lf, cutoff);
    if (lb <= cutoff) {
        double ba = directed(b, a, depth, lf, cutoff);
        lb = ba > lb ? ba : lb;
    }
    /* sums of products may round up: stay below the true bound */
    return lb * (1 - 1e-12);
}

/* ------------------------------------------------------------ packed form
 *
 * Little-endian, 64 bytes of header, then the arrays:
 *   0 magic "SL2FOLD\0"   8 u32 version   12 u32 dim   16 u64 nv   24 u64 nf
 *  32 u32 depths (cluster levels kept: 0 .. depths-1)   36 u32 leaf (no node
 *     with count <= leaf keeps its children)   40 u64 nodes   48 u64 clusters
 *  56 u32 CRC-32 (zlib) of every other byte   60 u32 0
 *  then depth_off (depths + 1 u64), cc (clusters x dim f64), cw, ce
 *  (clusters f64 each), box (nodes x 2 dim f32 bits), right, count (nodes
 *  u32 each). The nodes are the kept part of the tree in the same preorder
 *  (left child i + 1), so a bound walks the same nodes in the same order. */

#define PACK_HEADER 64

/* CRC-32 of the blob but its own field: a bound from damaged data would
 * not be a bound, so a flipped bit anywhere is an error, not a value */
static uint32_t
pack_crc(const unsigned char *b, size_t size)
{
    uLong c = crc32(0L, Z_NULL, 0);
    c = crc32(c, b, 56);
    for (size_t off = 60; off < size;) {
        uInt chunk = size - off > (1u << 30) ? (1u << 30) : (uInt)(size - off);
        c = crc32(c, b + off, chunk);
        off += chunk;
    }
    return (uint32_t)c;
}

/* copy the subtree of full node i into p's node arrays from index *at;
 * returns its new index */
static uint32_t
pack_nodes(const sl2_fold *f, uint32_t i, uint32_t leaf, float *box, uint32_t *right,
           uint32_t *count, uint32_t *at)
{
    uint32_t k = (*at)++;
    size_t dim = (size_t)f->dim;
    memcpy(box + 2 * k * dim, f->box + 2 * (size_t)i * dim, 2 * dim * sizeof *box);
    count[k] = f->count[i];
    right[k] = 0;
    if (f->right[i] != 0 && f->count[i] > leaf) {
        pack_nodes(f, i + 1, leaf, box, right, count, at);
        right[k] = pack_nodes(f, f->right[i], leaf, box, right, count, at);
    }
    return k;
}

/* nodes of the kept tree */
static size_t
kept_nodes(const sl2_fold *f, uint32_t i, uint32_t leaf)
{
    if (f->right[i] == 0 || f->count[i] <= leaf) {
        return 1;
    }
    return 1 + kept_nodes(f, i + 1, leaf) + kept_nodes(f, f->right[i], leaf);
}

sl2_status
sl2_fold_pack(const sl2_fold *f, int depth, int leaf, void **data, size_t *size, sl2_error *err)
{
    *data = NULL;
    *size = 0;
    if (!f || depth < 0 || leaf < 1) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_fold_pack: no fold, or depth %d < 0 or leaf %d < 1",
                       depth, leaf);
    }
    uint32_t depths = depth >= f->depths - 1 ? (uint32_t)f->depths : (uint32_t)depth + 1;
    size_t dim = (size_t)f->dim, clusters = f->depth_off[depths];
    size_t nodes = kept_nodes(f, 0, (uint32_t)leaf);
    size_t total = PACK_HEADER + 8 * (depths + 1) + 8 * clusters * (dim + 2) + 4 * nodes * (2 * dim + 2);
    unsigned char *b = sl2i_calloc(1, total);
    float *box = sl2i_malloc_array(nodes * 2 * dim, sizeof *box);
    uint32_t *right = sl2i_malloc_array(nodes, sizeof *right), *count = sl2i_malloc_array(nodes, sizeof *count);
    if (!b || !box || !right || !count) {
        sl2i_free(b);
        sl2i_free(box);
        sl2i_free(right);
        sl2i_free(count);
        return SL2_ENOMEM_ERR(err, "a packed fold");
    }
    uint32_t at = 0;
    pack_nodes(f, 0, (uint32_t)leaf, box, right, count, &at);
    memcpy(b, SL2_FOLD_MAGIC, 8);
    sl2i_put_le32(b + 8, SL2_FOLD_VERSION);
    sl2i_put_le32(b + 12, (uint32_t)dim);
    sl2i_put_le64(b + 16, f->nv);
    sl2i_put_le64(b + 24, f->nf);
    sl2i_put_le32(b + 32, depths);
    sl2i_put_le32(b + 36, (uint32_t)leaf);
    sl2i_put_le64(b + 40, nodes);
    sl2i_put_le64(b + 48, clusters);
    unsigned char *p = b + PACK_HEADER;
    for (size_t d = 0; d <= depths; d++, p += 8) {
        sl2i_put_le64(p, f->depth_off[d]);
    }
    for (size_t i = 0; i < clusters * dim; i++, p += 8) {
        sl2i_put_lef64(p, f->cc[i]);
    }
    for (size_t i = 0; i < clusters; i++, p += 8) {
        sl2i_put_lef64(p, f->cw[i]);
    }
    for (size_t i = 0; i < clusters; i++, p += 8) {
        sl2i_put_lef64(p, f->ce[i]);
    }
    for (size_t i = 0; i < nodes * 2 * dim; i++, p += 4) {
        uint32_t u;
        memcpy(&u, &box[i], 4);
        sl2i_put_le32(p, u);
    }
    for (size_t i = 0; i < nodes; i++, p += 4) {
        sl2i_put_le32(p, right[i]);
    }
    for (size_t i = 0; i < nodes; i++, p += 4) {
        sl2i_put_le32(p, count[i]);
    }
    sl2i_put_le32(b + 56, pack_crc(b, total));
    sl2i_free(box);
    sl2i_free(right);
    sl2i_free(count);
    *data = b;
    *size = total;
    return SL2_OK;
}

/* The kept tree must be a proper preorder tree (every node reached once,
 * in index order, children's counts adding up) no deeper than the bound's
 * stack allows; returns the next index expected, or 0 on a defect (*bad
 * says at which node). */
static uint32_t
check_tree(const sl2_fold *f, uint32_t i, int depth, uint32_t *bad)
{
    if (i >= f->nodes || depth > 60 || f->count[i] == 0) {
        *bad = i;
        return 0;
    }
    uint32_t r = f->right[i];
    if (r == 0) {
        return i + 1;
    }
    uint32_t next = check_tree(f, i + 1, depth + 1, bad);
    if (next == 0 || next != r || (uint64_t)f->count[i + 1] + f->count[r] != f->count[i]) {
        if (next != 0) {
            *bad = i;
        }
        return 0;
    }
    return check_tree(f, r, depth + 1, bad);
}

sl2_status
sl2_fold_unpack(const void *data, size_t size, sl2_fold **out, sl2_error *err)
{
    *out = NULL;
    const unsigned char *b = data;
    if (!b || size < PACK_HEADER || memcmp(b, SL2_FOLD_MAGIC, 8) != 0) {
        return SL2_ERR(err, SL2_EFORMAT, NULL, "not a packed fold (%zu bytes, no SL2FOLD header)", size);
    }
    uint32_t version = sl2i_get_le32(b + 8), dim = sl2i_get_le32(b + 12);
    if (version != SL2_FOLD_VERSION) {
        return SL2_ERR(err, SL2_EFORMAT, NULL, "packed fold of version %u; this build reads version %u "
                       "(fold the embedding again)", version, SL2_FOLD_VERSION);
    }
    uint64_t nv = sl2i_get_le64(b + 16), nf = sl2i_get_le64(b + 24), nodes = sl2i_get_le64(b + 40),
             clusters = sl2i_get_le64(b + 48);
    uint32_t depths = sl2i_get_le32(b + 32), leaf = sl2i_get_le32(b + 36);
    if (dim < 1 || dim > SL2_MAX_DIM || depths < 1 || depths > SL2_FOLD_MAX_DEPTH + 1 || leaf < 1 ||
        nv < 1 || nv > UINT32_MAX / 2 || nf < 1 || nf > UINT32_MAX / 2 || nodes < 1 || nodes > 2 * nf - 1 ||
        clusters < 1 || clusters > ((uint64_t)1 << depths)) {
        return SL2_ERR(err, SL2_EFORMAT, NULL,
                       "packed fold header out of range (dim %u, %llu vertices, %llu triangles, %u "
                       "depths, %llu nodes, %llu clusters)",
                       dim, (unsigned long long)nv, (unsigned long long)nf, depths,
                       (unsigned long long)nodes, (unsigned long long)clusters);
    }
    uint64_t want = PACK_HEADER + 8 * ((uint64_t)depths + 1) + 8 * clusters * (dim + 2) +
                    4 * nodes * (2 * (uint64_t)dim + 2);
    if (want != size) {
        return SL2_ERR(err, SL2_EFORMAT, NULL, "packed fold of %zu bytes; its header describes %llu",
                       size, (unsigned long long)want);
    }
    uint32_t crc = pack_crc(b, size);
    if (crc != sl2i_get_le32(b + 56)) {
        return SL2_ERR(err, SL2_EFORMAT, NULL,
                       "packed fold damaged: checksum %08x, computed %08x (fold the embedding again)",
                       sl2i_get_le32(b + 56), crc);
    }
    sl2_fold *f = sl2i_calloc(1, sizeof *f);
    if (!f) {
        return SL2_ENOMEM_ERR(err, "a fold");
    }
    f->dim = (int)dim;
    f->nv = nv;
    f->nf = nf;
    f->depths = (int)depths;
    f->nodes = nodes;
    f->depth_off = sl2i_malloc_array(depths + 1, sizeof *f->depth_off);
    f->cc = sl2i_malloc_array(clusters * dim, sizeof *f->cc);
    f->cw = sl2i_malloc_array(clusters, sizeof *f->cw);
    f->ce = sl2i_malloc_array(clusters, sizeof *f->ce);
    f->box = sl2i_malloc_array(nodes * 2 * dim, sizeof *f->box);
    f->right = sl2i_malloc_array(nodes, sizeof *f->right);
    f->count = sl2i_malloc_array(nodes, sizeof *f->count);
    if (!f->depth_off || !f->cc || !f->cw || !f->ce || !f->box || !f->right || !f->count) {
        sl2_fold_destroy(f);
        return SL2_ENOMEM_ERR(err, "a fold");
    }
    const unsigned char *p = b + PACK_HEADER;
    for (size_t d = 0; d <= depths; d++, p += 8) {
        f->depth_off[d] = sl2i_get_le64(p);
    }
    for (size_t i = 0; i < clusters * dim; i++, p += 8) {
        f->cc[i] = sl2i_get_lef64(p);
    }
    for (size_t i = 0; i < clusters; i++, p += 8) {
        f->cw[i] = sl2i_get_lef64(p);
    }
    for (size_t i = 0; i < clusters; i++, p += 8) {
        f->ce[i] = sl2i_get_lef64(p);
    }
    for (size_t i = 0; i < nodes * 2 * dim; i++, p += 4) {
        uint32_t u = sl2i_get_le32(p);
        memcpy(&f->box[i], &u, 4);
    }
    for (size_t i = 0; i < nodes; i++, p += 4) {
        f->right[i] = sl2i_get_le32(p);
    }
    for (size_t i = 0; i < nodes; i++, p += 4) {
        f->count[i] = sl2i_get_le32(p);
    }
    const char *what = NULL;
    size_t at = 0;
    /* cluster levels: depth d has 1 <= segments <= 2^d, ending at clusters */
    if (f->depth_off[0] != 0 || f->depth_off[depths] != clusters) {
        what = "cluster offsets";
    }
    for (uint32_t d = 0; d < depths && !what; d++) {
        uint64_t c = f->depth_off[d + 1] - f->depth_off[d];
        if (f->depth_off[d + 1] <= f->depth_off[d] || c > ((uint64_t)1 << d) || c > nv) {
            what = "cluster offsets";
            at = d;
        }
    }
    for (size_t i = 0; i < clusters && !what; i++) {
        bool ok = isfinite(f->cw[i]) && f->cw[i] >= 0 && isfinite(f->ce[i]) && f->ce[i] >= 0;
        for (size_t a = 0; a < dim && ok; a++) {
            ok = isfinite(f->cc[i * dim + a]);
        }
        if (!ok) {
            what = "cluster";
            at = i;
        }
    }
    for (size_t i = 0; i < nodes && !what; i++) {
        const float *lo = f->box + 2 * i * dim, *hi = lo + dim;
        for (size_t a = 0; a < dim; a++) {
            if (!(lo[a] >= 0 && lo[a] <= hi[a] && isfinite(hi[a]))) {
                what = "node box";
                at = i;
                break;
            }
        }
    }
    uint32_t bad = 0;
    if (!what && (f->count[0] != nf || check_tree(f, 0, 0, &bad) != nodes)) {
        what = "tree node";
        at = bad;
    }
    if (what) {
        sl2_fold_destroy(f);
        return SL2_ERR(err, SL2_EFORMAT, NULL, "packed fold damaged: %s %zu is inconsistent", what, at);
    }
    *out = f;
    return SL2_OK;
}
