/* core/src/read_vtk.c: legacy VTK polydata (.vtk), ASCII and BINARY.
 *
 *   # vtk DataFile Version 3.0 | 4.2 | 5.1
 *   title line
 *   ASCII | BINARY
 *   DATASET POLYDATA
 *   POINTS n float|double|...      3 n values
 *   VERTICES / LINES / POLYGONS / TRIANGLE_STRIPS, either
 *     classic:  KEYWORD n size, then n cells "k i1 .. ik" (size values in all)
 *     5.1:      KEYWORD noffsets nconn, OFFSETS type + noffsets values,
 *               CONNECTIVITY type + nconn values
 *   POINT_DATA / CELL_DATA ...     attributes: reading stops here
 *
 * DATASET UNSTRUCTURED_GRID (as meshio writes surfaces) is read too: CELLS
 * (either layout) then CELL_TYPES; triangles (5), quads (9), pixels (8),
 * polygons (7) and triangle strips (6) become faces, vertices and lines
 * (1-4) are skipped, volume and higher-order cells are an error.
 *
 * BINARY data is big endian and starts right after its keyword line.
 * VERTICES and LINES are skipped; each triangle of a strip is one face.
 * FIELD and METADATA blocks are skipped.
 */
#include "read_int.h"

#include <stdio.h>
#include <string.h>
#include <strings.h>

typedef struct vtk {
    sl2i_text t;
    bool binary;
    const char *name;
    sl2i_soup *s;
    sl2_error *err;
    char where[SL2_ERROR_WHERE_LEN];
    char desc[64];
    /* UNSTRUCTURED_GRID: cells are held until CELL_TYPES says what they are. */
    int64_t *ug_start; /* ug_ncells + 1 offsets into ug_conn */
    int64_t *ug_conn;
    size_t ug_ncells, ug_cap_cells, ug_nconn, ug_cap_conn;
    bool ug_have_cells;
} vtk;

static const char *
here(vtk *v)
{
    if (v->binary) {
        sl2i_where_byte(v->where, sizeof v->where, v->name, (size_t)(v->t.p - v->t.base));
    } else {
        sl2i_where_line(v->where, sizeof v->where, v->name, v->t.line);
    }
    return v->where;
}

/* "name:12: " or "name: byte 345: " prefix, the same place as here(). */
#define VTK_ERR(v, code, fmt, ...)                                                           \
    SL2_ERR((v)->err, (code), here(v), "%s: " fmt, (v)->where, __VA_ARGS__)

static bool
kw_is(const char *tok, size_t len, const char *kw)
{
    return strlen(kw) == len && strncasecmp(tok, kw, len) == 0;
}

static sl2i_type
parse_type(const char *tok, size_t len)
{
    static const struct { const char *name; sl2i_type t; } types[] = {
        {"unsigned_char", SL2I_U8},  {"char", SL2I_I8},          {"unsigned_short", SL2I_U16},
        {"short", SL2I_I16},         {"unsigned_int", SL2I_U32}, {"int", SL2I_I32},
        {"unsigned_long", SL2I_U64}, {"long", SL2I_I64},         {"float", SL2I_F32},
        {"double", SL2I_F64},        {"vtktypeint64", SL2I_I64}, {"vtktypeuint64", SL2I_U64},
        {"vtktypeint32", SL2I_I32},  {"vtktypeuint32", SL2I_U32}, {"vtkidtype", SL2I_I64},
    };
    for (size_t i = 0; i < sizeof types / sizeof types[0]; i++) {
        if (kw_is(tok, len, types[i].name)) {
            return types[i].t;
        }
    }
    return SL2I_NONE;
}

/* Next keyword-line token (skipping blank lines). */
static void
keyword(vtk *v, const char **tok, size_t *len)
{
    sl2i_text_skip_space(&v->t, 0);
    sl2i_text_token(&v->t, tok, len);
}

