/* clients/cli.h: shared pieces of the specl2 CLI. Each command is
 * `int cmd_NAME(int argc, char **argv)` with argv[0] = the command name,
 * returning the exit status (0 ok, 2 bad input, 1 internal error), and is
 * listed in the command table in specl2.c. */
#ifndef SL2_CLI_H
#define SL2_CLI_H

#include <stdbool.h>
#include <stdio.h>
#include <jansson.h>

#include "sl2/sl2.h"

#define EXIT_BAD_INPUT 2
#define EXIT_INTERNAL 1

/* exit status for a core status */
int status_exit(sl2_status s);
/* print "specl2: PLACE: message" for err and return its exit status */
int fail(const char *file, const sl2_error *err);
/* print "specl2: <fmt with arg>; see `specl2 help`" and return 2 */
int usage_error(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
/* getopt_long returned c ('?' unknown option, ':' missing value; the
 * optstring must start with ':' and opterr be 0): print one line naming
 * the option and return 2 */
int option_error(const char *cmd, int c, char **argv);
bool parse_int(const char *s, int lo, int hi, int *out);
/* A thread count option (--threads, or matrix's --jobs), the same for every
 * command: 0..1024, 0 = the CPU count. 0 on success, else prints
 * "specl2: CMD: OPT needs ..." naming the option as typed and returns 2 */
int parse_threads(const char *cmd, const char *opt, const char *s, int *out);
/* threads > 0 as it is, else the number of online CPUs */
int cpu_threads(int threads);
/* the whole of s as a number in [lo, hi] (not NaN, not out of double's
 * range: strtod's ERANGE); lo, hi may be infinite */
bool parse_real(const char *s, double lo, double hi, double *out);
/* Whether path ("-": stdout) can be written, asked before the work that
 * fills it: 0, or the errno creating it would meet (EISDIR for a
 * directory; a new file is tried beside it and removed) */
int output_errno(const char *path);
/* the same, printing "specl2: PATH: cannot create: REASON" (the CSV and
 * text writers' message); NULL path: nothing to write, true */
bool output_ok(const char *path);
/* An output written whole or not at all. out_open: "-" (or NULL) is
 * standard output; a new file, or a plain one of ours (writable, one
 * link, no set-id bits), is written under a temporary name beside it
 * (PATH.specl2-XXXXXX) and out_close renames it over PATH, so a write
 * that fails (a full disk, a file-size limit) leaves no partial file and
 * an older PATH as it was; anything else (another owner's file, a hard
 * link, a symlink, /dev/null, a FIFO, or where no temporary can be made)
 * is written in place as fopen would. NULL with "specl2: PATH: cannot
 * create: REASON" printed. out_close: 0, or EXIT_INTERNAL with one line
 * "specl2: PATH: cannot write: REASON" and the temporary removed. */
typedef struct outfile {
    FILE *f;
    const char *path;
    char *tmp; /* NULL: written in place */
    int err;   /* out_write: the errno of a short write */
} outfile;
FILE *out_open(outfile *o, const char *path);
/* fwrite to o->f, keeping the errno of a short write for out_close */
void out_write(outfile *o, const void *p, size_t n);
int out_close(outfile *o);
/* The rest of stream f in a new NUL-terminated buffer (free()), *size its
 * length, at most 4 GB; NULL with errno set (ENOMEM, or the read error: a
 * directory opens, then reads EISDIR). Pipes work: the stream is read once. */
char *slurp_stream(FILE *f, size_t *size);
/* slurp_stream of path ("-": standard input); NULL with errno when it
 * cannot be opened or read. */
char *slurp(const char *path, size_t *size);
/* --n0 against -n: an --n0 the user set above n is refused (2, one line
 * naming cmd); the default (4) is lowered to n; returns 0 */
int n0_check(const char *cmd, int *n0, bool n0_set, int n);
/* a sign vector as JSON: [+1/-1 for eigenfunctions 1..n] (new) */
json_t *signs_json(uint64_t signs, int n);
/* print j (and release it) to stdout; returns exit status */
int json_print(json_t *j);
double now_s(void);

/* progress on a terminal (stderr), as a sl2_progress_fn */
typedef struct {
    const char *what;
    int last; /* start at -1 */
    bool tty;
} progress_state;
int progress_cb(void *user, double frac);
void progress_done(progress_state *p);

/* a mesh, optionally with an eigen-system; from a mesh file or a spectrum file */
typedef struct shape {
    const char *path;
    sl2_mesh *mesh;
    sl2_eigen *eigen;
    bool from_spectrum;
    double load_s, eigen_s;
} shape;
bool file_is_spectrum(const char *path);
/* "specl2: warning: ..." when one eigen-system is of the lumped mass
 * matrix and the other of the consistent one (spectrum files made with
 * and without `eigen --lumped`): their distance compares two
 * discretisations, not two shapes alone */
void warn_mass_mix(const char *pa, const sl2_eigen *a, const char *pb, const sl2_eigen *b);
/* Whether path (a mesh of nv vertices, or a spectrum file holding `held`)
 * can give need eigenpairs beyond lambda_0; if not, SL2_EINVAL in err with
 * a message naming path, what it holds and why (the option that asks,
 * "-n 20"), and advice (NULL: the largest value that would do). */
bool eigen_capacity_ok(const char *path, size_t nv, const sl2_eigen *held, int need, const char *why,
                       const char *advice, sl2_error *err);
/* a mesh file, or the mesh of a spectrum file (and, when e is not NULL,
 * its eigen-system; NULL for a mesh file); the caller destroys them */
sl2_status read_surface_eig(const char *path, const sl2_mesh_opts *mo, sl2_mesh **m, sl2_eigen **e,
                            sl2_error *err);
/* need_k > 0: make sure at least need_k eigenpairs beyond lambda_0 exist
 * (computed when loading a mesh file); why names what asks for them in
 * the error ("-n 20"; NULL: "this command") */
sl2_status shape_load(shape *s, const char *path, const sl2_mesh_opts *mo, int need_k, const char *why,
                      bool lumped, sl2_error *err);
/* shape_load()'s second half, for a shape loaded with need_k = 0: the
 * same eigen-system check or computation */
sl2_status shape_solve(shape *s, int need_k, const char *why, bool lumped, sl2_error *err);
void shape_finish(shape *s);

/* commands */
int cmd_info(int argc, char **argv);
int cmd_eigen(int argc, char **argv);
int cmd_distance(int argc, char **argv);
int cmd_map(int argc, char **argv);
/* cmd_surface.c (sl2/surface.h) */
int cmd_geodesic(int argc, char **argv);
int cmd_evaluate_map(int argc, char **argv);
int cmd_export(int argc, char **argv);
int cmd_segment(int argc, char **argv);
int cmd_sulci(int argc, char **argv);
int cmd_matrix(int argc, char **argv);   /* cmd_retrieval.c */
int cmd_nearest(int argc, char **argv);
int cmd_mds(int argc, char **argv);
int cmd_evaluate(int argc, char **argv);
int cmd_refine_map(int argc, char **argv);
int cmd_remote(int argc, char **argv);   /* cmd_remote.c: the specl2d client (libcurl) */

/* cmd_retrieval.c helpers shared with cmd_remote.c */
void csv_field(FILE *f, const char *s);            /* one RFC 4180 field */
/* new: "dir/cat0.off" -> "cat0", "lh.pial" -> "lh.pial": the file name
 * without a mesh or spectrum format's extension (and .gz) */
char *base_name(const char *path);
char *prefix_label(const char *name);              /* new: "cat10" -> "cat" */
char *dir_label(const char *path);                 /* new: "data/cat/cat0.off" -> "cat" */
/* --labels CSV (rows file,label) onto labels[0..n) by path or name */
int labels_from_csv(const char *csv, char **paths, size_t n, char **names, char **labels);
int matrix_csv_output(const char *path, size_t n, char **names, char **labels, double *d,
                      bool evaluate);

#endif
