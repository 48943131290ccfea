/* core/src/read_ply.c: Stanford PLY, ascii and binary (little and big endian).
 *
 * The header declares elements with counts and typed properties; the body
 * holds the elements in header order. We read the vertex element's x, y, z
 * (any numeric type) and the face element's vertex_indices (or
 * vertex_index) list (any integer count and item type); every other
 * property and element is skipped. Counts are checked against the limits
 * and against the bytes the body needs before anything is reserved.
 */
#include "read_int.h"

#include <stdio.h>
#include <string.h>

#define MAX_ELEMS 32
#define MAX_PROPS 64
#define NAME_LEN 48

typedef struct prop {
    char name[NAME_LEN];
    sl2i_type type;       /* scalar type, or the item type of a list */
    sl2i_type count_type; /* SL2I_NONE for scalars */
} prop;

enum { ELEM_OTHER, ELEM_VERTEX, ELEM_FACE };

typedef struct elem {
    char name[NAME_LEN];
    uint64_t count;
    prop props[MAX_PROPS];
    size_t nprops;
    int kind;
    int xyz[3];  /* property index of x, y, z (vertex) */
    int indices; /* property index of the index list (face) */
} elem;

typedef struct ply {
    elem elems[MAX_ELEMS];
    size_t nelems;
    int format; /* 0 ascii, 1 binary le, 2 binary be */
} ply;

static sl2i_type
parse_type(const char *tok, size_t len)
{
    static const struct { const char *name; sl2i_type t; } types[] = {
        {"char", SL2I_I8},     {"int8", SL2I_I8},      {"uchar", SL2I_U8},   {"uint8", SL2I_U8},
        {"short", SL2I_I16},   {"int16", SL2I_I16},    {"ushort", SL2I_U16}, {"uint16", SL2I_U16},
        {"int", SL2I_I32},     {"int32", SL2I_I32},    {"uint", SL2I_U32},   {"uint32", SL2I_U32},
        {"float", SL2I_F32},   {"float32", SL2I_F32},  {"double", SL2I_F64}, {"float64", SL2I_F64},
        {"int64", SL2I_I64},   {"uint64", SL2I_U64},
    };
    for (size_t i = 0; i < sizeof types / sizeof types[0]; i++) {
        if (sl2i_tok_is(tok, len, types[i].name)) {
            return types[i].t;
        }
    }
    return SL2I_NONE;
}

static const char *
elem_noun(const elem *e, char *buf, size_t bufsize)
{
    if (e->kind == ELEM_VERTEX) {
        return "vertices";
    }
    if (e->kind == ELEM_FACE) {
        return "faces";
    }
    snprintf(buf, bufsize, "'%s' elements", e->name);
    return buf;
}

#define HDR_ERR(...)                                                                          \
    do {                                                                                      \
        sl2i_where_line(where, sizeof where, name, t->line);                                  \
        return SL2_ERR(err, SL2_EFORMAT, where, __VA_ARGS__);                                 \
    } while (0)