static bool
count_token(vtk *v, int64_t *out)
{
    const char *tok;
    size_t len;
    sl2i_text_token(&v->t, &tok, &len);
    return sl2i_parse_int64(tok, len, out) && *out >= 0;
}

/* Enter the data after a keyword line: binary data starts after its '\n'. */
static void
begin_data(vtk *v)
{
    if (v->binary) {
        sl2i_text_next_line(&v->t);
    }
}

/* Can `count` values of `type` still fit? */
static bool
fits(vtk *v, uint64_t count, sl2i_type type)
{
    uint64_t per = v->binary ? sl2i_type_size(type) : 2;
    size_t left = sl2i_text_left(&v->t);
    return count <= left && count * per <= (uint64_t)left + !v->binary;
}

static sl2_status
value(vtk *v, sl2i_type type, bool want_int, double *d, int64_t *i, const char *what)
{
    if (v->binary) {
        size_t sz = sl2i_type_size(type);
        if (sl2i_text_left(&v->t) < sz) {
            return VTK_ERR(v, SL2_EFORMAT, "the file ends inside %s", what);
        }
        const unsigned char *b = (const unsigned char *)v->t.p;
        if (want_int) {
            *i = sl2i_get_int(b, type, true);
        } else {
            *d = sl2i_get_double(b, type, true);
        }
        v->t.p += sz;
        return SL2_OK;
    }
    const char *tok;
    size_t len;
    sl2i_text_skip_space(&v->t, 0);
    sl2i_text_token(&v->t, &tok, &len);
    bool ok = want_int ? sl2i_parse_int64(tok, len, i) : sl2i_parse_double(tok, len, d);
    if (!ok) {
        return VTK_ERR(v, SL2_EFORMAT, "expected %s %s, found %s",
                       want_int ? "an integer in" : "a number in", what,
                       sl2i_tok_desc(v->desc, sizeof v->desc, tok, len, v->t.p >= v->t.end));
    }
    return SL2_OK;
}

static sl2_status
read_points(vtk *v)
{
    const char *tok;
    size_t len;
    int64_t n;
    if (v->s->nv > 0) {
        return VTK_ERR(v, SL2_EFORMAT, "%s", "a second POINTS section");
    }
    if (!count_token(v, &n)) {
        return VTK_ERR(v, SL2_EFORMAT, "%s", "expected the point count after POINTS");
    }
    sl2i_text_token(&v->t, &tok, &len);
    sl2i_type type = parse_type(tok, len);
    if (type == SL2I_NONE) {
        return VTK_ERR(v, SL2_EFORMAT, "unknown POINTS data type %s",
                       sl2i_tok_desc(v->desc, sizeof v->desc, tok, len, false));
    }
    begin_data(v);
    if (!fits(v, 3 * (uint64_t)n, type)) {
        return VTK_ERR(v, SL2_EFORMAT,
                       "header claims %lld vertices but the file holds only %zu more bytes",
                       (long long)n, sl2i_text_left(&v->t));
    }
    if ((uint64_t)n > v->s->opts->max_vertices) {
        return VTK_ERR(v, SL2_ELIMIT, "header claims %lld vertices, more than the limit of %zu",
                       (long long)n, v->s->opts->max_vertices);
    }
    sl2_status st = sl2i_soup_reserve(v->s, (size_t)n, 0, v->name, v->err);
    for (int64_t i = 0; i < n && st == SL2_OK; i++) {
        double xyz[3];
        char what[48];
        snprintf(what, sizeof what, "point %lld", (long long)i);
        for (int k = 0; k < 3 && st == SL2_OK; k++) {
            st = value(v, type, false, &xyz[k], NULL, what);
        }
        if (st == SL2_OK) {
            st = sl2i_soup_add_vertex(v->s, xyz[0], xyz[1], xyz[2], v->name, v->err);
        }
    }
    return st;
}

typedef enum { CELLS_SKIP, CELLS_POLYGONS, CELLS_STRIPS, CELLS_COLLECT } cell_kind;

