/* core/src/read.c: reading mesh files. The format is sniffed from the
 * content (never the file name), gzip is undone here for every format, then
 * the matching reader (read_<format>.c) fills a soup that sl2i_mesh_build()
 * validates. Also the small helpers the readers share (read_int.h).
 */
#define _GNU_SOURCE /* strtod_l, newlocale */
#include "read_int.h"

#include <errno.h>
#include <fcntl.h>
#include <locale.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <zlib.h>

#define FORMAT_LIST                                                                          \
    "OFF, OBJ, PLY (ascii or binary), STL (ascii or binary), GIfTI (.gii, .gii.gz), "        \
    "FreeSurfer binary surfaces and legacy VTK polydata"

/* ------------------------------------------------------------ text cursor */

void
sl2i_text_init(sl2i_text *t, const char *data, size_t size, const char *name)
{
    t->base = data;
    t->p = data;
    t->end = data + size;
    t->line = 1;
    t->name = name;
}

static bool
is_blank(char c)
{
    return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v';
}

void
sl2i_text_skip_blank(sl2i_text *t)
{
    while (t->p < t->end && is_blank(*t->p)) {
        t->p++;
    }
}

void
sl2i_text_skip_space(sl2i_text *t, char comment)
{
    while (t->p < t->end) {
        char c = *t->p;
        if (c == '\n') {
            t->line++;
            t->p++;
        } else if (is_blank(c)) {
            t->p++;
        } else if (comment && c == comment) {
            while (t->p < t->end && *t->p != '\n') {
                t->p++;
            }
        } else {
            break;
        }
    }
}

bool
sl2i_text_at_eol(sl2i_text *t)
{
    sl2i_text_skip_blank(t);
    return t->p >= t->end || *t->p == '\n';
}

void
sl2i_text_next_line(sl2i_text *t)
{
    const char *nl = memchr(t->p, '\n', (size_t)(t->end - t->p));
    if (nl) {
        t->p = nl + 1;
        t->line++;
    } else {
        t->p = t->end;
    }
}

bool
sl2i_text_token(sl2i_text *t, const char **tok, size_t *len)
{
    sl2i_text_skip_blank(t);
    const char *s = t->p;
    while (t->p < t->end && *t->p != '\n' && !is_blank(*t->p)) {
        t->p++;
    }
    *tok = s;
    *len = (size_t)(t->p - s);
    return *len > 0;
}

/* Numbers are parsed in the C locale whatever the application set. */
static locale_t c_loc;
static pthread_once_t c_loc_once = PTHREAD_ONCE_INIT;

static void
init_c_locale(void)
{
    c_loc = newlocale(LC_ALL_MASK, "C", (locale_t)0);
}

#define MAX_NUMBER_LEN 127

bool
sl2i_parse_double(const char *tok, size_t len, double *out)
{
    char buf[MAX_NUMBER_LEN + 1];
    if (len == 0 || len > MAX_NUMBER_LEN) {
        return false;
    }
    memcpy(buf, tok, len);
    buf[len] = '\0';
    pthread_once(&c_loc_once, init_c_locale);
    char *endp;
    double v = c_loc ? strtod_l(buf, &endp, c_loc) : strtod(buf, &endp);
    if (endp != buf + len) {
        return false;
    }
    *out = v; /* overflow gives +-inf, which validation reports */
    return true;
}

bool
sl2i_parse_int64(const char *tok, size_t len, int64_t *out)
{
    size_t i = 0;
    bool neg = false;
    if (len == 0) {
        return false;
    }
    if (tok[0] == '+' || tok[0] == '-') {
        neg = tok[0] == '-';
        i = 1;
    }
    if (i == len) {
        return false;
    }
    uint64_t v = 0;
    for (; i < len; i++) {
        if (tok[i] < '0' || tok[i] > '9') {
            return false;
        }
        uint64_t d = (uint64_t)(tok[i] - '0');
        if (v > (UINT64_C(9223372036854775808) - d) / 10) {
            return false;
        }
        v = v * 10 + d;
    }
    if (!neg && v > (uint64_t)INT64_MAX) {
        return false;
    }
    *out = neg ? (v == UINT64_C(9223372036854775808) ? INT64_MIN : -(int64_t)v) : (int64_t)v;
    return true;
}

