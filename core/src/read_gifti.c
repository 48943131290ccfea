/* core/src/read_gifti.c: GIfTI surfaces (.gii; .gii.gz arrives here
 * already gunzipped by read.c) through libgiftiio.
 *
 * libgiftiio only reads from a named file (fopen) and has no buffer API,
 * so the bytes go to a private temporary file (mkstemp, mode 0600, removed
 * before returning). It also keeps global state and is not thread-safe:
 * every call is serialised behind one mutex.
 *
 * Safety: a GIfTI file may point to external data files
 * (ExternalFileBinary), which would let an uploaded file read the server's
 * files; those are refused. Array sizes declared in the XML are checked
 * (a first pass without data) against the limits and against what the
 * file can hold before libgiftiio allocates for them.
 *
 * We take the first NIFTI_INTENT_POINTSET array (n x 3, float32/float64)
 * and the first NIFTI_INTENT_TRIANGLE array (m x 3, integer), in row- or
 * column-major order.
 */
#define _GNU_SOURCE /* memmem, mkstemp */
#include "read_int.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <expat.h>
#include <zlib.h>
#include <gifti_io.h>

static pthread_mutex_t gifti_lock = PTHREAD_MUTEX_INITIALIZER;

/* libgiftiio's verbosity is process-wide: every use takes gifti_lock and
 * runs quiet, and gives both back as it found them. */
typedef struct gifti_quiet {
    int verb, gxml;
} gifti_quiet;

static gifti_quiet
gifti_enter(void)
{
    pthread_mutex_lock(&gifti_lock);
    gifti_quiet q = {gifti_get_verb(), gxml_get_verb()};
    gifti_set_verb(0);
    gxml_set_verb(0);
    return q;
}

static void
gifti_leave(gifti_quiet q)
{
    gifti_set_verb(q.verb);
    gxml_set_verb(q.gxml);
    pthread_mutex_unlock(&gifti_lock);
}

/* base64+zlib can expand a file by about 1000:1 (deflate's limit is 1032:1). */
#define MAX_EXPANSION 1100

/* FreeSurfer (mris_convert) writes per-vertex data as n x 1 arrays, whose
 * trailing dimension of 1 libgiftiio reports on stderr ("** num_dim
 * violation"), whatever its verbosity, though it reads them. The copy it
 * reads says Dimensionality 1 instead (the same values, in the same
 * order): the offsets of the digits to rewrite, and the digits. */
typedef struct gifti_patch {
    size_t n, cap;
    size_t *at;  /* in document order */
    char *digit;
} gifti_patch;

static void
patch_free(gifti_patch *pt)
{
    free(pt->at);
    free(pt->digit);
    memset(pt, 0, sizeof *pt);
}

/* Structure first, with expat (which libgiftiio uses too): well-formed XML,
 * a GIFTI root, DataArray elements directly under it, each with at most one
 * Data element, as many as NumberOfDataArrays says. Broken files get a clear
 * message with the line, and libgiftiio never sees them (on some it prints
 * to stderr or leaks memory). */
typedef struct xml_check {
    XML_Parser p;
    int depth;
    bool in_da;      /* inside a DataArray (depth 2) */
    int data_in_da;  /* Data elements in the current DataArray */
    long n_da, declared;
    long external;       /* first DataArray naming an external file, or -1 */
    const char *problem; /* first structural problem: static text or msg */
    char msg[200];
    size_t line;
    /* the current DataArray's data, counted as it streams by (libgiftiio
     * leaves a short array's missing values 0 and says nothing) */
    int enc;            /* 0 ASCII, 1 Base64Binary, 2 GZipBase64Binary, 3 external */
    int nbyper;         /* bytes per value; 0: unknown type (not counted) */
    uint64_t want;      /* values the dimensions declare */
    bool in_data;       /* inside its Data element */
    bool in_tok;        /* ASCII: inside a token */
    uint64_t got;       /* ASCII: tokens; Base64: decoded bytes */
    uint32_t bits;      /* Base64: pending bits */
    int nbits, pad;
    bool z_on;          /* GZipBase64Binary: z is initialised */
    z_stream z;
    uint64_t zout;      /* inflated bytes */
    bool z_end, z_bad;
    size_t file_size;
    gifti_patch *patch; /* where libgiftiio must be given a smaller Dimensionality */
    const char *parent[8]; /* element names at depths 1..7 (GIfTI nests at most 5) */
    int other;             /* depth of an element GIfTI does not define, whose subtree
                              libgiftiio skips (0: none open) */
    int md_name, md_value; /* Name and Value elements in the open MD */
} xml_check;

/* The GIfTI elements and where each may appear: libgiftiio's handlers
 * dereference the parent's state unchecked (<GIFTI><Name/> or
 * <GIFTI><MatrixData/> is a NULL dereference in gifti_xml.c), so any other
 * placement is refused before it sees the file. */
static const char *const gifti_places[][2] = {
    {"MetaData", "GIFTI"},
    {"MetaData", "DataArray"},
    {"MD", "MetaData"},
    {"Name", "MD"},
    {"Value", "MD"},
    {"LabelTable", "GIFTI"},
    {"Label", "LabelTable"},
    {"DataArray", "GIFTI"},
    {"Data", "DataArray"},
    {"CoordinateSystemTransformMatrix", "DataArray"},
    {"DataSpace", "CoordinateSystemTransformMatrix"},
    {"TransformedSpace", "CoordinateSystemTransformMatrix"},
    {"MatrixData", "CoordinateSystemTransformMatrix"},
};
#define GIFTI_PLACES (sizeof gifti_places / sizeof gifti_places[0])

/* The parent name recorded for an element GIfTI does not define */
static const char other_element[] = "an element GIfTI does not define";

static bool
gifti_element(const char *el)
{
    for (size_t i = 0; i < GIFTI_PLACES; i++) {
        if (strcmp(el, gifti_places[i][0]) == 0) {
            return true;
        }
    }
    return strcmp(el, "GIFTI") == 0;
}

/* el's name as a static string when parent may hold it, else NULL (expat's
 * name buffers do not outlive the callback) */
static const char *
placement_ok(const char *el, const char *parent)
{
    for (size_t i = 0; i < GIFTI_PLACES; i++) {
        if (strcmp(el, gifti_places[i][0]) == 0 && parent && strcmp(parent, gifti_places[i][1]) == 0) {
            return gifti_places[i][0];
        }
    }
    return NULL;
}

/* The message for el inside parent, where placement_ok refused it: the
 * parents GIfTI allows it in, or that GIfTI has no such element. */