static sl2_status
grow(int64_t **a, size_t *cap, size_t n, sl2_error *err)
{
    if (n <= *cap) {
        return SL2_OK;
    }
    size_t ncap = n < 16 ? 16 : n;
    int64_t *na = sl2i_realloc(*a, ncap * sizeof(**a));
    if (!na) {
        return SL2_ENOMEM_ERR(err, "a VTK cell");
    }
    *a = na;
    *cap = ncap;
    return SL2_OK;
}

static sl2_status
collect_cell(vtk *v, const int64_t *pts, size_t n)
{
    sl2_status st;
    if (v->ug_ncells + 2 > v->ug_cap_cells) {
        size_t cap = v->ug_cap_cells ? 2 * v->ug_cap_cells : 1024;
        if ((st = grow(&v->ug_start, &v->ug_cap_cells, cap, v->err)) != SL2_OK) {
            return st;
        }
    }
    if (v->ug_nconn + n > v->ug_cap_conn || !v->ug_conn) {
        size_t cap = v->ug_cap_conn ? 2 * v->ug_cap_conn : 4096;
        if (cap < v->ug_nconn + n) {
            cap = v->ug_nconn + n;
        }
        if ((st = grow(&v->ug_conn, &v->ug_cap_conn, cap, v->err)) != SL2_OK) {
            return st;
        }
    }
    if (v->ug_ncells == 0) {
        v->ug_start[0] = 0;
    }
    if (n > 0) {
        memcpy(v->ug_conn + v->ug_nconn, pts, n * sizeof(*pts));
    }
    v->ug_nconn += n;
    v->ug_start[++v->ug_ncells] = (int64_t)v->ug_nconn;
    return SL2_OK;
}

static sl2_status
emit_cell(vtk *v, cell_kind kind, const int64_t *pts, size_t n, const char *where)
{
    if (kind == CELLS_COLLECT) {
        return collect_cell(v, pts, n);
    }
    if (kind == CELLS_POLYGONS) {
        return sl2i_soup_add_polygon(v->s, pts, n, v->name, where, v->err);
    }
    if (kind == CELLS_STRIPS) {
        if (n < 3) {
            return sl2i_soup_add_polygon(v->s, pts, n, v->name, where, v->err);
        }
        for (size_t j = 0; j + 2 < n; j++) {
            /* Every other triangle of a strip is reversed to keep one orientation. */
            int64_t tri[3] = {pts[j + (j & 1)], pts[j + 1 - (j & 1)], pts[j + 2]};
            sl2_status st = sl2i_soup_add_polygon(v->s, tri, 3, v->name, where, v->err);
            if (st != SL2_OK) {
                return st;
            }
        }
    }
    return SL2_OK;
}

/* Read a type name line ("OFFSETS vtktypeint64"). */
static sl2_status
array_header(vtk *v, const char *kw, sl2i_type *type)
{
    const char *tok;
    size_t len;
    keyword(v, &tok, &len);
    if (!kw_is(tok, len, kw)) {
        return VTK_ERR(v, SL2_EFORMAT, "expected %s, found %s", kw,
                       sl2i_tok_desc(v->desc, sizeof v->desc, tok, len, v->t.p >= v->t.end));
    }
    sl2i_text_token(&v->t, &tok, &len);
    *type = parse_type(tok, len);
    if (!sl2i_type_is_int(*type)) {
        return VTK_ERR(v, SL2_EFORMAT, "expected an integer type after %s, found %s", kw,
                       sl2i_tok_desc(v->desc, sizeof v->desc, tok, len, false));
    }
    begin_data(v);
    return SL2_OK;
}