static sl2_status
parse_header(sl2i_text *t, ply *h, const char *name, sl2_error *err)
{
    char where[SL2_ERROR_WHERE_LEN], desc[64];
    const char *tok;
    size_t len;
    bool have_format = false;

    sl2i_text_next_line(t); /* "ply" */
    for (;;) {
        if (t->p >= t->end) {
            HDR_ERR("%s:%zu: the PLY header has no end_header line", name, t->line);
        }
        if (!sl2i_text_token(t, &tok, &len)) {
            sl2i_text_next_line(t);
            continue;
        }
        if (sl2i_tok_is(tok, len, "end_header")) {
            sl2i_text_next_line(t);
            break;
        }
        if (sl2i_tok_is(tok, len, "comment") || sl2i_tok_is(tok, len, "obj_info")) {
            sl2i_text_next_line(t);
            continue;
        }
        if (sl2i_tok_is(tok, len, "format")) {
            sl2i_text_token(t, &tok, &len);
            if (sl2i_tok_is(tok, len, "ascii")) {
                h->format = 0;
            } else if (sl2i_tok_is(tok, len, "binary_little_endian")) {
                h->format = 1;
            } else if (sl2i_tok_is(tok, len, "binary_big_endian")) {
                h->format = 2;
            } else {
                HDR_ERR("%s:%zu: unknown PLY format %s; expected ascii, binary_little_endian or "
                        "binary_big_endian", name, t->line,
                        sl2i_tok_desc(desc, sizeof desc, tok, len, false));
            }
            have_format = true;
        } else if (sl2i_tok_is(tok, len, "element")) {
            if (h->nelems == MAX_ELEMS) {
                HDR_ERR("%s:%zu: the PLY header declares more than %d elements", name, t->line,
                        MAX_ELEMS);
            }
            elem *e = &h->elems[h->nelems];
            memset(e, 0, sizeof(*e));
            e->xyz[0] = e->xyz[1] = e->xyz[2] = e->indices = -1;
            sl2i_text_token(t, &tok, &len);
            if (len == 0) {
                HDR_ERR("%s:%zu: expected an element name after 'element'", name, t->line);
            }
            snprintf(e->name, sizeof e->name, "%.*s", (int)(len < NAME_LEN ? len : NAME_LEN - 1),
                     tok);
            e->kind = sl2i_tok_is(tok, len, "vertex") ? ELEM_VERTEX
                      : sl2i_tok_is(tok, len, "face") ? ELEM_FACE : ELEM_OTHER;
            for (size_t i = 0; i < h->nelems; i++) {
                if (e->kind != ELEM_OTHER && h->elems[i].kind == e->kind) {
                    HDR_ERR("%s:%zu: the PLY header declares the '%s' element twice", name,
                            t->line, e->name);
                }
            }
            int64_t c;
            sl2i_text_token(t, &tok, &len);
            if (!sl2i_parse_int64(tok, len, &c) || c < 0) {
                HDR_ERR("%s:%zu: expected a count for element '%s', found %s", name, t->line,
                        e->name, sl2i_tok_desc(desc, sizeof desc, tok, len, false));
            }
            e->count = (uint64_t)c;
            h->nelems++;
        } else if (sl2i_tok_is(tok, len, "property")) {
            if (h->nelems == 0) {
                HDR_ERR("%s:%zu: PLY property before any element", name, t->line);
            }
            elem *e = &h->elems[h->nelems - 1];
            if (e->nprops == MAX_PROPS) {
                HDR_ERR("%s:%zu: element '%s' has more than %d properties", name, t->line,
                        e->name, MAX_PROPS);
            }
            prop *p = &e->props[e->nprops];
            memset(p, 0, sizeof(*p));
            sl2i_text_token(t, &tok, &len);
            if (sl2i_tok_is(tok, len, "list")) {
                sl2i_text_token(t, &tok, &len);
                p->count_type = parse_type(tok, len);
                if (!sl2i_type_is_int(p->count_type)) {
                    HDR_ERR("%s:%zu: expected an integer type for a PLY list count, found %s",
                            name, t->line, sl2i_tok_desc(desc, sizeof desc, tok, len, false));
                }
                sl2i_text_token(t, &tok, &len);
            }
            p->type = parse_type(tok, len);
            if (p->type == SL2I_NONE) {
                HDR_ERR("%s:%zu: unknown PLY property type %s", name, t->line,
                        sl2i_tok_desc(desc, sizeof desc, tok, len, false));
            }
            sl2i_text_token(t, &tok, &len);
            if (len == 0) {
                HDR_ERR("%s:%zu: expected a property name", name, t->line);
            }
            snprintf(p->name, sizeof p->name, "%.*s", (int)(len < NAME_LEN ? len : NAME_LEN - 1),
                     tok);
            /* (names of NAME_LEN - 1 bytes or more are kept cut short: such a
             * pair could differ past the cut, so it is not compared) */
            for (size_t q = 0; q < e->nprops && len < NAME_LEN - 1; q++) {
                if (strcmp(e->props[q].name, p->name) == 0) {
                    HDR_ERR("%s:%zu: element '%s' declares property '%s' twice; which one holds "
                            "the data is ambiguous: remove one",
                            name, t->line, e->name, p->name);
                }
            }
            int pi = (int)e->nprops;
            if (e->kind == ELEM_VERTEX && p->count_type == SL2I_NONE) {
                for (int k = 0; k < 3; k++) {
                    if (sl2i_tok_is(tok, len, (const char *[]){"x", "y", "z"}[k])) {
                        e->xyz[k] = pi;
                    }
                }
            }
            if (e->kind == ELEM_FACE && p->count_type != SL2I_NONE && e->indices < 0 &&
                (sl2i_tok_is(tok, len, "vertex_indices") || sl2i_tok_is(tok, len, "vertex_index"))) {
                if (!sl2i_type_is_int(p->type)) {
                    HDR_ERR("%s:%zu: the face list '%s' must have an integer item type", name,
                            t->line, p->name);
                }
                e->indices = pi;
            }
            e->nprops++;
        } else {
            HDR_ERR("%s:%zu: unexpected %s in the PLY header; expected format, element, "
                    "property, comment or end_header", name, t->line,
                    sl2i_tok_desc(desc, sizeof desc, tok, len, false));
        }
        sl2i_text_next_line(t);
    }
    if (!have_format) {
        HDR_ERR("%s:%zu: the PLY header has no format line", name, t->line);
    }
    bool have_vertex = false;
    for (size_t i = 0; i < h->nelems; i++) {
        elem *e = &h->elems[i];
        if (e->kind == ELEM_VERTEX) {
            have_vertex = true;
            if (e->xyz[0] < 0 || e->xyz[1] < 0 || e->xyz[2] < 0) {
                HDR_ERR("%s:%zu: the PLY vertex element needs x, y and z properties", name,
                        t->line);
            }
        }
        if (e->kind == ELEM_FACE && e->indices < 0) {
            HDR_ERR("%s:%zu: the PLY face element has no vertex_indices list", name, t->line);
        }
    }
    if (!have_vertex) {
        HDR_ERR("%s:%zu: the PLY header declares no vertex element", name, t->line);
    }
    return SL2_OK;
}