static void
placement_msg(char *msg, size_t size, const char *el, const char *parent)
{
    char where[160] = "";
    size_t len = 0;
    for (size_t i = 0; i < GIFTI_PLACES; i++) {
        if (strcmp(el, gifti_places[i][0]) == 0 && len < sizeof where) {
            len += (size_t)snprintf(where + len, sizeof where - len, "%s%s", len ? " or " : "", gifti_places[i][1]);
        }
    }
    if (strcmp(el, "GIFTI") == 0) {
        snprintf(msg, size, "a GIFTI element inside %.40s; GIFTI is only the root element", parent);
    } else if (len == 0) {
        snprintf(msg, size, "a %.40s element, which GIfTI does not define (inside %.40s)", el, parent);
    } else {
        snprintf(msg, size, "a %.40s element inside %.40s; GIfTI allows it only inside %s", el, parent, where);
    }
}

static int
type_size(const char *t)
{
    static const struct {
        const char *name;
        int size;
    } types[] = {{"NIFTI_TYPE_UINT8", 1},   {"NIFTI_TYPE_INT8", 1},      {"NIFTI_TYPE_INT16", 2},
                 {"NIFTI_TYPE_UINT16", 2},  {"NIFTI_TYPE_INT32", 4},     {"NIFTI_TYPE_UINT32", 4},
                 {"NIFTI_TYPE_FLOAT32", 4}, {"NIFTI_TYPE_INT64", 8},     {"NIFTI_TYPE_UINT64", 8},
                 {"NIFTI_TYPE_FLOAT64", 8}, {"NIFTI_TYPE_RGB24", 3},     {"NIFTI_TYPE_RGBA32", 4},
                 {"NIFTI_TYPE_COMPLEX64", 8}, {"NIFTI_TYPE_COMPLEX128", 16}};
    for (size_t i = 0; t && i < sizeof types / sizeof types[0]; i++) {
        if (strcmp(t, types[i].name) == 0) {
            return types[i].size;
        }
    }
    return 0;
}

/* Inflate n decoded bytes of a GZipBase64Binary array, counting the output. */
static void
z_feed(xml_check *c, const unsigned char *in, size_t n)
{
    unsigned char out[16384];
    if (c->zout > c->want * (uint64_t)c->nbyper) {
        return; /* already more than declared (check_count says so) */
    }
    c->z.next_in = (unsigned char *)in;
    c->z.avail_in = (uInt)n;
    while (!c->z_bad && (c->z.avail_in > 0 || c->z.avail_out == 0)) {
        if (c->z_end) {
            c->z_bad = c->z.avail_in > 0; /* bytes after the end of the stream */
            break;
        }
        c->z.next_out = out;
        c->z.avail_out = sizeof out;
        int r = inflate(&c->z, Z_NO_FLUSH);
        c->zout += sizeof out - c->z.avail_out;
        if (r == Z_STREAM_END) {
            c->z_end = true;
        } else if (r != Z_OK) {
            c->z_bad = r != Z_BUF_ERROR || c->z.avail_in > 0;
            break;
        }
        if (c->zout > c->want * (uint64_t)c->nbyper) {
            break; /* already more than declared: no need to inflate the rest */
        }
    }
}

static int
b64_value(int ch)
{
    if (ch >= 'A' && ch <= 'Z') {
        return ch - 'A';
    }
    if (ch >= 'a' && ch <= 'z') {
        return ch - 'a' + 26;
    }
    if (ch >= '0' && ch <= '9') {
        return ch - '0' + 52;
    }
    return ch == '+' ? 62 : ch == '/' ? 63 : -1;
}

static bool
xml_space(char ch)
{
    return ch == ' ' || ch == '\t' || ch == '\r' || ch == '\n';
}

static void XMLCALL
xml_text(void *ud, const XML_Char *s, int len)
{
    xml_check *c = ud;
    if (!c->in_data || c->problem || c->enc == 3 || (c->enc > 0 && c->nbyper == 0)) {
        return;
    }
    if (c->enc == 0) {
        for (int i = 0; i < len; i++) {
            bool space = xml_space(s[i]);
            if (!space && !strchr("0123456789+-.eEnNaAiIfFtTyY", s[i])) {
                /* libgiftiio would read such a token as 0 */
                snprintf(c->msg, sizeof c->msg,
                         "DataArray %ld's ASCII data holds '%c', which is not part of a number",
                         c->n_da - 1, s[i] > 32 && s[i] < 127 ? s[i] : '?');
                c->problem = c->msg;
                c->line = (size_t)XML_GetCurrentLineNumber(c->p);
                return;
            }
            if (!space && !c->in_tok) {
                c->got++;
            }
            c->in_tok = !space;
        }
        return;
    }
    unsigned char buf[768];
    size_t nb = 0;
    for (int i = 0; i < len && !c->problem; i++) {
        int ch = (unsigned char)s[i];
        if (xml_space((char)ch)) {
            continue;
        }
        if (ch == '=') {
            c->pad++;
            continue;
        }
        int v = b64_value(ch);
        if (v < 0 || c->pad > 0) {
            snprintf(c->msg, sizeof c->msg, "DataArray %ld's Base64 data holds '%c', which is not "
                     "Base64", c->n_da - 1, ch > 32 && ch < 127 ? ch : '?');
            c->problem = c->msg;
            c->line = (size_t)XML_GetCurrentLineNumber(c->p);
            return;
        }
        c->bits = (c->bits << 6) | (uint32_t)v;
        c->nbits += 6;
        if (c->nbits >= 8) {
            c->nbits -= 8;
            buf[nb++] = (unsigned char)(c->bits >> c->nbits);
            c->got++;
            if (nb == sizeof buf) {
                if (c->enc == 2) {
                    z_feed(c, buf, nb);
                }
                nb = 0;
            }
        }
    }
    if (nb > 0 && c->enc == 2) {
        z_feed(c, buf, nb);
    }
}

