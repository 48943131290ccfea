/* core/src/store.c: the spectrum file (see sl2/store.h for the layout).
 *
 * The stored mesh is the kept part of the input: every input vertex slot
 * (dropped ones as 0,0,0, which nothing references) and the kept triangles
 * in input numbering. Rebuilding it gives the same compact numbering,
 * because compact order is input order of the referenced vertices; and
 * (version 2) each kept triangle's number in the input, so that maps to a
 * surface read from a spectrum file name triangles as its source file
 * does even when other components were dropped. */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "sl2/store.h"
#include "eigen_int.h"
#include "mesh_int.h"
#include "util.h"

#define HEADER_V1 48 /* version 1: no input triangle numbers */
#define HEADER_SIZE 64

bool
sl2_spectrum_sniff(const void *data, size_t size)
{
    return size >= 8 && memcmp(data, SL2_SPECTRUM_MAGIC, 8) == 0;
}

sl2_status
sl2_spectrum_pack(const sl2_mesh *m, const sl2_eigen *e, bool lumped, void **data, size_t *size,
                  sl2_error *err)
{
    if (!data || !size) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_spectrum_pack: NULL output pointer");
    }
    *data = NULL;
    *size = 0;
    if (!m || !e) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_spectrum_pack: NULL %s", m ? "eigen-system" : "mesh");
    }
    size_t nv_in = sl2_mesh_input_vertex_count(m), nf = sl2_mesh_face_count(m);
    size_t n = sl2_eigen_size(e), count = sl2_eigen_count(e);
    if (n != sl2_mesh_vertex_count(m)) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "the eigen-system has %zu rows but the mesh has %zu vertices", n,
                       sl2_mesh_vertex_count(m));
    }
    size_t total = HEADER_SIZE + 8 * (3 * nv_in + 4 * nf + 2 * count) + 8 * n * count;
    size_t nt_in = sl2i_mesh_input_triangle_count(m);
    unsigned char *buf = sl2i_calloc(1, total);
    if (!buf) {
        return SL2_ENOMEM_ERR(err, "the spectrum buffer");
    }
    memcpy(buf, SL2_SPECTRUM_MAGIC, 8);
    sl2i_put_le32(buf + 8, SL2_SPECTRUM_VERSION);
    sl2i_put_le32(buf + 12, (lumped ? 1u : 0u) | (nf < nt_in ? 2u : 0u));
    sl2i_put_le64(buf + 16, nv_in);
    sl2i_put_le64(buf + 24, nf);
    sl2i_put_le64(buf + 32, n);
    sl2i_put_le64(buf + 40, count);
    sl2i_put_le64(buf + 48, nt_in);
    sl2i_put_le64(buf + 56, sl2_mesh_input_face_count(m));
    unsigned char *p = buf + HEADER_SIZE;
    const double *pos = sl2_mesh_positions(m);
    /* input slots: kept vertices at their input index, others zero */
    for (size_t c = 0; c < n; c++) {
        size_t i = sl2_mesh_input_index(m, c);
        for (int j = 0; j < 3; j++) {
            sl2i_put_lef64(p + 8 * (3 * i + (size_t)j), pos[3 * c + (size_t)j]);
        }
    }
    p += 8 * 3 * nv_in;
    const int32_t *f = sl2_mesh_faces(m);
    for (size_t t = 0; t < 3 * nf; t++) {
        sl2i_put_le64(p, (uint64_t)sl2_mesh_input_index(m, (size_t)f[t]));
        p += 8;
    }
    for (size_t t = 0; t < nf; t++) {
        sl2i_put_le64(p, (uint64_t)sl2_mesh_triangle_input_index(m, t));
        p += 8;
    }
    const double *lam = sl2_eigen_values(e), *res = sl2_eigen_residuals(e), *phi = sl2_eigen_vectors(e);
    for (size_t i = 0; i < count; i++) {
        sl2i_put_lef64(p, lam[i]);
        p += 8;
    }
    for (size_t i = 0; i < count; i++) {
        sl2i_put_lef64(p, res[i]);
        p += 8;
    }
    for (size_t i = 0; i < n * count; i++) {
        sl2i_put_lef64(p, phi[i]);
        p += 8;
    }
    *data = buf;
    *size = total;
    return SL2_OK;
}