static sl2_status
read_cells(vtk *v, const char *kwname, cell_kind kind)
{
    int64_t n, size;
    sl2_status st = SL2_OK;
    int64_t *pts = NULL, *offs = NULL;
    size_t cap = 0, ocap = 0;
    char what[64], cwhere[SL2_ERROR_WHERE_LEN];

    if (!count_token(v, &n) || !count_token(v, &size)) {
        return VTK_ERR(v, SL2_EFORMAT, "expected two counts after %s", kwname);
    }
    /* Which layout? 5.1 files follow the counts with an OFFSETS line. */
    sl2i_text probe = v->t;
    const char *tok;
    size_t len;
    sl2i_text_next_line(&probe);
    sl2i_text_skip_space(&probe, 0);
    sl2i_text_token(&probe, &tok, &len);
    if (kw_is(tok, len, "OFFSETS")) {
        sl2i_type ot, ct;
        if ((st = array_header(v, "OFFSETS", &ot)) != SL2_OK) {
            return st;
        }
        if (!fits(v, (uint64_t)n, ot)) {
            return VTK_ERR(v, SL2_EFORMAT,
                           "%s claims %lld offsets but the file holds only %zu more bytes",
                           kwname, (long long)n, sl2i_text_left(&v->t));
        }
        if (kind != CELLS_SKIP && (uint64_t)n > v->s->opts->max_faces) {
            return VTK_ERR(v, SL2_ELIMIT, "header claims %lld %s, more than the face limit of %zu",
                           (long long)n, kwname, v->s->opts->max_faces);
        }
        if ((st = grow(&offs, &ocap, (size_t)n, v->err)) != SL2_OK) {
            return st;
        }
        for (int64_t i = 0; i < n && st == SL2_OK; i++) {
            snprintf(what, sizeof what, "the %s offsets", kwname);
            st = value(v, ot, true, NULL, &offs[i], what);
            if (st == SL2_OK && ((i == 0 && offs[0] != 0) || (i > 0 && offs[i] < offs[i - 1]) ||
                                 offs[i] > size)) {
                st = VTK_ERR(v, SL2_EFORMAT,
                             "%s offset %lld is %lld; offsets must start at 0, never decrease "
                             "and stay within the %lld connectivity values", kwname,
                             (long long)i, (long long)offs[i], (long long)size);
            }
        }
        if (st == SL2_OK && n > 0 && offs[n - 1] != size) {
            st = VTK_ERR(v, SL2_EFORMAT, "the last %s offset is %lld but there are %lld "
                         "connectivity values", kwname, (long long)offs[n - 1], (long long)size);
        }
        if (st == SL2_OK) {
            st = array_header(v, "CONNECTIVITY", &ct);
        }
        if (st == SL2_OK && !fits(v, (uint64_t)size, ct)) {
            st = VTK_ERR(v, SL2_EFORMAT,
                         "%s claims %lld connectivity values but the file holds only %zu more "
                         "bytes", kwname, (long long)size, sl2i_text_left(&v->t));
        }
        for (int64_t c = 0; c + 1 < n && st == SL2_OK; c++) {
            size_t k = (size_t)(offs[c + 1] - offs[c]);
            snprintf(cwhere, sizeof cwhere, "%s", here(v));
            snprintf(what, sizeof what, "%s cell %lld", kwname, (long long)c);
            if ((st = grow(&pts, &cap, k, v->err)) != SL2_OK) {
                break;
            }
            for (size_t j = 0; j < k && st == SL2_OK; j++) {
                st = value(v, ct, true, NULL, &pts[j], what);
            }
            if (st == SL2_OK) {
                st = emit_cell(v, kind, pts, k, cwhere);
            }
        }
        goto done;
    }

    begin_data(v);
    if (!fits(v, (uint64_t)size, SL2I_I32)) {
        return VTK_ERR(v, SL2_EFORMAT,
                       "%s claims %lld values but the file holds only %zu more bytes", kwname,
                       (long long)size, sl2i_text_left(&v->t));
    }
    if ((uint64_t)n > (uint64_t)size) {
        return VTK_ERR(v, SL2_EFORMAT, "%s claims %lld cells in only %lld values", kwname,
                       (long long)n, (long long)size);
    }
    if (kind != CELLS_SKIP && (uint64_t)n > v->s->opts->max_faces) {
        return VTK_ERR(v, SL2_ELIMIT, "header claims %lld %s, more than the face limit of %zu",
                       (long long)n, kwname, v->s->opts->max_faces);
    }
    int64_t used = 0;
    for (int64_t c = 0; c < n && st == SL2_OK; c++) {
        int64_t k;
        snprintf(what, sizeof what, "%s cell %lld", kwname, (long long)c);
        snprintf(cwhere, sizeof cwhere, "%s", here(v));
        if ((st = value(v, SL2I_I32, true, NULL, &k, what)) != SL2_OK) {
            break;
        }
        if (k < 0) {
            st = VTK_ERR(v, SL2_EFORMAT, "%s cell %lld claims %lld points; a count cannot be negative",
                         kwname, (long long)c, (long long)k);
            break;
        }
        if (k > size - used - 1) {
            st = VTK_ERR(v, SL2_EFORMAT, "%s cell %lld claims %lld points, more than the %lld "
                         "values left of the declared size", kwname, (long long)c, (long long)k,
                         (long long)(size - used - 1));
            break;
        }
        used += 1 + k;
        if ((st = grow(&pts, &cap, (size_t)k, v->err)) != SL2_OK) {
            break;
        }
        for (int64_t j = 0; j < k && st == SL2_OK; j++) {
            st = value(v, SL2I_I32, true, NULL, &pts[j], what);
        }
        if (st == SL2_OK) {
            st = emit_cell(v, kind, pts, (size_t)k, cwhere);
        }
    }
    if (st == SL2_OK && used != size) {
        st = VTK_ERR(v, SL2_EFORMAT, "%s declares %lld values but its %lld cells hold %lld",
                     kwname, (long long)size, (long long)n, (long long)used);
    }
done:
    sl2i_free(pts);
    sl2i_free(offs);
    return st;
}

