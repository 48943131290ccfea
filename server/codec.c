/* server/codec.c: JSON in and out.
 *
 * Request bodies are parsed with json_loadb(JSON_REJECT_DUPLICATES): a key
 * given twice is an error, not "last one wins". Unknown keys are errors
 * too (a typo like "n_0" must not silently mean the default). Numbers go
 * out with JSON_REAL_PRECISION(17), enough digits to round-trip a double:
 * the daemon's distances are bit-identical to the CLI's.
 */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "specl2d.h"

/* jansson refuses an integer past 64 bits ("too big integer"), which made
 * {"n": 9223372036854775808} a bad_json without a field name. Each such
 * integer is given again as a real (its digits + "e0") so that the field's
 * own check answers: codec_int() with the field and its range, codec_real()
 * with its value. NULL when the body has another error (then the first
 * error, at its true position, is the one reported). */
static json_t *
parse_big_ints(const char *body, size_t len)
{
    char *text = malloc(len + 1);
    if (!text) {
        return NULL;
    }
    memcpy(text, body, len);
    json_t *j = NULL;
    json_error_t je;
    for (int i = 0; i < 64; i++) {
        j = json_loadb(text, len, JSON_REJECT_DUPLICATES, &je);
        if (j || json_error_code(&je) != json_error_numeric_overflow) {
            break;
        }
        /* je.position is the end of the number; an integer's digits follow
         * nothing but an optional '-' */
        size_t end = (size_t)je.position, b = end;
        while (b > 0 && text[b - 1] >= '0' && text[b - 1] <= '9') {
            b--;
        }
        if (b > 0 && text[b - 1] == '-') {
            b--;
        }
        if (end > len || b == end || (b > 0 && strchr(".eE+", text[b - 1]))) {
            break; /* a real that overflows a double: left to bad_json */
        }
        char *t = realloc(text, len + 3);
        if (!t) {
            break;
        }
        text = t;
        memmove(text + end + 2, text + end, len - end);
        memcpy(text + end, "e0", 2);
        len += 2;
    }
    free(text);
    return j;
}

/* JSON has one number type, and many serialisers write an integer as
 * 10.0 or 1e1 (Python's json.dumps of a float, JavaScript's of some
 * computed values): every real with an integral value below 2^53 (where
 * a double still holds every integer, so the value is the one sent)
 * becomes that integer, in objects and arrays at any depth, so each
 * integer field (and what a job stores of its body) takes it as one. */
static void integral_reals(json_t *j);

/* v as the integer it should be read as (new), or NULL to keep it, after
 * converting what it holds */
static json_t *
as_integer(json_t *v)
{
    if (!json_is_real(v)) {
        integral_reals(v);
        return NULL;
    }
    double x = json_real_value(v);
    return x == floor(x) && fabs(x) < 0x1p53 ? json_integer((json_int_t)x) : NULL;
}

static void
integral_reals(json_t *j)
{
    json_t *v, *x;
    if (json_is_object(j)) {
        const char *k;
        json_object_foreach(j, k, v) {
            if ((x = as_integer(v))) {
                json_object_set_new(j, k, x);
            }
        }
    } else if (json_is_array(j)) {
        for (size_t i = 0; i < json_array_size(j); i++) {
            if ((x = as_integer(json_array_get(j, i)))) {
                json_array_set_new(j, i, x);
            }
        }
    }
}

json_t *
codec_parse_object(const char *body, size_t len, const char *const *allowed, apierr *e)
{
    size_t sp = 0;
    while (body && sp < len && (body[sp] == ' ' || body[sp] == '\t' || body[sp] == '\r' || body[sp] == '\n')) {
        sp++;
    }
    if (sp == len) {
        apierr_set(e, 400, "empty_body", "body", "the body is empty; send a JSON object, e.g. curl -d '{...}'");
        return NULL;
    }
    json_error_t je;
    json_t *j = json_loadb(body ? body : "", len, JSON_REJECT_DUPLICATES, &je);
    if (!j && json_error_code(&je) == json_error_numeric_overflow) {
        j = parse_big_ints(body, len);
    }
    if (!j) {
        char where[64];
        snprintf(where, sizeof where, "body: line %d column %d", je.line, je.column);
        if (json_error_code(&je) == json_error_null_character) {
            /* jansson's text names its flag JSON_ALLOW_NUL */
            apierr_set(e, 400, "bad_json", where,
                       "a string in the body holds \\u0000 (a NUL byte), which no field takes; "
                       "remove it");
        } else {
            apierr_set(e, 400, "bad_json", where, "the body is not valid JSON: %s", je.text);
        }
        return NULL;
    }
    if (!json_is_object(j)) {
        apierr_set(e, 400, "bad_json", "body", "the body must be a JSON object");
        json_decref(j);
        return NULL;
    }
    integral_reals(j);
    const char *k;
    json_t *v;
    json_object_foreach(j, k, v) {
        bool ok = false;
        for (const char *const *a = allowed; *a; a++) {
            if (strcmp(*a, k) == 0) {
                ok = true;
                break;
            }
        }
        if (!ok) {
            char list[256] = "";
            for (const char *const *a = allowed; *a; a++) {
                strncat(list, *a, sizeof list - strlen(list) - 3);
                if (a[1]) {
                    strncat(list, ", ", sizeof list - strlen(list) - 1);
                }
            }
            apierr_set(e, 400, "unknown_field", k,
                       "unknown field '%.64s'; this endpoint takes: %s", k, list);
            json_decref(j);
            return NULL;
        }
    }
    return j;
}

