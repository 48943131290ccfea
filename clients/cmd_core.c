/* clients/cmd_core.c: specl2 info, eigen, distance, map. */
#define _GNU_SOURCE
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <jansson.h>

#include "sl2/sl2.h"
#include "cli.h"

/* ------------------------------------------------------------ info */

int
cmd_info(int argc, char **argv)
{
    static const struct option opts[] = {
        {"json", no_argument, NULL, 'j'},
        {"largest-component", no_argument, NULL, 'L'},
        {"drop-degenerate", no_argument, NULL, 'G'},
        {NULL, 0, NULL, 0},
    };
    bool json = false;
    sl2_mesh_opts mo;
    sl2_mesh_opts_init(&mo);
    int c;
    while ((c = getopt_long(argc, argv, ":", opts, NULL)) != -1) {
        switch (c) {
        case 'j': json = true; break;
        case 'L': mo.largest_component = true; break;
        case 'G': mo.drop_degenerate = true; break;
        default: return option_error("info", c, argv);
        }
    }
    if (optind + 1 != argc) {
        return usage_error("%s needs exactly one MESH argument", "info");
    }
    const char *path = argv[optind];
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    sl2_eigen *e = NULL; /* a spectrum file's */
    if (read_surface_eig(path, &mo, &m, &e, &err) != SL2_OK) {
        return fail(path, &err);
    }
    int genus = sl2_mesh_genus(m);
    const char *format = sl2_mesh_format(m); /* "spectrum" for a spectrum file */
    if (json) {
        json_t *w = json_array();
        for (size_t i = 0; i < sl2_mesh_warning_count(m); i++) {
            json_array_append_new(w, json_string(sl2_mesh_warning(m, i)));
        }
        json_t *j = json_pack("{s:s, s:s, s:I, s:I, s:I, s:I, s:f, s:I, s:I, s:I, s:I, s:I, s:o, s:b, s:o}",
                              "file", path, "format", format,
                              "vertices", (json_int_t)sl2_mesh_vertex_count(m),
                              "input_vertices", (json_int_t)sl2_mesh_input_vertex_count(m),
                              "faces", (json_int_t)sl2_mesh_face_count(m),
                              "input_faces", (json_int_t)sl2_mesh_input_face_count(m),
                              "area", sl2_mesh_area(m),
                              "components", (json_int_t)sl2_mesh_components(m),
                              "edges", (json_int_t)sl2_mesh_edge_count(m),
                              "boundary_edges", (json_int_t)sl2_mesh_boundary_edges(m),
                              "boundary_loops", (json_int_t)sl2_mesh_boundary_loops(m),
                              "nonmanifold_edges", (json_int_t)sl2_mesh_nonmanifold_edges(m),
                              "genus", genus >= 0 ? json_integer(genus) : json_null(),
                              "orientable", sl2_mesh_orientable(m),
                              "warnings", w);
        if (j && e) {
            json_t *ev = json_array();
            for (size_t i = 0; i < sl2_eigen_count(e); i++) {
                json_array_append_new(ev, json_real(sl2_eigen_values(e)[i]));
            }
            json_object_set_new(j, "spectrum", json_pack("{s:I, s:o, s:f, s:b}", "eigenpairs",
                                                         (json_int_t)sl2_eigen_count(e), "eigenvalues", ev,
                                                         "max_residual", sl2_eigen_max_residual(e),
                                                         "lumped_mass", sl2_eigen_lumped(e)));
        }
        sl2_mesh_destroy(m);
        sl2_eigen_destroy(e);
        return json_print(j);
    }
    printf("file               %s (%s)\n", path, format);
    printf("vertices           %zu (%zu in the file)\n", sl2_mesh_vertex_count(m),
           sl2_mesh_input_vertex_count(m));
    printf("faces              %zu triangles (%zu faces in the file)\n", sl2_mesh_face_count(m),
           sl2_mesh_input_face_count(m));
    printf("area               %.10g\n", sl2_mesh_area(m));
    printf("components         %zu\n", sl2_mesh_components(m));
    printf("edges              %zu\n", sl2_mesh_edge_count(m));
    printf("boundary edges     %zu (%zu loops)\n", sl2_mesh_boundary_edges(m),
           sl2_mesh_boundary_loops(m));
    printf("non-manifold edges %zu\n", sl2_mesh_nonmanifold_edges(m));
    if (genus >= 0) {
        printf("genus              %d\n", genus);
    } else {
        printf("genus              undefined (%s)\n",
               sl2_mesh_nonmanifold_edges(m) ? "non-manifold" : "non-orientable");
    }
    printf("orientable         %s\n", sl2_mesh_orientable(m) ? "yes" : "no");
    printf("warnings           %zu\n", sl2_mesh_warning_count(m));
    for (size_t i = 0; i < sl2_mesh_warning_count(m); i++) {
        printf("  - %s\n", sl2_mesh_warning(m, i));
    }
    if (e) {
        size_t cnt = sl2_eigen_count(e);
        printf("spectrum file      %zu eigenpairs (lambda_0 .. lambda_%zu), max residual %.2e, %s mass\n",
               cnt, cnt - 1, sl2_eigen_max_residual(e), sl2_eigen_lumped(e) ? "lumped" : "consistent");
        for (size_t i = 0; i < cnt; i++) {
            printf("  lambda_%-3zu %.17g\n", i, sl2_eigen_values(e)[i]);
        }
    }
    sl2_mesh_destroy(m);
    sl2_eigen_destroy(e);
    return 0;
}

