/* Mesh readers: every format and variant on files this test writes itself
 * (a square pyramid with a quad base: exact counts, coordinates, faces and
 * fan triangulation), the real GIfTI surfaces in the shared data compared
 * with their OFF conversions, tests/data/valid/ (MANIFEST: name nv nf), and
 * robustness (every truncation and random byte flips of every generated
 * file must give a clean status, never a crash; run under ASan/valgrind).
 */
#define _GNU_SOURCE
#include <dirent.h>
#include <errno.h>
#include <pthread.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include "sl2/sl2.h"
#include "sl2/alloc_test.h"
#include "../../core/src/read_int.h"
#include "tap.h"

/* ---------------------------------------------------------------- reference */

/* Square pyramid: base quad (0,3,2,1) facing down, four sides; values that
 * float32 cannot hold exactly, so float formats are checked for rounding. */
static const double V[5][3] = {
    {0.1, 0.2, -0.3}, {1.1, 0.2, -0.3}, {1.1, 1.3, -0.3}, {0.1, 1.3, -0.3}, {0.6, 0.75, 0.9},
};
static const int QUAD[4] = {0, 3, 2, 1};
static const int SIDES[4][3] = {{0, 1, 4}, {1, 2, 4}, {2, 3, 4}, {3, 0, 4}};
/* After fan triangulation of the quad: */
static const int TRIS[6][3] = {{0, 3, 2}, {0, 2, 1}, {0, 1, 4}, {1, 2, 4}, {2, 3, 4}, {3, 0, 4}};
static const size_t TRI_FACE_POLY[6] = {0, 0, 1, 2, 3, 4}; /* quad written as a quad */
static const size_t TRI_FACE_TRIS[6] = {0, 1, 2, 3, 4, 5}; /* quad written as 2 triangles */

static char tmpdir[256];

static const char *
tmp(const char *name)
{
    static char buf[512];
    snprintf(buf, sizeof buf, "%s/%s", tmpdir, name);
    return buf;
}

static double
want(int v, int c, bool f32)
{
    return f32 ? (double)(float)V[v][c] : V[v][c];
}

static sl2_mesh_opts opts;

static sl2_status
read_file_soup(const char *path, sl2i_soup *s, sl2_error *err)
{
    size_t n;
    char *d = tap_slurp(path, &n);
    sl2i_soup_init(s, &opts, "unknown");
    sl2_error_clear(err);
    sl2_status st = sl2i_read_soup(d, n, path, s, err);
    free(d);
    return st;
}

/* indexed: vertex order and indices must be the file's; otherwise (STL,
 * welded) triangles are compared by corner positions. */
static void
check_pyramid(const char *label, const char *path, const char *format, bool f32, bool quad,
              bool indexed)
{
    sl2i_soup s;
    sl2_error err = {0};
    sl2_status st = read_file_soup(path, &s, &err);
    if (!tap_ok(st == SL2_OK, "%s: reads (%s)", label, st ? err.message : "ok")) {
        sl2i_soup_finish(&s);
        return;
    }
    tap_str(s.format, format, "%s: format sniffed", label);
    bool ok = s.nv == 5 && s.nt == 6 && s.nfaces == (quad ? 5u : 6u);
    tap_ok(ok, "%s: counts nv=%zu nt=%zu nfaces=%zu", label, s.nv, s.nt, s.nfaces);
    if (!ok) {
        sl2i_soup_finish(&s);
        return;
    }
    bool cok = true, fok = true;
    for (size_t t = 0; t < 6; t++) {
        for (int k = 0; k < 3; k++) {
            int64_t got = s.tri[3 * t + k];
            if (got < 0 || got >= 5) {
                fok = false;
                continue;
            }
            if (indexed) {
                fok &= got == TRIS[t][k];
            }
            for (int c = 0; c < 3; c++) {
                cok &= s.xyz[3 * got + c] == want(TRIS[t][k], c, f32);
            }
        }
        fok &= s.tri_face[t] == (quad ? TRI_FACE_POLY[t] : TRI_FACE_TRIS[t]);
    }
    if (indexed) {
        for (int v = 0; v < 5; v++) {
            for (int c = 0; c < 3; c++) {
                cok &= s.xyz[3 * v + c] == want(v, c, f32);
            }
        }
    }
    tap_ok(cok, "%s: coordinates exact%s", label, f32 ? " (float32 rounding)" : "");
    tap_ok(fok, "%s: faces and triangle->face map exact", label);
    sl2i_soup_finish(&s);

    /* The whole path, validation included. */
    sl2_mesh *m = NULL;
    sl2_error_clear(&err);
    st = sl2_mesh_read(path, &opts, &m, &err);
    if (tap_ok(st == SL2_OK, "%s: sl2_mesh_read accepts it (%s)", label, st ? err.message : "ok")) {
        tap_ok(sl2_mesh_vertex_count(m) == 5 && sl2_mesh_face_count(m) == 6 &&
                   sl2_mesh_input_face_count(m) == (quad ? 5u : 6u),
               "%s: mesh counts", label);
        tap_str(sl2_mesh_format(m), format, "%s: mesh format", label);
    }
    sl2_mesh_destroy(m);
}

static FILE *
open_w(const char *name)
{
    FILE *f = fopen(tmp(name), "wb");
    if (!f) {
        tap_ok(false, "cannot write %s", tmp(name));
        exit(tap_done());
    }
    return f;
}

/* ---------------------------------------------------------------- writers */

static void
write_off(const char *name, int variant)
{
    FILE *f = open_w(name);
    const char *kw = variant == 2 ? "COFF" : variant == 3 ? "NOFF" : "OFF";
    if (variant == 1) {
        fprintf(f, "# leading comment\n%s # keyword comment\n\n# between\n5 5 8 # counts\n", kw);
    } else if (variant == 4) {
        fprintf(f, "%s 5 5 8\n", kw);
    } else if (variant == 5) {
        fprintf(f, "%s\n5 5\n", kw); /* no edge count */
    } else {
        fprintf(f, "%s\n5 5 8\n", kw);
    }
    for (int v = 0; v < 5; v++) {
        fprintf(f, "%.17g %.17g %.17g", V[v][0], V[v][1], V[v][2]);
        if (variant == 2) {
            fprintf(f, " 255 0 0 255");
        } else if (variant == 3) {
            fprintf(f, " 0 0 1");
        } else if (variant == 1) {
            fprintf(f, "   # vertex %d\n\n", v);
            continue;
        }
        fprintf(f, "\n");
    }
    fprintf(f, "4 %d %d %d %d%s\n", QUAD[0], QUAD[1], QUAD[2], QUAD[3],
            variant == 2 ? " 0.5 0.5 0.5" : "");
    for (int t = 0; t < 4; t++) {
        fprintf(f, "3\t%d %d  %d%s\n", SIDES[t][0], SIDES[t][1], SIDES[t][2],
                variant == 1 ? "# side" : "");
    }
    fclose(f);
}

