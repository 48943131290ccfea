/* sl2/mesh.h: stage 0 of the pipeline, validated triangle meshes.
 *
 * mesh -> operator -> eigen -> embed -> match
 *
 * A sl2_mesh is a connected triangle surface read from a file or a buffer
 * (OFF, OBJ, PLY ascii/binary, STL ascii/binary, GIfTI .gii/.gii.gz,
 * FreeSurfer binary surfaces, legacy VTK polydata; the format is sniffed
 * from the content, never from the file name) or built from arrays.
 * Coordinates are kept as double. Polygons are fan-triangulated.
 *
 * Vertex numbering. The file's vertices are the "input" vertices. Vertices
 * that no face uses (and, with largest_component, vertices of dropped
 * components) are removed, so the mesh has vertex_count() <= input_vertex_count()
 * "compact" vertices. Every per-vertex output of specl2 is reported indexed
 * like the input file: use sl2_mesh_input_index() / sl2_mesh_compact_index()
 * to translate.
 *
 * Validation (errors, SL2_EMESH unless noted): non-finite coordinates,
 * out-of-range or negative indices, faces with a repeated vertex, zero-area
 * faces, duplicate faces, no faces, more than one connected component
 * (unless opts.largest_component), counts over opts limits (SL2_ELIMIT).
 * Tolerated with a warning: unreferenced vertices, non-manifold edges,
 * inconsistent face orientation, boundaries (Neumann boundary condition).
 *
 * Ownership: sl2_mesh objects are immutable once built and may be read
 * from any number of threads at once. Destroy with sl2_mesh_destroy().
 */
#ifndef SL2_MESH_H
#define SL2_MESH_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#include "sl2/error.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sl2_mesh sl2_mesh;

typedef struct sl2_mesh_opts {
    size_t max_vertices;    /* input vertices allowed; default SL2_DEFAULT_MAX_VERTICES */
    size_t max_faces;       /* triangles allowed after fan triangulation; default SL2_DEFAULT_MAX_FACES */
    bool largest_component; /* keep the largest component instead of failing; default false */
    bool drop_degenerate;   /* drop faces with a repeated vertex or zero area, and repeats of an
                               earlier face, with a warning, instead of failing; default false */
} sl2_mesh_opts;

/* 5 million vertices is ~4 GB of eigen-system at k = 100; beyond that a
 * single surface should be decimated first. Faces: twice that, as for any
 * closed triangle mesh (F = 2V - 4 + 4g). */
#define SL2_DEFAULT_MAX_VERTICES ((size_t)5000000)
#define SL2_DEFAULT_MAX_FACES ((size_t)10000000)

/* Set *opts to the defaults above. */
void sl2_mesh_opts_init(sl2_mesh_opts *opts);

/* Read and validate a mesh file. opts may be NULL for the defaults.
 * On success *out is a new mesh (caller destroys). Errors: SL2_EIO (cannot
 * open/read; err->detail = errno), SL2_EFORMAT (err->where = "file:line" or
 * "file: byte N"), SL2_EMESH (err->where = "face N" / "vertex N", numbered
 * as in the file, 0-based), SL2_ELIMIT, SL2_ENOMEM. */
sl2_status sl2_mesh_read(const char *path, const sl2_mesh_opts *opts, sl2_mesh **out,
                         sl2_error *err);

/* The same from a buffer in memory. `name` is used in messages ("<upload>"). */
sl2_status sl2_mesh_read_buffer(const void *data, size_t size, const char *name,
                                const sl2_mesh_opts *opts, sl2_mesh **out, sl2_error *err);

/* Per-vertex data from a GIfTI file (.shape.gii, .func.gii, .label.gii) or
 * a FreeSurfer curvature-format file (lh.curv, lh.sulc, lh.thickness),
 * gzip-compressed or not; the content decides, not the name. GIfTI: the
 * first data array that holds one value per vertex (1-D, or n x 1), of any
 * float or integer type; label files give their label keys. FreeSurfer: its
 * float32 values. As doubles, in the file's vertex order. *values is new (free() it), *count its length; checking
 * the count against a mesh is the caller's. max_values: at most this many
 * values (0: SL2_DEFAULT_MAX_VERTICES). Errors: SL2_EIO (cannot read path),
 * SL2_EFORMAT (neither format, a surface rather than data, no such array,
 * external data files, a header that claims more than the file holds),
 * SL2_ELIMIT, SL2_ENOMEM. */
