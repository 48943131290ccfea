/* core/src/curvature.c: mean curvature from the cotangent Laplacian of the
 * coordinates (Meyer, Desbrun, Schroeder, Barr 2003). The lumped mass here is
 * their "mixed" Voronoi area (Voronoi cell inside non-obtuse triangles, half
 * / quarter of an obtuse one), not one third of the triangle areas: with the
 * barycentric third, vertices of unusual valence (the 12 of an icosphere)
 * are off by ~15%, with the mixed area by well under 1%.
 *
 * Laplace(x) = -2 H_geo n for the outward normal n and H_geo = (k1 + k2)/2
 * (positive on a sphere). Discretely Laplace(x) ~ -B^-1 A x, so
 * H_geo = (1/2) (B^-1 A x) . n, and we return H = -H_geo (FreeSurfer's sign:
 * positive in sulci). See sl2/surface.h.
 */
#include <math.h>
#include <string.h>

#include "sl2/surface.h"
#include "surf_int.h"

sl2_status
sl2_vertex_areas(const sl2_mesh *m, double *area, sl2_error *err)
{
    size_t nv = sl2_mesh_vertex_count(m), nf = sl2_mesh_face_count(m);
    const double *x = sl2_mesh_positions(m);
    const int32_t *tri = sl2_mesh_faces(m);
    memset(area, 0, nv * sizeof(double));
    for (size_t t = 0; t < nf; t++) {
        const double *p = x + 3 * (size_t)tri[3 * t], *q = x + 3 * (size_t)tri[3 * t + 1],
                     *r = x + 3 * (size_t)tri[3 * t + 2];
        double u[3] = {q[0] - p[0], q[1] - p[1], q[2] - p[2]};
        double v[3] = {r[0] - p[0], r[1] - p[1], r[2] - p[2]};
        double c[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                       u[0] * v[1] - u[1] * v[0]};
        double a = 0.5 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
        for (int k = 0; k < 3; k++) {
            area[tri[3 * t + k]] += a / 3.0;
        }
    }
    (void)err;
    return SL2_OK;
}

sl2_status
sl2_mean_curvature(const sl2_mesh *m, double *H, sl2_error *err)
{
    sl2i_fem f;
    sl2_status st = sl2i_fem_build(m, &f, err);
    if (st != SL2_OK) {
        return st;
    }
    size_t n = f.nv;
    const double *x = sl2_mesh_positions(m);
    double *buf = sl2i_malloc_array(8 * n, sizeof(double));
    if (!buf) {
        sl2i_fem_finish(&f);
        return SL2_ENOMEM_ERR(err, "the mean curvature");
    }
    double *xc = buf, *mixed = buf + n, *nrm = buf + 2 * n, *lap = buf + 5 * n; /* n,n,3n,3n */
    memset(mixed, 0, n * sizeof(double));
    /* vertex normals (area weighted) and the signed volume */
    memset(nrm, 0, 3 * n * sizeof(double));
    double vol = 0;
    for (size_t t = 0; t < f.nf; t++) {
        const int32_t *v = f.tri + 3 * t;
        const double *p = x + 3 * (size_t)v[0], *q = x + 3 * (size_t)v[1], *r = x + 3 * (size_t)v[2];
        double u[3] = {q[0] - p[0], q[1] - p[1], q[2] - p[2]};
        double w[3] = {r[0] - p[0], r[1] - p[1], r[2] - p[2]};
        double c[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                       u[0] * w[1] - u[1] * w[0]};
        for (int k = 0; k < 3; k++) {
            for (int d = 0; d < 3; d++) {
                nrm[3 * (size_t)v[k] + d] += c[d];
            }
        }
        /* mixed area: squared edge lengths l2[k] opposite vertex k, cot at k */
        const double *P[3] = {p, q, r};
        double l2[3], dotk[3];
        for (int k = 0; k < 3; k++) {
            const double *a = P[(k + 1) % 3], *b = P[(k + 2) % 3], *o = P[k];
            l2[k] = (a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                    (a[2] - b[2]) * (a[2] - b[2]);
            dotk[k] = (a[0] - o[0]) * (b[0] - o[0]) + (a[1] - o[1]) * (b[1] - o[1]) +
                      (a[2] - o[2]) * (b[2] - o[2]);
        }
        double twoA = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), ta = 0.5 * twoA;
        int obtuse = -1;
        for (int k = 0; k < 3; k++) {
            if (dotk[k] < 0) {
                obtuse = k;
            }
        }
        for (int k = 0; k < 3; k++) {
            double ak;
            if (obtuse < 0 && twoA > 0) { /* Voronoi: (|e_j|^2 cot_j + |e_l|^2 cot_l) / 8 */
                int j = (k + 1) % 3, l = (k + 2) % 3;
                ak = (l2[j] * dotk[j] / twoA + l2[l] * dotk[l] / twoA) / 8.0;
            } else {
                ak = (obtuse == k) ? ta / 2 : ta / 4;
            }
            mixed[v[k]] += ak;
        }
        vol += (p[0] * (q[1] * r[2] - q[2] * r[1]) - p[1] * (q[0] * r[2] - q[2] * r[0]) +
                p[2] * (q[0] * r[1] - q[1] * r[0])) / 6.0;
    }
    /* closed surface: orient outward (positive enclosed volume); open: file winding */
    double orient = (f.nboundary == 0 && vol < 0) ? -1.0 : 1.0;
    /* A x, one coordinate at a time */
    for (int d = 0; d < 3; d++) {
        for (size_t i = 0; i < n; i++) {
            xc[i] = x[3 * i + d];
        }
        sl2i_fem_stiffness_apply(&f, xc, lap + d * n);
    }
    for (size_t i = 0; i < n; i++) {
        double *nn = nrm + 3 * i;
        double len = sqrt(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]);
        double dot = 0;
        for (int d = 0; d < 3; d++) {
            dot += lap[d * n + i] * nn[d];
        }
        H[i] = (len > 0 && mixed[i] > 0) ? -0.5 * orient * dot / (len * mixed[i]) : 0.0;
    }
    /* boundary vertices: the Laplacian there carries the boundary term */
    if (f.nboundary) {
        for (size_t i = 0; i < n; i++) {
            if (!f.boundary[i]) {
                continue;
            }
            double s = 0;
            int c = 0;
            for (int64_t e = f.adj_ptr[i]; e < f.adj_ptr[i + 1]; e++) {
                int32_t j = f.adj[e];
                if (!f.boundary[j]) {
                    s += H[j];
                    c++;
                }
            }
            xc[i] = c ? s / c : 0.0;
        }
        for (size_t i = 0; i < n; i++) {
            if (f.boundary[i]) {
                H[i] = xc[i];
            }
        }
    }
    sl2i_free(buf);
    sl2i_fem_finish(&f);
    return SL2_OK;
}