static void
write_obj(const char *name, int variant)
{
    FILE *f = open_w(name);
    fprintf(f, "# OBJ test\nmtllib x.mtl\no pyramid\n");
    for (int v = 0; v < 5; v++) {
        fprintf(f, "v %.17g %.17g %.17g%s\n", V[v][0], V[v][1], V[v][2], variant == 2 ? " 1.0" : "");
        fprintf(f, "vt 0.5 0.5\nvn 0 0 1\n");
    }
    fprintf(f, "g base\nusemtl m\ns 1\n");
    /* variant 0: plain 1-based; 1: v/vt/vn and v//vn; 2: negative (relative) */
    for (int p = 0; p < 5; p++) {
        int n = p == 0 ? 4 : 3;
        const int *ix = p == 0 ? QUAD : SIDES[p - 1];
        fprintf(f, "f");
        for (int k = 0; k < n; k++) {
            int i = ix[k] + 1;
            if (variant == 0) {
                fprintf(f, " %d", i);
            } else if (variant == 1) {
                fprintf(f, (p + k) % 2 ? " %d/%d/%d" : " %d//%d", i, i, i);
            } else {
                fprintf(f, " %d/%d", ix[k] - 5, i);
            }
        }
        fprintf(f, "\n");
    }
    fprintf(f, "l 1 2\n");
    fclose(f);
}

static void
put(FILE *f, const void *p, size_t n, bool big)
{
    const unsigned char *b = p;
    for (size_t i = 0; i < n; i++) {
        fputc(b[big ? n - 1 - i : i], f);
    }
}

static void
put_int(FILE *f, int64_t v, size_t size, bool big)
{
    if (size == 1) {
        uint8_t x = (uint8_t)v;
        put(f, &x, 1, big);
    } else if (size == 2) {
        uint16_t x = (uint16_t)v;
        put(f, &x, 2, big);
    } else if (size == 4) {
        uint32_t x = (uint32_t)v;
        put(f, &x, 4, big);
    } else {
        uint64_t x = (uint64_t)v;
        put(f, &x, 8, big);
    }
}

static void
put_real(FILE *f, double v, bool f32, bool big)
{
    if (f32) {
        float x = (float)v;
        put(f, &x, 4, big);
    } else {
        put(f, &v, 8, big);
    }
}

/* fmt: 0 ascii, 1 le, 2 be. */
static void
write_ply(const char *name, int fmt, bool f32, const char *count_t, size_t count_sz,
          const char *idx_t, size_t idx_sz, const char *list_name)
{
    FILE *f = open_w(name);
    bool big = fmt == 2;
    const char *real = f32 ? "float" : "double";
    fprintf(f, "ply\nformat %s 1.0\ncomment made by test_readers\n",
            fmt == 0 ? "ascii" : fmt == 1 ? "binary_little_endian" : "binary_big_endian");
    fprintf(f, "element vertex 5\nproperty %s x\nproperty %s y\nproperty %s z\n", real, real, real);
    fprintf(f, "property uchar red\nproperty float nx\nproperty list uchar int dummy\n");
    fprintf(f, "element face 5\nproperty uchar flags\nproperty list %s %s %s\n", count_t, idx_t,
            list_name);
    fprintf(f, "property float quality\n");
    fprintf(f, "element edge 2\nproperty int vertex1\nproperty int vertex2\nend_header\n");
    for (int v = 0; v < 5; v++) {
        if (fmt == 0) {
            fprintf(f, "%.17g %.17g %.17g 200 0.5 2 7 8\n", V[v][0], V[v][1], V[v][2]);
        } else {
            for (int c = 0; c < 3; c++) {
                put_real(f, V[v][c], f32, big);
            }
            put_int(f, 200, 1, big);
            put_real(f, 0.5, true, big);
            put_int(f, 2, 1, big);
            put_int(f, 7, 4, big);
            put_int(f, 8, 4, big);
        }
    }
    for (int p = 0; p < 5; p++) {
        int n = p == 0 ? 4 : 3;
        const int *ix = p == 0 ? QUAD : SIDES[p - 1];
        if (fmt == 0) {
            fprintf(f, "1 %d", n);
            for (int k = 0; k < n; k++) {
                fprintf(f, " %d", ix[k]);
            }
            fprintf(f, " 0.25\n");
        } else {
            put_int(f, 1, 1, big);
            put_int(f, n, count_sz, big);
            for (int k = 0; k < n; k++) {
                put_int(f, ix[k], idx_sz, big);
            }
            put_real(f, 0.25, true, big);
        }
    }
    for (int e = 0; e < 2; e++) {
        if (fmt == 0) {
            fprintf(f, "%d %d\n", e, e + 1);
        } else {
            put_int(f, e, 4, big);
            put_int(f, e + 1, 4, big);
        }
    }
    fclose(f);
}

static void
write_stl(const char *name, bool binary, bool solid_header)
{
    FILE *f = open_w(name);
    if (binary) {
        char hdr[80];
        memset(hdr, ' ', sizeof hdr);
        memcpy(hdr, solid_header ? "solid binary but not ascii" : "binary STL", solid_header ? 26 : 10);
        fwrite(hdr, 1, 80, f);
        put_int(f, 6, 4, false);
        for (int t = 0; t < 6; t++) {
            for (int c = 0; c < 3; c++) {
                put_real(f, 0.0, true, false);
            }
            for (int k = 0; k < 3; k++) {
                for (int c = 0; c < 3; c++) {
                    put_real(f, V[TRIS[t][k]][c], true, false);
                }
            }
            put_int(f, 0, 2, false);
        }
    } else {
        fprintf(f, "solid pyramid\n");
        for (int t = 0; t < 6; t++) {
            fprintf(f, "  facet normal 0 0 0\n    outer loop\n");
            for (int k = 0; k < 3; k++) {
                fprintf(f, "      vertex %.17g %.17g %.17g\n", V[TRIS[t][k]][0], V[TRIS[t][k]][1],
                        V[TRIS[t][k]][2]);
            }
            fprintf(f, "    endloop\n  endfacet\n");
        }
        fprintf(f, "endsolid pyramid\n");
    }
    fclose(f);
}

static void
write_freesurfer(const char *name)
{
    FILE *f = open_w(name);
    fputc(0xFF, f);
    fputc(0xFF, f);
    fputc(0xFE, f);
    fprintf(f, "created by test on today\n\n");
    put_int(f, 5, 4, true);
    put_int(f, 6, 4, true);
    for (int v = 0; v < 5; v++) {
        for (int c = 0; c < 3; c++) {
            put_real(f, V[v][c], true, true);
        }
    }
    for (int t = 0; t < 6; t++) {
        for (int k = 0; k < 3; k++) {
            put_int(f, TRIS[t][k], 4, true);
        }
    }
    fprintf(f, "trailing tags are ignored");
    fclose(f);
}

/* layout: 0 classic POLYGONS, 1 VTK 5.1 OFFSETS/CONNECTIVITY, 2 classic with
 * the sides as one TRIANGLE_STRIPS-free polygon list plus VERTICES/LINES. */
