/* sl2/store.h: the spectrum file, a mesh with its eigen-system.
 *
 * `specl2 eigen -o FILE` writes it, `specl2 distance/map` and the daemon's
 * SQLite cache read it back. Format version 2, all little-endian:
 *
 *   offset  size           field
 *   0       8              magic "SL2SPEC\0"
 *   8       4   u32        format version (2)
 *   12      4   u32        flags: bit 0 lumped mass, bit 1 triangles were
 *                          dropped (the largest component kept)
 *   16      8   u64        nv_in   input vertices (as in the source file)
 *   24      8   u64        nf      triangles kept
 *   32      8   u64        n       compact vertices (rows of phi)
 *   40      8   u64        count   eigenpairs
 *   48      8   u64        nt_in   triangles of the fan-triangulated input
 *   56      8   u64        nf_in   faces (polygons) of the input
 *   64      8*3*nv_in f64  input vertex positions (file units)
 *   ..      8*3*nf  i64    triangles, input vertex indices
 *   ..      8*nf    u64    each triangle's number in the input, increasing
 *                          (what maps to this surface print)
 *   ..      8*count f64    eigenvalues, ascending (unit-area surface)
 *   ..      8*count f64    residuals
 *   ..      8*n*count f64  eigenvectors, column-major (n x count), compact
 *                          vertex order, B-orthonormal on the unit-area surface
 *
 * Version 1 (read as well) had a 48-byte header without nt_in and nf_in
 * and no input triangle numbers: its triangles are numbered 0..nf-1.
 *
 * Reading rebuilds and re-validates the mesh from the stored input
 * vertices and triangles, so the compact numbering is identical, checks
 * every size against the bytes present before allocating, and refuses
 * non-finite eigenvectors.
 */
#ifndef SL2_STORE_H
#define SL2_STORE_H

#include <stddef.h>
#include <stdbool.h>

#include "sl2/error.h"
#include "sl2/mesh.h"
#include "sl2/eigen.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SL2_SPECTRUM_MAGIC "SL2SPEC"
#define SL2_SPECTRUM_VERSION 2u

/* Serialise to a new buffer (*data, caller frees with free()). */
sl2_status sl2_spectrum_pack(const sl2_mesh *m, const sl2_eigen *e, bool lumped, void **data,
                             size_t *size, sl2_error *err);
/* Parse a buffer; *m and *e are new on success. Errors: SL2_EFORMAT
 * (bad magic, version, truncated), SL2_EMESH, SL2_ENOMEM. */
sl2_status sl2_spectrum_unpack(const void *data, size_t size, const char *name, sl2_mesh **m,
                               sl2_eigen **e, sl2_error *err);

sl2_status sl2_spectrum_write(const char *path, const sl2_mesh *m, const sl2_eigen *e,
                              bool lumped, sl2_error *err);
sl2_status sl2_spectrum_read(const char *path, sl2_mesh **m, sl2_eigen **e, sl2_error *err);

/* true when the bytes start with the spectrum magic. */
bool sl2_spectrum_sniff(const void *data, size_t size);

#ifdef __cplusplus
}
#endif

#endif
