/* clients/specl2.c: the offline command-line front end of libspecl2.
 *
 * Uses only core's public API (sl2/sl2.h) plus jansson for --json output.
 * Exit status: 0 ok, 2 bad input (one line on stderr starting "specl2: "),
 * 1 internal error. See `specl2 help` and README.md.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <getopt.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>

#include "sl2/sl2.h"
#include "cli.h"

/* OpenBLAS's global thread count */
void openblas_set_num_threads(int num_threads);

/* The usage text in two literals (C99 promises literals of 4095 bytes),
 * joined by usage_text(). */
static const char usage_1[] =
    "usage: specl2 COMMAND [OPTIONS]\n"
    "\n"
    "commands:\n"
    "  info MESH [--json] [--largest-component] [--drop-degenerate]\n"
    "      vertices, faces, area, components, boundary edges, genus, warnings (of a\n"
    "      spectrum file also its stored eigenvalues)\n"
    "  eigen MESH -k K [--json] [-o FILE] [--lumped] [--largest-component] [--drop-degenerate] [--sigma -0.01]\n"
    "        [--tol 1e-9]\n"
    "      the K+1 smallest Laplace-Beltrami eigenpairs of the unit-area surface;\n"
    "      -o writes a spectrum file that distance/map read back (a file name, not -);\n"
    "      --sigma: the shift, -1e4..1e4; --tol: ARPACK's tolerance, 0 (machine) .. 1e-3\n"
    "  distance A B [-n 20] [--n0 4 | --exhaustive] [--json] [--threads T] [--cutoff T]\n"
    "           [--largest-component] [--drop-degenerate]\n"
    "      spectral l2-distance d_n; A, B are meshes or spectrum files\n"
    "  map A B [-n 30] -o MAP.csv [--both] [--n0 4 | --exhaustive] [--threads T]\n"
    "      [--largest-component] [--drop-degenerate]\n"
    "      direct surface map A -> B (CSV vertex,triangle,w0,w1,w2,nearest_vertex);\n"
    "      --both also writes B -> A to MAP.ba.csv; -o - writes A -> B to standard\n"
    "      output (not with --both)\n"
    "  geodesic MESH --source V[,V...] [-o DIST.txt] [--t-factor F] [--largest-component] [--drop-degenerate]\n"
    "      geodesic distance (heat method) from the source vertices, one per vertex;\n"
    "      --t-factor: the heat time in squared mean edge lengths, 1e-6..1e6 (default 1)\n"
    "  evaluate-map MAP.csv TARGET --truth TRUTH [--symmetry SYM] [--json] [--nearest-vertex]\n"
    "               [--samples N] [--errors FILE] [--threads T] [--largest-component] [--drop-degenerate]\n"
    "      map error as geodesic distance / sqrt(area) (Kim-Lipman-Funkhouser 2011):\n"
    "      TRUTH = identity | FILE (row i: target vertex of source i) | A.vts:B.vts (each row a pair);\n"
    "      SYM = FILE (target vertex -> its mirror image) | A.vts:B.sym.vts (row k mirrors TRUTH's row k);\n"
    "      --errors: CSV vertex,error[,error_sym], a row per evaluated pair\n"
    "  export MESH [--color SPEC] -o OUT.ply [--source SRC] [--largest-component] [--drop-degenerate]\n"
    "      PLY with vertex colours; SPEC = eigenfunction:K | labels:FILE | scalar:FILE |\n"
    "      curvature | positions (the default) | map:MAP.csv (MESH = the map's target, --source its source);\n"
    "      -o - writes the PLY to standard output\n"
    "  segment MESH -o MASK.txt [--regions R.txt] [--u U.txt] [--image curvature|FILE] [--mu 100]\n"
    "          [--min-region 0.001] [--json] [--largest-component] [--drop-degenerate]\n"
    "      convexified Chan-Vese segmentation of the mean curvature (sulci = 1); --u writes\n"
    "      the relaxed u in [0, 1] (the mask is u >= 1/2; nan where no face is)\n"
    "  sulci --template T --labels T_LABELS.txt TARGET [-n 20] [--n0 4] -o LABELS.txt\n"
    "        [--truth L.txt] [--per-vertex] [--mu 100] [--min-region 0.001] [--min-overlap 0.1]\n"
    "        [--threads T] [--json]\n"
    "      template labels of sulcal regions transferred in the optimal embedding\n"
    ;