/* At the end of a DataArray: its data hold as many values as declared. */
static void
check_count(xml_check *c)
{
    long da = c->n_da - 1;
    uint64_t bytes = c->want * (uint64_t)c->nbyper, have;
    /* external files are refused, and a size the file cannot hold gets
     * check_sizes()'s message ("header claims N vertices but ...") */
    if (c->problem || c->enc == 3 || c->nbyper == 0 || c->external == da ||
        bytes > (uint64_t)c->file_size * MAX_EXPANSION + 4096) {
        return;
    }
    if (c->enc == 0) {
        have = c->got;
        if (have == c->want) {
            return;
        }
        snprintf(c->msg, sizeof c->msg,
                 "DataArray %ld holds %llu ASCII values but its dimensions declare %llu", da,
                 (unsigned long long)have, (unsigned long long)c->want);
    } else if (c->enc == 1) {
        if (c->got == bytes) {
            return;
        }
        snprintf(c->msg, sizeof c->msg,
                 "DataArray %ld's Base64 data decode to %llu bytes but its dimensions declare "
                 "%llu values of %d bytes (%llu)", da, (unsigned long long)c->got,
                 (unsigned long long)c->want, c->nbyper, (unsigned long long)bytes);
    } else {
        if (!c->z_on || c->z_bad) {
            snprintf(c->msg, sizeof c->msg,
                     "DataArray %ld's GZipBase64Binary data are not valid zlib data", da);
        } else if (c->zout > bytes) {
            snprintf(c->msg, sizeof c->msg,
                     "DataArray %ld's data inflate to more than its dimensions declare (%llu "
                     "values of %d bytes)", da, (unsigned long long)c->want, c->nbyper);
        } else if (!c->z_end) {
            snprintf(c->msg, sizeof c->msg,
                     "DataArray %ld's GZipBase64Binary data end before their zlib stream does",
                     da);
        } else if (c->zout != bytes) {
            snprintf(c->msg, sizeof c->msg,
                     "DataArray %ld's data inflate to %llu bytes but its dimensions declare %llu "
                     "values of %d bytes (%llu)", da, (unsigned long long)c->zout,
                     (unsigned long long)c->want, c->nbyper, (unsigned long long)bytes);
        } else {
            return;
        }
    }
    c->problem = c->msg;
    c->line = (size_t)XML_GetCurrentLineNumber(c->p);
}

static const char *
attr_get(const XML_Char **attr, const char *name)
{
    for (int i = 0; attr[i] && attr[i + 1]; i += 2) {
        if (strcmp(attr[i], name) == 0) {
            return attr[i + 1];
        }
    }
    return NULL;
}

static bool
one_of(const char *v, const char *const *set)
{
    for (; *set; set++) {
        if (strcmp(v, *set) == 0) {
            return true;
        }
    }
    return false;
}

/* Record, for the DataArray start tag being parsed, where the last digit
 * of its Dimensionality value is in the input, to be replaced by digit
 * (found in the tag's own bytes, outside the other attributes' values; a
 * value written with a character reference is left alone). */
static void
patch_dims(xml_check *c, char digit)
{
    gifti_patch *pt = c->patch;
    int off = 0, size = 0, len = XML_GetCurrentByteCount(c->p);
    const char *buf = pt ? XML_GetInputContext(c->p, &off, &size) : NULL;
    if (!buf || len <= 0 || off < 0 || off + len > size) {
        return;
    }
    if (pt->n == pt->cap) {
        /* out of memory: this array is not patched (libgiftiio then
         * prints its warning, and reads it all the same) */
        size_t cap = pt->cap ? 2 * pt->cap : 16;
        size_t *at = realloc(pt->at, cap * sizeof *at);
        if (!at) {
            return;
        }
        pt->at = at;
        char *dg = realloc(pt->digit, cap);
        if (!dg) {
            return;
        }
        pt->digit = dg;
        pt->cap = cap;
    }
    const char *tag = buf + off;
    static const char key[] = "Dimensionality";
    const int kl = (int)sizeof key - 1;
    char inq = 0; /* inside another attribute's value, quoted thus */
    for (int i = 1; i + kl < len; i++) {
        if (inq || tag[i] == '"' || tag[i] == '\'') {
            inq = !inq ? tag[i] : (tag[i] == inq ? 0 : inq);
            continue;
        }
        if (memcmp(tag + i, key, (size_t)kl) != 0 || !xml_space(tag[i - 1])) {
            continue;
        }
        int j = i + kl;
        while (j < len && xml_space(tag[j])) {
            j++;
        }
        if (j >= len || tag[j] != '=') {
            continue; /* a longer name (DimensionalityNote=...) */
        }
        for (j++; j < len && xml_space(tag[j]); j++) {
        }
        if (j >= len || (tag[j] != '"' && tag[j] != '\'')) {
            return;
        }
        int e = j + 1;
        for (; e < len && tag[e] != tag[j]; e++) {
            if (!xml_space(tag[e]) && (tag[e] < '0' || tag[e] > '9')) {
                return; /* a character reference: left alone */
            }
        }
        if (e >= len || tag[e - 1] < '0' || tag[e - 1] > '9') {
            return;
        }
        pt->at[pt->n] = (size_t)XML_GetCurrentByteIndex(c->p) + (size_t)(e - 1);
        pt->digit[pt->n++] = digit;
        return;
    }
}

/* The DataArray attributes libgiftiio needs to lay out the data, checked
 * here so that a file it would complain about on stderr (and then half
 * read) gets one message with the line instead. NULL if they are fine,
 * else c->msg. */
static const char *
da_attrs_problem(xml_check *c, const XML_Char **attr)
{
    static const char *const enc[] = {"ASCII", "Base64Binary", "GZipBase64Binary",
                                      "ExternalFileBinary", NULL};
    static const char *const endian[] = {"LittleEndian", "BigEndian", NULL};
    static const char *const order[] = {"RowMajorOrder", "ColumnMajorOrder", NULL};
    long da = c->n_da - 1;
    const char *v = attr_get(attr, "Dimensionality");
    char *end;
    long nd = v ? strtol(v, &end, 10) : 0;
    if (!v || *end != '\0' || nd < 1 || nd > 6) {
        snprintf(c->msg, sizeof c->msg, "DataArray %ld needs Dimensionality from 1 to 6, not %s%.20s%s",
                 da, v ? "\"" : "", v ? v : "none", v ? "\"" : "");
        return c->msg;
    }
    uint64_t prod = 1;
    long dims[6];
    for (long d = 0; d < nd; d++) {
        char name[8];
        snprintf(name, sizeof name, "Dim%ld", d);
        v = attr_get(attr, name);
        long k = v ? strtol(v, &end, 10) : 0;
        if (!v || *end != '\0' || k < 1 || k > INT32_MAX) {
            snprintf(c->msg, sizeof c->msg,
                     "DataArray %ld has Dimensionality %ld, so %s must be a positive count, not "
                     "%s%.20s%s", da, nd, name, v ? "\"" : "", v ? v : "none", v ? "\"" : "");
            return c->msg;
        }
        dims[d] = k;
        prod *= (uint64_t)k;
        if (prod > ((uint64_t)1 << 40)) { /* 2^40 values: far past any limit, and no overflow */
            snprintf(c->msg, sizeof c->msg,
                     "DataArray %ld's dimensions multiply to more than 2^40 values", da);
            return c->msg;
        }
    }
    c->want = prod;
    long keep = nd;
    while (keep > 1 && dims[keep - 1] == 1) {
        keep--;
    }
    if (keep < nd) {
        patch_dims(c, (char)('0' + keep));
    }
    c->nbyper = type_size(attr_get(attr, "DataType"));
    const char *const *sets[3] = {enc, endian, order};
    const char *names[3] = {"Encoding", "Endian", "ArrayIndexingOrder"};
    const char *want[3] = {"ASCII, Base64Binary or GZipBase64Binary", "LittleEndian or BigEndian",
                           "RowMajorOrder or ColumnMajorOrder"};
    for (int i = 0; i < 3; i++) {
        v = attr_get(attr, names[i]);
        if (!v || !one_of(v, sets[i])) {
            snprintf(c->msg, sizeof c->msg, "DataArray %ld needs %s %s, not %s%.30s%s", da,
                     names[i], want[i], v ? "\"" : "", v ? v : "none", v ? "\"" : "");
            return c->msg;
        }
    }
    v = attr_get(attr, "Encoding");
    c->enc = strcmp(v, "ASCII") == 0 ? 0 : strcmp(v, "Base64Binary") == 0 ? 1
             : strcmp(v, "GZipBase64Binary") == 0 ? 2 : 3;
    return NULL;
}