/* Fewest bytes one element can take in the body. */
static uint64_t
elem_min_bytes(const elem *e, bool binary)
{
    uint64_t n = 0;
    for (size_t i = 0; i < e->nprops; i++) {
        const prop *p = &e->props[i];
        n += binary ? sl2i_type_size(p->count_type != SL2I_NONE ? p->count_type : p->type) : 2;
    }
    return n;
}

static sl2_status
grow_idx(int64_t **idx, size_t *cap, size_t n, sl2_error *err)
{
    if (n <= *cap) {
        return SL2_OK;
    }
    size_t ncap = n < 16 ? 16 : n;
    int64_t *ni = sl2i_realloc(*idx, ncap * sizeof(**idx));
    if (!ni) {
        return SL2_ENOMEM_ERR(err, "a polygon");
    }
    *idx = ni;
    *cap = ncap;
    return SL2_OK;
}

static sl2_status
read_binary(const unsigned char *base, size_t off, size_t size, const ply *h, const char *name,
            sl2i_soup *s, sl2_error *err)
{
    bool big = h->format == 2;
    char where[SL2_ERROR_WHERE_LEN];
    int64_t *idx = NULL;
    size_t idx_cap = 0;
    sl2_status st = SL2_OK;

    for (size_t ei = 0; ei < h->nelems; ei++) {
        const elem *e = &h->elems[ei];
        if (e->nprops == 0) {
            continue;
        }
        for (uint64_t i = 0; i < e->count; i++) {
            double xyz[3] = {0, 0, 0};
            size_t nidx = 0;
            size_t elem_off = off;
            for (size_t pi = 0; pi < e->nprops; pi++) {
                const prop *p = &e->props[pi];
                size_t sz = sl2i_type_size(p->type);
                if (p->count_type == SL2I_NONE) {
                    if (size - off < sz) {
                        goto truncated;
                    }
                    for (int k = 0; k < 3; k++) {
                        if (e->xyz[k] == (int)pi) {
                            xyz[k] = sl2i_get_double(base + off, p->type, big);
                        }
                    }
                    off += sz;
                    continue;
                }
                size_t csz = sl2i_type_size(p->count_type);
                if (size - off < csz) {
                    goto truncated;
                }
                int64_t n = sl2i_get_int(base + off, p->count_type, big);
                if (n < 0) {
                    sl2i_where_byte(where, sizeof where, name, off);
                    st = SL2_ERR(err, SL2_EFORMAT, where,
                                 "%s: byte %zu: list '%s' of %s %llu has a negative length %lld",
                                 name, off, p->name, e->name, (unsigned long long)i,
                                 (long long)n);
                    goto done;
                }
                off += csz;
                if ((uint64_t)n > (size - off) / sz) {
                    goto truncated;
                }
                if ((int)pi == e->indices) {
                    if ((st = grow_idx(&idx, &idx_cap, (size_t)n, err)) != SL2_OK) {
                        goto done;
                    }
                    for (int64_t k = 0; k < n; k++) {
                        idx[k] = sl2i_get_int(base + off + (size_t)k * sz, p->type, big);
                    }
                    nidx = (size_t)n;
                }
                off += (size_t)n * sz;
            }
            if (e->kind == ELEM_VERTEX) {
                st = sl2i_soup_add_vertex(s, xyz[0], xyz[1], xyz[2], name, err);
            } else if (e->kind == ELEM_FACE) {
                sl2i_where_byte(where, sizeof where, name, elem_off);
                st = sl2i_soup_add_polygon(s, idx, nidx, name, where, err);
            }
            if (st != SL2_OK) {
                goto done;
            }
            continue;
        truncated:
            sl2i_where_byte(where, sizeof where, name, size);
            st = SL2_ERR(err, SL2_EFORMAT, where,
                         "%s: byte %zu: the file ends inside %s %llu of %llu", name, size,
                         e->name, (unsigned long long)i, (unsigned long long)e->count);
            goto done;
        }
    }
done:
    sl2i_free(idx);
    return st;
}