const char *
sl2i_tok_desc(char *buf, size_t bufsize, const char *tok, size_t len, bool at_end)
{
    if (len == 0) {
        snprintf(buf, bufsize, "%s", at_end ? "end of file" : "end of line");
        return buf;
    }
    size_t o = 0, max = bufsize > 8 ? bufsize - 6 : 0;
    if (o < bufsize) {
        buf[o++] = '\'';
    }
    for (size_t i = 0; i < len && o < max; i++) {
        unsigned char c = (unsigned char)tok[i];
        buf[o++] = (c >= 0x20 && c < 0x7f) ? (char)c : '?';
        if (i + 1 < len && o >= max) {
            buf[o++] = '.';
            buf[o++] = '.';
            buf[o++] = '.';
        }
    }
    buf[o++] = '\'';
    buf[o] = '\0';
    return buf;
}

void
sl2i_where_line(char *buf, size_t bufsize, const char *name, size_t line)
{
    snprintf(buf, bufsize, "%s:%zu", name, line);
}

void
sl2i_where_byte(char *buf, size_t bufsize, const char *name, size_t byte)
{
    snprintf(buf, bufsize, "%s: byte %zu", name, byte);
}

bool
sl2i_tok_is(const char *tok, size_t len, const char *kw)
{
    size_t n = strlen(kw);
    return len == n && memcmp(tok, kw, n) == 0;
}

/* ------------------------------------------------------------ binary */

