/* tests/fuzz/fuzz_read.c: libFuzzer targets for everything specl2 parses
 * from bytes it did not write itself or that may be damaged: mesh files
 * of every format (sl2_mesh_read_buffer, the daemon's upload path),
 * spectrum files and packed folds (read back from disk and SQLite).
 *
 * Build (clang only; `-Dfuzz=true` builds tests/fuzz with
 * -fsanitize=fuzzer and adds coverage to the library):
 *   CC=clang meson setup build-fuzz -Dfuzz=true -Db_sanitize=address,undefined -Dserver=false
 *   ninja -C build-fuzz tests/fuzz/fuzz_read
 *   build-fuzz/tests/fuzz/fuzz_read -max_total_time=300 CORPUS tests/data/valid tests/data/invalid
 * The first input byte picks the parser (0-1: mesh, 2: spectrum, 3: packed
 * fold, 4: per-vertex GIfTI data; a seed file without that byte is read as
 * a mesh), so one corpus serves all four. Every input must end in SL2_OK or a reported error:
 * never a crash, a sanitizer report, an allocation past the limits below
 * (libFuzzer's -rss_limit_mb), or an error without a message. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/sl2.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void
check(sl2_status st, const sl2_error *err)
{
    if (st != SL2_OK && (err->code != st || err->message[0] == '\0')) {
        fprintf(stderr, "status %d reported with code %d and message \"%s\"\n", (int)st, (int)err->code,
                err->message);
        abort();
    }
}

int
LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    sl2_error err;
    sl2_error_clear(&err);
    unsigned kind = size > 0 && data[0] < 5 ? data[0] : 0;
    const uint8_t *body = size > 0 && data[0] < 5 ? data + 1 : data;
    size_t n = size > 0 && data[0] < 5 ? size - 1 : size;
    if (kind <= 1) {
        sl2_mesh_opts o;
        sl2_mesh_opts_init(&o);
        o.max_vertices = 200000; /* an honest header of this size fits in the fuzzer's memory */
        o.max_faces = 400000;
        o.largest_component = kind == 1;
        sl2_mesh *m = NULL;
        sl2_status st = sl2_mesh_read_buffer(body, n, "<fuzz>", &o, &m, &err);
        check(st, &err);
        if (st == SL2_OK) {
            size_t nv = sl2_mesh_vertex_count(m);
            if (nv == 0 || sl2_mesh_face_count(m) == 0) {
                abort(); /* a valid mesh has faces */
            }
        }
        sl2_mesh_destroy(m);
    } else if (kind == 2) {
        sl2_mesh *m = NULL;
        sl2_eigen *e = NULL;
        sl2_status st = sl2_spectrum_unpack(body, n, "<fuzz>", &m, &e, &err);
        check(st, &err);
        sl2_mesh_destroy(m);
        sl2_eigen_destroy(e);
    } else if (kind == 4) {
        double *v = NULL;
        size_t count = 0;
        sl2_status st = sl2_vertex_data_read_buffer(body, n, "<fuzz>", 200000, &v, &count, &err);
        check(st, &err);
        if (st == SL2_OK ? count > 200000 : v != NULL) {
            abort();
        }
        free(v);
    } else {
        sl2_fold *f = NULL;
        sl2_status st = sl2_fold_unpack(body, n, &f, &err);
        check(st, &err);
        if (st == SL2_OK) {
            /* a fold that unpacks is safe to bound with, at every level */
            double lb = sl2_fold_bound(f, f, 6, 1, INFINITY) + sl2_fold_bound(f, f, -1, 1, INFINITY);
            if (!(lb >= 0)) {
                abort();
            }
        }
        sl2_fold_destroy(f);
    }
    return 0;
}