/* ------------------------------------------------------------ eigen */

int
cmd_eigen(int argc, char **argv)
{
    static const struct option opts[] = {
        {"json", no_argument, NULL, 'j'},
        {"output", required_argument, NULL, 'o'},
        {"lumped", no_argument, NULL, 'l'},
        {"largest-component", no_argument, NULL, 'L'},
        {"drop-degenerate", no_argument, NULL, 'G'},
        {"sigma", required_argument, NULL, 's'},
        {"tol", required_argument, NULL, 't'},
        {NULL, 0, NULL, 0},
    };
    bool json = false, lumped = false;
    int k = -1;
    const char *out = NULL;
    sl2_mesh_opts mo;
    sl2_mesh_opts_init(&mo);
    sl2_eigen_opts eo;
    sl2_eigen_opts_init(&eo);
    int c;
    while ((c = getopt_long(argc, argv, ":k:o:", opts, NULL)) != -1) {
        switch (c) {
        case 'k':
            if (!parse_int(optarg, 1, 10000, &k)) {
                return usage_error("-k needs an integer between 1 and 10000, not '%s'", optarg);
            }
            break;
        case 'o': out = optarg; break;
        case 'j': json = true; break;
        case 'l': lumped = true; break;
        case 'L': mo.largest_component = true; break;
        case 'G': mo.drop_degenerate = true; break;
        case 's':
            /* far from the spectrum the shifted factor loses digits: -1e4 gives residuals
             * ~1e-7 on a 642-vertex sphere, -1e8 3e-2, -1e12 wrong eigenvalues; 1e300 an
             * ARPACK internal error */
            if (!parse_real(optarg, -1e4, 1e4, &eo.sigma)) {
                return usage_error("eigen: --sigma needs a shift between -1e4 and 1e4 (default -0.01, below "
                                   "the spectrum), not '%s'",
                                   optarg);
            }
            break;
        case 't':
            if (!parse_real(optarg, 0.0, 1e-3, &eo.tol)) {
                return usage_error("eigen: --tol needs ARPACK's relative tolerance between 0 (machine "
                                   "precision) and 1e-3 (default 1e-9), not '%s'",
                                   optarg);
            }
            break;
        default: return option_error("eigen", c, argv);
        }
    }
    if (optind + 1 != argc) {
        return usage_error("%s needs exactly one MESH argument", "eigen");
    }
    if (k < 0) {
        return usage_error("%s needs -k K (the number of eigenpairs beyond lambda_0)", "eigen");
    }
    const char *path = argv[optind];
    if (out && strcmp(out, "-") == 0) {
        return usage_error("eigen: -o - would mix the binary spectrum file with the report on standard "
                           "output; give a file name%s", "");
    }
    int oe = out ? output_errno(out) : 0;
    if (oe) {
        /* sl2_spectrum_write's message, before the solve rather than after */
        fprintf(stderr, "specl2: %s: cannot create %s: %s\n", out, out, strerror(oe));
        return EXIT_BAD_INPUT;
    }
    sl2_error err;
    sl2_error_clear(&err);
    double t0 = now_s();
    sl2_mesh *m = NULL;
    /* a spectrum file's mesh is solved again (`specl2 info` shows its stored eigenvalues) */
    if (read_surface_eig(path, &mo, &m, NULL, &err) != SL2_OK) {
        return fail(path, &err);
    }
    double t_read = now_s() - t0;
    sl2_operator_opts oo;
    sl2_operator_opts_init(&oo);
    oo.lumped_mass = lumped;
    sl2_operator *op = NULL;
    double t1 = now_s();
    if (sl2_operator_build(m, &oo, &op, &err) != SL2_OK) {
        sl2_mesh_destroy(m);
        return fail(path, &err);
    }
    double t_assemble = now_s() - t1;
    eo.k = k;
    char what[512];
    snprintf(what, sizeof(what), "eigen-system of %s", path);
    progress_state ps = {what, -1, isatty(2) != 0};
    eo.progress = progress_cb;
    eo.progress_user = &ps;
    sl2_eigen *e = NULL;
    sl2_status st = sl2_eigen_solve(op, &eo, &e, &err);
    progress_done(&ps);
    sl2_operator_destroy(op);
    if (st != SL2_OK) {
        sl2_mesh_destroy(m);
        return fail(path, &err);
    }
    if (out && sl2_spectrum_write(out, m, e, lumped, &err) != SL2_OK) {
        sl2_mesh_destroy(m);
        sl2_eigen_destroy(e);
        return fail(out, &err);
    }
    sl2_eigen_timings tm;
    sl2_eigen_timings_get(e, &tm);
    const double *lam = sl2_eigen_values(e), *res = sl2_eigen_residuals(e);
    size_t count = sl2_eigen_count(e);
    size_t shown = (size_t)k + 1 <= count ? (size_t)k + 1 : count;
    double total = now_s() - t0;
    /* What certifies that no eigenpair is missing: the inertia count below
     * tau, or (no inertia check ran: sl2_eigen_inertia_count() is -1) a
     * dense solve that computed every eigenpair of the pencil */
    int64_t below = sl2_eigen_inertia_count(e);
    size_t nv = sl2_eigen_size(e);
    const char *completeness = below >= 0 ? "inertia" : count == nv ? "dense" : "unchecked";
    if (json) {
        json_t *ev = json_array(), *rs = json_array(), *extra = json_array();
        for (size_t i = 0; i < count; i++) {
            json_array_append_new(i < shown ? ev : extra, json_real(lam[i]));
            json_array_append_new(rs, json_real(res[i]));
        }
        json_t *j = json_pack(
            "{s:s, s:I, s:I, s:i, s:o, s:o, s:o, s:f, s:b, s:{s:f, s:f, s:f, s:f, s:f, s:f}}",
            "file", path, "vertices", (json_int_t)sl2_mesh_vertex_count(m),
            "faces", (json_int_t)sl2_mesh_face_count(m), "k", k, "eigenvalues", ev,
            "cluster_extra", extra, "residuals", rs, "max_residual", sl2_eigen_max_residual(e),
            "lumped_mass", lumped, "timings", "read_s", t_read, "assemble_s", t_assemble,
            "factor_s", tm.factor_s, "arpack_s", tm.arpack_s, "verify_s", tm.verify_s,
            "total_s", total);
        json_object_set_new(j, "inertia",
                            below >= 0 ? json_pack("{s:f, s:I}", "tau", sl2_eigen_inertia_tau(e),
                                                   "below_tau", (json_int_t)below)
                                       : json_null());
        json_object_set_new(j, "completeness", json_string(completeness));
        if (out) {
            json_object_set_new(j, "output", json_string(out));
        }
        sl2_mesh_destroy(m);
        sl2_eigen_destroy(e);
        return json_print(j);
    }
    printf("# %s: %zu vertices, %zu faces, unit-area %s mass\n", path, sl2_mesh_vertex_count(m),
           sl2_mesh_face_count(m), lumped ? "lumped" : "consistent");
    printf("# %-4s %-24s %s\n", "i", "lambda_i", "residual");
    for (size_t i = 0; i < count; i++) {
        printf("%6zu %-24.17g %.2e%s\n", i, lam[i], res[i],
               i >= shown ? "  (completes the cluster at k)" : "");
    }
    if (below >= 0) {
        printf("# verified: %lld eigenvalues below tau = %.10g\n", (long long)below, sl2_eigen_inertia_tau(e));
    } else if (count == nv) {
        printf("# complete: all %zu eigenpairs of the %zu x %zu pencil, computed by a dense solver "
               "(LAPACK dsygvd); no inertia check is needed\n",
               count, nv, nv);
    } else {
        printf("# not verified: no inertia check ran\n");
    }
    printf("# time: read %.3f s, assemble %.3f s, factor %.3f s, arpack %.3f s, verify %.3f s, total %.3f s\n",
           t_read, t_assemble, tm.factor_s, tm.arpack_s, tm.verify_s, total);
    if (out) {
        printf("# wrote %s\n", out);
    }
    sl2_mesh_destroy(m);
    sl2_eigen_destroy(e);
    return 0;
}