float
sl2i_get_f32(const unsigned char *b, bool big)
{
    uint32_t u = sl2i_get_u32(b, big);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

double
sl2i_get_f64(const unsigned char *b, bool big)
{
    uint64_t u = sl2i_get_u64(b, big);
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

size_t
sl2i_type_size(sl2i_type t)
{
    switch (t) {
    case SL2I_I8: case SL2I_U8: return 1;
    case SL2I_I16: case SL2I_U16: return 2;
    case SL2I_I32: case SL2I_U32: case SL2I_F32: return 4;
    case SL2I_I64: case SL2I_U64: case SL2I_F64: return 8;
    case SL2I_NONE: return 0;
    }
    return 0;
}

bool
sl2i_type_is_int(sl2i_type t)
{
    return t != SL2I_NONE && t != SL2I_F32 && t != SL2I_F64;
}

bool
sl2i_int_fits(int64_t v, sl2i_type t)
{
    switch (t) {
    case SL2I_I8: return v >= INT8_MIN && v <= INT8_MAX;
    case SL2I_U8: return v >= 0 && v <= UINT8_MAX;
    case SL2I_I16: return v >= INT16_MIN && v <= INT16_MAX;
    case SL2I_U16: return v >= 0 && v <= UINT16_MAX;
    case SL2I_I32: return v >= INT32_MIN && v <= INT32_MAX;
    case SL2I_U32: return v >= 0 && v <= (int64_t)UINT32_MAX;
    case SL2I_U64: return v >= 0;
    default: return true;
    }
}

const char *
sl2i_type_name(sl2i_type t)
{
    static const char *const names[] = {"none", "char", "uchar", "short", "ushort", "int", "uint",
                                        "int64", "uint64", "float", "double"};
    return (unsigned)t < sizeof names / sizeof names[0] ? names[t] : "?";
}

int64_t
sl2i_get_int(const unsigned char *b, sl2i_type t, bool big)
{
    switch (t) {
    case SL2I_I8: return (int8_t)b[0];
    case SL2I_U8: return b[0];
    case SL2I_I16: return (int16_t)sl2i_get_u16(b, big);
    case SL2I_U16: return sl2i_get_u16(b, big);
    case SL2I_I32: return (int32_t)sl2i_get_u32(b, big);
    case SL2I_U32: return sl2i_get_u32(b, big);
    case SL2I_I64: return (int64_t)sl2i_get_u64(b, big);
    case SL2I_U64: {
        uint64_t u = sl2i_get_u64(b, big);
        return u > (uint64_t)INT64_MAX ? INT64_MAX : (int64_t)u;
    }
    case SL2I_F32: case SL2I_F64: case SL2I_NONE: break;
    }
    return 0;
}

double
sl2i_get_double(const unsigned char *b, sl2i_type t, bool big)
{
    switch (t) {
    case SL2I_F32: return sl2i_get_f32(b, big);
    case SL2I_F64: return sl2i_get_f64(b, big);
    case SL2I_U64: return (double)sl2i_get_u64(b, big);
    default: return (double)sl2i_get_int(b, t, big);
    }
}

/* ------------------------------------------------------------ welding */

static uint64_t
mix64(uint64_t h)
{
    h ^= h >> 33;
    h *= UINT64_C(0xff51afd7ed558ccd);
    h ^= h >> 33;
    h *= UINT64_C(0xc4ceb9fe1a85ec53);
    h ^= h >> 33;
    return h;
}

/* A per-process random seed: the mixer is invertible, so with a fixed seed
 * an uploaded STL could be built to put every corner in one probe chain
 * (quadratic welding). The seed changes no output: vertices are numbered in
 * order of first appearance whatever the table layout. */
static uint64_t weld_seed;
static pthread_once_t weld_seed_once = PTHREAD_ONCE_INIT;

static void
init_weld_seed(void)
{
    uint64_t s = 0;
    if (getrandom(&s, sizeof s, GRND_NONBLOCK) != (ssize_t)sizeof s) {
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        s = (uint64_t)ts.tv_nsec ^ ((uint64_t)ts.tv_sec << 32) ^ (uint64_t)(uintptr_t)&s;
    }
    weld_seed = mix64(s | 1);
}

void
sl2i_weld_init(sl2i_weld *w)
{
    memset(w, 0, sizeof(*w));
    pthread_once(&weld_seed_once, init_weld_seed);
}

void
sl2i_weld_finish(sl2i_weld *w)
{
    sl2i_free(w->slot);
    memset(w, 0, sizeof(*w));
}

/* Positions are compared bit for bit, with -0 taken as +0. */
static uint64_t
pos_bits(double v)
{
    uint64_t u;
    if (v == 0.0) {
        v = 0.0;
    }
    memcpy(&u, &v, sizeof u);
    return u;
}

static uint64_t
pos_hash(const double *p)
{
    return mix64(weld_seed ^ pos_bits(p[0]) ^
                 mix64((weld_seed + pos_bits(p[1])) ^ mix64(pos_bits(p[2]) - weld_seed)));
}

static bool
pos_equal(const double *a, const double *b)
{
    return pos_bits(a[0]) == pos_bits(b[0]) && pos_bits(a[1]) == pos_bits(b[1]) &&
           pos_bits(a[2]) == pos_bits(b[2]);
}

static sl2_status
weld_grow(sl2i_weld *w, const sl2i_soup *s, sl2_error *err)
{
    size_t cap = w->cap ? 2 * w->cap : 1024;
    int64_t *slot = sl2i_malloc_array(cap, sizeof(*slot));
    if (!slot) {
        return SL2_ENOMEM_ERR(err, "the vertex welding table");
    }
    for (size_t i = 0; i < cap; i++) {
        slot[i] = -1;
    }
    for (size_t i = 0; i < w->cap; i++) {
        if (w->slot[i] >= 0) {
            size_t h = (size_t)pos_hash(s->xyz + 3 * w->slot[i]) & (cap - 1);
            while (slot[h] >= 0) {
                h = (h + 1) & (cap - 1);
            }
            slot[h] = w->slot[i];
        }
    }
    sl2i_free(w->slot);
    w->slot = slot;
    w->cap = cap;
    return SL2_OK;
}

sl2_status
sl2i_weld_vertex(sl2i_weld *w, sl2i_soup *s, double x, double y, double z, int64_t *index,
                 const char *name, sl2_error *err)
{
    sl2_status st;
    if (2 * (w->used + 1) > w->cap && (st = weld_grow(w, s, err)) != SL2_OK) {
        return st;
    }
    double p[3] = {x, y, z};
    size_t h = (size_t)pos_hash(p) & (w->cap - 1);
    while (w->slot[h] >= 0) {
        if (pos_equal(s->xyz + 3 * w->slot[h], p)) {
            *index = w->slot[h];
            return SL2_OK;
        }
        h = (h + 1) & (w->cap - 1);
    }
    if ((st = sl2i_soup_add_vertex(s, x, y, z, name, err)) != SL2_OK) {
        return st;
    }
    w->slot[h] = (int64_t)(s->nv - 1);
    w->used++;
    *index = w->slot[h];
    return SL2_OK;
}

/* ------------------------------------------------------------ sniffing */

static bool
starts_with(const char *data, size_t size, const char *s)
{
    size_t n = strlen(s);
    return size >= n && memcmp(data, s, n) == 0;
}

/* First word of the first line that is not blank or a '#' comment. */
static void
first_word(const char *data, size_t size, const char **w, size_t *len)
{
    sl2i_text t;
    sl2i_text_init(&t, data, size, "");
    sl2i_text_skip_space(&t, '#');
    sl2i_text_token(&t, w, len);
}

static bool
is_off_keyword(const char *w, size_t len)
{
    /* [ST][C][N][4][n]OFF; we read the 3D ones, the others are rejected by read_off. */
    if (len < 3 || len > 8 || memcmp(w + len - 3, "OFF", 3) != 0) {
        return false;
    }
    for (size_t i = 0; i + 3 < len; i++) {
        if (!strchr("STCN4n", w[i])) {
            return false;
        }
    }
    return true;
}

/* Also accept "OFF" glued to its counts ("OFF8 6 0" is not a thing, but "OFF 8 6 0" is). */
static bool
looks_off(const char *data, size_t size)
{
    const char *w;
    size_t len;
    first_word(data, size, &w, &len);
    return is_off_keyword(w, len);
}

static bool
looks_obj(const char *data, size_t size)
{
    static const char *const kw[] = {"v", "vt", "vn", "vp", "f", "o", "g", "s", "mtllib",
                                     "usemtl", "l", "p"};
    const char *w;
    size_t len;
    first_word(data, size, &w, &len);
    for (size_t i = 0; i < sizeof kw / sizeof kw[0]; i++) {
        if (sl2i_tok_is(w, len, kw[i])) {
            return true;
        }
    }
    /* A file of nothing but comments: OBJ writers start with "# ..." lines. */
    return len == 0 && size > 0 && data[0] == '#';
}

static bool
is_text(const char *data, size_t size)
{
    for (size_t i = 0; i < size; i++) {
        unsigned char c = (unsigned char)data[i];
        if (c < 0x20 && c != '\n' && c != '\r' && c != '\t' && c != '\f' && c != '\v') {
            return false;
        }
    }
    return true;
}

static bool
looks_gifti(const char *data, size_t size)
{
    sl2i_text t;
    sl2i_text_init(&t, data, size, "");
    sl2i_text_skip_space(&t, 0);
    size_t left = sl2i_text_left(&t);
    if (!starts_with(t.p, left, "<?xml") && !starts_with(t.p, left, "<GIFTI") &&
        !starts_with(t.p, left, "<!DOCTYPE GIFTI")) {
        return false;
    }
    size_t scan = left < 4096 ? left : 4096;
    for (size_t i = 0; i + 5 <= scan; i++) {
        if (memcmp(t.p + i, "GIFTI", 5) == 0) {
            return true;
        }
    }
    return false;
}

static bool
stl_header_like(const char *data)
{
    for (size_t i = 0; i < 80; i++) {
        unsigned char c = (unsigned char)data[i];
        if (c != 0 && (c < 0x20 || c >= 0x7f) && c != '\n' && c != '\r' && c != '\t') {
            return false;
        }
    }
    return true;
}

static bool
stl_binary_size_matches(const char *data, size_t size)
{
    if (size < 84) {
        return false;
    }
    uint64_t n = sl2i_get_u32((const unsigned char *)data + 80, false);
    return 84 + 50 * n == (uint64_t)size;
}

sl2_status
sl2i_read_any(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    /* A UTF-8 byte order mark is not part of any format. */
    if (size >= 3 && memcmp(data, "\xEF\xBB\xBF", 3) == 0) {
        data += 3;
        size -= 3;
    }
    if (size == 0) {
        return SL2_ERR(err, SL2_EFORMAT, name, "%s is empty; expected a mesh in one of: %s",
                       name, FORMAT_LIST);
    }
    if (size >= 3 && (unsigned char)data[0] == 0xFF && (unsigned char)data[1] == 0xFF &&
        ((unsigned char)data[2] == 0xFE || (unsigned char)data[2] == 0xFD ||
         (unsigned char)data[2] == 0xFF)) {
        return sl2i_read_freesurfer(data, size, name, s, err);
    }
    if (starts_with(data, size, "ply\n") || starts_with(data, size, "ply\r\n")) {
        return sl2i_read_ply(data, size, name, s, err);
    }
    if (starts_with(data, size, "# vtk DataFile")) {
        return sl2i_read_vtk(data, size, name, s, err);
    }
    if (stl_binary_size_matches(data, size)) {
        return sl2i_read_stl(data, size, name, s, err);
    }
    if (looks_gifti(data, size)) {
        return sl2i_read_gifti(data, size, name, s, err);
    }
    size_t head = size < 4096 ? size : 4096;
    bool text = is_text(data, head);
    const char *w;
    size_t len;
    first_word(data, size, &w, &len);
    if (text && sl2i_tok_is(w, len, "solid")) {
        return sl2i_read_stl(data, size, name, s, err);
    }
    if (text && looks_off(data, size)) {
        return sl2i_read_off(data, size, name, s, err);
    }
    if (text && looks_obj(data, size)) {
        return sl2i_read_obj(data, size, name, s, err);
    }
    /* A text (or NUL-padded) 80-byte header, binary bytes after it and no
     * other signature: a binary STL whose triangle count does not match its
     * size; read_stl says so. Other binary garbage is an unknown format. */
    if (size >= 84 && stl_header_like(data) &&
        !is_text(data + 80, size - 80 < 4096 ? size - 80 : 4096)) {
        return sl2i_read_stl(data, size, name, s, err);
    }
    return SL2_ERR(err, SL2_EFORMAT, name,
                   "%s is not a mesh file in a format specl2 knows; it reads %s", name,
                   FORMAT_LIST);
}

/* ------------------------------------------------------------ gzip */

/* Bound on decompressed bytes and on files read into memory: generous for
 * the configured limits (an ASCII file spends far less than 128 bytes per
 * vertex or face), but a gzip bomb cannot exhaust memory. */
static size_t
byte_limit(const sl2_mesh_opts *opts)
{
    size_t items = opts->max_vertices + opts->max_faces;
    size_t lim;
    if (items < opts->max_vertices || sl2i_mul_overflow(items, 128, &lim) ||
        lim + ((size_t)64 << 20) < lim) {
        return SIZE_MAX;
    }
    return lim + ((size_t)64 << 20);
}

static voidpf
z_alloc(voidpf opaque, uInt items, uInt size)
{
    (void)opaque;
    return sl2i_malloc_array(items, size);
}

static void
z_free(voidpf opaque, voidpf p)
{
    (void)opaque;
    sl2i_free(p);
}

static bool
is_gzip(const char *data, size_t size)
{
    return size >= 2 && (unsigned char)data[0] == 0x1f && (unsigned char)data[1] == 0x8b;
}

/* Inflate all gzip members of data into a new buffer (NUL-terminated). */
static sl2_status
gunzip(const char *data, size_t size, const char *name, size_t limit, char **out,
       size_t *out_size, sl2_error *err)
{
    z_stream z;
    memset(&z, 0, sizeof z);
    z.zalloc = z_alloc;
    z.zfree = z_free;
    if (inflateInit2(&z, 15 + 16) != Z_OK) {
        return SL2_ENOMEM_ERR(err, "the gzip decoder");
    }
    size_t cap = size < limit / 4 ? 4 * size + 1024 : limit;
    if (cap > limit) {
        cap = limit;
    }
    char *buf = sl2i_malloc(cap + 1);
    size_t n = 0;
    sl2_status st = SL2_OK;
    char where[SL2_ERROR_WHERE_LEN];
    if (!buf) {
        inflateEnd(&z);
        return SL2_ENOMEM_ERR(err, "the decompressed file");
    }
    const unsigned char *in = (const unsigned char *)data;
    size_t in_left = size;
    for (;;) {
        if (n == cap) {
            if (cap >= limit) {
                st = SL2_ERR(err, SL2_ELIMIT, name,
                             "%s decompresses to more than %zu bytes, more than a mesh within "
                             "the vertex and face limits needs; raise the limits if it is real",
                             name, limit);
                break;
            }
            size_t ncap = cap > limit / 2 ? limit : 2 * cap;
            char *nb = sl2i_realloc(buf, ncap + 1);
            if (!nb) {
                st = SL2_ENOMEM_ERR(err, "the decompressed file");
                break;
            }
            buf = nb;
            cap = ncap;
        }
        uInt chunk_in = in_left > 1u << 30 ? 1u << 30 : (uInt)in_left;
        uInt chunk_out = cap - n > 1u << 30 ? 1u << 30 : (uInt)(cap - n);
        z.next_in = (Bytef *)(uintptr_t)in;
        z.avail_in = chunk_in;
        z.next_out = (Bytef *)buf + n;
        z.avail_out = chunk_out;
        int r = inflate(&z, Z_NO_FLUSH);
        in += chunk_in - z.avail_in;
        in_left -= chunk_in - z.avail_in;
        n += chunk_out - z.avail_out;
        if (r == Z_STREAM_END) {
            /* Another member may follow (gzip files may be concatenated). */
            if (in_left >= 2 && in[0] == 0x1f && in[1] == 0x8b) {
                inflateReset(&z);
                continue;
            }
            /* zeros after the end are padding (tar, tape), as gzip -d
             * takes them; other bytes mean damage or two files joined,
             * which gzip -d reports too ("trailing garbage") */
            size_t junk = 0;
            while (junk < in_left && in[junk] == 0) {
                junk++;
            }
            if (junk < in_left) {
                sl2i_where_byte(where, sizeof where, name, size - in_left + junk);
                st = SL2_ERR(err, SL2_EFORMAT, where,
                             "%s: byte %zu: %zu bytes after the end of the gzip data are not gzip; the "
                             "file is damaged, or something was appended to it",
                             name, size - in_left + junk, in_left - junk);
            }
            break;
        }
        if (r == Z_BUF_ERROR && z.avail_out != 0 && in_left == 0) {
            sl2i_where_byte(where, sizeof where, name, size);
            st = SL2_ERR(err, SL2_EFORMAT, where,
                         "%s: byte %zu: the gzip stream ends early; the file is truncated", name,
                         size);
            break;
        }
        if (r == Z_MEM_ERROR) {
            st = SL2_ENOMEM_ERR(err, "the gzip decoder");
            break;
        }
        if (r != Z_OK && r != Z_BUF_ERROR) {
            sl2i_where_byte(where, sizeof where, name, size - in_left);
            st = SL2_ERR(err, SL2_EFORMAT, where, "%s: byte %zu: corrupt gzip data (zlib: %s)",
                         name, size - in_left, z.msg ? z.msg : "unknown error");
            break;
        }
    }
    inflateEnd(&z);
    if (st != SL2_OK) {
        sl2i_free(buf);
        return st;
    }
    buf[n] = '\0';
    *out = buf;
    *out_size = n;
    return SL2_OK;
}

/* ------------------------------------------------------------ public */

sl2_status
sl2i_read_soup(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    char *plain = NULL;
    size_t plain_size = 0;
    sl2_status st;
    if (is_gzip(data, size)) {
        if ((st = gunzip(data, size, name, byte_limit(s->opts), &plain, &plain_size, err)) !=
            SL2_OK) {
            return st;
        }
        data = plain;
        size = plain_size;
    }
    st = sl2i_read_any(data, size, name, s, err);
    sl2i_free(plain);
    return st;
}

static sl2_status
read_buffer(const char *data, size_t size, const char *name, const sl2_mesh_opts *opts,
            sl2_mesh **out, sl2_error *err)
{
    sl2i_soup s;
    sl2i_soup_init(&s, opts, "unknown");
    sl2_status st = sl2i_read_soup(data, size, name, &s, err);
    if (st == SL2_OK) {
        st = sl2i_mesh_build(&s, opts, out, err);
    }
    sl2i_soup_finish(&s);
    return st;
}

sl2_status
sl2_mesh_read_buffer(const void *data, size_t size, const char *name, const sl2_mesh_opts *opts,
                     sl2_mesh **out, sl2_error *err)
{
    sl2_mesh_opts def;
    if (!out || (!data && size > 0)) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "sl2_mesh_read_buffer needs a buffer and an output pointer");
    }
    *out = NULL;
    if (!opts) {
        sl2_mesh_opts_init(&def);
        opts = &def;
    }
    if (!name) {
        name = "<buffer>";
    }
    return read_buffer(data ? data : "", size, name, opts, out, err);
}