static void XMLCALL
xml_start(void *ud, const XML_Char *el, const XML_Char **attr)
{
    xml_check *c = ud;
    c->depth++;
    if (c->problem) {
        return;
    }
    /* Elements of other schemas are left alone, as libgiftiio skips them
     * with all they hold (measured: even a misplaced MetaData or
     * MatrixData inside one is harmless), but a GIFTI element anywhere
     * below the root is refused. DataArray and Data are checked below
     * wherever they are. */
    const int max_depth = (int)(sizeof c->parent / sizeof c->parent[0]) - 1;
    const char *parent = c->depth >= 2 && c->depth - 1 <= max_depth ? c->parent[c->depth - 1] : "deeper elements";
    const char *known = NULL;
    if (c->depth == 1) {
        known = "GIFTI";
    } else if (c->other > 0 || !gifti_element(el)) {
        known = strcmp(el, "GIFTI") == 0 ? NULL : other_element;
        if (c->other == 0) {
            c->other = c->depth;
        }
    } else if (c->depth <= max_depth) {
        known = placement_ok(el, parent);
    }
    if (!known) {
        placement_msg(c->msg, sizeof c->msg, el, parent);
        c->problem = c->msg;
        c->line = (size_t)XML_GetCurrentLineNumber(c->p);
        return;
    }
    if (c->depth <= max_depth) {
        c->parent[c->depth] = known;
    }
    /* libgiftiio keeps one Name and one Value per MD and leaks any other
     * (2 MB per MB of input, measured): GIfTI has one of each */
    if (known == gifti_places[2][0]) { /* MD */
        c->md_name = c->md_value = 0;
    } else if ((known == gifti_places[3][0] && ++c->md_name > 1) ||
               (known == gifti_places[4][0] && ++c->md_value > 1)) {
        snprintf(c->msg, sizeof c->msg, "an MD element with more than one %s; GIfTI gives each MD one Name "
                 "and one Value", known);
        c->problem = c->msg;
        c->line = (size_t)XML_GetCurrentLineNumber(c->p);
        return;
    }
    bool bad = false;
    if (c->depth == 1) {
        if (strcmp(el, "GIFTI") != 0) {
            c->problem = "the root element is not GIFTI";
        }
        for (int i = 0; attr[i] && attr[i + 1]; i += 2) {
            if (strcmp(attr[i], "NumberOfDataArrays") == 0) {
                char *end;
                c->declared = strtol(attr[i + 1], &end, 10);
                bad = *end != '\0' || c->declared < 0;
            }
        }
        if (bad) {
            c->problem = "NumberOfDataArrays is not a count";
        } else if (c->declared < 0 && !c->problem) {
            c->problem = "the GIFTI element has no NumberOfDataArrays";
        }
    } else if (strcmp(el, "DataArray") == 0) {
        if (c->depth != 2) {
            c->problem = "a DataArray is nested inside another element";
        }
        c->in_da = true;
        c->data_in_da = 0;
        c->n_da++;
        if (!c->problem) {
            c->problem = da_attrs_problem(c, attr);
        }
        /* libgiftiio reads a named external file while it parses, before
         * any check of ours, whatever the Encoding says (up to Dim0 x Dim1
         * values of it: /dev/zero would fill gigabytes), so such a file
         * must never reach it */
        for (int i = 0; attr[i] && attr[i + 1]; i += 2) {
            if (strcmp(attr[i], "ExternalFileName") == 0 &&
                attr[i + 1][strspn(attr[i + 1], " \t\r\n")] != '\0' && c->external < 0) {
                c->external = c->n_da - 1;
                c->line = (size_t)XML_GetCurrentLineNumber(c->p);
            }
        }
    } else if (strcmp(el, "Data") == 0) {
        if (!c->in_da || c->depth != 3) {
            c->problem = "a Data element is outside a DataArray";
        } else if (++c->data_in_da > 1) {
            c->problem = "a DataArray has more than one Data element";
        } else {
            c->in_data = true;
            if (c->enc == 2 && c->nbyper > 0) {
                memset(&c->z, 0, sizeof c->z);
                c->z_on = inflateInit(&c->z) == Z_OK;
            }
        }
    }
    if (c->problem) {
        c->line = (size_t)XML_GetCurrentLineNumber(c->p);
    }
}

static void XMLCALL
xml_end(void *ud, const XML_Char *el)
{
    xml_check *c = ud;
    if (c->depth == 3 && c->in_data && strcmp(el, "Data") == 0) {
        c->in_data = false;
    } else if (c->depth == 2 && strcmp(el, "DataArray") == 0) {
        check_count(c);
        if (c->z_on) {
            inflateEnd(&c->z);
            c->z_on = false;
        }
        c->in_da = false;
        c->got = c->zout = 0;
        c->bits = 0;
        c->nbits = c->pad = 0;
        c->in_tok = c->z_end = c->z_bad = false;
    }
    if (c->other == c->depth) {
        c->other = 0;
    }
    c->depth--;
}

/* An entity declared in the file's DTD: GIfTI files have none (their
 * DOCTYPE names an external DTD, which expat does not read), and an
 * element built from one escapes the checks above (libgiftiio then finds
 * no data arrays and says so on stderr) */