sl2_status
sl2_spectrum_unpack(const void *data, size_t size, const char *name, sl2_mesh **mout,
                    sl2_eigen **eout, sl2_error *err)
{
    const unsigned char *b = data;
    if (!mout || !eout) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_spectrum_unpack: NULL output pointer");
    }
    *mout = NULL;
    *eout = NULL;
    if (!data && size > 0) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_spectrum_unpack: NULL data of %zu bytes", size);
    }
    if (!name) {
        name = "<spectrum>";
    }
    if (!sl2_spectrum_sniff(data, size)) {
        return SL2_ERR(err, SL2_EFORMAT, name, "%s is not a specl2 spectrum file (bad magic); write one with `specl2 eigen MESH -o FILE`", name);
    }
    uint32_t version = size >= 12 ? sl2i_get_le32(b + 8) : 0;
    size_t hsize = version == 1 ? HEADER_V1 : HEADER_SIZE;
    if (size < hsize) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s is a truncated specl2 spectrum file: %zu bytes, shorter than its %d-byte header; write it again with `specl2 eigen MESH -o FILE`",
                       name, size, (int)hsize);
    }
    if (version != 1 && version != SL2_SPECTRUM_VERSION) {
        return SL2_ERR(err, SL2_EFORMAT, name, "%s has spectrum format version %u but this specl2 reads versions 1 and %u; recompute it with `specl2 eigen`", name, version, SL2_SPECTRUM_VERSION);
    }
    uint64_t nv_in = sl2i_get_le64(b + 16), nf = sl2i_get_le64(b + 24), n = sl2i_get_le64(b + 32), count = sl2i_get_le64(b + 40);
    uint64_t nt_in = version == 1 ? nf : sl2i_get_le64(b + 48), nf_in = version == 1 ? nf : sl2i_get_le64(b + 56);
    /* every count is bounded by the bytes present before any multiplication can overflow */
    uint64_t avail = (size - hsize) / 8, tri_words = version == 1 ? 3 : 4;
    if (nv_in > avail / 3 || nf > avail / 4 || count > avail || n > avail ||
        (count && n > avail / count) ||
        3 * nv_in + tri_words * nf + 2 * count + n * count != avail || (size - hsize) % 8) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s is truncated or corrupt: its header describes %llu input vertices, %llu triangles and %llu x %llu eigenvectors, which does not match its %zu bytes",
                       name, (unsigned long long)nv_in, (unsigned long long)nf,
                       (unsigned long long)n, (unsigned long long)count, size);
    }
    sl2_status st = SL2_OK;
    double *xyz = sl2i_malloc_array(3 * nv_in, sizeof(double));
    int64_t *tri = sl2i_malloc_array(3 * nf, sizeof(int64_t));
    double *lam = sl2i_malloc_array(count, sizeof(double));
    double *res = sl2i_malloc_array(count, sizeof(double));
    double *phi = sl2i_malloc_array(n * count, sizeof(double));
    uint64_t *tin = sl2i_malloc_array(nf ? nf : 1, sizeof(uint64_t));
    if (!xyz || !tri || !lam || !res || !phi || !tin) {
        st = SL2_ENOMEM_ERR(err, "a spectrum");
        goto done;
    }
    const unsigned char *p = b + hsize;
    for (uint64_t i = 0; i < 3 * nv_in; i++, p += 8) {
        xyz[i] = sl2i_get_lef64(p);
    }
    for (uint64_t i = 0; i < 3 * nf; i++, p += 8) {
        tri[i] = (int64_t)sl2i_get_le64(p);
    }
    for (uint64_t i = 0; i < nf; i++) {
        if (version == 1) {
            tin[i] = i;
        } else {
            tin[i] = sl2i_get_le64(p);
            p += 8;
        }
    }
    for (uint64_t i = 0; i < count; i++, p += 8) {
        lam[i] = sl2i_get_lef64(p);
    }
    for (uint64_t i = 0; i < count; i++, p += 8) {
        res[i] = sl2i_get_lef64(p);
    }
    for (uint64_t i = 0; i < n * count; i++, p += 8) {
        phi[i] = sl2i_get_lef64(p);
    }
    st = sl2_mesh_from_arrays(nv_in, xyz, nf, tri, NULL, mout, err);
    if (st != SL2_OK) {
        goto done;
    }
    if (sl2_mesh_vertex_count(*mout) != n) {
        st = SL2_ERR(err, SL2_EFORMAT, name, "%s is corrupt: its mesh has %zu vertices but its eigenvectors %llu rows", name, sl2_mesh_vertex_count(*mout), (unsigned long long)n);
        goto done;
    }
    if ((st = sl2i_mesh_set_input_numbering(*mout, (size_t)nf_in, (size_t)nt_in, tin, "spectrum", name, err)) !=
        SL2_OK) {
        goto done;
    }
    for (uint64_t i = 0; i < n * count; i++) {
        if (!isfinite(phi[i])) {
            st = SL2_ERR(err, SL2_EFORMAT, name,
                         "%s is corrupt: eigenvector %llu is not finite at vertex %llu; recompute it with `specl2 eigen`",
                         name, (unsigned long long)(i / n), (unsigned long long)(i % n));
            goto done;
        }
    }
    st = sl2_eigen_from_arrays(n, count, lam, phi, res, eout, err);
    if (st == SL2_OK) {
        (*eout)->lumped = (sl2i_get_le32(b + 12) & 1u) != 0;
    }