/* The whole of path in a new NUL-terminated buffer (sl2i_free), at most
 * limit bytes; `what` names the limit in messages ("a mesh within the
 * vertex and face limits"). */
static sl2_status
slurp(const char *path, size_t limit, const char *what, char **out, size_t *out_size,
      sl2_error *err)
{
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0) {
        int e = errno;
        sl2_status st = SL2_ERR(err, SL2_EIO, path, "cannot open %s: %s", path, strerror(e));
        if (err) {
            err->detail = e;
        }
        return st;
    }
    struct stat sb;
    if (fstat(fd, &sb) != 0 || S_ISDIR(sb.st_mode)) {
        int e = S_ISDIR(sb.st_mode) ? EISDIR : errno;
        close(fd);
        sl2_status st = SL2_ERR(err, SL2_EIO, path, "cannot read %s: %s", path, strerror(e));
        if (err) {
            err->detail = e;
        }
        return st;
    }
    bool regular = S_ISREG(sb.st_mode);
    if (regular && (uint64_t)sb.st_size > (uint64_t)limit) {
        close(fd);
        return SL2_ERR(err, SL2_ELIMIT, path,
                       "%s is %lld bytes, more than %s needs (%zu bytes); raise the limits if "
                       "it is real",
                       path, (long long)sb.st_size, what, limit);
    }
    /* Regular files: one read of the known size. Pipes and devices
     * (/dev/stdin, <(zcat ...)): grow until end of file, up to the limit. */
    size_t cap = regular ? (size_t)sb.st_size : 65536;
    char *buf = sl2i_malloc(cap + 1);
    if (!buf) {
        close(fd);
        return SL2_ENOMEM_ERR(err, "the file contents");
    }
    size_t got = 0;
    for (;;) {
        if (got == cap) {
            if (regular) {
                break;
            }
            if (cap >= limit) {
                close(fd);
                sl2i_free(buf);
                return SL2_ERR(err, SL2_ELIMIT, path,
                               "%s holds more than %zu bytes, more than %s needs; raise the "
                               "limits if it is real",
                               path, limit, what);
            }
            size_t ncap = cap > limit / 2 ? limit : 2 * cap;
            char *nb = sl2i_realloc(buf, ncap + 1);
            if (!nb) {
                close(fd);
                sl2i_free(buf);
                return SL2_ENOMEM_ERR(err, "the file contents");
            }
            buf = nb;
            cap = ncap;
        }
        ssize_t r = read(fd, buf + got, cap - got);
        if (r < 0 && errno == EINTR) {
            continue;
        }
        if (r < 0) {
            int e = errno;
            close(fd);
            sl2i_free(buf);
            sl2_status st = SL2_ERR(err, SL2_EIO, path, "cannot read %s: %s", path, strerror(e));
            if (err) {
                err->detail = e;
            }
            return st;
        }
        if (r == 0) {
            break; /* end of file (a regular file may also have shrunk meanwhile) */
        }
        got += (size_t)r;
    }
    close(fd);
    buf[got] = '\0';
    *out = buf;
    *out_size = got;
    return SL2_OK;
}