static void XMLCALL
xml_entity(void *ud, const XML_Char *entity, int parameter, const XML_Char *value, int value_length,
           const XML_Char *base, const XML_Char *system_id, const XML_Char *public_id,
           const XML_Char *notation)
{
    (void)parameter, (void)value, (void)value_length, (void)base, (void)system_id, (void)public_id,
        (void)notation;
    xml_check *c = ud;
    if (!c->problem) {
        snprintf(c->msg, sizeof c->msg, "it declares an XML entity (%.40s), which GIfTI files do not use",
                 entity);
        c->problem = c->msg;
        c->line = (size_t)XML_GetCurrentLineNumber(c->p);
    }
}

static sl2_status
check_xml(const char *data, size_t size, const char *name, gifti_patch *patch, sl2_error *err)
{
    char where[SL2_ERROR_WHERE_LEN];
    xml_check c;
    memset(&c, 0, sizeof c);
    c.patch = patch;
    c.declared = -1;
    c.external = -1;
    c.file_size = size;
    c.p = XML_ParserCreate(NULL);
    if (!c.p) {
        return SL2_ENOMEM_ERR(err, "the XML parser");
    }
    XML_SetUserData(c.p, &c);
    XML_SetElementHandler(c.p, xml_start, xml_end);
    XML_SetCharacterDataHandler(c.p, xml_text);
    XML_SetEntityDeclHandler(c.p, xml_entity);
    sl2_status st = SL2_OK;
    size_t off = 0;
    do {
        size_t chunk = size - off > (1u << 30) ? (1u << 30) : size - off;
        if (XML_Parse(c.p, data + off, (int)chunk, off + chunk == size) == XML_STATUS_ERROR) {
            size_t line = (size_t)XML_GetCurrentLineNumber(c.p);
            sl2i_where_line(where, sizeof where, name, line);
            st = SL2_ERR(err, SL2_EFORMAT, where, "%s:%zu: the GIfTI XML is not well-formed (%s)",
                         name, line, XML_ErrorString(XML_GetErrorCode(c.p)));
            break;
        }
        off += chunk;
    } while (off < size && !c.problem);
    XML_ParserFree(c.p);
    if (c.z_on) {
        inflateEnd(&c.z); /* the parse stopped inside a GZipBase64Binary array */
    }
    if (st != SL2_OK) {
        return st;
    }
    if (c.problem) {
        sl2i_where_line(where, sizeof where, name, c.line);
        return SL2_ERR(err, SL2_EFORMAT, where, "%s:%zu: not a valid GIfTI file: %s", name,
                       c.line, c.problem);
    }
    if (c.external >= 0) {
        sl2i_where_line(where, sizeof where, name, c.line);
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "%s:%zu: data array %ld refers to an external data file "
                       "(ExternalFileName), which specl2 does not read; embed the data "
                       "(Base64Binary or GZipBase64Binary)",
                       name, c.line, c.external);
    }
    if (c.declared >= 0 && c.declared != c.n_da) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: not a valid GIfTI file: NumberOfDataArrays is %ld but it holds %ld "
                       "DataArray elements", name, c.declared, c.n_da);
    }
    return SL2_OK;
}

/* The temporary file libgiftiio reads: data, with patch's digits (NULL:
 * none) in place. */
static sl2_status
write_temp(const char *data, size_t size, const gifti_patch *patch, char *path, size_t pathsize,
           sl2_error *err)
{
    const char *dir = getenv("TMPDIR");
    if (!dir || !*dir) {
        dir = "/tmp";
    }
    snprintf(path, pathsize, "%s/specl2-gifti-XXXXXX", dir);
    int fd = mkstemp(path);
    if (fd < 0) {
        int e = errno;
        sl2_status st = SL2_ERR(err, SL2_EIO, path,
                                "cannot create a temporary file in %s for libgiftiio: %s", dir,
                                strerror(e));
        if (err) {
            err->detail = e;
        }
        return st;
    }
    size_t done = 0, np = 0;
    while (done < size) {
        /* up to the next patched digit, then the digit (offsets in
         * document order) */
        const char *src = data + done;
        size_t len = size - done;
        while (patch && np < patch->n && patch->at[np] < done) {
            np++; /* never: the offsets increase */
        }
        if (patch && np < patch->n && patch->at[np] < size) {
            if (patch->at[np] == done) {
                src = &patch->digit[np];
                len = 1;
            } else {
                len = patch->at[np] - done;
            }
        }
        ssize_t w = write(fd, src, len);
        if (w < 0 && errno == EINTR) {
            continue;
        }
        if (w <= 0) {
            int e = errno;
            close(fd);
            unlink(path);
            sl2_status st = SL2_ERR(err, SL2_EIO, path, "cannot write the temporary file %s: %s",
                                    path, strerror(e));
            if (err) {
                err->detail = e;
            }
            return st;
        }
        np += src != data + done;
        done += (size_t)w;
    }
    if (close(fd) != 0) {
        int e = errno;
        unlink(path);
        sl2_status st = SL2_ERR(err, SL2_EIO, path, "cannot write the temporary file %s: %s",
                                path, strerror(e));
        if (err) {
            err->detail = e;
        }
        return st;
    }
    return SL2_OK;
}

static bool
get_double(const giiDataArray *da, long long i, double *out)
{
    switch (da->datatype) {
    case NIFTI_TYPE_FLOAT32: *out = ((const float *)da->data)[i]; return true;
    case NIFTI_TYPE_FLOAT64: *out = ((const double *)da->data)[i]; return true;
    default: return false;
    }
}

static bool
get_int(const giiDataArray *da, long long i, int64_t *out)
{
    switch (da->datatype) {
    case NIFTI_TYPE_INT32: *out = ((const int32_t *)da->data)[i]; return true;
    case NIFTI_TYPE_UINT32: *out = ((const uint32_t *)da->data)[i]; return true;
    case NIFTI_TYPE_INT64: *out = ((const int64_t *)da->data)[i]; return true;
    case NIFTI_TYPE_UINT64: {
        uint64_t u = ((const uint64_t *)da->data)[i];
        *out = u > (uint64_t)INT64_MAX ? INT64_MAX : (int64_t)u;
        return true;
    }
    case NIFTI_TYPE_INT16: *out = ((const int16_t *)da->data)[i]; return true;
    case NIFTI_TYPE_UINT16: *out = ((const uint16_t *)da->data)[i]; return true;
    case NIFTI_TYPE_UINT8: *out = ((const uint8_t *)da->data)[i]; return true;
    case NIFTI_TYPE_INT8: *out = ((const int8_t *)da->data)[i]; return true;
    default: return false;
    }
}

/* The array's dimensions without its trailing 1s (at least 1): an n x 1
 * array is a vector and n x 3 x 1 is n x 3, whether or not the copy
 * libgiftiio parsed was patched (see gifti_patch); the values and their
 * order are the same. */