/* ------------------------------------------------------------ distance & map */

typedef struct pair_args {
    int n, n0, threads;
    bool exhaustive, json, both;
    double cutoff; /* INFINITY: none */
    const char *out;
    sl2_mesh_opts mo;
} pair_args;

static int
parse_pair_args(int argc, char **argv, const char *cmd, pair_args *a, int default_n)
{
    static const struct option opts[] = {
        {"n0", required_argument, NULL, 'b'},
        {"exhaustive", no_argument, NULL, 'x'},
        {"json", no_argument, NULL, 'j'},
        {"threads", required_argument, NULL, 'T'},
        {"output", required_argument, NULL, 'o'},
        {"both", no_argument, NULL, 'B'},
        {"largest-component", no_argument, NULL, 'L'},
        {"drop-degenerate", no_argument, NULL, 'G'},
        {"cutoff", required_argument, NULL, 'C'},
        {NULL, 0, NULL, 0},
    };
    memset(a, 0, sizeof(*a));
    a->n = default_n;
    a->cutoff = INFINITY;
    a->n0 = 4;
    sl2_mesh_opts_init(&a->mo);
    bool n0_set = false;
    int c;
    while ((c = getopt_long(argc, argv, ":n:o:", opts, NULL)) != -1) {
        switch (c) {
        case 'n':
            if (!parse_int(optarg, 1, SL2_MAX_DIM, &a->n)) {
                return usage_error("-n needs an integer between 1 and 64, not '%s'", optarg);
            }
            break;
        case 'b':
            if (!parse_int(optarg, 1, 16, &a->n0)) {
                return usage_error("--n0 needs an integer between 1 and 16, not '%s'", optarg);
            }
            n0_set = true;
            break;
        case 'x': a->exhaustive = true; break;
        case 'j': a->json = true; break;
        case 'T':
            if (parse_threads(cmd, "--threads", optarg, &a->threads) != 0) {
                return EXIT_BAD_INPUT;
            }
            break;
        case 'o': a->out = optarg; break;
        case 'B': a->both = true; break;
        case 'L': a->mo.largest_component = true; break;
        case 'G': a->mo.drop_degenerate = true; break;
        case 'C':
            if (!parse_real(optarg, 0.0, INFINITY, &a->cutoff)) {
                return usage_error("%s: --cutoff needs a number >= 0 (the distance to decide against; every "
                                   "distance is >= 0), not '%s'",
                                   cmd, optarg);
            }
            break;
        default: return option_error(cmd, c, argv);
        }
    }
    if (optind + 2 != argc) {
        return usage_error("%s needs two arguments, A and B (meshes or spectrum files)", cmd);
    }
    if (n0_set && a->exhaustive) {
        return usage_error("%s: --n0 and --exhaustive exclude each other", cmd);
    }
    if (n0_check(cmd, &a->n0, n0_set, a->n) != 0) {
        return EXIT_BAD_INPUT;
    }
    if (a->exhaustive && a->n > 30) {
        return usage_error("%s: --exhaustive tries 2^n sign vectors; use n <= 30 or the band-wise search",
                           cmd);
    }
    return -1;
}