static const char usage_2[] =
    "  matrix FILES... [-n 20] [--n0 4 | --exhaustive] [--method l2|shapedna|shapedna-inv]\n"
    "         [--labels CSV | --labels-from prefix|dir] [-o MATRIX.csv] [--json] [--jobs J]\n"
    "         [--threads J (= --jobs)]\n"
    "         [--index-mb M] [--confusion OUT.csv] [--largest-component] [--drop-degenerate]\n"
    "      labelled distance matrix of meshes or spectrum files (CSV name,label,...);\n"
    "      with -o and labels, also the retrieval evaluation; each shape's hierarchy is\n"
    "      built once while they fit in M MB (default 1024; 0: every pair builds its own)\n"
    "  nearest QUERY FILES... [-k 5] [-n 20] [--n0 4 | --exhaustive] [--no-prune] [--json]\n"
    "          [--threads T] [--largest-component] [--drop-degenerate]\n"
    "      the exact k nearest FILES to QUERY (pruned by the folded bound; --no-prune: all)\n"
    "  mds MATRIX.csv [--dims 2] [-o mds.csv] [--svg mds.svg] [--title T] [--json] [--labels CSV]\n"
    "      classical MDS coordinates of a matrix; --svg draws a labelled scatter plot\n"
    "      (--title its title); --labels CSV (rows file,label) replaces the matrix's labels\n"
    "  evaluate MATRIX.csv [--json] [--confusion OUT.csv] [--labels CSV]\n"
    "      1-NN leave-one-out accuracy, nearest neighbour, first/second tier, mAP;\n"
    "      --labels CSV (rows file,label) replaces the matrix's labels\n"
    "  refine-map MAP.csv A B -o OUT.csv [--k0 20] [--k1 80] [--step 5]\n"
    "      ZoomOut spectral refinement of a vertex map A -> B (needs k1 eigenpairs)\n"
    "  remote upload FILE... [--label L | --labels CSV | --labels-from dir|prefix] [--name N]\n"
    "                [--wait] [--json] [--largest-component] [--drop-degenerate]\n"
    "  remote distance A B [-n 20] [--n0 4 | --exhaustive] [--json] [--cutoff T]\n"
    "  remote nearest (ID | --mesh FILE [--largest-component] [--drop-degenerate]) [-k 5] [-n 20] [--n0 4 | --exhaustive] [--label L]\n"
    "                 [--no-prune] [--json]\n"
    "  remote job (--shapes ID,ID,...|@FILE | --label L) [-n 20] [--n0 4 | --exhaustive]\n"
    "             [-o MATRIX.csv] [--mds mds.csv [--dims 2]] [--json] [--poll S] [--no-wait]\n"
    "  remote job --status ID [-o MATRIX.csv] [--mds mds.csv] [--json] | remote job --cancel ID\n"
    "      client of the specl2d daemon (ids: 64 hex digits from upload); every remote\n"
    "      command takes --server URL (default $SPECL2_SERVER, else http://127.0.0.1:8080)\n"
    "      and --token T (default $SPECL2_TOKEN); exit 2 when the server refuses (4xx),\n"
    "      1 when it fails (5xx) or cannot be reached\n"
    "  help\n"
    "\n"
    "per-vertex input files (labels:, scalar:, --image, --labels, --truth, ...): text, one\n"
    "value per vertex, GIfTI data (.shape.gii, .func.gii, .label.gii) or FreeSurfer\n"
    "curvature-format files (lh.sulc, lh.thickness), gzipped or not;\n"
    "per-vertex outputs (geodesic, segment, sulci -o) are GIfTI when named *.gii, else text\n"
    "exit status: 0 ok, 2 bad input, 1 internal error\n";

/* The command table: add a command here and declare it in cli.h. */
static const struct {
    const char *name;
    int (*fn)(int argc, char **argv);
} commands[] = {
    {"info", cmd_info},
    {"eigen", cmd_eigen},
    {"distance", cmd_distance},
    {"map", cmd_map},
    {"geodesic", cmd_geodesic},
    {"evaluate-map", cmd_evaluate_map},
    {"export", cmd_export},
    {"segment", cmd_segment},
    {"sulci", cmd_sulci},
    {"matrix", cmd_matrix},
    {"nearest", cmd_nearest},
    {"mds", cmd_mds},
    {"evaluate", cmd_evaluate},
    {"refine-map", cmd_refine_map},
    {"remote", cmd_remote},
};