/* CELL_TYPES n, then n integers; emits the collected cells. */
static sl2_status
read_cell_types(vtk *v)
{
    int64_t n;
    sl2_status st = SL2_OK;
    char cwhere[SL2_ERROR_WHERE_LEN];
    if (!v->ug_have_cells) {
        return VTK_ERR(v, SL2_EFORMAT, "%s", "CELL_TYPES before CELLS");
    }
    if (!count_token(v, &n) || (uint64_t)n != v->ug_ncells) {
        return VTK_ERR(v, SL2_EFORMAT, "expected CELL_TYPES %zu (one type per cell)",
                       v->ug_ncells);
    }
    begin_data(v);
    if (!fits(v, (uint64_t)n, SL2I_I32)) {
        return VTK_ERR(v, SL2_EFORMAT,
                       "CELL_TYPES claims %lld values but the file holds only %zu more bytes",
                       (long long)n, sl2i_text_left(&v->t));
    }
    for (size_t c = 0; c < v->ug_ncells && st == SL2_OK; c++) {
        int64_t type;
        snprintf(cwhere, sizeof cwhere, "%s", here(v));
        if ((st = value(v, SL2I_I32, true, NULL, &type, "CELL_TYPES")) != SL2_OK) {
            break;
        }
        const int64_t *pts = v->ug_conn + v->ug_start[c];
        size_t k = (size_t)(v->ug_start[c + 1] - v->ug_start[c]);
        switch (type) {
        case 1: case 2: case 3: case 4: /* vertex, poly-vertex, line, poly-line */
            break;
        case 5: case 9: /* triangle, quad */
            if (k != (type == 5 ? 3u : 4u)) {
                st = VTK_ERR(v, SL2_EFORMAT, "cell %zu is a %s with %zu points", c,
                             type == 5 ? "triangle" : "quad", k);
                break;
            }
            st = emit_cell(v, CELLS_POLYGONS, pts, k, cwhere);
            break;
        case 7: /* polygon */
            st = emit_cell(v, CELLS_POLYGONS, pts, k, cwhere);
            break;
        case 8: { /* pixel: corners in raster order */
            if (k != 4) {
                st = VTK_ERR(v, SL2_EFORMAT, "cell %zu is a pixel with %zu points", c, k);
                break;
            }
            int64_t q[4] = {pts[0], pts[1], pts[3], pts[2]};
            st = emit_cell(v, CELLS_POLYGONS, q, 4, cwhere);
            break;
        }
        case 6: /* triangle strip */
            st = emit_cell(v, CELLS_STRIPS, pts, k, cwhere);
            break;
        default:
            st = VTK_ERR(v, SL2_EFORMAT,
                         "cell %zu has VTK cell type %lld, a volume or higher-order cell; "
                         "specl2 reads surfaces (triangles, quads, polygons, strips): extract "
                         "the boundary surface first", c, (long long)type);
        }
    }
    return st;
}