static void
write_vtk(const char *name, bool binary, bool f32, int layout)
{
    FILE *f = open_w(name);
    fprintf(f, "# vtk DataFile Version %s\npyramid\n%s\nDATASET POLYDATA\n",
            layout == 1 ? "5.1" : "3.0", binary ? "BINARY" : "ASCII");
    if (layout == 2) {
        fprintf(f, "FIELD FieldData 1\nTIME 1 1 double\n");
        if (binary) {
            put_real(f, 2.5, false, true);
            fprintf(f, "\n");
        } else {
            fprintf(f, "2.5\n");
        }
    }
    fprintf(f, "POINTS 5 %s\n", f32 ? "float" : "double");
    for (int v = 0; v < 5; v++) {
        for (int c = 0; c < 3; c++) {
            if (binary) {
                put_real(f, V[v][c], f32, true);
            } else {
                fprintf(f, "%.17g ", V[v][c]);
            }
        }
        if (!binary) {
            fprintf(f, "\n");
        }
    }
    if (binary) {
        fprintf(f, "\n");
    }
    if (layout == 1) {
        fprintf(f, "METADATA\nINFORMATION 0\n\n");
        fprintf(f, "POLYGONS 6 16\nOFFSETS vtktypeint64\n");
        int64_t off[6] = {0, 4, 7, 10, 13, 16};
        for (int i = 0; i < 6; i++) {
            if (binary) {
                put_int(f, off[i], 8, true);
            } else {
                fprintf(f, "%lld ", (long long)off[i]);
            }
        }
        fprintf(f, "\nCONNECTIVITY vtktypeint64\n");
        for (int p = 0; p < 5; p++) {
            int n = p == 0 ? 4 : 3;
            const int *ix = p == 0 ? QUAD : SIDES[p - 1];
            for (int k = 0; k < n; k++) {
                if (binary) {
                    put_int(f, ix[k], 8, true);
                } else {
                    fprintf(f, "%d ", ix[k]);
                }
            }
        }
        fprintf(f, "\n");
    } else {
        if (layout == 2) {
            fprintf(f, "VERTICES 1 2\n");
            if (binary) {
                put_int(f, 1, 4, true);
                put_int(f, 0, 4, true);
                fprintf(f, "\n");
            } else {
                fprintf(f, "1 0\n");
            }
            fprintf(f, "LINES 1 3\n");
            if (binary) {
                put_int(f, 2, 4, true);
                put_int(f, 0, 4, true);
                put_int(f, 1, 4, true);
                fprintf(f, "\n");
            } else {
                fprintf(f, "2 0 1\n");
            }
        }
        fprintf(f, "POLYGONS 5 21\n");
        for (int p = 0; p < 5; p++) {
            int n = p == 0 ? 4 : 3;
            const int *ix = p == 0 ? QUAD : SIDES[p - 1];
            if (binary) {
                put_int(f, n, 4, true);
            } else {
                fprintf(f, "%d", n);
            }
            for (int k = 0; k < n; k++) {
                if (binary) {
                    put_int(f, ix[k], 4, true);
                } else {
                    fprintf(f, " %d", ix[k]);
                }
            }
            if (!binary) {
                fprintf(f, "\n");
            }
        }
        if (binary) {
            fprintf(f, "\n");
        }
    }
    fprintf(f, "POINT_DATA 5\nSCALARS s float 1\nLOOKUP_TABLE default\n0 1 2 3 4\n");
    fclose(f);
}

/* UNSTRUCTURED_GRID as meshio writes it: the quad as a quad (9) or a pixel
 * (8, raster corner order), the sides as triangles (5), plus a vertex (1)
 * and a line (3) cell that are skipped. */
static void
write_vtk_ugrid(const char *name, bool binary, bool v51, bool pixel)
{
    FILE *f = open_w(name);
    fprintf(f, "# vtk DataFile Version %s\npyramid\n%s\nDATASET UNSTRUCTURED_GRID\nPOINTS 5 double\n",
            v51 ? "5.1" : "4.2", binary ? "BINARY" : "ASCII");
    for (int v = 0; v < 5; v++) {
        for (int c = 0; c < 3; c++) {
            if (binary) {
                put_real(f, V[v][c], false, true);
            } else {
                fprintf(f, "%.17g ", V[v][c]);
            }
        }
    }
    fprintf(f, "\n");
    /* cells: vertex 4; quad; line 0-4; 4 triangles */
    int64_t conn[32];
    int64_t start[8];
    int types[7];
    size_t nc = 0, nconn = 0;
    start[0] = 0;
    conn[nconn++] = 4;
    types[nc] = 1;
    start[++nc] = (int64_t)nconn;
    if (pixel) {
        int px[4] = {QUAD[0], QUAD[1], QUAD[3], QUAD[2]};
        for (int k = 0; k < 4; k++) {
            conn[nconn++] = px[k];
        }
    } else {
        for (int k = 0; k < 4; k++) {
            conn[nconn++] = QUAD[k];
        }
    }
    types[nc] = pixel ? 8 : 9;
    start[++nc] = (int64_t)nconn;
    conn[nconn++] = 0;
    conn[nconn++] = 4;
    types[nc] = 3;
    start[++nc] = (int64_t)nconn;
    for (int t = 0; t < 4; t++) {
        for (int k = 0; k < 3; k++) {
            conn[nconn++] = SIDES[t][k];
        }
        types[nc] = 5;
        start[++nc] = (int64_t)nconn;
    }
    if (v51) {
        fprintf(f, "CELLS %zu %zu\nOFFSETS vtktypeint64\n", nc + 1, nconn);
        for (size_t i = 0; i <= nc; i++) {
            binary ? put_int(f, start[i], 8, true) : (void)fprintf(f, "%lld ", (long long)start[i]);
        }
        fprintf(f, "\nCONNECTIVITY vtktypeint64\n");
        for (size_t i = 0; i < nconn; i++) {
            binary ? put_int(f, conn[i], 8, true) : (void)fprintf(f, "%lld ", (long long)conn[i]);
        }
    } else {
        fprintf(f, "CELLS %zu %zu\n", nc, nconn + nc);
        for (size_t c = 0; c < nc; c++) {
            int64_t k = start[c + 1] - start[c];
            binary ? put_int(f, k, 4, true) : (void)fprintf(f, "%lld", (long long)k);
            for (int64_t j = start[c]; j < start[c + 1]; j++) {
                binary ? put_int(f, conn[j], 4, true) : (void)fprintf(f, " %lld", (long long)conn[j]);
            }
            if (!binary) {
                fprintf(f, "\n");
            }
        }
    }
    fprintf(f, "\nCELL_TYPES %zu\n", nc);
    for (size_t c = 0; c < nc; c++) {
        binary ? put_int(f, types[c], 4, true) : (void)fprintf(f, "%d\n", types[c]);
    }
    fprintf(f, "\nCELL_DATA %zu\nSCALARS c int 1\nLOOKUP_TABLE default\n", nc);
    fclose(f);
}

/* A triangle strip covering the same surface: 0 1 4 ... is not one strip, so
 * write the sides as the strip 0 1 4 2? No: strips are checked on their own
 * little mesh (a quad as the strip a b c d = triangles abc, cbd). */
static void
check_vtk_strip(bool binary)
{
    const char *path = tmp(binary ? "strip_bin.vtk" : "strip.vtk");
    FILE *f = fopen(path, "wb");
    fprintf(f, "# vtk DataFile Version 3.0\nstrip\n%s\nDATASET POLYDATA\nPOINTS 5 float\n",
            binary ? "BINARY" : "ASCII");
    for (int v = 0; v < 5; v++) {
        for (int c = 0; c < 3; c++) {
            if (binary) {
                put_real(f, V[v][c], true, true);
            } else {
                fprintf(f, "%.9g ", (double)(float)V[v][c]);
            }
        }
    }
    fprintf(f, "\nTRIANGLE_STRIPS 1 6\n");
    int strip[6] = {5, 0, 1, 3, 2, 4};
    for (int i = 0; i < 6; i++) {
        if (binary) {
            put_int(f, strip[i], 4, true);
        } else {
            fprintf(f, "%d ", strip[i]);
        }
    }
    fprintf(f, "\n");
    fclose(f);
    sl2i_soup s;
    sl2_error err = {0};
    sl2_status st = read_file_soup(path, &s, &err);
    /* strip 0 1 3 2 4: (0,1,3), (3,1,2) reversed, (3,2,4) */
    static const int64_t wt[9] = {0, 1, 3, 3, 1, 2, 3, 2, 4};
    bool ok = st == SL2_OK && s.nv == 5 && s.nt == 3 && memcmp(s.tri, wt, sizeof wt) == 0;
    tap_ok(ok, "vtk %s TRIANGLE_STRIPS: alternate triangles reversed (%s)",
           binary ? "binary" : "ascii", st ? err.message : "ok");
    sl2i_soup_finish(&s);
}

