/* sl2/error.h: status codes and the caller-owned error struct.
 *
 * Every fallible call in libspecl2 returns an sl2_status and takes an
 * `sl2_error *err` as its last argument (modelled on jansson's json_error_t).
 * The caller owns the struct, normally on the stack; it has a fixed size so
 * that reporting an error never allocates. NULL is accepted. The first error
 * recorded wins: later failures (for example cleanup after the root cause)
 * do not overwrite it, and no call clears it on entry. So initialise it
 * before the first call (`sl2_error err = {0};` or sl2_error_clear()) and
 * clear it again before reusing it after a failure: a struct that still
 * holds an error (or garbage) keeps it, and the later failure's status is
 * then only in the return value. On success its contents are unspecified.
 *
 * `message` is one sentence without a trailing newline that names the fact,
 * the place and, where there is one, what to do next. `where` names the
 * place on its own ("bunny.off:12:7", "face 4031", "vertex 17") so servers
 * can put it in a separate JSON field. src_file/src_line are for logs only.
 *
 * Thread safety: sl2_status_name() and sl2_status_str() return static
 * strings and are safe from any thread.
 */
#ifndef SL2_ERROR_H
#define SL2_ERROR_H

#ifdef __cplusplus
extern "C" {
#endif

typedef enum sl2_status {
    SL2_OK = 0,
    SL2_EINVAL,    /* a caller bug: bad argument to the API */
    SL2_ENOMEM,    /* an allocation failed */
    SL2_EIO,       /* the operating system refused a read or write */
    SL2_EFORMAT,   /* the bytes are not a mesh / eigen file in any known format */
    SL2_EMESH,     /* well-formed but unusable surface (degenerate, disconnected, ...) */
    SL2_ELIMIT,    /* a configured or hard limit was exceeded */
    SL2_ENUMERIC,  /* factorisation failed, matrix not positive definite, ... */
    SL2_ENOCONV,   /* the eigensolver did not converge */
    SL2_ECANCELED, /* the caller's progress callback asked to stop */
    SL2_EINTERNAL  /* a broken invariant: a bug in specl2 */
} sl2_status;

#define SL2_ERROR_WHERE_LEN 128
#define SL2_ERROR_MESSAGE_LEN 384

typedef struct sl2_error {
    sl2_status code;                     /* SL2_OK when nothing was recorded */
    long detail;                         /* errno, CHOLMOD status or ARPACK info; 0 if none */
    char where[SL2_ERROR_WHERE_LEN];     /* the place, "" if none */
    char message[SL2_ERROR_MESSAGE_LEN]; /* one sentence, no newline */
    const char *src_file;                /* source location that raised it (logs only) */
    int src_line;
} sl2_error;

/* Reset *err to "no error". NULL: no-op. */
void sl2_error_clear(sl2_error *err);

/* Stable snake_case identifier of a status ("mesh_invalid", ...), for JSON. */
const char *sl2_status_name(sl2_status s);

/* Short English text of a status ("unusable mesh", ...). */
const char *sl2_status_str(sl2_status s);

#ifdef __cplusplus
}
#endif

#endif /* SL2_ERROR_H */