/* FIELD name n, then n arrays "name ncomp ntuples type" + values. */
static sl2_status
skip_field(vtk *v)
{
    const char *tok;
    size_t len;
    int64_t narr;
    sl2i_text_token(&v->t, &tok, &len); /* name */
    if (!count_token(v, &narr)) {
        return VTK_ERR(v, SL2_EFORMAT, "%s", "expected the array count after FIELD");
    }
    for (int64_t a = 0; a < narr; a++) {
        int64_t nc, nt;
        keyword(v, &tok, &len);
        if (len == 0 || !count_token(v, &nc) || !count_token(v, &nt)) {
            return VTK_ERR(v, SL2_EFORMAT, "expected 'name components tuples type' for FIELD "
                           "array %lld", (long long)a);
        }
        sl2i_text_token(&v->t, &tok, &len);
        sl2i_type type = parse_type(tok, len);
        bool is_string = kw_is(tok, len, "string");
        if (type == SL2I_NONE || is_string) {
            return VTK_ERR(v, SL2_EFORMAT, "cannot skip FIELD array of type %s",
                           sl2i_tok_desc(v->desc, sizeof v->desc, tok, len, false));
        }
        begin_data(v);
        if (nc != 0 && (uint64_t)nt > UINT64_MAX / (uint64_t)nc) {
            return VTK_ERR(v, SL2_EFORMAT, "%s", "FIELD array too large");
        }
        uint64_t cnt = (uint64_t)nc * (uint64_t)nt;
        if (!fits(v, cnt, type)) {
            return VTK_ERR(v, SL2_EFORMAT, "FIELD array %lld claims %llu values but the file "
                           "holds only %zu more bytes", (long long)a, (unsigned long long)cnt,
                           sl2i_text_left(&v->t));
        }
        if (v->binary) {
            v->t.p += cnt * sl2i_type_size(type);
        } else {
            for (uint64_t i = 0; i < cnt; i++) {
                double d;
                sl2_status st = value(v, type, false, &d, NULL, "a FIELD array");
                if (st != SL2_OK) {
                    return st;
                }
            }
        }
    }
    return SL2_OK;
}