int
codec_int(json_t *o, const char *key, long def, long lo, long hi, long *out, apierr *e)
{
    json_t *v = json_object_get(o, key);
    if (!v || json_is_null(v)) {
        *out = def;
        return 0;
    }
    double big = json_is_real(v) ? json_real_value(v) : 0;
    if (fabs(big) >= 0x1p53 && big == floor(big)) {
        /* an integer past 64 bits (parse_big_ints) or a real past 2^53
         * (integral_reals): its digits are gone (a double holds 17), so
         * it is quoted as what it is about, not as a number the client
         * did not send */
        apierr_set(e, 400, "bad_parameter", key, "%s = about %.3g is out of range [%ld, %ld]", key, big,
                   lo, hi);
        return -1;
    }
    if (!json_is_integer(v)) {
        apierr_set(e, 400, "bad_parameter", key, "%s must be an integer in [%ld, %ld]", key, lo,
                   hi);
        return -1;
    }
    json_int_t x = json_integer_value(v);
    if (x < lo || x > hi) {
        apierr_set(e, 400, "bad_parameter", key, "%s = %lld is out of range [%ld, %ld]", key,
                   (long long)x, lo, hi);
        return -1;
    }
    *out = (long)x;
    return 0;
}

int
codec_real(json_t *o, const char *key, double def, double lo, bool lo_open, double hi, double *out,
           apierr *e)
{
    json_t *v = json_object_get(o, key);
    if (!v || json_is_null(v)) {
        *out = def;
        return 0;
    }
    double x = json_is_number(v) ? json_number_value(v) : NAN;
    if (!json_is_number(v) || !(lo_open ? x > lo : x >= lo) || !(x <= hi)) {
        if (lo == -INFINITY && hi == INFINITY) {
            apierr_set(e, 400, "bad_parameter", key, "%s must be a number or null", key);
        } else if (hi == INFINITY) {
            apierr_set(e, 400, "bad_parameter", key, "%s must be a number %s %g, not %s", key,
                       lo_open ? ">" : ">=", lo, json_is_number(v) ? "less" : "a non-number");
        } else {
            apierr_set(e, 400, "bad_parameter", key, "%s must be a number in %s%g, %g]%s", key,
                       lo_open ? "(" : "[", lo, hi, json_is_number(v) ? "" : ", not a non-number");
        }
        return -1;
    }
    *out = x;
    return 0;
}

int
codec_str(json_t *o, const char *key, const char *def, const char **out, apierr *e)
{
    json_t *v = json_object_get(o, key);
    if (!v || json_is_null(v)) {
        *out = def;
        return 0;
    }
    if (!json_is_string(v)) {
        apierr_set(e, 400, "bad_parameter", key, "%s must be a string", key);
        return -1;
    }
    *out = json_string_value(v);
    return 0;
}

int
codec_param_bool(const char *name, const char *s, bool def, bool *out, apierr *e)
{
    if (!s) {
        *out = def;
        return 0;
    }
    if (strcmp(s, "true") != 0 && strcmp(s, "false") != 0) {
        apierr_set(e, 400, "bad_parameter", name, "%s must be true or false", name);
        return -1;
    }
    *out = strcmp(s, "true") == 0;
    return 0;
}

int
codec_param_int(const char *name, const char *s, long def, long lo, long hi, long *out,
                apierr *e)
{
    if (!s) {
        *out = def;
        return 0;
    }
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    /* strtol also takes leading spaces ("%201"): digits with an optional sign only */
    bool plain = isdigit((unsigned char)s[0]) ||
                 ((s[0] == '-' || s[0] == '+') && isdigit((unsigned char)s[1]));
    if (!plain || end == s || *end) {
        apierr_set(e, 400, "bad_parameter", name, "query parameter %s must be an integer, not '%.32s'",
                   name, s);
        return -1;
    }
    if (errno == ERANGE) {
        apierr_set(e, 400, "bad_parameter", name,
                   "query parameter %s = %.32s is out of range [%ld, %ld]", name, s, lo, hi);
        return -1;
    }
    if (v < lo || v > hi) {
        apierr_set(e, 400, "bad_parameter", name, "query parameter %s = %ld is out of range [%ld, %ld]",
                   name, v, lo, hi);
        return -1;
    }
    *out = v;
    return 0;
}

