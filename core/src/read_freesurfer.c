/* core/src/read_freesurfer.c: FreeSurfer binary triangle surfaces
 * (lh.white, lh.pial, ...).
 *
 *   3 bytes   magic 0xFF 0xFF 0xFE
 *   text      "created by <user> on <date>\n\n" (two newlines end it)
 *   int32     nv, nf (big endian, as everything below)
 *   float32   3 nv coordinates
 *   int32     3 nf vertex indices (0-based)
 *   ...       optional tags (volume geometry), ignored
 *
 * Quadrangle surfaces (magics 0xFFFFFD, 0xFFFFFF) are rejected with a hint;
 * so are FreeSurfer curvature-format files (lh.curv, lh.sulc, lh.thickness:
 * magic 0xFFFFFF, then int32 nv, nf, values per vertex, then float32 values),
 * which share the quadrangle magic but hold per-vertex data, not a surface.
 */
#include "read_int.h"

#include <string.h>

sl2_status
sl2i_read_freesurfer(const char *data, size_t size, const char *name, sl2i_soup *s,
                     sl2_error *err)
{
    char where[SL2_ERROR_WHERE_LEN];
    const unsigned char *b = (const unsigned char *)data;
    sl2_status st;

    s->format = "freesurfer";
    if (size >= 15 && b[0] == 0xFF && b[1] == 0xFF && b[2] == 0xFF) {
        uint32_t nv = sl2i_get_u32(b + 3, true), vpv = sl2i_get_u32(b + 11, true);
        if (vpv >= 1 && vpv <= 16 && nv > 0 && (size - 15) / 4 / vpv == nv) {
            return SL2_ERR(err, SL2_EFORMAT, name,
                           "%s: this is a FreeSurfer curvature-format file (a value per vertex "
                           "for %u vertices, like lh.curv or lh.sulc), not a surface; give the "
                           "surface (lh.white, lh.pial, ...) here", name, nv);
        }
    }
    if (size < 3 || b[0] != 0xFF || b[1] != 0xFF || b[2] != 0xFE) {
        sl2i_where_byte(where, sizeof where, name, 0);
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: byte 0: FreeSurfer quadrangle surfaces are not supported; convert "
                       "to a triangle surface (mris_convert) first", name);
    }
    const char *nl = NULL;
    for (size_t i = 3; i + 1 < size; i++) {
        if (data[i] == '\n' && data[i + 1] == '\n') {
            nl = data + i;
            break;
        }
    }
    if (!nl) {
        sl2i_where_byte(where, sizeof where, name, size);
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: byte %zu: the FreeSurfer header text does not end with two newlines",
                       name, size);
    }
    size_t off = (size_t)(nl - data) + 2;
    if (size - off < 8) {
        sl2i_where_byte(where, sizeof where, name, off);
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: byte %zu: the file ends before the FreeSurfer vertex and face counts",
                       name, off);
    }
    int32_t nv = (int32_t)sl2i_get_u32(b + off, true), nf = (int32_t)sl2i_get_u32(b + off + 4, true);
    sl2i_where_byte(where, sizeof where, name, off);
    if (nv < 0 || nf < 0) {
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: byte %zu: negative FreeSurfer counts (%d vertices, %d faces)", name,
                       off, (int)nv, (int)nf);
    }
    size_t left = size - off - 8;
    if ((uint64_t)nv * 12 > left) {
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: header claims %d vertices but the file holds only %zu bytes after "
                       "the header", name, (int)nv, left);
    }
    if ((uint64_t)nv * 12 + (uint64_t)nf * 12 > left) {
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s: header claims %d vertices and %d faces but the file holds only %zu "
                       "bytes after the header", name, (int)nv, (int)nf, left);
    }
    if ((size_t)nv > s->opts->max_vertices) {
        return SL2_ERR(err, SL2_ELIMIT, where,
                       "%s: header claims %d vertices, more than the limit of %zu", name, (int)nv,
                       s->opts->max_vertices);
    }
    if ((size_t)nf > s->opts->max_faces) {
        return SL2_ERR(err, SL2_ELIMIT, where,
                       "%s: header claims %d faces, more than the limit of %zu", name, (int)nf,
                       s->opts->max_faces);
    }
    off += 8;
    if ((st = sl2i_soup_reserve(s, (size_t)nv, (size_t)nf, name, err)) != SL2_OK) {
        return st;
    }
    for (size_t i = 0; i < (size_t)nv; i++, off += 12) {
        if ((st = sl2i_soup_add_vertex(s, sl2i_get_f32(b + off, true), sl2i_get_f32(b + off + 4, true),
                                       sl2i_get_f32(b + off + 8, true), name, err)) != SL2_OK) {
            return st;
        }
    }
    for (size_t f = 0; f < (size_t)nf; f++, off += 12) {
        int64_t idx[3];
        for (int k = 0; k < 3; k++) {
            idx[k] = (int32_t)sl2i_get_u32(b + off + 4 * k, true);
        }
        sl2i_where_byte(where, sizeof where, name, off);
        if ((st = sl2i_soup_add_polygon(s, idx, 3, name, where, err)) != SL2_OK) {
            return st;
        }
    }
    return SL2_OK;
}