static sl2_status
read_ascii(sl2i_text *t, const ply *h, const char *name, sl2i_soup *s, sl2_error *err)
{
    char where[SL2_ERROR_WHERE_LEN], desc[64];
    const char *tok;
    size_t len;
    int64_t *idx = NULL;
    size_t idx_cap = 0;
    sl2_status st = SL2_OK;

    for (size_t ei = 0; ei < h->nelems; ei++) {
        const elem *e = &h->elems[ei];
        if (e->nprops == 0) {
            continue;
        }
        for (uint64_t i = 0; i < e->count; i++) {
            double xyz[3] = {0, 0, 0};
            size_t nidx = 0;
            size_t line0 = 0;
            for (size_t pi = 0; pi < e->nprops; pi++) {
                const prop *p = &e->props[pi];
                sl2i_text_skip_space(t, 0);
                if (pi == 0) {
                    line0 = t->line;
                }
                sl2i_text_token(t, &tok, &len);
                if (p->count_type == SL2I_NONE) {
                    double v;
                    if (!sl2i_parse_double(tok, len, &v)) {
                        sl2i_where_line(where, sizeof where, name, t->line);
                        st = SL2_ERR(err, SL2_EFORMAT, where,
                                     "%s:%zu: expected a number for property '%s' of %s %llu, "
                                     "found %s", name, t->line, p->name, e->name,
                                     (unsigned long long)i,
                                     sl2i_tok_desc(desc, sizeof desc, tok, len, t->p >= t->end));
                        goto done;
                    }
                    for (int k = 0; k < 3; k++) {
                        if (e->xyz[k] == (int)pi) {
                            xyz[k] = v;
                        }
                    }
                    continue;
                }
                int64_t n;
                if (!sl2i_parse_int64(tok, len, &n) || n < 0 ||
                    (uint64_t)n > sl2i_text_left(t) / 2 + 1) {
                    sl2i_where_line(where, sizeof where, name, t->line);
                    st = SL2_ERR(err, SL2_EFORMAT, where,
                                 "%s:%zu: expected the length of list '%s' of %s %llu, found %s",
                                 name, t->line, p->name, e->name, (unsigned long long)i,
                                 sl2i_tok_desc(desc, sizeof desc, tok, len, t->p >= t->end));
                    goto done;
                }
                if (!sl2i_int_fits(n, p->count_type)) {
                    sl2i_where_line(where, sizeof where, name, t->line);
                    st = SL2_ERR(err, SL2_EFORMAT, where,
                                 "%s:%zu: the length %lld of list '%s' of %s %llu does not fit its declared "
                                 "type %s; declare a wider count type in the header",
                                 name, t->line, (long long)n, p->name, e->name, (unsigned long long)i,
                                 sl2i_type_name(p->count_type));
                    goto done;
                }
                bool keep = (int)pi == e->indices;
                if (keep && (st = grow_idx(&idx, &idx_cap, (size_t)n, err)) != SL2_OK) {
                    goto done;
                }
                for (int64_t k = 0; k < n; k++) {
                    sl2i_text_skip_space(t, 0);
                    sl2i_text_token(t, &tok, &len);
                    int64_t v = 0;
                    double dv;
                    bool ok = sl2i_type_is_int(p->type) ? sl2i_parse_int64(tok, len, &v)
                                                         : sl2i_parse_double(tok, len, &dv);
                    if (!ok) {
                        sl2i_where_line(where, sizeof where, name, t->line);
                        st = SL2_ERR(err, SL2_EFORMAT, where,
                                     "%s:%zu: expected %lld integers in list '%s' of %s %llu, "
                                     "found %s", name, t->line, (long long)n, p->name, e->name,
                                     (unsigned long long)i,
                                     sl2i_tok_desc(desc, sizeof desc, tok, len, t->p >= t->end));
                        goto done;
                    }
                    if (keep) {
                        idx[k] = v;
                    }
                }
                if (keep) {
                    nidx = (size_t)n;
                }
            }
            if (e->kind == ELEM_VERTEX) {
                st = sl2i_soup_add_vertex(s, xyz[0], xyz[1], xyz[2], name, err);
            } else if (e->kind == ELEM_FACE) {
                sl2i_where_line(where, sizeof where, name, line0);
                st = sl2i_soup_add_polygon(s, idx, nidx, name, where, err);
            }
            if (st != SL2_OK) {
                goto done;
            }
        }
    }
done:
    sl2i_free(idx);
    return st;
}