static int
eff_dims(const giiDataArray *da)
{
    int nd = da->num_dim;
    while (nd > 1 && nd <= GIFTI_DARRAY_DIM_LEN && da->dims[nd - 1] == 1) {
        nd--;
    }
    return nd;
}

/* Index of element (row r, column c) of an n x 3 array. */
static long long
at(const giiDataArray *da, long long r, int c)
{
    return da->ind_ord == GIFTI_IND_ORD_COL_MAJOR ? (long long)c * da->dims[0] + r : 3 * r + c;
}

static const char *
intent_name(int intent)
{
    return intent == NIFTI_INTENT_POINTSET ? "NIFTI_INTENT_POINTSET" : "NIFTI_INTENT_TRIANGLE";
}

static sl2_status
check_shape(const giiDataArray *da, const char *name, sl2_error *err)
{
    int nd = eff_dims(da);
    if (nd != 2 || da->dims[1] != 3 || da->dims[0] < 0 || da->nvals != 3 * (long long)da->dims[0]) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: the %s array must be n x 3, found %d dimensions (%d x %d)", name,
                       intent_name(da->intent), nd, da->dims[0], nd > 1 ? da->dims[1] : 1);
    }
    return SL2_OK;
}

/* Check the arrays' declared sizes (pass 1, no data read yet): first
 * against the bytes of the file (a lying header is a broken file), then
 * against the limits. */
static sl2_status
check_sizes(const gifti_image *g, size_t file_size, size_t max_vertices, size_t max_faces,
            const char *name, sl2_error *err)
{
    /* any array: at most three values per allowed vertex or face (an n x 3
     * array), checked before libgiftiio allocates for it */
    size_t big = max_vertices > max_faces ? max_vertices : max_faces;
    uint64_t max_vals = big > SIZE_MAX / 3 ? UINT64_MAX : 3 * (uint64_t)big;
    uint64_t total = 0;
    for (int i = 0; i < g->numDA; i++) {
        const giiDataArray *da = g->darray[i];
        if (!da) {
            continue;
        }
        if (da->encoding == GIFTI_ENCODING_EXTBIN || (da->ext_fname && da->ext_fname[0])) {
            return SL2_ERR(err, SL2_EFORMAT, name,
                           "%s: data array %d refers to an external data file, which specl2 "
                           "does not read; embed the data (Base64Binary or GZipBase64Binary)",
                           name, i);
        }
        if (da->nvals < 0 || da->nbyper <= 0 || (uint64_t)da->nvals > UINT64_MAX / 16) {
            return SL2_ERR(err, SL2_EFORMAT, name, "%s: data array %d has an invalid size", name,
                           i);
        }
        uint64_t bytes = (uint64_t)da->nvals * (uint64_t)da->nbyper;
        if (bytes > (uint64_t)file_size * MAX_EXPANSION + 4096) {
            if (da->intent == NIFTI_INTENT_POINTSET || da->intent == NIFTI_INTENT_TRIANGLE) {
                return SL2_ERR(err, SL2_EFORMAT, name,
                               "%s: header claims %d %s but the file holds only %zu bytes", name,
                               da->num_dim > 0 ? da->dims[0] : 0,
                               da->intent == NIFTI_INTENT_POINTSET ? "vertices" : "faces",
                               file_size);
            }
            return SL2_ERR(err, SL2_EFORMAT, name,
                           "%s: data array %d claims %llu bytes but the file holds only %zu "
                           "bytes", name, i, (unsigned long long)bytes, file_size);
        }
        total += bytes;
    }
    if (total > (uint64_t)file_size * MAX_EXPANSION + 4096) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: the data arrays claim %llu bytes but the file holds only %zu bytes",
                       name, (unsigned long long)total, file_size);
    }
    for (int i = 0; i < g->numDA; i++) {
        const giiDataArray *da = g->darray[i];
        if (!da || da->num_dim < 1 || da->dims[0] < 0) {
            continue;
        }
        if (da->intent == NIFTI_INTENT_POINTSET && (size_t)da->dims[0] > max_vertices) {
            return SL2_ERR(err, SL2_ELIMIT, name,
                           "%s: header claims %d vertices, more than the limit of %zu", name,
                           da->dims[0], max_vertices);
        }
        if (da->intent == NIFTI_INTENT_TRIANGLE && (size_t)da->dims[0] > max_faces) {
            return SL2_ERR(err, SL2_ELIMIT, name,
                           "%s: header claims %d faces, more than the limit of %zu", name,
                           da->dims[0], max_faces);
        }
        if ((uint64_t)da->nvals > max_vals) {
            return SL2_ERR(err, SL2_ELIMIT, name,
                           "%s: data array %d holds %lld values, more than the limit of %llu (three "
                           "per allowed vertex or face)", name, i, (long long)da->nvals,
                           (unsigned long long)max_vals);
        }
    }
    return SL2_OK;
}

static sl2_status
fill_soup(gifti_image *g, const char *name, sl2i_soup *s, sl2_error *err)
{
    giiDataArray *pts = gifti_find_DA(g, NIFTI_INTENT_POINTSET, 0);
    giiDataArray *tri = gifti_find_DA(g, NIFTI_INTENT_TRIANGLE, 0);
    sl2_status st;
    if (!pts) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: the GIfTI file has no NIFTI_INTENT_POINTSET array; it holds data, "
                       "not a surface (read the matching surface .gii instead)", name);
    }
    if (!tri) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: the GIfTI file has no NIFTI_INTENT_TRIANGLE array, so no faces",
                       name);
    }
    if ((st = check_shape(pts, name, err)) != SL2_OK || (st = check_shape(tri, name, err)) != SL2_OK) {
        return st;
    }
    if (!pts->data || !tri->data) {
        return SL2_ERR(err, SL2_EFORMAT, name, "%s: a GIfTI data array has no data", name);
    }
    long long nv = pts->dims[0], nf = tri->dims[0];
    if ((st = sl2i_soup_reserve(s, (size_t)nv, (size_t)nf, name, err)) != SL2_OK) {
        return st;
    }
    double d;
    int64_t k;
    if (!get_double(pts, 0, &d) && nv > 0) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: NIFTI_INTENT_POINTSET data must be NIFTI_TYPE_FLOAT32 or FLOAT64, "
                       "found type code %d", name, pts->datatype);
    }
    if (!get_int(tri, 0, &k) && nf > 0) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: NIFTI_INTENT_TRIANGLE data must be an integer type, found type code "
                       "%d", name, tri->datatype);
    }
    for (long long i = 0; i < nv; i++) {
        /* the type was checked above, so every get_ succeeds; the zeros
         * only keep -O3's maybe-uninitialized analysis quiet */
        double xyz[3] = {0.0, 0.0, 0.0};
        for (int c = 0; c < 3; c++) {
            get_double(pts, at(pts, i, c), &xyz[c]);
        }
        if ((st = sl2i_soup_add_vertex(s, xyz[0], xyz[1], xyz[2], name, err)) != SL2_OK) {
            return st;
        }
    }
    for (long long f = 0; f < nf; f++) {
        int64_t idx[3] = {0, 0, 0};
        for (int c = 0; c < 3; c++) {
            get_int(tri, at(tri, f, c), &idx[c]);
        }
        if ((st = sl2i_soup_add_polygon(s, idx, 3, name, name, err)) != SL2_OK) {
            return st;
        }
    }
    return SL2_OK;
}

