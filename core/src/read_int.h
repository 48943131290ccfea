/* core/src/read_int.h: helpers shared by the mesh readers (read*.c).
 *
 * Text readers walk a sl2i_text cursor over the buffer; nothing here
 * assumes the buffer is NUL-terminated, every access is bounded by `end`.
 * Binary readers use sl2i_get_* with an explicit byte order.
 */
#ifndef SL2_READ_INT_H
#define SL2_READ_INT_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#include "mesh_int.h"

/* Gunzip when the bytes start with the gzip magic, then sl2i_read_any().
 * The soup must be initialised; the caller finishes it. */
sl2_status sl2i_read_soup(const char *data, size_t size, const char *name, sl2i_soup *s,
                          sl2_error *err);

/* ---- text cursor ---- */
typedef struct sl2i_text {
    const char *base, *p, *end;
    size_t line; /* 1-based line of p */
    const char *name;
} sl2i_text;

void sl2i_text_init(sl2i_text *t, const char *data, size_t size, const char *name);
/* Skip spaces, tabs, \r, \f, \v (not newlines). */
void sl2i_text_skip_blank(sl2i_text *t);
/* Skip all whitespace including newlines; if `comment` is nonzero, also
 * skip from that character to the end of the line. */
void sl2i_text_skip_space(sl2i_text *t, char comment);
/* After skip_blank: at '\n' or at the end. */
bool sl2i_text_at_eol(sl2i_text *t);
/* Move past the next '\n' (or to the end). */
void sl2i_text_next_line(sl2i_text *t);
/* Next token on this line (skips blanks first, never crosses '\n').
 * false (and *len = 0) at the end of the line. */
bool sl2i_text_token(sl2i_text *t, const char **tok, size_t *len);
/* Bytes left from p. */
static inline size_t sl2i_text_left(const sl2i_text *t) { return (size_t)(t->end - t->p); }

/* Parse a whole token as a double (C locale, strtod syntax: also nan/inf,
 * passed on to validation) or as a decimal int64. false on junk or overflow. */
bool sl2i_parse_double(const char *tok, size_t len, double *out);
bool sl2i_parse_int64(const char *tok, size_t len, int64_t *out);
/* A token as a printable, quoted string for messages: 'abc', or
 * "end of line" / "end of file" when len == 0 (at_end selects which). */
const char *sl2i_tok_desc(char *buf, size_t bufsize, const char *tok, size_t len, bool at_end);
/* where = "name:line" / "name: byte N". */
void sl2i_where_line(char *buf, size_t bufsize, const char *name, size_t line);
void sl2i_where_byte(char *buf, size_t bufsize, const char *name, size_t byte);
/* A case-sensitive keyword match of a whole token. */
bool sl2i_tok_is(const char *tok, size_t len, const char *kw);

/* ---- binary ---- */
static inline uint32_t sl2i_get_u32(const unsigned char *b, bool big)
{
    return big ? ((uint32_t)b[0] << 24 | (uint32_t)b[1] << 16 | (uint32_t)b[2] << 8 | b[3])
               : ((uint32_t)b[3] << 24 | (uint32_t)b[2] << 16 | (uint32_t)b[1] << 8 | b[0]);
}
static inline uint64_t sl2i_get_u64(const unsigned char *b, bool big)
{
    uint64_t hi = sl2i_get_u32(b + (big ? 0 : 4), big), lo = sl2i_get_u32(b + (big ? 4 : 0), big);
    return hi << 32 | lo;
}
static inline uint16_t sl2i_get_u16(const unsigned char *b, bool big)
{
    return big ? (uint16_t)(b[0] << 8 | b[1]) : (uint16_t)(b[1] << 8 | b[0]);
}
float sl2i_get_f32(const unsigned char *b, bool big);
double sl2i_get_f64(const unsigned char *b, bool big);

/* Scalar types shared by PLY and VTK. */
typedef enum sl2i_type {
    SL2I_NONE = 0, SL2I_I8, SL2I_U8, SL2I_I16, SL2I_U16, SL2I_I32, SL2I_U32, SL2I_I64,
    SL2I_U64, SL2I_F32, SL2I_F64
} sl2i_type;
size_t sl2i_type_size(sl2i_type t);
bool sl2i_type_is_int(sl2i_type t);
/* Whether integer v is in t's range (true for the 64-bit signed and float types) */
bool sl2i_int_fits(int64_t v, sl2i_type t);
/* t's PLY name: char, uchar, short, ... */
const char *sl2i_type_name(sl2i_type t);
/* Value of one binary scalar (b holds sl2i_type_size(t) bytes). Integers
 * that do not fit int64 (u64 > INT64_MAX) are reported as INT64_MAX. */
double sl2i_get_double(const unsigned char *b, sl2i_type t, bool big);
int64_t sl2i_get_int(const unsigned char *b, sl2i_type t, bool big);

/* Hash table of exact 3D positions -> vertex index, for welding (STL). */
typedef struct sl2i_weld {
    int64_t *slot; /* -1 empty, else index into the soup's vertices */
    size_t cap;    /* power of two */
    size_t used;
} sl2i_weld;
void sl2i_weld_init(sl2i_weld *w);
void sl2i_weld_finish(sl2i_weld *w);
/* Index of (x,y,z) in the soup, adding the vertex when new. */
sl2_status sl2i_weld_vertex(sl2i_weld *w, sl2i_soup *s, double x, double y, double z,
                            int64_t *index, const char *name, sl2_error *err);

#endif