sl2_status
sl2i_read_ply(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    char where[SL2_ERROR_WHERE_LEN], noun[NAME_LEN + 16];
    sl2_status st;
    sl2i_text t;

    s->format = "ply";
    ply *h = sl2i_calloc(1, sizeof(*h));
    if (!h) {
        return SL2_ENOMEM_ERR(err, "the PLY header");
    }
    sl2i_text_init(&t, data, size, name);
    if ((st = parse_header(&t, h, name, err)) != SL2_OK) {
        goto done;
    }
    size_t off = (size_t)(t.p - data), left = size - off;
    bool binary = h->format != 0;
    uint64_t need = 0;
    size_t nv = 0, nf = 0;
    sl2i_where_line(where, sizeof where, name, t.line);
    for (size_t i = 0; i < h->nelems; i++) {
        const elem *e = &h->elems[i];
        uint64_t m = elem_min_bytes(e, binary);
        /* m <= 8 * MAX_PROPS, so count <= left keeps the product in range. */
        if (m > 0 && (e->count > left + 1 || need + e->count * m > (uint64_t)left + !binary)) {
            st = SL2_ERR(err, SL2_EFORMAT, where,
                         "%s: header claims %llu %s but the file holds only %zu bytes after the "
                         "header", name, (unsigned long long)e->count,
                         elem_noun(e, noun, sizeof noun), left);
            goto done;
        }
        if (e->kind == ELEM_VERTEX && e->count > s->opts->max_vertices) {
            st = SL2_ERR(err, SL2_ELIMIT, where,
                         "%s: header claims %llu vertices, more than the limit of %zu", name,
                         (unsigned long long)e->count, s->opts->max_vertices);
            goto done;
        }
        if (e->kind == ELEM_FACE && e->count > s->opts->max_faces) {
            st = SL2_ERR(err, SL2_ELIMIT, where,
                         "%s: header claims %llu faces, more than the limit of %zu", name,
                         (unsigned long long)e->count, s->opts->max_faces);
            goto done;
        }
        need += e->count * m;
        if (e->kind == ELEM_VERTEX) {
            nv = (size_t)e->count;
        } else if (e->kind == ELEM_FACE) {
            nf = (size_t)e->count;
        }
    }
    if ((st = sl2i_soup_reserve(s, nv, nf, name, err)) != SL2_OK) {
        goto done;
    }
    if (binary) {
        st = read_binary((const unsigned char *)data, off, size, h, name, s, err);
    } else {
        st = read_ascii(&t, h, name, s, err);
    }
done:
    sl2i_free(h);
    return st;
}