static sl2_status
pair_distance(const shape *sa, const shape *sb, const pair_args *a, sl2_embed **ea,
              sl2_embed **eb, sl2_distance_result *res, double *embed_s, sl2_error *err)
{
    double t0 = now_s();
    sl2_status st = sl2_embed_build(sa->mesh, sa->eigen, a->n, ea, err);
    if (st == SL2_OK) {
        st = sl2_embed_build(sb->mesh, sb->eigen, a->n, eb, err);
    }
    *embed_s = now_s() - t0;
    if (st != SL2_OK) {
        return st;
    }
    sl2_distance_opts d;
    sl2_distance_opts_init(&d);
    d.n = a->n;
    d.n0 = a->n0;
    d.method = a->exhaustive ? SL2_SEARCH_EXHAUSTIVE : SL2_SEARCH_FBS;
    d.threads = a->threads;
    d.cutoff = a->cutoff;
    progress_state ps = {"sign search", -1, isatty(2) != 0};
    d.progress = progress_cb;
    d.progress_user = &ps;
    st = sl2_distance(*ea, *eb, &d, res, err);
    progress_done(&ps);
    return st;
}

/* Everything distance and map share: both shapes, their embeddings and d_n. */
typedef struct pair_run {
    shape sa, sb;
    sl2_embed *ea, *eb;
    sl2_distance_result res;
    double embed_s;
} pair_run;