/* extras: every element GIfTI defines, each where it belongs (metadata,
 * a label table, a coordinate transform), and elements of another schema
 * holding GIfTI names, which libgiftiio skips */
static void
write_gifti_ascii(const char *name, bool col_major, bool extras)
{
    FILE *f = open_w(name);
    fprintf(f, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
               "<!DOCTYPE GIFTI SYSTEM \"http://www.nitrc.org/frs/download.php/115/gifti.dtd\">\n"
               "<GIFTI Version=\"1.0\" NumberOfDataArrays=\"2\">\n");
    if (extras) {
        fprintf(f, "<MetaData><MD><Name>AnatomicalStructurePrimary</Name><Value>CortexLeft</Value></MD>"
                   "</MetaData>\n<LabelTable><Label Key=\"0\">unknown</Label></LabelTable>\n"
                   "<x:Extra xmlns:x=\"urn:example\"><MetaData><MetaData/></MetaData><Name>n</Name>"
                   "<MatrixData>1</MatrixData></x:Extra>\n");
    }
    const char *order = col_major ? "ColumnMajorOrder" : "RowMajorOrder";
    fprintf(f, "<DataArray Intent=\"NIFTI_INTENT_POINTSET\" DataType=\"NIFTI_TYPE_FLOAT32\" "
               "ArrayIndexingOrder=\"%s\" Dimensionality=\"2\" Dim0=\"5\" Dim1=\"3\" "
               "Encoding=\"ASCII\" Endian=\"LittleEndian\" ExternalFileName=\"\" "
               "ExternalFileOffset=\"\">\n", order);
    if (extras) {
        fprintf(f, "<MetaData><MD><Name>Name</Name><Value>pyramid</Value></MD><Other/></MetaData>\n"
                   "<CoordinateSystemTransformMatrix><DataSpace>NIFTI_XFORM_UNKNOWN</DataSpace>"
                   "<TransformedSpace>NIFTI_XFORM_UNKNOWN</TransformedSpace>"
                   "<MatrixData>1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1</MatrixData>"
                   "</CoordinateSystemTransformMatrix>\n");
    }
    fprintf(f, "<Data>");
    for (int i = 0; i < 15; i++) {
        int v = col_major ? i % 5 : i / 3, c = col_major ? i / 5 : i % 3;
        fprintf(f, "%.9g ", (double)(float)V[v][c]);
    }
    fprintf(f, "</Data>\n</DataArray>\n");
    fprintf(f, "<DataArray Intent=\"NIFTI_INTENT_TRIANGLE\" DataType=\"NIFTI_TYPE_INT32\" "
               "ArrayIndexingOrder=\"%s\" Dimensionality=\"2\" Dim0=\"6\" Dim1=\"3\" "
               "Encoding=\"ASCII\" Endian=\"LittleEndian\" ExternalFileName=\"\" "
               "ExternalFileOffset=\"\">\n<Data>", order);
    for (int i = 0; i < 18; i++) {
        int t = col_major ? i % 6 : i / 3, k = col_major ? i / 6 : i % 3;
        fprintf(f, "%d ", TRIS[t][k]);
    }
    fprintf(f, "</Data>\n</DataArray>\n</GIFTI>\n");
    fclose(f);
}

/* gzip a file with zlib (the gzip container, not a raw deflate stream). */
static void
gzip_file(const char *src_name, const char *dst_name)
{
    size_t n;
    char *d = tap_slurp(tmp(src_name), &n);
    gzFile g = gzopen(tmp(dst_name), "wb");
    gzwrite(g, d, (unsigned)n);
    gzclose(g);
    free(d);
}

/* ---------------------------------------------------------------- real GIfTI */

static void
compare_gifti_off(const char *gii, const char *off)
{
    sl2i_soup a, b;
    sl2_error err = {0};
    char gpath[1024];
    snprintf(gpath, sizeof gpath, "%s", tap_data(gii));
    sl2_status sa = read_file_soup(gpath, &a, &err);
    tap_ok(sa == SL2_OK, "%s reads (%s)", gii, sa ? err.message : "ok");
    sl2_status sb = read_file_soup(tap_data(off), &b, &err);
    tap_ok(sb == SL2_OK, "%s reads (%s)", off, sb ? err.message : "ok");
    if (sa == SL2_OK && sb == SL2_OK) {
        tap_ok(a.nv == b.nv && a.nt == b.nt, "%s: %zu vertices %zu triangles, OFF has %zu %zu",
               gii, a.nv, a.nt, b.nv, b.nt);
        if (a.nv == b.nv && a.nt == b.nt) {
            double worst = 0;
            for (size_t i = 0; i < 3 * a.nv; i++) {
                /* The OFF files were written from the float32 GIfTI data with
                 * limited digits: equal to float precision, relative 1e-6. */
                double d = fabs(a.xyz[i] - b.xyz[i]) / fmax(1.0, fabs(b.xyz[i]));
                worst = fmax(worst, d);
            }
            tap_ok(worst <= 1e-6, "%s: coordinates match the OFF to float precision (worst "
                   "relative difference %.2g)", gii, worst);
            tap_ok(memcmp(a.tri, b.tri, 3 * a.nt * sizeof(int64_t)) == 0,
                   "%s: faces identical to the OFF", gii);
        }
    }
    sl2i_soup_finish(&a);
    sl2i_soup_finish(&b);
}

/* ---------------------------------------------------------------- valid/ */

/* Corner positions of every triangle of m equal those of the same triangle
 * of ref (triangle order is the file's in every format; vertex order is not
 * for STL, which welds), to float precision. */
static void
compare_to_ref(const char *fname, const sl2_mesh *m, const char *ref_rel)
{
    sl2_mesh *r = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    if (!tap_ok(sl2_mesh_read(tap_data(ref_rel), &opts, &r, &err) == SL2_OK, "reference %s reads",
                ref_rel)) {
        return;
    }
    size_t nf = sl2_mesh_face_count(m);
    bool same = nf == sl2_mesh_face_count(r);
    double worst = 0;
    const double *pm = sl2_mesh_positions(m), *pr = sl2_mesh_positions(r);
    const int32_t *fm = sl2_mesh_faces(m), *fr = sl2_mesh_faces(r);
    for (size_t i = 0; same && i < 3 * nf; i++) {
        for (int c = 0; c < 3; c++) {
            double a = pm[3 * (size_t)fm[i] + (size_t)c], b = pr[3 * (size_t)fr[i] + (size_t)c];
            worst = fmax(worst, fabs(a - b) / fmax(1.0, fabs(b)));
        }
    }
    tap_ok(same && worst <= 1e-6, "valid/%s: every triangle corner matches %s (worst relative "
           "difference %.2g)", fname, ref_rel, worst);
    sl2_mesh_destroy(r);
}