sl2_status sl2_vertex_data_read(const char *path, size_t max_values, double **values,
                                size_t *count, sl2_error *err);
sl2_status sl2_vertex_data_read_buffer(const void *data, size_t size, const char *name,
                                       size_t max_values, double **values, size_t *count,
                                       sl2_error *err);
/* Whether the first bytes of a file (any number; a few hundred suffice) are
 * ones sl2_vertex_data_read takes for its own: gzip, XML (GIfTI) or the
 * FreeSurfer curvature magic. A caller that also reads text files sends
 * these here and parses the rest itself. */
bool sl2_vertex_data_sniff(const void *data, size_t size);

/* Write count per-vertex values as a GIfTI file (GZipBase64Binary, one
 * data array): scalars as NIFTI_INTENT_SHAPE float32 (a .shape.gii or
 * .func.gii), or, with labels, integers as NIFTI_INTENT_LABEL int32 with a
 * label table of the keys present (a .label.gii; 0 is "unlabelled").
 * Errors: SL2_EINVAL (a label that is not an integer), SL2_EIO (err->detail
 * = errno when known; the file is written whole or the error says so), SL2_ELIMIT,
 * SL2_ENOMEM. */
sl2_status sl2_vertex_data_write(const char *path, const double *values, size_t count,
                                 bool labels, sl2_error *err);

/* Build and validate a mesh from arrays: nv vertices (xyz, 3*nv doubles) and
 * nf triangles (tri, 3*nf indices into the nv vertices; int64 so that
 * negative or huge values from callers can be reported, not truncated). */
sl2_status sl2_mesh_from_arrays(size_t nv, const double *xyz, size_t nf, const int64_t *tri,
                                const sl2_mesh_opts *opts, sl2_mesh **out, sl2_error *err);

/* NULL: no-op. */
void sl2_mesh_destroy(sl2_mesh *m);

/* ---- queries (cannot fail on a valid mesh) ---- */

size_t sl2_mesh_vertex_count(const sl2_mesh *m);       /* compact vertices */
size_t sl2_mesh_face_count(const sl2_mesh *m);         /* triangles */
size_t sl2_mesh_input_vertex_count(const sl2_mesh *m); /* vertices in the file */
size_t sl2_mesh_input_face_count(const sl2_mesh *m);   /* faces (polygons) in the file */

/* Borrowed, valid until the mesh is destroyed. positions: 3*vertex_count()
 * doubles in the file's units; faces: 3*face_count() compact indices,
 * orientation as in the file. */
const double *sl2_mesh_positions(const sl2_mesh *m);
const int32_t *sl2_mesh_faces(const sl2_mesh *m);

/* Input index of compact vertex c. */
size_t sl2_mesh_input_index(const sl2_mesh *m, size_t c);
/* Compact index of input vertex i, or -1 when it was dropped. */
int64_t sl2_mesh_compact_index(const sl2_mesh *m, size_t i);
/* Number of triangle t in the input's fan-triangulated face list (equal to
 * the file's face number for a triangle mesh when nothing was dropped). */
size_t sl2_mesh_triangle_input_index(const sl2_mesh *m, size_t t);

double sl2_mesh_area(const sl2_mesh *m);          /* total area, file units squared */
size_t sl2_mesh_components(const sl2_mesh *m);    /* components in the file (before largest_component) */
size_t sl2_mesh_boundary_edges(const sl2_mesh *m);
size_t sl2_mesh_boundary_loops(const sl2_mesh *m);
size_t sl2_mesh_nonmanifold_edges(const sl2_mesh *m);
size_t sl2_mesh_edge_count(const sl2_mesh *m);
/* Genus from the Euler characteristic: g = (2 - V + E - F - b) / 2, where b
 * counts boundary loops. Only meaningful for manifold orientable surfaces;
 * -1 when the mesh is non-manifold or non-orientable. */
int sl2_mesh_genus(const sl2_mesh *m);
bool sl2_mesh_orientable(const sl2_mesh *m);
/* "off", "obj", "ply", "stl", "gifti", "freesurfer", "vtk", or "arrays". */
const char *sl2_mesh_format(const sl2_mesh *m);

/* Warnings found while validating, in order; borrowed strings. */
size_t sl2_mesh_warning_count(const sl2_mesh *m);
const char *sl2_mesh_warning(const sl2_mesh *m, size_t i);

#ifdef __cplusplus
}
#endif

#endif /* SL2_MESH_H */