sl2_status
sl2i_read_vtk(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    vtk v;
    const char *tok;
    size_t len;
    sl2_status st = SL2_OK;

    memset(&v, 0, sizeof v);
    v.name = name;
    v.s = s;
    v.err = err;
    s->format = "vtk";
    sl2i_text_init(&v.t, data, size, name);
    sl2i_text_next_line(&v.t); /* # vtk DataFile Version x.y */
    sl2i_text_next_line(&v.t); /* title */
    keyword(&v, &tok, &len);
    if (kw_is(tok, len, "BINARY")) {
        v.binary = true;
    } else if (!kw_is(tok, len, "ASCII")) {
        return VTK_ERR(&v, SL2_EFORMAT, "expected ASCII or BINARY on the third line, found %s",
                       sl2i_tok_desc(v.desc, sizeof v.desc, tok, len, v.t.p >= v.t.end));
    }
    bool binary = v.binary;
    v.binary = false; /* keyword lines are text; where = line until data starts */
    keyword(&v, &tok, &len);
    if (!kw_is(tok, len, "DATASET")) {
        return VTK_ERR(&v, SL2_EFORMAT, "expected DATASET POLYDATA, found %s",
                       sl2i_tok_desc(v.desc, sizeof v.desc, tok, len, v.t.p >= v.t.end));
    }
    sl2i_text_token(&v.t, &tok, &len);
    bool ugrid = kw_is(tok, len, "UNSTRUCTURED_GRID");
    if (!ugrid && !kw_is(tok, len, "POLYDATA")) {
        return VTK_ERR(&v, SL2_EFORMAT, "only DATASET POLYDATA and UNSTRUCTURED_GRID are "
                       "supported, found %s; save the surface as polydata (e.g. with "
                       "vtkGeometryFilter)", sl2i_tok_desc(v.desc, sizeof v.desc, tok, len, false));
    }
    v.binary = binary;
    bool have_points = false, ugrid_done = false;
    for (;;) {
        keyword(&v, &tok, &len);
        if (len == 0) {
            break; /* end of file */
        }
        if (kw_is(tok, len, "POINTS")) {
            st = read_points(&v);
            have_points = true;
        } else if (ugrid && kw_is(tok, len, "CELLS")) {
            if (v.ug_have_cells) {
                st = VTK_ERR(&v, SL2_EFORMAT, "%s", "a second CELLS section");
            } else {
                st = read_cells(&v, "CELLS", CELLS_COLLECT);
                v.ug_have_cells = true;
            }
        } else if (ugrid && kw_is(tok, len, "CELL_TYPES")) {
            st = read_cell_types(&v);
            ugrid_done = true;
        } else if (!ugrid && kw_is(tok, len, "POLYGONS")) {
            st = read_cells(&v, "POLYGONS", CELLS_POLYGONS);
        } else if (!ugrid && kw_is(tok, len, "TRIANGLE_STRIPS")) {
            st = read_cells(&v, "TRIANGLE_STRIPS", CELLS_STRIPS);
        } else if (!ugrid && kw_is(tok, len, "VERTICES")) {
            st = read_cells(&v, "VERTICES", CELLS_SKIP);
        } else if (!ugrid && kw_is(tok, len, "LINES")) {
            st = read_cells(&v, "LINES", CELLS_SKIP);
        } else if (kw_is(tok, len, "METADATA")) {
            /* Ends at the first empty line. */
            for (;;) {
                sl2i_text_next_line(&v.t);
                if (v.t.p >= v.t.end || sl2i_text_at_eol(&v.t)) {
                    break;
                }
            }
        } else if (kw_is(tok, len, "FIELD")) {
            st = skip_field(&v);
        } else if (kw_is(tok, len, "POINT_DATA") || kw_is(tok, len, "CELL_DATA")) {
            break; /* attributes follow; the geometry is complete */
        } else {
            bool b = v.binary;
            v.binary = false;
            st = VTK_ERR(&v, SL2_EFORMAT, "unexpected %s; expected %s", 
                         sl2i_tok_desc(v.desc, sizeof v.desc, tok, len, false),
                         ugrid ? "POINTS, CELLS, CELL_TYPES, POINT_DATA or CELL_DATA"
                               : "POINTS, POLYGONS, TRIANGLE_STRIPS, VERTICES, LINES, "
                                 "POINT_DATA or CELL_DATA");
            v.binary = b;
        }
        if (st != SL2_OK) {
            goto out;
        }
    }
    if (!have_points) {
        st = VTK_ERR(&v, SL2_EFORMAT, "%s", "the file has no POINTS section");
    } else if (ugrid && v.ug_have_cells && !ugrid_done) {
        st = VTK_ERR(&v, SL2_EFORMAT, "%s", "CELLS without CELL_TYPES");
    }
out:
    sl2i_free(v.ug_start);
    sl2i_free(v.ug_conn);
    return st;
}