static void
pair_run_finish(pair_run *r)
{
    sl2_embed_destroy(r->ea);
    sl2_embed_destroy(r->eb);
    shape_finish(&r->sa);
    shape_finish(&r->sb);
}

/* Load A and B (argv[0], argv[1]) and compute d_n; returns 0 or an exit
 * status (the message is printed, r is finished). */
static int
pair_run_start(char **argv, const pair_args *a, pair_run *r)
{
    memset(r, 0, sizeof(*r));
    sl2_error err;
    sl2_error_clear(&err);
    int rc = 0;
    char why[32];
    snprintf(why, sizeof(why), "-n %d", a->n);
    if (shape_load(&r->sa, argv[0], &a->mo, a->n, why, false, &err) != SL2_OK) {
        rc = fail(argv[0], &err);
    } else if (shape_load(&r->sb, argv[1], &a->mo, a->n, why, false, &err) != SL2_OK) {
        rc = fail(argv[1], &err);
    } else {
        warn_mass_mix(argv[0], r->sa.eigen, argv[1], r->sb.eigen);
        if (pair_distance(&r->sa, &r->sb, a, &r->ea, &r->eb, &r->res, &r->embed_s, &err) != SL2_OK) {
            rc = fail(NULL, &err);
        }
    }
    if (rc != 0) {
        pair_run_finish(r);
    }
    return rc;
}

