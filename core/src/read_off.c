/* core/src/read_off.c: Object File Format (Geomview OFF).
 *
 *   [ST][C][N]OFF        header keyword (texture, colour, normal variants)
 *   nv nf [ne]           counts (may follow the keyword on the same line)
 *   x y z [extras]       nv vertex lines; extras (normals, colours, uv) ignored
 *   n i1 .. in [colour]  nf faces, 0-based indices; colour ignored
 *
 * '#' starts a comment anywhere. Vertices and faces are one per line.
 * 4OFF/nOFF (other dimensions) and the binary OFF variant are rejected.
 */
#include "read_int.h"

#include <string.h>

/* Fewest bytes a vertex ("0 0 0\n") and a face line ("0\n", an error, but
 * the bound must hold for any file that gets as far as the faces) take. */
#define MIN_VERTEX_BYTES 6
#define MIN_FACE_BYTES 2

/* Skip blanks, newlines and comments up to the next content line. */
static void
next_content(sl2i_text *t)
{
    sl2i_text_skip_space(t, '#');
}

/* Next token on the current line; a '#' ends the line. */
static bool
line_token(sl2i_text *t, const char **tok, size_t *len)
{
    sl2i_text_skip_blank(t);
    if (t->p < t->end && *t->p == '#') {
        *tok = t->p;
        *len = 0;
        return false;
    }
    if (!sl2i_text_token(t, tok, len)) {
        return false;
    }
    /* A comment glued to a token: "1.0#c". */
    const char *h = memchr(*tok, '#', *len);
    if (h) {
        t->p = h;
        *len = (size_t)(h - *tok);
    }
    return *len > 0;
}

static void
skip_rest_of_line(sl2i_text *t)
{
    sl2i_text_next_line(t);
}