sl2_status
sl2_mesh_read(const char *path, const sl2_mesh_opts *opts, sl2_mesh **out, sl2_error *err)
{
    sl2_mesh_opts def;
    if (!out || !path) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_mesh_read needs a path and an output pointer");
    }
    *out = NULL;
    if (!opts) {
        sl2_mesh_opts_init(&def);
        opts = &def;
    }
    char *buf;
    size_t got;
    sl2_status st = slurp(path, byte_limit(opts), "a mesh within the vertex and face limits",
                          &buf, &got, err);
    if (st != SL2_OK) {
        return st;
    }
    st = read_buffer(buf, got, path, opts, out, err);
    sl2i_free(buf);
    return st;
}

/* ------------------------------------------------- per-vertex data */

/* A FreeSurfer curvature-format file (lh.curv, lh.sulc, lh.thickness, ...):
 * magic 0xFFFFFF, then big-endian int32 vertex count, face count and values
 * per vertex (1), then the float32 values. */
static sl2_status
read_curv(const char *data, size_t size, const char *name, size_t max_values, double **values,
          size_t *count, sl2_error *err)
{
    const unsigned char *b = (const unsigned char *)data;
    if (size < 15) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: the FreeSurfer curvature-format header is cut short (%zu of 15 bytes)",
                       name, size);
    }
    uint32_t nv = sl2i_get_u32(b + 3, true), vpv = sl2i_get_u32(b + 11, true);
    if (vpv != 1) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: a FreeSurfer curvature-format file with %u values per vertex; specl2 "
                       "reads files of one value per vertex (lh.curv, lh.sulc, lh.thickness)",
                       name, vpv);
    }
    if ((uint64_t)nv > (uint64_t)max_values) {
        return SL2_ERR(err, SL2_ELIMIT, name,
                       "%s: header claims %u vertices, more than the limit of %zu", name, nv,
                       max_values);
    }
    if ((size - 15) / 4 < nv) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: header claims %u vertices but the file holds only %zu values", name,
                       nv, (size - 15) / 4);
    }
    double *v = sl2i_malloc_array(nv > 0 ? nv : 1, sizeof(double));
    if (!v) {
        return SL2_ENOMEM_ERR(err, "the per-vertex values");
    }
    for (uint32_t i = 0; i < nv; i++) {
        uint32_t u = sl2i_get_u32(b + 15 + 4 * (size_t)i, true);
        float f;
        memcpy(&f, &u, sizeof f);
        v[i] = f;
    }
    *values = v;
    *count = nv;
    return SL2_OK;
}