/* The steps every GIfTI read shares, under gifti_lock: the pre-checks,
 * libgiftiio's metadata pass, check_sizes, then the data pass. On success
 * *g is the image with its data (gifti_free_image) and *path the temporary
 * file (unlinked by gifti_close). */
static sl2_status
gifti_open(const char *data, size_t size, const char *name, size_t max_vertices,
           size_t max_faces, char *path, size_t pathsize, gifti_image **g, sl2_error *err)
{
    sl2_status st;
    *g = NULL;
    path[0] = '\0';
    /* Cheap pre-check, before libgiftiio might open a file named in the XML. */
    if (memmem(data, size, "ExternalFileBinary", 18)) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: the GIfTI file keeps its data in external files "
                       "(ExternalFileBinary), which specl2 does not read; embed the data", name);
    }
    gifti_patch patch = {0};
    if ((st = check_xml(data, size, name, &patch, err)) != SL2_OK ||
        (st = write_temp(data, size, &patch, path, pathsize, err)) != SL2_OK) {
        patch_free(&patch);
        path[0] = '\0';
        return st;
    }
    patch_free(&patch);
    gifti_image *m = gifti_read_image(path, 0);
    if (!m) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: libgiftiio could not parse the file as GIfTI XML", name);
    }
    st = check_sizes(m, size, max_vertices, max_faces, name, err);
    gifti_free_image(m);
    if (st != SL2_OK) {
        return st;
    }
    *g = gifti_read_image(path, 1);
    if (!*g) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s: libgiftiio could not decode the GIfTI data arrays", name);
    }
    return SL2_OK;
}

static void
gifti_close(gifti_image *g, const char *path)
{
    if (g) {
        gifti_free_image(g);
    }
    if (path[0]) {
        unlink(path);
    }
}

sl2_status
sl2i_read_gifti(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err)
{
    char path[4096];
    gifti_image *g = NULL;
    s->format = "gifti";
    gifti_quiet quiet = gifti_enter();
    sl2_status st = gifti_open(data, size, name, s->opts->max_vertices, s->opts->max_faces, path,
                               sizeof path, &g, err);
    if (st == SL2_OK) {
        st = fill_soup(g, name, s, err);
    }
    gifti_close(g, path);
    gifti_leave(quiet);
    return st;
}

/* ------------------------------------------------- per-vertex data */

/* A data array of one value per vertex: 1-D, or n x 1 / 1 x n. */
static bool
is_vector(const giiDataArray *da)
{
    if (da->intent == NIFTI_INTENT_POINTSET || da->intent == NIFTI_INTENT_TRIANGLE ||
        da->num_dim < 1 || eff_dims(da) > 2 || da->dims[0] < 0) {
        return false;
    }
    return eff_dims(da) == 1 || da->dims[0] == 1;
}

sl2_status
sl2i_read_gifti_values(const char *data, size_t size, const char *name, size_t max_values,
                       double **values, size_t *count, sl2_error *err)
{
    char path[4096];
    gifti_image *g = NULL;
    double *v = NULL;
    gifti_quiet quiet = gifti_enter();
    /* a surface's arrays are checked against the same limit */
    size_t max_faces = max_values > SIZE_MAX / 2 ? SIZE_MAX : 2 * max_values;
    sl2_status st = gifti_open(data, size, name, max_values, max_faces, path, sizeof path, &g,
                               err);
    if (st != SL2_OK) {
        goto done;
    }
    const giiDataArray *da = NULL;
    for (int i = 0; i < g->numDA && !da; i++) {
        if (g->darray[i] && is_vector(g->darray[i])) {
            da = g->darray[i];
        }
    }
    if (!da) {
        bool surface = gifti_find_DA(g, NIFTI_INTENT_POINTSET, 0) != NULL;
        st = SL2_ERR(err, SL2_EFORMAT, name,
                     surface ? "%s: this GIfTI file is a surface (NIFTI_INTENT_POINTSET), not "
                               "per-vertex data; give the matching .shape.gii, .func.gii or "
                               ".label.gii"
                             : "%s: the GIfTI file has no data array of one value per vertex "
                               "(a 1-D array or n x 1)",
                     name);
        goto done;
    }
    long long n = da->nvals;
    if (n < 0 || (uint64_t)n > (uint64_t)max_values) {
        st = SL2_ERR(err, SL2_ELIMIT, name, "%s: the data array holds %lld values, more than the "
                     "limit of %zu vertices", name, n, max_values);
        goto done;
    }
    if (n > 0 && !da->data) {
        st = SL2_ERR(err, SL2_EFORMAT, name, "%s: a GIfTI data array has no data", name);
        goto done;
    }
    v = sl2i_malloc_array(n > 0 ? (size_t)n : 1, sizeof(double));
    if (!v) {
        st = SL2_ENOMEM_ERR(err, "the per-vertex values");
        goto done;
    }
    for (long long i = 0; i < n; i++) {
        int64_t k;
        if (get_double(da, i, &v[i])) {
            continue;
        }
        if (!get_int(da, i, &k)) {
            st = SL2_ERR(err, SL2_EFORMAT, name,
                         "%s: per-vertex data must be a float or integer type, found type "
                         "code %d", name, da->datatype);
            goto done;
        }
        v[i] = (double)k;
    }
    *values = v;
    *count = (size_t)n;
    v = NULL;
done:
    sl2i_free(v);
    gifti_close(g, path);
    gifti_leave(quiet);
    return st;
}

/* ------------------------------------------------- writing */

static int
cmp_i32(const void *a, const void *b)
{
    int32_t x = *(const int32_t *)a, y = *(const int32_t *)b;
    return (x > y) - (x < y);
}

/* The label table of a .label.gii: every key in v, 0 named "unlabelled"
 * and transparent, the others "label K" in well-spread hues. */