done:
    if (st != SL2_OK) {
        sl2_mesh_destroy(*mout);
        *mout = NULL;
        sl2_eigen_destroy(*eout);
        *eout = NULL;
    }
    sl2i_free(xyz);
    sl2i_free(tri);
    sl2i_free(lam);
    sl2i_free(res);
    sl2i_free(phi);
    sl2i_free(tin);
    return st;
}

sl2_status
sl2_spectrum_write(const char *path, const sl2_mesh *m, const sl2_eigen *e, bool lumped,
                   sl2_error *err)
{
    if (!path) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_spectrum_write: NULL path");
    }
    void *buf;
    size_t size;
    sl2_status st = sl2_spectrum_pack(m, e, lumped, &buf, &size, err);
    if (st != SL2_OK) {
        return st;
    }
    /* write to a temporary name and rename, so a crash never leaves half a
     * file; but a path that exists as anything other than a plain regular
     * file (a symlink such as /dev/stdout, a device, a FIFO) is written in
     * place: renaming over it would replace it */
    struct stat sb;
    bool special = lstat(path, &sb) == 0 && !S_ISREG(sb.st_mode);
    char tmp[4096];
    snprintf(tmp, sizeof(tmp), "%s.tmp%ld", path, (long)getpid());
    if (special) {
        snprintf(tmp, sizeof(tmp), "%s", path);
    }
    FILE *f = fopen(tmp, "wb");
    if (!f) {
        int e2 = errno;
        sl2i_free(buf);
        st = SL2_ERR(err, SL2_EIO, path, "cannot create %s: %s", path, strerror(e2));
        if (err) {
            err->detail = e2;
        }
        return st;
    }
    size_t w = fwrite(buf, 1, size, f);
    int close_rc = fclose(f);
    sl2i_free(buf);
    if (w != size || close_rc != 0) {
        int e2 = errno;
        if (!special) {
            remove(tmp);
        }
        return SL2_ERR(err, SL2_EIO, path, "cannot write %s: %s", path, strerror(e2));
    }
    if (!special && rename(tmp, path) != 0) {
        int e2 = errno;
        remove(tmp);
        return SL2_ERR(err, SL2_EIO, path, "cannot rename %s to %s: %s", tmp, path, strerror(e2));
    }
    return SL2_OK;
}

sl2_status
sl2_spectrum_read(const char *path, sl2_mesh **m, sl2_eigen **e, sl2_error *err)
{
    *m = NULL;
    *e = NULL;
    FILE *f = fopen(path, "rb");
    if (!f) {
        int e2 = errno;
        sl2_status st = SL2_ERR(err, SL2_EIO, path, "cannot open %s: %s", path, strerror(e2));
        if (err) {
            err->detail = e2;
        }
        return st;
    }
    size_t cap = 1 << 20, len = 0, r;
    unsigned char *buf = sl2i_malloc(cap);
    while (buf && (r = fread(buf + len, 1, cap - len, f)) > 0) {
        len += r;
        if (len == cap) {
            unsigned char *nb = sl2i_realloc(buf, cap * 2);
            if (!nb) {
                sl2i_free(buf);
                buf = NULL;
                break;
            }
            buf = nb;
            cap *= 2;
        }
    }
    int rerr = ferror(f);
    fclose(f);
    if (!buf) {
        return SL2_ENOMEM_ERR(err, "the spectrum file");
    }
    if (rerr) {
        sl2i_free(buf);
        return SL2_ERR(err, SL2_EIO, path, "cannot read %s", path);
    }
    sl2_status st = sl2_spectrum_unpack(buf, len, path, m, e, err);
    sl2i_free(buf);
    return st;
}