int
cmd_distance(int argc, char **argv)
{
    pair_args a;
    int rc = parse_pair_args(argc, argv, "distance", &a, 20);
    if (rc >= 0) {
        return rc;
    }
    if (a.out || a.both) {
        return usage_error("%s: -o and --both belong to `specl2 map`", "distance");
    }
    pair_run r;
    if ((rc = pair_run_start(argv + optind, &a, &r)) != 0) {
        return rc;
    }
    const sl2_distance_result res = r.res;
    const shape sa = r.sa, sb = r.sb;
    if (a.json) {
        /* above the cutoff only a lower bound is known: no signs, ab, ba */
        json_t *signs = res.above_cutoff ? json_null() : signs_json(res.signs, a.n);
        json_t *j = json_pack(
            "{s:f, s:o, s:o, s:o, s:i, s:i, s:s, s:I, s:I, s:{s:f, s:f, s:f, s:f, s:f}}",
            "distance", res.distance, "signs", signs, "ab",
            res.above_cutoff ? json_null() : json_real(res.ab), "ba",
            res.above_cutoff ? json_null() : json_real(res.ba), "n", a.n,
            "n0", a.exhaustive ? a.n : a.n0, "method", a.exhaustive ? "exhaustive" : "fbs",
            "sign_vectors", (json_int_t)res.sign_vectors, "pruned", (json_int_t)res.pruned,
            "timings", "search_s", res.search_s, "build_s", res.build_s, "embed_s", r.embed_s,
            "load_s", sa.load_s + sb.load_s, "eigen_s", sa.eigen_s + sb.eigen_s);
        if (j) {
            json_object_set_new(j, "deferred", json_integer((json_int_t)res.deferred));
            json_object_set_new(j, "queries", json_integer((json_int_t)res.queries));
            json_object_set_new(j, "triangle_tests", json_integer((json_int_t)res.triangle_tests));
        }
        if (j && a.cutoff < INFINITY) {
            json_object_set_new(j, "cutoff", json_real(a.cutoff));
            /* as the daemon says it: the result exceeds the cutoff (an exact value just
             * above it, within the proof's margin, is computed in full) */
            json_object_set_new(j, "above_cutoff", json_boolean(res.above_cutoff || res.distance > a.cutoff));
        }
        rc = json_print(j);
    } else if (res.above_cutoff) {
        printf("d_%d(%s, %s) > %.17g: certified lower bound %.17g (the search stopped at --cutoff)\n",
               a.n, sa.path, sb.path, a.cutoff, res.distance);
        printf("search: %s, %llu sign vectors (%llu pruned early), %.3f s; hierarchies %.3f s\n",
               a.exhaustive ? "exhaustive" : "band-wise (FBS)",
               (unsigned long long)res.sign_vectors, (unsigned long long)res.pruned, res.search_s,
               res.build_s);
        rc = 0;
    } else {
        printf("d_%d(%s, %s) = %.17g\n", a.n, sa.path, sb.path, res.distance);
        printf("ab = %.17g  ba = %.17g\n", res.ab, res.ba);
        printf("signs of %s (eigenfunctions 1..%d): ", sb.path, a.n);
        for (int i = 0; i < a.n; i++) {
            putchar((res.signs >> i) & 1 ? '-' : '+');
        }
        printf("\nsearch: %s, %llu sign vectors (%llu pruned early), %.3f s; hierarchies %.3f s\n",
               a.exhaustive ? "exhaustive" : "band-wise (FBS)",
               (unsigned long long)res.sign_vectors, (unsigned long long)res.pruned, res.search_s,
               res.build_s);
        rc = 0;
    }
    pair_run_finish(&r);
    return rc;
}