static sl2_status
label_table(gifti_image *g, const int32_t *v, size_t n, sl2_error *err)
{
    int32_t *k = sl2i_malloc_array(n > 0 ? n : 1, sizeof *k);
    if (!k) {
        return SL2_ENOMEM_ERR(err, "the label table");
    }
    memcpy(k, v, n * sizeof *k);
    qsort(k, n, sizeof *k, cmp_i32);
    size_t nk = 0;
    for (size_t i = 0; i < n; i++) {
        if (nk == 0 || k[i] != k[nk - 1]) {
            k[nk++] = k[i];
        }
    }
    giiLabelTable *t = &g->labeltable;
    /* gifti_free_image frees these with free() */
    t->key = malloc((nk > 0 ? nk : 1) * sizeof(int));
    t->label = calloc(nk > 0 ? nk : 1, sizeof(char *));
    t->rgba = malloc((nk > 0 ? nk : 1) * 4 * sizeof(float));
    t->length = (int)nk;
    bool ok = t->key && t->label && t->rgba;
    for (size_t i = 0; ok && i < nk; i++) {
        char name[32];
        if (k[i] == 0) {
            snprintf(name, sizeof name, "unlabelled");
        } else {
            snprintf(name, sizeof name, "label %ld", (long)k[i]);
        }
        t->key[i] = k[i];
        t->label[i] = strdup(name);
        ok = t->label[i] != NULL;
        /* hue by the golden angle, full saturation and value */
        double h = fmod(0.61803398874989485 * (double)i, 1.0) * 6.0, f = h - floor(h);
        float rgb[6][3] = {{1, (float)f, 0}, {(float)(1 - f), 1, 0}, {0, 1, (float)f},
                           {0, (float)(1 - f), 1}, {(float)f, 0, 1}, {1, 0, (float)(1 - f)}};
        const float *c = rgb[(int)h % 6];
        for (int j = 0; j < 3; j++) {
            t->rgba[4 * i + (size_t)j] = k[i] == 0 ? 0.0f : c[j];
        }
        t->rgba[4 * i + 3] = k[i] == 0 ? 0.0f : 1.0f;
    }
    sl2i_free(k);
    return ok ? SL2_OK : SL2_ENOMEM_ERR(err, "the label table");
}

static sl2_status
io_error(sl2_error *err, const char *path, const char *what, int e)
{
    sl2_status st = SL2_ERR(err, SL2_EIO, path, "cannot write %s%s%s%s", path, what,
                            e ? ": " : "", e ? strerror(e) : "");
    if (err) {
        err->detail = e;
    }
    return st;
}

/* gifti_write_image notices neither a failed write nor a failed close, and
 * writes in place: so the image goes to a private temporary file first, is
 * checked to be whole (it ends with the GIFTI end tag), and only then is
 * copied to path with every write and the close checked. */
static sl2_status
write_checked(gifti_image *g, const char *path, sl2_error *err)
{
    char tpath[4096];
    sl2_status st = write_temp("", 0, NULL, tpath, sizeof tpath, err);
    if (st != SL2_OK) {
        return st;
    }
    FILE *t = NULL, *f = NULL;
    char *buf = NULL;
    errno = 0;
    if (gifti_write_image(g, tpath, 1) != 0) {
        st = io_error(err, path, " (libgiftiio)", errno);
        goto done;
    }
    t = fopen(tpath, "rb");
    long n = -1;
    if (t && fseek(t, 0, SEEK_END) == 0) {
        n = ftell(t);
    }
    buf = n > 0 ? sl2i_malloc((size_t)n) : NULL;
    if (!buf || fseek(t, 0, SEEK_SET) != 0 || fread(buf, 1, (size_t)n, t) != (size_t)n ||
        n < 9 || !memmem(buf + (n > 32 ? n - 32 : 0), (size_t)(n > 32 ? 32 : n), "</GIFTI>", 8)) {
        st = buf || n <= 0 ? io_error(err, path, " (the temporary copy is incomplete; is "
                                      "TMPDIR full?)", 0)
                           : SL2_ENOMEM_ERR(err, "the GIfTI file");
        goto done;
    }
    f = fopen(path, "wb");
    if (!f) {
        st = io_error(err, path, "", errno);
        goto done;
    }
    errno = 0;
    bool ok = fwrite(buf, 1, (size_t)n, f) == (size_t)n;
    ok = fflush(f) == 0 && ok;
    int e = errno;
    ok = fclose(f) == 0 && ok;
    e = e ? e : errno;
    f = NULL;
    if (!ok) {
        st = io_error(err, path, "", e);
    }
done:
    if (t) {
        fclose(t);
    }
    sl2i_free(buf);
    unlink(tpath);
    return st;
}

sl2_status
sl2_vertex_data_write(const char *path, const double *values, size_t count, bool labels,
                      sl2_error *err)
{
    if (!path || (!values && count > 0)) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_vertex_data_write needs a path and the values");
    }
    if (count > (size_t)INT32_MAX) {
        return SL2_ERR(err, SL2_ELIMIT, path, "%zu values are more than a GIfTI array holds",
                       count);
    }
    for (size_t i = 0; labels && i < count; i++) {
        if (!(values[i] == floor(values[i]) && fabs(values[i]) <= 2147483647.0)) {
            return SL2_ERR(err, SL2_EINVAL, path,
                           "label %zu is %g, not an integer; write labels as integers", i,
                           values[i]);
        }
    }
    sl2_status st = SL2_OK;
    int dims[1] = {(int)count};
    gifti_quiet quiet = gifti_enter();
    gifti_image *g = gifti_create_image(1, labels ? NIFTI_INTENT_LABEL : NIFTI_INTENT_SHAPE,
                                        labels ? NIFTI_TYPE_INT32 : NIFTI_TYPE_FLOAT32, 1, dims,
                                        1);
    if (!g || g->numDA != 1 || !g->darray[0] || (count > 0 && !g->darray[0]->data)) {
        st = SL2_ENOMEM_ERR(err, "the GIfTI image");
        goto done;
    }
    giiDataArray *da = g->darray[0];
    da->encoding = GIFTI_ENCODING_B64GZ;
    da->endian = gifti_get_this_endian();
    da->ind_ord = GIFTI_IND_ORD_ROW_MAJOR;
    for (size_t i = 0; i < count; i++) {
        if (labels) {
            ((int32_t *)da->data)[i] = (int32_t)values[i];
        } else {
            ((float *)da->data)[i] = (float)values[i];
        }
    }
    if (labels && (st = label_table(g, da->data, count, err)) != SL2_OK) {
        goto done;
    }
    gifti_add_to_meta(&g->meta, "Generator", "specl2", 1);
    st = write_checked(g, path, err);
done:
    if (g) {
        gifti_free_image(g);
    }
    gifti_leave(quiet);
    return st;
}