/* Whether bytes start like XML (after a UTF-8 byte order mark and white
 * space) with a declaration or a GIFTI element. */
static bool
looks_xml(const char *d, size_t size)
{
    size_t i = size >= 3 && memcmp(d, "\xef\xbb\xbf", 3) == 0 ? 3 : 0;
    while (i < size && d[i] != '\0' && strchr(" \t\r\n", d[i])) {
        i++;
    }
    return size - i >= 5 && (memcmp(d + i, "<?xml", 5) == 0 || memcmp(d + i, "<GIFT", 5) == 0);
}

bool
sl2_vertex_data_sniff(const void *data, size_t size)
{
    const char *d = data;
    return d && (is_gzip(d, size) || (size >= 3 && memcmp(d, "\xff\xff\xff", 3) == 0) ||
                 looks_xml(d, size));
}

sl2_status
sl2_vertex_data_read_buffer(const void *data, size_t size, const char *name, size_t max_values,
                            double **values, size_t *count, sl2_error *err)
{
    if (!values || !count || (!data && size > 0)) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "sl2_vertex_data_read_buffer needs a buffer and output pointers");
    }
    *values = NULL;
    *count = 0;
    if (!name) {
        name = "<buffer>";
    }
    sl2_mesh_opts lim; /* byte_limit() of max_values vertices and no faces */
    sl2_mesh_opts_init(&lim);
    if (max_values > 0) {
        lim.max_vertices = max_values;
    }
    lim.max_faces = 0;
    const char *d = data ? data : "";
    char *plain = NULL;
    size_t plain_size = 0;
    sl2_status st;
    if (is_gzip(d, size)) {
        if ((st = gunzip(d, size, name, byte_limit(&lim), &plain, &plain_size, err)) != SL2_OK) {
            return st;
        }
        d = plain;
        size = plain_size;
    }
    if (size >= 3 && memcmp(d, "\xff\xff\xff", 3) == 0) {
        st = read_curv(d, size, name, lim.max_vertices, values, count, err);
        sl2i_free(plain);
        return st;
    }
    if (!looks_xml(d, size)) {
        bool gz = plain != NULL;
        sl2i_free(plain);
        return SL2_ERR(err, SL2_EFORMAT, name, "%s: %s", name,
                       gz ? "gzip-compressed data that is not GIfTI (a compressed text file? "
                            "decompress it first)"
                          : "neither a GIfTI nor a FreeSurfer curvature-format file");
    }
    st = sl2i_read_gifti_values(d, size, name, lim.max_vertices, values, count, err);
    sl2i_free(plain);
    return st;
}

sl2_status
sl2_vertex_data_read(const char *path, size_t max_values, double **values, size_t *count,
                     sl2_error *err)
{
    if (!path || !values || !count) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_vertex_data_read needs a path and output pointers");
    }
    *values = NULL;
    *count = 0;
    sl2_mesh_opts lim; /* byte_limit() of max_values vertices and no faces */
    sl2_mesh_opts_init(&lim);
    if (max_values > 0) {
        lim.max_vertices = max_values;
    }
    lim.max_faces = 0;
    char *buf;
    size_t got;
    sl2_status st = slurp(path, byte_limit(&lim), "per-vertex data within the vertex limit", &buf,
                          &got, err);
    if (st != SL2_OK) {
        return st;
    }
    st = sl2_vertex_data_read_buffer(buf, got, path, lim.max_vertices, values, count, err);
    sl2i_free(buf);
    return st;
}
