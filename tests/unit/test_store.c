/* Spectrum file: round trip is bit-exact (including input numbering with a
 * dropped vertex); truncated, corrupt and lying files are errors. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/sl2.h"
#include "tap.h"

int
main(void)
{
    /* tetrahedron with an unused vertex 2 in the middle of the input */
    const double v[] = {0, 0, 0, 1, 0, 0, 9, 9, 9, 0, 1, 0, 0, 0, 1};
    const int64_t f[] = {0, 3, 1, 0, 1, 4, 0, 4, 3, 1, 3, 4};
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    tap_ok(sl2_mesh_from_arrays(5, v, 4, f, NULL, &m, &err) == SL2_OK, "mesh builds");
    size_t n = 4, count = 3;
    double lam[3] = {0, 1.5, 2.25}, res[3] = {1e-15, 2e-14, 3e-13}, phi[12];
    for (int i = 0; i < 12; i++) {
        phi[i] = (double)(i * 7 % 5) / 3.0 - 0.1 * i;
    }
    sl2_eigen *e = NULL;
    tap_ok(sl2_eigen_from_arrays(n, count, lam, phi, res, &e, &err) == SL2_OK, "eigen from arrays");
    void *buf;
    size_t size;
    tap_ok(sl2_spectrum_pack(m, e, false, &buf, &size, &err) == SL2_OK, "pack");
    tap_ok(size == 48 + 8 * (15 + 12 + 6 + 12), "packed size matches the documented layout");
    tap_ok(sl2_spectrum_sniff(buf, size), "sniff");

    sl2_mesh *m2;
    sl2_eigen *e2;
    tap_ok(sl2_spectrum_unpack(buf, size, "t", &m2, &e2, &err) == SL2_OK, "unpack");
    tap_ok(sl2_mesh_vertex_count(m2) == 4 && sl2_mesh_input_vertex_count(m2) == 5, "counts kept");
    tap_ok(memcmp(sl2_mesh_positions(m2), sl2_mesh_positions(m), 12 * sizeof(double)) == 0, "positions bit-exact");
    tap_ok(memcmp(sl2_mesh_faces(m2), sl2_mesh_faces(m), 12 * sizeof(int32_t)) == 0, "faces identical");
    tap_ok(sl2_mesh_input_index(m2, 2) == 3 && sl2_mesh_compact_index(m2, 2) == -1, "input numbering kept");
    tap_ok(memcmp(sl2_eigen_vectors(e2), phi, sizeof(phi)) == 0 && memcmp(sl2_eigen_values(e2), lam, sizeof(lam)) == 0 &&
           memcmp(sl2_eigen_residuals(e2), res, sizeof(res)) == 0, "eigen-system bit-exact");
    sl2_mesh_destroy(m2);
    sl2_eigen_destroy(e2);

    /* every truncation is an error, never a crash */
    int all = 1;
    for (size_t cut = 0; cut < size; cut += 7) {
        sl2_error_clear(&err);
        if (sl2_spectrum_unpack(buf, cut, "t", &m2, &e2, &err) != SL2_EFORMAT || m2 || e2) {
            all = 0;
        }
    }
    tap_ok(all, "every truncated buffer is SL2_EFORMAT");
    sl2_error_clear(&err);
    sl2_spectrum_unpack(buf, size - 8, "cut.sl2", &m2, &e2, &err);
    tap_str(err.message, "cut.sl2 is truncated or corrupt: its header describes 5 input vertices, 4 triangles and 4 x 3 eigenvectors, which does not match its 400 bytes", "truncation message");
    sl2_error_clear(&err);
    sl2_spectrum_unpack(buf, 20, "short.sl2", &m2, &e2, &err);
    tap_str(err.message, "short.sl2 is a truncated specl2 spectrum file: 20 bytes, shorter than its 48-byte header; write it again with `specl2 eigen MESH -o FILE`",
            "a file cut inside its header is truncated, not 'bad magic'");

    /* NULL arguments are EINVAL, never a crash */
    void *pk = NULL;
    size_t pks = 0;
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_pack(NULL, e, false, &pk, &pks, &err) == SL2_EINVAL && !pk, "pack: NULL mesh");
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_pack(m, e, false, NULL, &pks, &err) == SL2_EINVAL, "pack: NULL output");
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_unpack(NULL, 100, "n", &m2, &e2, &err) == SL2_EINVAL && !m2 && !e2, "unpack: NULL data");
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_write(NULL, m, e, false, &err) == SL2_EINVAL, "write: NULL path");
    tap_str(err.message, "sl2_spectrum_write: NULL path", "... says so (it wrote '(null).tmpPID')");

    /* a lying header: 2^62 vertices */
    unsigned char *lie = malloc(size);
    memcpy(lie, buf, size);
    lie[16 + 7] = 0x40;
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_unpack(lie, size, "lie", &m2, &e2, &err) == SL2_EFORMAT, "huge claimed count rejected without allocating");
    memcpy(lie, buf, size);
    lie[8] = 9;
    sl2_error_clear(&err);
    sl2_spectrum_unpack(lie, size, "v9", &m2, &e2, &err);
    tap_str(err.message, "v9 has spectrum format version 9 but this specl2 reads version 1; recompute it with `specl2 eigen`", "version message");
    memcpy(lie, buf, size);
    lie[0] = 'X';
    sl2_error_clear(&err);
    sl2_spectrum_unpack(lie, size, "x", &m2, &e2, &err);
    tap_str(err.message, "x is not a specl2 spectrum file (bad magic); write one with `specl2 eigen MESH -o FILE`", "magic message");
    /* corrupt face index inside an otherwise consistent file */
    memcpy(lie, buf, size);
    lie[48 + 8 * 15] = 77;
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_unpack(lie, size, "bad", &m2, &e2, &err) == SL2_EMESH, "corrupt index is re-validated");
    free(lie);

    /* file round trip */
    char path[] = "/tmp/sl2storeXXXXXX";
    int fd = mkstemp(path);
    tap_ok(fd >= 0, "temp file");
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_write(path, m, e, false, &err) == SL2_OK, "write");
    tap_ok(sl2_spectrum_read(path, &m2, &e2, &err) == SL2_OK && sl2_eigen_count(e2) == 3, "read back");
    sl2_mesh_destroy(m2);
    sl2_eigen_destroy(e2);
    remove(path);
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_read("/nonexistent/x.sl2", &m2, &e2, &err) == SL2_EIO, "missing file is EIO");
    tap_str(err.message, "cannot open /nonexistent/x.sl2: No such file or directory", "EIO message");

    free(buf);
    sl2_mesh_destroy(m);
    sl2_eigen_destroy(e);
    return tap_done();
}