/* Write one map src -> dst as CSV, a row per input vertex of src. */
static int
write_map(const char *path, const shape *src, const shape *dst, const sl2_embed *es,
          const sl2_embed *ed, int n, uint64_t signs_of_dst, int threads)
{
    size_t nv = sl2_embed_vertex_count(es);
    int32_t *tri = malloc(nv * sizeof(int32_t));
    double *bary = malloc(3 * nv * sizeof(double));
    int32_t *near = malloc(nv * sizeof(int32_t));
    if (!tri || !bary || !near) {
        free(tri);
        free(bary);
        free(near);
        fprintf(stderr, "specl2: out of memory for a map of %zu vertices\n", nv);
        return EXIT_INTERNAL;
    }
    sl2_error err;
    sl2_error_clear(&err);
    if (sl2_map(es, ed, n, signs_of_dst, threads, tri, bary, near, NULL, &err) != SL2_OK) {
        free(tri);
        free(bary);
        free(near);
        return fail(NULL, &err);
    }
    outfile o;
    FILE *f = out_open(&o, path);
    if (!f) {
        free(tri);
        free(bary);
        free(near);
        return EXIT_BAD_INPUT;
    }
    fprintf(f, "vertex,triangle,w0,w1,w2,nearest_vertex\n");
    size_t nin = sl2_mesh_input_vertex_count(src->mesh);
    for (size_t i = 0; i < nin; i++) {
        int64_t c = sl2_mesh_compact_index(src->mesh, i);
        if (c < 0) {
            fprintf(f, "%zu,,,,,\n", i);
            continue;
        }
        fprintf(f, "%zu,%zu,%.17g,%.17g,%.17g,%zu\n", i,
                sl2_mesh_triangle_input_index(dst->mesh, (size_t)tri[c]), bary[3 * c],
                bary[3 * c + 1], bary[3 * c + 2], sl2_mesh_input_index(dst->mesh, (size_t)near[c]));
    }
    free(tri);
    free(bary);
    free(near);
    return out_close(&o);
}

/* Signs for the reverse direction: signs flip B relative to A; flipping A
 * relative to B by the same vector is the same isometry. */
int
cmd_map(int argc, char **argv)
{
    pair_args a;
    int rc = parse_pair_args(argc, argv, "map", &a, 30);
    if (rc >= 0) {
        return rc;
    }
    if (!a.out) {
        return usage_error("%s needs -o MAP.csv", "map");
    }
    if (a.cutoff < INFINITY) {
        return usage_error("%s: --cutoff belongs to `specl2 distance` (a map needs the optimal signs)", "map");
    }
    if (a.json) {
        return usage_error("%s: --json belongs to `specl2 distance` (a map is a CSV; d_n is on stderr)", "map");
    }
    if (a.both && strcmp(a.out, "-") == 0) {
        return usage_error("map: --both writes B -> A to a second file beside MAP.csv; with -o - (standard "
                           "output) there is none: give -o MAP.csv%s", "");
    }
    char *ba = NULL; /* --both: the B -> A file */
    if (a.both) {
        ba = malloc(strlen(a.out) + 8);
        if (!ba) {
            fprintf(stderr, "specl2: out of memory\n");
            return EXIT_INTERNAL;
        }
        const char *dot = strrchr(a.out, '.');
        if (dot && strcmp(dot, ".csv") == 0) {
            sprintf(ba, "%.*s.ba.csv", (int)(dot - a.out), a.out);
        } else {
            sprintf(ba, "%s.ba.csv", a.out);
        }
    }
    if (!output_ok(a.out) || !output_ok(ba)) {
        free(ba);
        return EXIT_BAD_INPUT; /* before the search, not after */
    }
    pair_run r;
    if ((rc = pair_run_start(argv + optind, &a, &r)) != 0) {
        free(ba);
        return rc;
    }
    const sl2_distance_result res = r.res;
    const shape sa = r.sa, sb = r.sb;
    rc = write_map(a.out, &sa, &sb, r.ea, r.eb, a.n, res.signs, a.threads);
    if (rc == 0 && ba) {
        rc = write_map(ba, &sb, &sa, r.eb, r.ea, a.n, res.signs, a.threads);
        if (rc == 0) {
            fprintf(stderr, "specl2: wrote %s and %s (d_%d = %.6g)\n", a.out, ba, a.n, res.distance);
        }
    } else if (rc == 0 && strcmp(a.out, "-") != 0) {
        fprintf(stderr, "specl2: wrote %s (d_%d = %.6g)\n", a.out, a.n, res.distance);
    }
    free(ba);
    pair_run_finish(&r);
    return rc;
}

