/* server/errors.c: the one table from core status codes to HTTP, and the
 * error envelope every endpoint answers with:
 *
 *   {"error": {"code": "...", "message": "...", "where": "...", "request_id": "..."}}
 *
 * `code` is a stable snake_case identifier (core's sl2_status_name() for
 * core errors), `message` one sentence for a person, `where` the place in
 * the input ("face 7", a JSON field, a query parameter; "" if none).
 * 500 answers carry a generic message: the detail goes to the log only.
 */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include <stdatomic.h>

#include "specl2d.h"

static const struct {
    sl2_status status;
    int http;
} table[] = {
    {SL2_OK, 200},
    {SL2_EINVAL, 400},    /* a parameter the request chose (n, n0 out of range) */
    {SL2_ENOMEM, 503},    /* try again later, with Retry-After */
    {SL2_EIO, 500},       /* the daemon's own files */
    {SL2_EFORMAT, 400},   /* the bytes are not a mesh in any format the readers know */
    {SL2_EMESH, 422},     /* well-formed but unusable surface: the reader's message */
    {SL2_ELIMIT, 413},    /* over the configured vertex / face limits */
    {SL2_ENUMERIC, 422},  /* the surface defeats the FEM operator or factorisation */
    {SL2_ENOCONV, 422},   /* the eigensolver did not converge on this surface */
    {SL2_ECANCELED, 504}, /* the request deadline passed (or the server is stopping) */
    {SL2_EINTERNAL, 500}, /* a bug */
};

int
errors_http_status(sl2_status s)
{
    for (size_t i = 0; i < sizeof table / sizeof table[0]; i++) {
        if (table[i].status == s) {
            return table[i].http;
        }
    }
    return 500;
}

const char *
errors_default_code(int status)
{
    switch (status) {
    case 400: return "bad_request";
    case 401: return "unauthorized";
    case 403: return "forbidden";
    case 404: return "not_found";
    case 405: return "method_not_allowed";
    case 409: return "conflict";
    case 413: return "payload_too_large";
    case 415: return "unsupported_media_type";
    case 422: return "unprocessable";
    case 503: return "unavailable";
    case 504: return "deadline_exceeded";
    default: return "internal_error";
    }
}

void
apierr_set(apierr *e, int status, const char *code, const char *where, const char *fmt, ...)
{
    e->status = status;
    e->code = code ? code : errors_default_code(status);
    snprintf(e->where, sizeof e->where, "%s", where ? where : "");
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(e->message, sizeof e->message, fmt, ap);
    va_end(ap);
    e->retry_after = (status == 503) ? g_cfg.retry_after_s : 0;
}

/* Set once the server stops (pool_stop): a search canceled from then on
 * was canceled by the stop, not by its deadline. */
static atomic_bool stopping;

void
errors_server_stopping(void)
{
    atomic_store(&stopping, true);
}

void
apierr_from_sl2(apierr *e, const sl2_error *err)
{
    int http = errors_http_status(err->code);
    if (err->code == SL2_ECANCELED && atomic_load(&stopping)) {
        /* canceled by a SIGTERM, as a queued request is answered */
        apierr_set(e, 503, "shutting_down", "", "the server is stopping; retry shortly");
        return;
    }
    if (err->code == SL2_ECANCELED) {
        apierr_set(e, 504, "deadline_exceeded", "",
                   "the request took longer than its deadline of %g s; retry, or raise "
                   "request_timeout_s",
                   g_cfg.request_timeout_s);
        return;
    }
    if (http == 500) {
        log_msg(LOG_ERROR, "core error %s at %s:%d: %s (%s)", sl2_status_name(err->code),
                err->src_file ? err->src_file : "?", err->src_line, err->message, err->where);
        apierr_set(e, 500, "internal_error", "",
                   "internal error; the details are in the server log under this request id");
        return;
    }
    apierr_set(e, http, sl2_status_name(err->code), err->where, "%s", err->message);
}

/* Messages may quote client bytes; keep the JSON valid whatever they are. */
static void
ascii_copy(char *dst, size_t cap, const char *src)
{
    size_t i = 0;
    for (; src[i] && i + 1 < cap; i++) {
        unsigned char ch = (unsigned char)src[i];
        dst[i] = (ch >= 0x20 && ch < 0x7f) ? (char)ch : '?';
    }
    dst[i] = '\0';
}

json_t *
errors_envelope(const apierr *e, const char *request_id)
{
    char msg[sizeof e->message], where[sizeof e->where];
    ascii_copy(msg, sizeof msg, e->message);
    ascii_copy(where, sizeof where, e->where);
    return json_pack("{s:{s:s,s:s,s:s,s:s}}", "error", "code", e->code, "message", msg, "where",
                     where, "request_id", request_id ? request_id : "");
}

bool
apierr_storage(apierr *e, int rc, const char *what)
{
    const char *why = NULL;
    switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
        why = "the database is locked by another process or too busy; retry later";
        break;
    case SQLITE_FULL:
        why = "the disk that holds the database is full; retry once the server's operator "
              "has freed space";
        break;
    case SQLITE_READONLY:
        why = "the database cannot be written (read-only); retry once the server's operator "
              "has made it writable";
        break;
    case SQLITE_IOERR:
        why = "an I/O error on the server's disk; retry later";
        break;
    default:
        return false;
    }
    apierr_set(e, 503, "unavailable", "database", "%s: %s", what, why);
    return true;
}