static void
check_valid_folder(void)
{
    char mpath[1024];
    snprintf(mpath, sizeof mpath, "%s", tap_testdata("valid/MANIFEST"));
    FILE *f = fopen(mpath, "r");
    if (!tap_ok(f != NULL, "tests/data/valid/MANIFEST exists")) {
        return;
    }
    char line[512], fname[256], fmt[32], ref[256];
    size_t nv, nf, nin, count = 0;
    while (fgets(line, sizeof line, f)) {
        if (line[0] == '#' || line[0] == '\n') {
            continue;
        }
        int fields = sscanf(line, "%255s %31s %zu %zu %zu %255s", fname, fmt, &nv, &nf, &nin, ref);
        if (fields < 5) {
            tap_ok(false, "MANIFEST line '%s' has 5 or 6 fields", line);
            continue;
        }
        char rel[300];
        snprintf(rel, sizeof rel, "valid/%s", fname);
        sl2_mesh *m = NULL;
        sl2_error err;
        sl2_error_clear(&err);
        sl2_status st = sl2_mesh_read(tap_testdata(rel), &opts, &m, &err);
        if (tap_ok(st == SL2_OK, "valid/%s reads (%s)", fname, st ? err.message : "ok")) {
            tap_ok(sl2_mesh_vertex_count(m) == nv && sl2_mesh_face_count(m) == nf &&
                       sl2_mesh_input_face_count(m) == nin,
                   "valid/%s: %zu vertices, %zu triangles, %zu input faces (want %zu %zu %zu)",
                   fname, sl2_mesh_vertex_count(m), sl2_mesh_face_count(m),
                   sl2_mesh_input_face_count(m), nv, nf, nin);
            tap_str(sl2_mesh_format(m), fmt, "valid/%s: format", fname);
            if (fields == 6) {
                compare_to_ref(fname, m, ref);
            }
        }
        sl2_mesh_destroy(m);
        count++;
    }
    fclose(f);
    tap_ok(count >= 5, "MANIFEST lists %zu files", count);
}

/* ---------------------------------------------------------------- robustness */

static uint64_t rng = 0x9E3779B97F4A7C15u;

static uint64_t
next_rand(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return rng;
}

static void
torture(const char *name)
{
    size_t n;
    char *d = tap_slurp(tmp(name), &n);
    size_t bad = 0;
    /* Every prefix, as its own allocation so ASan sees reads past the end. */
    for (size_t len = 0; len < n; len++) {
        char *c = malloc(len ? len : 1);
        memcpy(c, d, len);
        sl2i_soup s;
        sl2_error err;
        sl2i_soup_init(&s, &opts, "unknown");
        sl2_error_clear(&err);
        sl2_status st = sl2i_read_soup(c, len, "cut", &s, &err);
        if (st != SL2_OK && (err.code != st || err.message[0] == '\0')) {
            bad++;
        }
        sl2i_soup_finish(&s);
        free(c);
    }
    for (int r = 0; r < 300; r++) {
        char *c = malloc(n);
        memcpy(c, d, n);
        int flips = 1 + (int)(next_rand() % 4);
        for (int k = 0; k < flips; k++) {
            size_t at = next_rand() % n;
            uint64_t how = next_rand();
            c[at] = how & 1 ? (char)(how >> 8) : (char)"0123456789-. \n#e/xFf"[(how >> 8) % 20];
        }
        sl2i_soup s;
        sl2_error err;
        sl2i_soup_init(&s, &opts, "unknown");
        sl2_error_clear(&err);
        sl2_status st = sl2i_read_soup(c, n, "flip", &s, &err);
        if (st != SL2_OK && (err.code != st || err.message[0] == '\0')) {
            bad++;
        }
        sl2i_soup_finish(&s);
        free(c);
    }
    tap_ok(bad == 0, "%s: %zu truncations and 300 mutations give clean statuses (%zu bad)", name,
           n, bad);
    free(d);
}

/* Fail the 1st, 2nd, ... allocation of a whole read: every failure must be
 * reported as out_of_memory (never a crash, a leak or another code), and the
 * read must succeed once the failure point is past its last allocation. */
static void
chaos(const char *name)
{
    size_t bad = 0, n;
    bool done = false;
    for (n = 0; n < 2000 && !done; n++) {
        sl2_mesh *m = NULL;
        sl2_error err;
        sl2_error_clear(&err);
        sl2_test_fail_alloc_after((int64_t)n);
        sl2_status st = sl2_mesh_read(tmp(name), &opts, &m, &err);
        sl2_test_fail_alloc_after(-1);
        if (st == SL2_OK) {
            done = true;
        } else if (st != SL2_ENOMEM) {
            bad++;
            tap_diag("%s: allocation %zu failed gives %s: %s", name, n, sl2_status_name(st),
                     err.message);
        }
        sl2_mesh_destroy(m);
    }
    tap_ok(done && bad == 0, "%s: each of the first %zu allocations failing gives out_of_memory",
           name, n - 1);
}

/* Readers are reentrant (GIfTI serialises libgiftiio behind a lock): four
 * threads reading different formats at once all get the right mesh. */
static void *
reader_thread(void *arg)
{
    const char *const *names = arg;
    static _Atomic int failures;
    for (int r = 0; r < 10; r++) {
        for (int i = 0; names[i]; i++) {
            char path[512];
            snprintf(path, sizeof path, "%s/%s", tmpdir, names[i]);
            sl2_mesh *m = NULL;
            sl2_error err;
            sl2_error_clear(&err);
            if (sl2_mesh_read(path, &opts, &m, &err) != SL2_OK || sl2_mesh_vertex_count(m) != 5 ||
                sl2_mesh_face_count(m) != 6) {
                failures++;
            }
            sl2_mesh_destroy(m);
        }
    }
    return (void *)(intptr_t)failures;
}

static void
check_threads(void)
{
    static const char *const names[] = {"row.gii", "col.gii", "ascii.ply", "binary.stl",
                                        "comments.off.gz", "ascii51.vtk", NULL};
    pthread_t th[4];
    for (int i = 0; i < 4; i++) {
        pthread_create(&th[i], NULL, reader_thread, (void *)names);
    }
    intptr_t fails = 0;
    for (int i = 0; i < 4; i++) {
        void *r;
        pthread_join(th[i], &r);
        fails = (intptr_t)r > fails ? (intptr_t)r : fails;
    }
    tap_ok(fails == 0, "4 threads x 10 rounds x 6 files (GIfTI, PLY, STL, gzip OFF, VTK) read "
           "concurrently: %ld failures", (long)fails);
}

/* A gzip bomb: 80 MB of blanks compress to ~80 kB; with tiny limits the
 * decompression stops at the byte limit (limit_exceeded), not at memory. */
static void
check_gzip_bomb(void)
{
    gzFile g = gzopen(tmp("bomb.off.gz"), "wb1");
    static char blanks[1 << 20];
    memset(blanks, ' ', sizeof blanks);
    gzwrite(g, "OFF\n", 4);
    for (int i = 0; i < 80; i++) {
        gzwrite(g, blanks, sizeof blanks);
    }
    gzclose(g);
    sl2_mesh_opts small = opts;
    small.max_vertices = 10;
    small.max_faces = 10;
    sl2_mesh *m = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_status st = sl2_mesh_read(tmp("bomb.off.gz"), &small, &m, &err);
    tap_ok(st == SL2_ELIMIT && strstr(err.message, "decompresses to more than"),
           "gzip bomb stops at the byte limit (%s)", err.message);
    sl2_mesh_destroy(m);
}

