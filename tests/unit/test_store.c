/* Spectrum file: round trip is bit-exact (including input numbering with a
 * dropped vertex, and triangle numbering with a dropped component); the
 * version 1 layout still reads; truncated, corrupt and lying files and
 * non-finite eigenvectors are errors. */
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
    tap_ok(size == 64 + 8 * (15 + 12 + 4 + 6 + 12), "packed size matches the documented layout");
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
    tap_ok(!sl2_eigen_lumped(e2) && !sl2_eigen_lumped(e), "consistent mass: sl2_eigen_lumped false");
    sl2_mesh_destroy(m2);
    sl2_eigen_destroy(e2);
    /* the lumped flag (header bit 0) comes back as sl2_eigen_lumped */
    void *bufl;
    size_t sizel;
    tap_ok(sl2_spectrum_pack(m, e, true, &bufl, &sizel, &err) == SL2_OK &&
               sl2_spectrum_unpack(bufl, sizel, "l", &m2, &e2, &err) == SL2_OK && sl2_eigen_lumped(e2),
           "a lumped spectrum reads back lumped");
    sl2_mesh_destroy(m2);
    sl2_eigen_destroy(e2);
    free(bufl);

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
    tap_str(err.message, "cut.sl2 is truncated or corrupt: its header describes 5 input vertices, 4 triangles and 4 x 3 eigenvectors, which does not match its 448 bytes", "truncation message");
    sl2_error_clear(&err);
    sl2_spectrum_unpack(buf, 20, "short.sl2", &m2, &e2, &err);
    tap_str(err.message, "short.sl2 is a truncated specl2 spectrum file: 20 bytes, shorter than its 64-byte header; write it again with `specl2 eigen MESH -o FILE`",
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
    tap_str(err.message, "v9 has spectrum format version 9 but this specl2 reads versions 1 and 2; recompute it with `specl2 eigen`", "version message");
    memcpy(lie, buf, size);
    lie[0] = 'X';
    sl2_error_clear(&err);
    sl2_spectrum_unpack(lie, size, "x", &m2, &e2, &err);
    tap_str(err.message, "x is not a specl2 spectrum file (bad magic); write one with `specl2 eigen MESH -o FILE`", "magic message");
    /* corrupt face index inside an otherwise consistent file */
    memcpy(lie, buf, size);
    lie[64 + 8 * 15] = 77;
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_unpack(lie, size, "bad", &m2, &e2, &err) == SL2_EMESH, "corrupt index is re-validated");
    /* triangle input numbers that do not increase */
    memcpy(lie, buf, size);
    lie[64 + 8 * (15 + 12) + 8] = 0; /* triangle 1's number 1 -> 0, equal to triangle 0's */
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_unpack(lie, size, "order.sl2", &m2, &e2, &err) == SL2_EFORMAT && !m2 && !e2,
           "triangle input numbers out of order are refused");
    tap_str(err.message, "order.sl2 is corrupt: triangle 1 has input number 0 (the input numbers must increase and stay below 4)",
            "... with a message");
    /* a non-finite eigenvector entry */
    memcpy(lie, buf, size);
    double nan = 0.0 / 0.0;
    memcpy(lie + 64 + 8 * (15 + 12 + 4 + 6 + 5), &nan, 8); /* phi column 1, vertex 1 */
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_unpack(lie, size, "nan.sl2", &m2, &e2, &err) == SL2_EFORMAT && !m2 && !e2,
           "a NaN in an eigenvector is refused");
    tap_str(err.message, "nan.sl2 is corrupt: eigenvector 1 is not finite at vertex 1; recompute it with `specl2 eigen`",
            "... naming the eigenvector and the vertex");
    /* the version 1 layout (no triangle numbers) still reads */
    size_t size1 = size - 16 - 8 * 4;
    unsigned char *v1 = malloc(size1);
    memcpy(v1, buf, 48);
    v1[8] = 1;
    memcpy(v1 + 48, (unsigned char *)buf + 64, 8 * (15 + 12));
    memcpy(v1 + 48 + 8 * (15 + 12), (unsigned char *)buf + 64 + 8 * (15 + 12 + 4), 8 * (6 + 12));
    sl2_error_clear(&err);
    tap_ok(sl2_spectrum_unpack(v1, size1, "v1.sl2", &m2, &e2, &err) == SL2_OK &&
               memcmp(sl2_eigen_vectors(e2), phi, sizeof(phi)) == 0 && sl2_mesh_triangle_input_index(m2, 3) == 3,
           "a version 1 file reads, its triangles numbered in order");
    sl2_mesh_destroy(m2);
    sl2_eigen_destroy(e2);
    free(v1);
    free(lie);

    /* Triangle numbers survive a dropped component: a triangle (input
     * face 0, vertices 5-7) before the tetrahedron's four faces; with the
     * largest component kept, the file's triangles are input faces 1-4,
     * and a surface read back must name them so (maps print them). */
    {
        const double v2[] = {0, 0, 0, 1, 0, 0, 9, 9, 9, 0, 1, 0, 0, 0, 1, 5, 5, 5, 6, 5, 5, 5, 6, 5};
        const int64_t f2[] = {5, 6, 7, 0, 3, 1, 0, 1, 4, 0, 4, 3, 1, 3, 4};
        sl2_mesh_opts mo;
        sl2_mesh_opts_init(&mo);
        mo.largest_component = true;
        sl2_mesh *mc = NULL;
        sl2_error_clear(&err);
        tap_ok(sl2_mesh_from_arrays(8, v2, 5, f2, &mo, &mc, &err) == SL2_OK && sl2_mesh_face_count(mc) == 4 &&
                   sl2_mesh_triangle_input_index(mc, 0) == 1,
               "two components: the tetrahedron kept, its first triangle input face 1");
        void *b2 = NULL;
        size_t s2 = 0;
        tap_ok(sl2_spectrum_pack(mc, e, false, &b2, &s2, &err) == SL2_OK, "pack the kept component");
        tap_ok(s2 >= 16 && (((unsigned char *)b2)[12] & 2u), "flags bit 1: triangles were dropped");
        sl2_error_clear(&err);
        tap_ok(sl2_spectrum_unpack(b2, s2, "cc.sl2", &m2, &e2, &err) == SL2_OK, "unpack it");
        int same = 1;
        for (size_t t = 0; m2 && t < 4; t++) {
            same &= sl2_mesh_triangle_input_index(m2, t) == sl2_mesh_triangle_input_index(mc, t);
        }
        tap_ok(m2 && same && sl2_mesh_input_face_count(m2) == 5 && sl2_mesh_input_vertex_count(m2) == 8,
               "the triangles keep their input numbers 1-4, and the input's 5 faces and 8 vertices are known");
        tap_str(m2 ? sl2_mesh_format(m2) : "", "spectrum", "the surface's format reads 'spectrum'");
        sl2_mesh_destroy(m2);
        sl2_eigen_destroy(e2);
        free(b2);
        sl2_mesh_destroy(mc);
    }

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