sl2_status
sl2i_read_off(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    sl2i_text t;
    char where[SL2_ERROR_WHERE_LEN], desc[64];
    const char *tok;
    size_t len;
    sl2_status st;
    int64_t *idx = NULL;
    size_t idx_cap = 0;

    s->format = "off";
    sl2i_text_init(&t, data, size, name);
    next_content(&t);
    line_token(&t, &tok, &len);
    sl2i_where_line(where, sizeof where, name, t.line);
    if (len < 3 || memcmp(tok + len - 3, "OFF", 3) != 0) {
        return SL2_ERR(err, SL2_EFORMAT, where, "%s:%zu: expected the OFF header keyword, found %s",
                       name, t.line, sl2i_tok_desc(desc, sizeof desc, tok, len, t.p >= t.end));
    }
    if (memchr(tok, '4', len) || memchr(tok, 'n', len)) {
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s:%zu: %.*s files are not 3D surfaces; specl2 reads OFF, COFF, NOFF "
                       "and STOFF", name, t.line, (int)(len < 16 ? len : 16), tok);
    }
    /* Counts: on the keyword line or on the next content line. */
    if (sl2i_text_at_eol(&t) || *t.p == '#') {
        next_content(&t);
    }
    int64_t cnt[3] = {0, 0, 0};
    for (int k = 0; k < 2; k++) {
        line_token(&t, &tok, &len);
        sl2i_where_line(where, sizeof where, name, t.line);
        if (!sl2i_parse_int64(tok, len, &cnt[k]) || cnt[k] < 0) {
            if (len > 0 && strncmp(tok, "BINARY", len) == 0) {
                return SL2_ERR(err, SL2_EFORMAT, where,
                               "%s:%zu: binary OFF is not supported; convert it to ASCII OFF",
                               name, t.line);
            }
            return SL2_ERR(err, SL2_EFORMAT, where,
                           "%s:%zu: expected the %s count in the OFF header, found %s", name,
                           t.line, k == 0 ? "vertex" : "face",
                           sl2i_tok_desc(desc, sizeof desc, tok, len, t.p >= t.end));
        }
    }
    /* The edge count is optional and unused. */
    if (line_token(&t, &tok, &len) && !sl2i_parse_int64(tok, len, &cnt[2])) {
        sl2i_where_line(where, sizeof where, name, t.line);
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s:%zu: expected the edge count or the end of the OFF header line, "
                       "found %s", name, t.line, sl2i_tok_desc(desc, sizeof desc, tok, len, false));
    }
    skip_rest_of_line(&t);

    size_t nv = (size_t)cnt[0], nf = (size_t)cnt[1];
    size_t left = sl2i_text_left(&t);
    sl2i_where_line(where, sizeof where, name, t.line);
    /* A header that lies about its counts is a broken file (bad_format), not
     * a big one: check the bytes first (count <= left first, so the products
     * cannot overflow). */
    if ((uint64_t)nv > left || (uint64_t)nv * MIN_VERTEX_BYTES > (uint64_t)left + 1) {
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: header claims %zu vertices but the file holds only %zu bytes after "
                       "the header", name, nv, left);
    }
    if ((uint64_t)nf > left ||
        (uint64_t)nv * MIN_VERTEX_BYTES + (uint64_t)nf * MIN_FACE_BYTES > (uint64_t)left + 1) {
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: header claims %zu vertices and %zu faces but the file holds only "
                       "%zu bytes after the header", name, nv, nf, left);
    }
    if ((uint64_t)cnt[0] > s->opts->max_vertices) {
        return SL2_ERR(err, SL2_ELIMIT, where,
                       "%s: header claims %zu vertices, more than the limit of %zu", name, nv,
                       s->opts->max_vertices);
    }
    if ((uint64_t)cnt[1] > s->opts->max_faces) {
        return SL2_ERR(err, SL2_ELIMIT, where,
                       "%s: header claims %zu faces, more than the limit of %zu", name, nf,
                       s->opts->max_faces);
    }
    if ((st = sl2i_soup_reserve(s, nv, nf, name, err)) != SL2_OK) {
        return st;
    }

    for (size_t i = 0; i < nv; i++) {
        next_content(&t);
        double xyz[3];
        for (int k = 0; k < 3; k++) {
            line_token(&t, &tok, &len);
            if (!sl2i_parse_double(tok, len, &xyz[k])) {
                sl2i_where_line(where, sizeof where, name, t.line);
                return SL2_ERR(err, SL2_EFORMAT, where,
                               "%s:%zu: expected 3 coordinates for vertex %zu, found %s", name,
                               t.line, i, sl2i_tok_desc(desc, sizeof desc, tok, len, t.p >= t.end));
            }
        }
        if ((st = sl2i_soup_add_vertex(s, xyz[0], xyz[1], xyz[2], name, err)) != SL2_OK) {
            return st;
        }
        skip_rest_of_line(&t);
    }

    for (size_t f = 0; f < nf; f++) {
        next_content(&t);
        int64_t n;
        line_token(&t, &tok, &len);
        sl2i_where_line(where, sizeof where, name, t.line);
        if (!sl2i_parse_int64(tok, len, &n)) {
            st = SL2_ERR(err, SL2_EFORMAT, where,
                         "%s:%zu: expected the vertex count of face %zu, found %s", name, t.line,
                         f, sl2i_tok_desc(desc, sizeof desc, tok, len, t.p >= t.end));
            goto done;
        }
        /* Each index takes at least two bytes of this line. */
        const char *eol = memchr(t.p, '\n', sl2i_text_left(&t));
        size_t line_left = eol ? (size_t)(eol - t.p) : sl2i_text_left(&t);
        if (n < 0 || (uint64_t)n > line_left / 2 + 1) {
            st = SL2_ERR(err, SL2_EFORMAT, where,
                         "%s:%zu: face %zu claims %lld vertices but its line holds only %zu "
                         "more bytes", name, t.line, f, (long long)n, line_left);
            goto done;
        }
        if ((size_t)n > idx_cap) {
            size_t ncap = (size_t)n < 16 ? 16 : (size_t)n;
            int64_t *ni = sl2i_realloc(idx, ncap * sizeof(*idx));
            if (!ni) {
                st = SL2_ENOMEM_ERR(err, "a polygon");
                goto done;
            }
            idx = ni;
            idx_cap = ncap;
        }
        for (int64_t k = 0; k < n; k++) {
            line_token(&t, &tok, &len);
            if (!sl2i_parse_int64(tok, len, &idx[k])) {
                st = SL2_ERR(err, SL2_EFORMAT, where,
                             "%s:%zu: expected %lld vertex indices for face %zu, found %s at "
                             "position %lld", name, t.line, (long long)n, f,
                             sl2i_tok_desc(desc, sizeof desc, tok, len, t.p >= t.end),
                             (long long)k);
                goto done;
            }
        }
        if ((st = sl2i_soup_add_polygon(s, idx, (size_t)n, name, where, err)) != SL2_OK) {
            goto done;
        }
        skip_rest_of_line(&t);
    }
    st = SL2_OK;
done:
    sl2i_free(idx);
    return st;
}
