/* core/src/read_stl.c: STL, binary and ascii.
 *
 * Binary: 80-byte header, uint32 (little endian) triangle count n, then n
 * records of 12 float32 (normal, 3 corners) and a uint16 attribute; the
 * file is exactly 84 + 50 n bytes. Ascii: "solid name", then facets of
 * "facet normal nx ny nz / outer loop / vertex x y z (x3) / endloop /
 * endfacet", then "endsolid"; several solids may follow one another.
 *
 * STL stores each triangle's corners separately; corners are welded into
 * shared vertices by exact position (a hash table), so the mesh is
 * connected. Normals and attributes are ignored.
 */
#include "read_int.h"

#include <string.h>

static sl2_status
read_binary(const unsigned char *b, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    char where[SL2_ERROR_WHERE_LEN];
    uint64_t n = sl2i_get_u32(b + 80, false);
    uint64_t need = 84 + 50 * n;
    if (need != size) {
        sl2i_where_byte(where, sizeof where, name, 80);
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: byte 80: binary STL header claims %llu triangles, which take %llu "
                       "bytes, but the file holds %zu bytes", name, (unsigned long long)n,
                       (unsigned long long)need, size);
    }
    if (n > s->opts->max_faces) {
        sl2i_where_byte(where, sizeof where, name, 80);
        return SL2_ERR(err, SL2_ELIMIT, where,
                       "%s: binary STL header claims %llu triangles, more than the limit of %zu",
                       name, (unsigned long long)n, s->opts->max_faces);
    }
    sl2_status st = sl2i_soup_reserve(s, 0, (size_t)n, name, err);
    if (st != SL2_OK) {
        return st;
    }
    sl2i_weld w;
    sl2i_weld_init(&w);
    for (size_t i = 0; i < n; i++) {
        const unsigned char *r = b + 84 + 50 * i + 12;
        int64_t idx[3];
        for (int k = 0; k < 3; k++) {
            double x = sl2i_get_f32(r + 12 * k, false), y = sl2i_get_f32(r + 12 * k + 4, false),
                   z = sl2i_get_f32(r + 12 * k + 8, false);
            if ((st = sl2i_weld_vertex(&w, s, x, y, z, &idx[k], name, err)) != SL2_OK) {
                goto done;
            }
        }
        sl2i_where_byte(where, sizeof where, name, 84 + 50 * i);
        if ((st = sl2i_soup_add_polygon(s, idx, 3, name, where, err)) != SL2_OK) {
            goto done;
        }
    }
done:
    sl2i_weld_finish(&w);
    return st;
}

/* Expect keyword `kw` as the next token (tokens may span lines). */
static bool
expect(sl2i_text *t, const char *kw, const char **tok, size_t *len)
{
    sl2i_text_skip_space(t, 0);
    sl2i_text_token(t, tok, len);
    return sl2i_tok_is(*tok, *len, kw);
}

static sl2_status
read_ascii(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    char where[SL2_ERROR_WHERE_LEN], desc[64];
    const char *tok;
    size_t len;
    sl2_status st = SL2_OK;
    sl2i_text t;
    sl2i_weld w;
    int64_t *idx = NULL;
    size_t idx_cap = 0;

#define STL_ERR(what)                                                                         \
    do {                                                                                      \
        sl2i_where_line(where, sizeof where, name, t.line);                                   \
        st = SL2_ERR(err, SL2_EFORMAT, where, "%s:%zu: expected %s, found %s", name, t.line,  \
                     (what), sl2i_tok_desc(desc, sizeof desc, tok, len, t.p >= t.end));       \
        goto done;                                                                            \
    } while (0)

    sl2i_weld_init(&w);
    sl2i_text_init(&t, data, size, name);
    for (;;) {
        /* solid [name...] */
        sl2i_text_skip_space(&t, 0);
        if (t.p >= t.end) {
            break;
        }
        if (!expect(&t, "solid", &tok, &len)) {
            STL_ERR("'solid'");
        }
        sl2i_text_next_line(&t); /* the name is free text */
        for (;;) {
            sl2i_text_skip_space(&t, 0);
            sl2i_text_token(&t, &tok, &len);
            if (sl2i_tok_is(tok, len, "endsolid")) {
                sl2i_text_next_line(&t);
                break;
            }
            if (!sl2i_tok_is(tok, len, "facet")) {
                STL_ERR("'facet' or 'endsolid'");
            }
            size_t fline = t.line;
            sl2i_text_next_line(&t); /* "normal nx ny nz" is ignored */
            if (!expect(&t, "outer", &tok, &len)) {
                STL_ERR("'outer loop'");
            }
            if (!expect(&t, "loop", &tok, &len)) {
                STL_ERR("'outer loop'");
            }
            size_t n = 0;
            for (;;) {
                sl2i_text_skip_space(&t, 0);
                sl2i_text_token(&t, &tok, &len);
                if (sl2i_tok_is(tok, len, "endloop")) {
                    break;
                }
                if (!sl2i_tok_is(tok, len, "vertex")) {
                    STL_ERR("'vertex' or 'endloop'");
                }
                double xyz[3];
                for (int k = 0; k < 3; k++) {
                    sl2i_text_token(&t, &tok, &len);
                    if (!sl2i_parse_double(tok, len, &xyz[k])) {
                        STL_ERR("3 coordinates after 'vertex'");
                    }
                }
                if (n == idx_cap) {
                    size_t ncap = idx_cap ? 2 * idx_cap : 8;
                    int64_t *ni = sl2i_realloc(idx, ncap * sizeof(*idx));
                    if (!ni) {
                        st = SL2_ENOMEM_ERR(err, "a polygon");
                        goto done;
                    }
                    idx = ni;
                    idx_cap = ncap;
                }
                if ((st = sl2i_weld_vertex(&w, s, xyz[0], xyz[1], xyz[2], &idx[n], name, err)) !=
                    SL2_OK) {
                    goto done;
                }
                n++;
            }
            if (!expect(&t, "endfacet", &tok, &len)) {
                STL_ERR("'endfacet'");
            }
            sl2i_where_line(where, sizeof where, name, fline);
            if ((st = sl2i_soup_add_polygon(s, idx, n, name, where, err)) != SL2_OK) {
                goto done;
            }
        }
    }
#undef STL_ERR
done:
    sl2i_free(idx);
    sl2i_weld_finish(&w);
    return st;
}

sl2_status
sl2i_read_stl(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    s->format = "stl";
    const char *tok;
    size_t len;
    sl2i_text t;
    sl2i_text_init(&t, data, size, name);
    sl2i_text_skip_space(&t, 0);
    sl2i_text_token(&t, &tok, &len);
    /* Binary files whose header starts with "solid" exist; the exact size decides. */
    if (size >= 84 && 84 + 50 * (uint64_t)sl2i_get_u32((const unsigned char *)data + 80, false) ==
                          (uint64_t)size) {
        return read_binary((const unsigned char *)data, size, name, s, err);
    }
    if (sl2i_tok_is(tok, len, "solid") && memchr(data, '\0', size) == NULL) {
        return read_ascii(data, size, name, s, err);
    }
    if (size < 84) {
        char where[SL2_ERROR_WHERE_LEN];
        sl2i_where_byte(where, sizeof where, name, size);
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: byte %zu: binary STL needs at least 84 bytes (header and count), the "
                       "file holds %zu", name, size, size);
    }
    return read_binary((const unsigned char *)data, size, name, s, err);
}