/* Pipes (/dev/stdin, <(zcat ...)) have no size: read until end of file. */
static char fifo_path[512];

static void *
fifo_writer(void *arg)
{
    size_t n;
    char *d = tap_slurp((const char *)arg, &n);
    FILE *f = fopen(fifo_path, "wb");
    if (f) {
        fwrite(d, 1, n, f);
        fclose(f);
    }
    free(d);
    return NULL;
}

static void
check_fifo(void)
{
    snprintf(fifo_path, sizeof fifo_path, "%s", tmp("fifo"));
    static char src[512];
    snprintf(src, sizeof src, "%s", tmp("be_float_ushort.ply"));
    if (!tap_ok(mkfifo(fifo_path, 0600) == 0, "mkfifo")) {
        return;
    }
    pthread_t th;
    pthread_create(&th, NULL, fifo_writer, src);
    sl2_mesh *m = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_status st = sl2_mesh_read(fifo_path, &opts, &m, &err);
    pthread_join(th, NULL);
    tap_ok(st == SL2_OK && sl2_mesh_vertex_count(m) == 5 && sl2_mesh_face_count(m) == 6,
           "a binary PLY through a FIFO reads (%s)", st ? err.message : "ok");
    sl2_mesh_destroy(m);
}

/* ---------------------------------------------------------------- main */