char *
codec_dump(json_t *j, size_t *len)
{
    char *s = json_dumps(j, JSON_COMPACT | JSON_REAL_PRECISION(17));
    if (s && len) {
        *len = strlen(s);
    }
    return s;
}

json_t *
codec_doubles(const double *v, size_t n)
{
    json_t *a = json_array();
    for (size_t i = 0; a && i < n; i++) {
        json_array_append_new(a, json_real(v[i]));
    }
    return a;
}

bool
codec_is_hex_id(const char *s)
{
    size_t i = 0;
    for (; s[i]; i++) {
        if (!((s[i] >= '0' && s[i] <= '9') || (s[i] >= 'a' && s[i] <= 'f'))) {
            return false;
        }
    }
    return i == 64;
}

/* RFC 9110's qvalue: "0" ["." 0*3DIGIT] / "1" ["." 0*3("0")] (more
 * digits are taken, the first three counted), then the end of the
 * parameter; false for anything else (a hex or signed number, 5) */
static bool
qvalue(const char *s, double *q)
{
    if ((s[0] != '0' && s[0] != '1')) {
        return false;
    }
    double v = s[0] - '0', scale = 0.1;
    int i = 1;
    if (s[i] == '.') {
        /* digits past the third are more than the RFC allows: read, not counted */
        for (i++; s[i] >= '0' && s[i] <= '9'; i++) {
            v += i < 5 ? (s[i] - '0') * scale : 0.0;
            scale *= 0.1;
        }
    }
    while (s[i] == ' ' || s[i] == '\t') {
        i++;
    }
    if ((s[i] && s[i] != ',' && s[i] != ';') || v > 1.0) {
        return false;
    }
    *q = v;
    return true;
}

/* past a quoted string at s ('"'), backslash escapes included */
static const char *
skip_quoted(const char *s)
{
    for (s++; *s && *s != '"'; s++) {
        if (*s == '\\' && s[1]) {
            s++;
        }
    }
    return *s ? s + 1 : s;
}

/* One element of an Accept list at *p: its media range (without
 * parameters, spaces trimmed) into range/rn and its q (1 when absent or
 * not a qvalue); *p moves past the element. Parameter values may be
 * quoted strings, whose commas and semicolons are theirs. */
static void
accept_next(const char **p, const char **range, size_t *rn, double *q)
{
    const char *s = *p;
    while (*s == ' ' || *s == '\t' || *s == ',') {
        s++;
    }
    const char *e = s;
    while (*e && *e != ',' && *e != ';') {
        e++;
    }
    const char *re = e;
    while (re > s && (re[-1] == ' ' || re[-1] == '\t')) {
        re--;
    }
    *range = s;
    *rn = (size_t)(re - s);
    *q = 1.0;
    while (*e == ';') {
        e++;
        while (*e == ' ' || *e == '\t') {
            e++;
        }
        if ((e[0] == 'q' || e[0] == 'Q') && e[1] == '=') {
            double v;
            if (qvalue(e + 2, &v)) {
                *q = v;
            }
        }
        while (*e && *e != ',' && *e != ';') {
            e = *e == '"' ? skip_quoted(e) : e + 1;
        }
    }
    *p = e;
}

/* q of `type` under accept, from its most specific matching range: its
 * own, else its major type's wildcard, else the any-type one; -1 when
 * none matches */
static double
accept_q(const char *accept, const char *type)
{
    const char *slash = strchr(type, '/');
    size_t major = slash ? (size_t)(slash - type) : strlen(type);
    size_t tn = strlen(type);
    int best = 0;
    double q = -1.0;
    for (const char *p = accept; *p;) {
        const char *r;
        size_t rn;
        double v;
        accept_next(&p, &r, &rn, &v);
        int spec = 0;
        if (rn == tn && strncasecmp(r, type, tn) == 0) {
            spec = 3;
        } else if (rn == major + 2 && strncasecmp(r, type, major) == 0 && r[major] == '/' &&
                   r[major + 1] == '*') {
            spec = 2;
        } else if (rn == 3 && strncmp(r, "*/*", 3) == 0) {
            spec = 1;
        }
        if (spec > best) {
            best = spec;
            q = v;
        }
    }
    return q;
}

bool
codec_accept_prefers(const char *accept, const char *type)
{
    if (!accept) {
        return false;
    }
    double qt = accept_q(accept, type);
    double qj = accept_q(accept, "application/json");
    /* a tie is JSON's, the default: "application/json, text/plain, * / *"
     * (axios's default) asks for JSON */
    return qt > 0.0 && qt > qj;
}