static const char *
usage_text(void)
{
    static char all[sizeof usage_1 + sizeof usage_2];
    if (!all[0]) {
        snprintf(all, sizeof all, "%s%s", usage_1, usage_2);
    }
    return all;
}

/* `specl2 CMD --help`: CMD's lines of usage_text on stdout (a command's
 * lines start with two spaces and its name; its continuation and
 * description lines are indented further). */
static int
command_help(const char *cmd)
{
    size_t cl = strlen(cmd);
    bool in = false;
    for (const char *p = usage_text(); *p;) {
        const char *e = strchr(p, '\n');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        bool head = len > 2 && p[0] == ' ' && p[1] == ' ' && p[2] != ' ';
        if (head) {
            in = len >= 2 + cl && strncmp(p + 2, cmd, cl) == 0 && (len == 2 + cl || p[2 + cl] == ' ');
        } else if (len < 2 || p[0] != ' ') {
            in = false;
        }
        if (in) {
            if (head) {
                printf("usage: specl2 %.*s\n", (int)(len - 2), p + 2);
            } else {
                printf("%.*s\n", (int)len, p);
            }
        }
        p += len + (e ? 1 : 0);
    }
    printf("exit status: 0 ok, 2 bad input, 1 internal error (README.md describes every option)\n");
    return 0;
}

/* A command's results on stdout must all have been written: a full disk
 * or a closed pipe behind stdout is an error, not exit 0 (status 1). */
static int
finish_stdout(int rc)
{
    if (fflush(stdout) != 0 || ferror(stdout)) {
        int e = errno;
        /* a command that failed has said why (out_close names standard
         * output): one line */
        if (e != EPIPE && rc == 0) {
            fprintf(stderr, "specl2: writing the results to standard output failed: %s\n", strerror(e));
        }
        return rc != 0 ? rc : EXIT_INTERNAL;
    }
    return rc;
}

/* ------------------------------------------------------------ main */

int
main(int argc, char **argv)
{
    /* BLAS runs single-threaded, as in specl2d: threaded OpenBLAS splits
     * the reductions ARPACK calls by the thread count, so eigen-systems
     * would differ in their last bits between machines and between the
     * CLI and the daemon; the parallelism lives in specl2's own threads. */
    openblas_set_num_threads(1);
    /* a write past a file-size limit (ulimit -f) fails with EFBIG, which
     * out_close reports and cleans up after, instead of killing the
     * process with a temporary file left behind */
    signal(SIGXFSZ, SIG_IGN);
    if (argc < 2) {
        fputs(usage_text(), stderr);
        return EXIT_BAD_INPUT;
    }
    const char *cmd = argv[1];
    /* getopt_long sees the command's own argv: argv[0] = command */
    argc--;
    argv++;
    optind = 1;
    opterr = 0; /* option_error() reports, in one line */
    for (size_t i = 0; i < sizeof(commands) / sizeof(commands[0]); i++) {
        if (strcmp(cmd, commands[i].name) == 0) {
            for (int a = 1; a < argc && strcmp(argv[a], "--") != 0; a++) {
                if (strcmp(argv[a], "--help") == 0 || strcmp(argv[a], "-h") == 0) {
                    return command_help(cmd);
                }
            }
            return finish_stdout(commands[i].fn(argc, argv));
        }
    }
    if (strcmp(cmd, "help") == 0 || strcmp(cmd, "--help") == 0 || strcmp(cmd, "-h") == 0) {
        if (argc >= 2 && strcmp(argv[1], "--help") != 0 && strcmp(argv[1], "-h") != 0) {
            /* `specl2 help map`: map's lines, as `specl2 map --help` */
            for (size_t i = 0; i < sizeof(commands) / sizeof(commands[0]); i++) {
                if (strcmp(argv[1], commands[i].name) == 0) {
                    return command_help(argv[1]);
                }
            }
            return usage_error("help: unknown command '%s'", argv[1]);
        }
        fputs(usage_text(), stdout);
        return 0;
    }
    if (strcmp(cmd, "--version") == 0 || strcmp(cmd, "version") == 0) {
        printf("specl2 %s\n", SL2_VERSION_STRING);
        return 0;
    }
    return usage_error("unknown command '%s'", cmd);
}