int
main(void)
{
    /* Fail on missing fixtures before making the temporary folder. */
    tap_data("originals/gifti");
    tap_testdata("valid");
    snprintf(tmpdir, sizeof tmpdir, "%s/sl2readersXXXXXX", getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp");
    if (!mkdtemp(tmpdir)) {
        tap_ok(false, "mkdtemp");
        return tap_done();
    }
    sl2_mesh_opts_init(&opts);

    static const char *const off_names[] = {"plain.off", "comments.off", "colors.coff",
                                            "normals.noff", "inline.off", "noedges.off"};
    for (int v = 0; v < 6; v++) {
        write_off(off_names[v], v);
        check_pyramid(off_names[v], tmp(off_names[v]), "off", false, true, true);
    }
    static const char *const obj_names[] = {"plain.obj", "slashes.obj", "relative.obj"};
    for (int v = 0; v < 3; v++) {
        write_obj(obj_names[v], v);
        check_pyramid(obj_names[v], tmp(obj_names[v]), "obj", false, true, true);
    }
    write_ply("ascii.ply", 0, false, "uchar", 1, "int", 4, "vertex_indices");
    write_ply("le_float_uchar.ply", 1, true, "uchar", 1, "int", 4, "vertex_indices");
    write_ply("le_double_int.ply", 1, false, "int", 4, "uint", 4, "vertex_index");
    write_ply("be_float_ushort.ply", 2, true, "ushort", 2, "short", 2, "vertex_indices");
    write_ply("be_double_uchar.ply", 2, false, "uint8", 1, "int32", 4, "vertex_indices");
    check_pyramid("ply ascii", tmp("ascii.ply"), "ply", false, true, true);
    check_pyramid("ply le float/uchar", tmp("le_float_uchar.ply"), "ply", true, true, true);
    check_pyramid("ply le double/int/vertex_index", tmp("le_double_int.ply"), "ply", false, true, true);
    check_pyramid("ply be float/ushort", tmp("be_float_ushort.ply"), "ply", true, true, true);
    check_pyramid("ply be double/uchar", tmp("be_double_uchar.ply"), "ply", false, true, true);

    write_stl("ascii.stl", false, false);
    write_stl("binary.stl", true, false);
    write_stl("binary_solid.stl", true, true);
    check_pyramid("stl ascii", tmp("ascii.stl"), "stl", false, false, false);
    check_pyramid("stl binary", tmp("binary.stl"), "stl", true, false, false);
    check_pyramid("stl binary with 'solid' header", tmp("binary_solid.stl"), "stl", true, false, false);

    write_freesurfer("lh.test");
    check_pyramid("freesurfer", tmp("lh.test"), "freesurfer", true, false, true);

    write_vtk("ascii.vtk", false, false, 0);
    write_vtk("binary.vtk", true, true, 0);
    write_vtk("ascii51.vtk", false, false, 1);
    write_vtk("binary51.vtk", true, false, 1);
    write_vtk("field.vtk", false, true, 2); /* POINTS float, but ASCII text keeps double */
    write_vtk("field_bin.vtk", true, false, 2);
    check_pyramid("vtk ascii", tmp("ascii.vtk"), "vtk", false, true, true);
    check_pyramid("vtk binary float", tmp("binary.vtk"), "vtk", true, true, true);
    check_pyramid("vtk 5.1 ascii", tmp("ascii51.vtk"), "vtk", false, true, true);
    check_pyramid("vtk 5.1 binary double", tmp("binary51.vtk"), "vtk", false, true, true);
    check_pyramid("vtk FIELD/VERTICES/LINES skipped", tmp("field.vtk"), "vtk", false, true, true);
    check_pyramid("vtk binary FIELD/VERTICES/LINES", tmp("field_bin.vtk"), "vtk", false, true, true);
    write_vtk_ugrid("ugrid.vtk", false, false, false);
    write_vtk_ugrid("ugrid_bin.vtk", true, false, true);
    write_vtk_ugrid("ugrid51.vtk", false, true, true);
    write_vtk_ugrid("ugrid51_bin.vtk", true, true, false);
    check_pyramid("vtk unstructured grid ascii", tmp("ugrid.vtk"), "vtk", false, true, true);
    check_pyramid("vtk unstructured grid binary, pixel", tmp("ugrid_bin.vtk"), "vtk", false, true, true);
    check_pyramid("vtk 5.1 unstructured grid ascii, pixel", tmp("ugrid51.vtk"), "vtk", false, true, true);
    check_pyramid("vtk 5.1 unstructured grid binary", tmp("ugrid51_bin.vtk"), "vtk", false, true, true);
    check_vtk_strip(false);
    check_vtk_strip(true);

    write_gifti_ascii("row.gii", false, false);
    write_gifti_ascii("col.gii", true, false);
    write_gifti_ascii("extras.gii", false, true);
    check_pyramid("gifti ascii row-major", tmp("row.gii"), "gifti", true, false, true);
    check_pyramid("gifti ascii column-major", tmp("col.gii"), "gifti", true, false, true);
    check_pyramid("gifti with metadata, labels, a transform and foreign elements", tmp("extras.gii"), "gifti", true,
                  false, true);

    /* gzip is undone for any format, and the name plays no part. */
    gzip_file("comments.off", "comments.off.gz");
    gzip_file("be_float_ushort.ply", "mesh.stl");
    gzip_file("row.gii", "row.gii.gz");
    check_pyramid("gzipped OFF", tmp("comments.off.gz"), "off", false, true, true);
    check_pyramid("gzipped PLY named .stl", tmp("mesh.stl"), "ply", true, true, true);
    check_pyramid("gzipped GIfTI", tmp("row.gii.gz"), "gifti", true, false, true);

    /* Limits are checked before anything is allocated. */
    {
        sl2_mesh_opts small = opts;
        small.max_vertices = 4;
        sl2_mesh *m = NULL;
        sl2_error err;
        static const char *const names[] = {"plain.off", "ascii.ply", "lh.test", "ascii.vtk",
                                            "row.gii", "plain.obj", "binary.stl"};
        for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
            sl2_error_clear(&err);
            sl2_status st = sl2_mesh_read(tmp(names[i]), &small, &m, &err);
            tap_ok(st == SL2_ELIMIT && m == NULL, "%s with max_vertices=4: limit_exceeded (%s)",
                   names[i], err.message);
        }
        small = opts;
        small.max_faces = 5;
        sl2_error_clear(&err);
        sl2_status st = sl2_mesh_read(tmp("plain.off"), &small, &m, &err);
        tap_ok(st == SL2_ELIMIT, "6 triangles with max_faces=5: limit_exceeded (%s)", err.message);
    }

    /* Missing file: io_error with errno. */
    {
        sl2_mesh *m = NULL;
        sl2_error err;
        sl2_error_clear(&err);
        sl2_status st = sl2_mesh_read(tmp("does-not-exist.off"), &opts, &m, &err);
        tap_ok(st == SL2_EIO && err.detail != 0, "missing file: io_error with errno (%s)",
               err.message);
        sl2_error_clear(&err);
        st = sl2_mesh_read(tmpdir, &opts, &m, &err);
        tap_ok(st == SL2_EIO, "a directory: io_error (%s)", err.message);
    }

    /* Real GIfTI surfaces against their OFF conversions. */
    compare_gifti_off("originals/gifti/pial_left.gii.gz", "fsaverage5/lh.pial.off");
    compare_gifti_off("originals/gifti/white_right.gii.gz", "fsaverage5/rh.white.off");
    compare_gifti_off("originals/gifti/flat_left.gii.gz", "fsaverage5/lh.flat.off");
    compare_gifti_off("originals/gifti/conte69_5k_left_hemisphere.gii", "conte69_5k/lh.midthickness.off");
    compare_gifti_off("originals/gifti/conte69_32k_rh_sphere.gii", "conte69_32k/rh.sphere.off");
    {
        sl2_mesh *m = NULL;
        sl2_error err;
        sl2_error_clear(&err);
        sl2_status st = sl2_mesh_read(tap_data("originals/gifti/sulc_left.gii.gz"), &opts, &m, &err);
        tap_ok(st == SL2_EFORMAT && strstr(err.message, "no NIFTI_INTENT_POINTSET"),
               "a GIfTI data map (sulc) is refused as not a surface (%s)", err.message);
        sl2_error_clear(&err);
        st = sl2_mesh_read(tap_data("originals/gifti/pial_left.gii.gz"), &opts, &m, &err);
        if (tap_ok(st == SL2_OK, "pial_left.gii.gz through sl2_mesh_read (%s)", err.message)) {
            tap_ok(sl2_mesh_vertex_count(m) == 10242 && sl2_mesh_face_count(m) == 20480,
                   "pial_left.gii.gz: 10242 vertices, 20480 faces");
        }
        sl2_mesh_destroy(m);
    }

    /* Per-vertex GIfTI data (sl2_vertex_data_read*) */
    {
        double *v = NULL;
        size_t n = 0;
        sl2_error err;
        sl2_error_clear(&err);
        sl2_status st = sl2_vertex_data_read(tap_data("originals/gifti/thick_left.gii.gz"), 0, &v, &n, &err);
        /* Python's gzip/base64/zlib/struct decode of the file: min -0.0027941903099417686
         * (resampling leaves a few slightly negative), max 4.655208587646484, no NaN */
        double lo = INFINITY, hi = -INFINITY;
        for (size_t i = 0; st == SL2_OK && i < n; i++) {
            lo = v[i] < lo ? v[i] : lo;
            hi = v[i] > hi ? v[i] : hi;
        }
        tap_ok(st == SL2_OK && n == 10242 && lo == -0.0027941903099417686 && hi == 4.655208587646484,
               "fsaverage5 thick_left.gii.gz: 10242 thicknesses, min %.17g and max %.17g as Python "
               "decodes them (%s)", lo, hi, err.message);
        free(v);
        v = NULL;
        static const char lab[] =
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<GIFTI Version=\"1.0\" NumberOfDataArrays=\"1\">\n"
            "<LabelTable><Label Key=\"0\" Red=\"0\" Green=\"0\" Blue=\"0\" Alpha=\"0\">unknown</Label>"
            "<Label Key=\"7\" Red=\"1\" Green=\"0\" Blue=\"0\" Alpha=\"1\">sulcus</Label></LabelTable>\n"
            "<DataArray Intent=\"NIFTI_INTENT_LABEL\" DataType=\"NIFTI_TYPE_UINT8\" ArrayIndexingOrder=\"RowMajorOrder\" "
            "Dimensionality=\"1\" Dim0=\"4\" Encoding=\"ASCII\" Endian=\"LittleEndian\" ExternalFileName=\"\" "
            "ExternalFileOffset=\"\">\n<Data>0 7 7 0</Data>\n</DataArray>\n</GIFTI>\n";
        sl2_error_clear(&err);
        st = sl2_vertex_data_read_buffer(lab, sizeof lab - 1, "lab.label.gii", 0, &v, &n, &err);
        tap_ok(st == SL2_OK && n == 4 && v[0] == 0 && v[1] == 7 && v[2] == 7 && v[3] == 0,
               "a uint8 ASCII .label.gii gives its keys 0 7 7 0 (%s)", err.message);
        free(v);
        v = NULL;
        sl2_error_clear(&err);
        st = sl2_vertex_data_read_buffer(lab, sizeof lab - 1, "lab.label.gii", 3, &v, &n, &err);
        tap_ok(st == SL2_ELIMIT && v == NULL, "4 values over max_values = 3: limit_exceeded");
        tap_str(err.message, "lab.label.gii: the data array holds 4 values, more than the limit of 3 vertices",
                "  its message");
        /* an array far over the limit is refused from its header, before libgiftiio
         * decodes it (the message of check_sizes, not of the vector's count) */
        static const char big[] =
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<GIFTI Version=\"1.0\" NumberOfDataArrays=\"1\">\n"
            "<DataArray Intent=\"NIFTI_INTENT_SHAPE\" DataType=\"NIFTI_TYPE_FLOAT32\" ArrayIndexingOrder=\"RowMajorOrder\" "
            "Dimensionality=\"1\" Dim0=\"20\" Encoding=\"ASCII\" Endian=\"LittleEndian\" ExternalFileName=\"\" "
            "ExternalFileOffset=\"\">\n<Data>1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20</Data>\n</DataArray>\n</GIFTI>\n";
        sl2_error_clear(&err);
        st = sl2_vertex_data_read_buffer(big, sizeof big - 1, "big.shape.gii", 3, &v, &n, &err);
        tap_ok(st == SL2_ELIMIT && v == NULL, "20 values with max_values = 3: limit_exceeded from the header");
        tap_str(err.message, "big.shape.gii: data array 0 holds 20 values, more than the limit of 18 (three per "
                "allowed vertex or face)", "  its message");
        /* FreeSurfer's mris_convert writes n x 1 arrays, which libgiftiio reads
         * but reports on stderr ("** num_dim violation") at any verbosity: the
         * copy it reads says Dimensionality 1, so nothing is printed (stderr
         * captured), and the values are the same. Whether an array is read
         * does not depend on the patch: one written with a character
         * reference (not patched: the warning is printed) is read too. */
        {
            static const struct {
                const char *dims;
                int arrays;
                bool read, silent;
            } fs[] = {
                {"Dimensionality=\"2\" Dim0=\"4\" Dim1=\"1\"", 1, true, true},
                {"Dimensionality = '3' Dim0=\"4\" Dim1=\"1\" Dim2=\"1\"", 1, true, true},
                {"Dim0=\"4\" Dim1=\"1\" Dimensionality=\"02\"", 1, true, true},
                {"DimensionalityNote=\"\" Dimensionality=\"2\" Dim0=\"4\" Dim1=\"1\"", 1, true, true},
                {"Note=\"a Dimensionality='3'\" Dimensionality=\"2\" Dim0=\"4\" Dim1=\"1\"", 1, true, true},
                {"Dimensionality=\"2\" Dim0=\"4\" Dim1=\"1\"", 70, true, true},
                {"Dimensionality=\"&#51;\" Dim0=\"4\" Dim1=\"1\" Dim2=\"1\"", 1, true, false},
                {"Dimensionality=\"3\" Dim0=\"2\" Dim1=\"2\" Dim2=\"1\"", 1, false, true},
            };
            for (size_t f = 0; f < sizeof fs / sizeof fs[0]; f++) {
                size_t cap = 512 + (size_t)fs[f].arrays * 512, len = 0;
                char *doc = malloc(cap);
                len += (size_t)snprintf(doc, cap, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<GIFTI Version=\"1.0\" "
                                        "NumberOfDataArrays=\"%d\">\n", fs[f].arrays);
                for (int k = 0; k < fs[f].arrays; k++) {
                    len += (size_t)snprintf(doc + len, cap - len,
                                            "<DataArray Intent=\"NIFTI_INTENT_SHAPE\" DataType=\"NIFTI_TYPE_FLOAT32\" "
                                            "ArrayIndexingOrder=\"RowMajorOrder\" %s Encoding=\"ASCII\" "
                                            "Endian=\"LittleEndian\" ExternalFileName=\"\" ExternalFileOffset=\"\">\n"
                                            "<Data>0.5 -1 2 8</Data>\n</DataArray>\n", fs[f].dims);
                }
                len += (size_t)snprintf(doc + len, cap - len, "</GIFTI>\n");
                fflush(stderr);
                int saved = dup(2);
                FILE *capf = fopen(tmp("stderr.txt"), "w+");
                dup2(fileno(capf), 2);
                sl2_error_clear(&err);
                st = sl2_vertex_data_read_buffer(doc, len, "fs.shape.gii", 0, &v, &n, &err);
                fflush(stderr);
                dup2(saved, 2);
                close(saved);
                fseek(capf, 0, SEEK_END);
                long said = ftell(capf);
                fclose(capf);
                free(doc);
                if (fs[f].read) {
                    tap_ok(st == SL2_OK && n == 4 && v[0] == 0.5 && v[1] == -1 && v[2] == 2 && v[3] == 8,
                           "%s (%d arrays): the 4 values (%s)", fs[f].dims, fs[f].arrays, err.message);
                } else {
                    tap_ok(st == SL2_EFORMAT && strstr(err.message, "no data array of one value per vertex"),
                           "%s: a 2 x 2 array, refused (%s)", fs[f].dims, err.message);
                }
                if (fs[f].silent) {
                    tap_ok(said == 0, "  and libgiftiio printed nothing (%ld bytes on stderr)", said);
                }
                free(v);
                v = NULL;
            }
        }
        sl2_error_clear(&err);
        st = sl2_vertex_data_read_buffer("0.5\n1.5\n", 8, "v.txt", 0, &v, &n, &err);
        tap_ok(st == SL2_EFORMAT && v == NULL, "a text file: bad_format");
        tap_str(err.message, "v.txt: neither a GIfTI nor a FreeSurfer curvature-format file", "  its message");
        sl2_error_clear(&err);
        st = sl2_vertex_data_read(tap_data("originals/gifti/pial_left.gii.gz"), 0, &v, &n, &err);
        tap_ok(st == SL2_EFORMAT && strstr(err.message, "is a surface (NIFTI_INTENT_POINTSET), not per-vertex data"),
               "a GIfTI surface is refused as per-vertex data (%s)", err.message);
        sl2_error_clear(&err);
        st = sl2_vertex_data_read(tmp("nonexistent.gii"), 0, &v, &n, &err);
        tap_ok(st == SL2_EIO && err.detail == ENOENT, "a missing file: io_error, ENOENT (%s)", err.message);
        /* writing: labels and scalars round trip through the reader */
        const double lw[5] = {0, 3, -2, 3, 2147483647.0}, sw[3] = {0.25, -1e-3, NAN};
        sl2_error_clear(&err);
        st = sl2_vertex_data_write(tmp("w.label.gii"), lw, 5, true, &err);
        if (tap_ok(st == SL2_OK, "write 5 labels (%s)", err.message)) {
            st = sl2_vertex_data_read(tmp("w.label.gii"), 0, &v, &n, &err);
            tap_ok(st == SL2_OK && n == 5 && memcmp(v, lw, sizeof lw) == 0, "  they read back (%s)", err.message);
            free(v);
            v = NULL;
        }
        st = sl2_vertex_data_write(tmp("w.shape.gii"), sw, 3, false, &err);
        if (tap_ok(st == SL2_OK, "write 3 scalars (%s)", err.message)) {
            st = sl2_vertex_data_read(tmp("w.shape.gii"), 0, &v, &n, &err);
            tap_ok(st == SL2_OK && n == 3 && v[0] == 0.25 && v[1] == (double)(float)-1e-3 && isnan(v[2]),
                   "  they read back as float32 values, nan kept (%s)", err.message);
            free(v);
            v = NULL;
        }
        const double frac[2] = {1, 2.5};
        sl2_error_clear(&err);
        st = sl2_vertex_data_write(tmp("f.label.gii"), frac, 2, true, &err);
        tap_ok(st == SL2_EINVAL && access(tmp("f.label.gii"), F_OK) != 0, "a fractional label: invalid_argument, no file");
        tap_str(err.message, "label 1 is 2.5, not an integer; write labels as integers", "  its message");
    }

    check_valid_folder();

    static const char *const tort[] = {"comments.off", "slashes.obj", "relative.obj", "ascii.ply",
                                       "le_float_uchar.ply", "be_double_uchar.ply", "ascii.stl",
                                       "binary.stl", "lh.test", "ascii.vtk", "binary.vtk",
                                       "ascii51.vtk", "binary51.vtk", "field_bin.vtk",
                                       "ugrid.vtk", "ugrid51_bin.vtk",
                                       "comments.off.gz", "row.gii"};
    for (size_t i = 0; i < sizeof tort / sizeof tort[0]; i++) {
        torture(tort[i]);
    }

    check_threads();
    check_gzip_bomb();
    check_fifo();

    static const char *const ch[] = {"comments.off", "slashes.obj", "be_double_uchar.ply",
                                     "ascii.ply", "ascii.stl", "binary.stl", "lh.test",
                                     "binary51.vtk", "field.vtk", "row.gii.gz", "comments.off.gz"};
    for (size_t i = 0; i < sizeof ch / sizeof ch[0]; i++) {
        chaos(ch[i]);
    }

    /* Clean up the temporary folder. */
    DIR *dir = opendir(tmpdir);
    if (dir) {
        struct dirent *e;
        while ((e = readdir(dir))) {
            if (e->d_name[0] != '.') {
                unlink(tmp(e->d_name));
            }
        }
        closedir(dir);
    }
    rmdir(tmpdir);
    return tap_done();
}
