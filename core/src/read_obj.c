/* core/src/read_obj.c: Wavefront OBJ.
 *
 *   v x y z [w | r g b]   vertex (extras ignored)
 *   f a b c ...           polygon; each corner a, a/t, a/t/n or a//n with
 *                         1-based indices, negative = relative to the
 *                         vertices read so far (-1 is the last one)
 *
 * Every other record (vt, vn, o, g, s, usemtl, mtllib, l, p, ...) and '#'
 * comments are ignored. OBJ has no header, so there is no count to trust.
 */
#include "read_int.h"

#include <string.h>

sl2_status
sl2i_read_obj(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    sl2i_text t;
    char where[SL2_ERROR_WHERE_LEN], desc[64];
    const char *tok;
    size_t len;
    sl2_status st = SL2_OK;
    int64_t *idx = NULL;
    size_t idx_cap = 0;

    s->format = "obj";
    sl2i_text_init(&t, data, size, name);
    while (t.p < t.end) {
        if (!sl2i_text_token(&t, &tok, &len) || tok[0] == '#') {
            sl2i_text_next_line(&t);
            continue;
        }
        if (sl2i_tok_is(tok, len, "v")) {
            double xyz[3];
            for (int k = 0; k < 3; k++) {
                sl2i_text_token(&t, &tok, &len);
                if (!sl2i_parse_double(tok, len, &xyz[k])) {
                    sl2i_where_line(where, sizeof where, name, t.line);
                    st = SL2_ERR(err, SL2_EFORMAT, where,
                                 "%s:%zu: expected 3 coordinates for vertex %zu, found %s", name,
                                 t.line, s->nv,
                                 sl2i_tok_desc(desc, sizeof desc, tok, len, t.p >= t.end));
                    goto done;
                }
            }
            if ((st = sl2i_soup_add_vertex(s, xyz[0], xyz[1], xyz[2], name, err)) != SL2_OK) {
                goto done;
            }
        } else if (sl2i_tok_is(tok, len, "f")) {
            size_t n = 0;
            sl2i_where_line(where, sizeof where, name, t.line);
            while (sl2i_text_token(&t, &tok, &len)) {
                if (tok[0] == '#') {
                    break;
                }
                const char *slash = memchr(tok, '/', len);
                size_t ilen = slash ? (size_t)(slash - tok) : len;
                int64_t v;
                if (!sl2i_parse_int64(tok, ilen, &v) || v == 0) {
                    st = SL2_ERR(err, SL2_EFORMAT, where,
                                 "%s:%zu: expected a vertex index (1-based, or negative for "
                                 "relative) as corner %zu of face %zu, found %s", name, t.line,
                                 n, s->nfaces, sl2i_tok_desc(desc, sizeof desc, tok, len, false));
                    goto done;
                }
                if (v < 0) {
                    if ((uint64_t)(-(v + 1)) >= s->nv) {
                        st = SL2_ERR(err, SL2_EFORMAT, where,
                                     "%s:%zu: relative index %lld in face %zu reaches before the "
                                     "first vertex (%zu vertices so far)", name, t.line,
                                     (long long)v, s->nfaces, s->nv);
                        goto done;
                    }
                    v = (int64_t)s->nv + v;
                } else {
                    v -= 1;
                }
                if (n == idx_cap) {
                    size_t ncap = idx_cap ? 2 * idx_cap : 16;
                    int64_t *ni = sl2i_realloc(idx, ncap * sizeof(*idx));
                    if (!ni) {
                        st = SL2_ENOMEM_ERR(err, "a polygon");
                        goto done;
                    }
                    idx = ni;
                    idx_cap = ncap;
                }
                idx[n++] = v;
            }
            if ((st = sl2i_soup_add_polygon(s, idx, n, name, where, err)) != SL2_OK) {
                goto done;
            }
        }
        sl2i_text_next_line(&t);
    }
done:
    sl2i_free(idx);
    return st;
}
