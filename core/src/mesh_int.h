/* core/src/mesh_int.h: private to the mesh readers and validation.
 *
 * Readers turn bytes into a "soup": input vertices and fan-triangulated
 * faces, each triangle remembering the polygon (input face) it came from.
 * sl2i_mesh_build() validates a soup and makes the sl2_mesh.
 *
 * Reader contract: never trust a count in a header. Before allocating for
 * a claimed count, check it against opts->max_* (SL2_ELIMIT) and against
 * the bytes left in the buffer (SL2_EFORMAT: "header claims N vertices but
 * the file holds only M bytes"). Grow arrays with sl2i_soup_add_*.
 */
#ifndef SL2_MESH_INT_H
#define SL2_MESH_INT_H

#include "sl2/mesh.h"
#include "util.h"

typedef struct sl2i_soup {
    double *xyz;     /* 3*nv input coordinates */
    size_t nv, cap_v;
    int64_t *tri;    /* 3*nt indices into the input vertices (unchecked) */
    size_t *tri_face; /* nt: input face (polygon) each triangle came from */
    size_t nt, cap_t;
    size_t nfaces;   /* input polygons */
    const char *format; /* static string: "off", "obj", ... */
    const sl2_mesh_opts *opts; /* limits; never NULL inside readers */
} sl2i_soup;

void sl2i_soup_init(sl2i_soup *s, const sl2_mesh_opts *opts, const char *format);
void sl2i_soup_finish(sl2i_soup *s);
/* Reserve room for n more vertices / triangles; ELIMIT past the opts limits. */
sl2_status sl2i_soup_reserve(sl2i_soup *s, size_t more_vertices, size_t more_tris,
                             const char *name, sl2_error *err);
sl2_status sl2i_soup_add_vertex(sl2i_soup *s, double x, double y, double z, const char *name,
                                sl2_error *err);
/* Add one polygon of n >= 3 indices (fan triangulated: (0,i,i+1)); indices
 * are input indices, checked later by validation. n < 3 is SL2_EFORMAT with
 * `where` as given by the caller. */
sl2_status sl2i_soup_add_polygon(sl2i_soup *s, const int64_t *idx, size_t n, const char *name,
                                 const char *where, sl2_error *err);

/* Readers. data/size is the whole file in memory (already gunzipped for
 * anything but GIfTI). `name` is for messages. */
sl2_status sl2i_read_off(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err);
sl2_status sl2i_read_obj(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err);
sl2_status sl2i_read_ply(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err);
sl2_status sl2i_read_stl(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err);
sl2_status sl2i_read_gifti(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err);
/* The first data array of one value per vertex in a GIfTI file, as doubles
 * (sl2_vertex_data_read_buffer without the gzip and sniffing steps). */
sl2_status sl2i_read_gifti_values(const char *data, size_t size, const char *name, size_t max_values,
                                  double **values, size_t *count, sl2_error *err);
sl2_status sl2i_read_freesurfer(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err);
sl2_status sl2i_read_vtk(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err);

/* Sniff the format from the content and run the matching reader. */
sl2_status sl2i_read_any(const char *data, size_t size, const char *name, sl2i_soup *s, sl2_error *err);

/* Validate the soup and build the mesh; the soup is left for the caller to finish. */
sl2_status sl2i_mesh_build(const sl2i_soup *s, const sl2_mesh_opts *opts, sl2_mesh **out,
                           sl2_error *err);

/* Triangles of the mesh's fan-triangulated input (face_count() plus those
 * dropped with the other components). */
size_t sl2i_mesh_input_triangle_count(const sl2_mesh *m);
/* Give a mesh rebuilt from stored arrays (a spectrum file) the numbering of
 * its original input: nf_in input faces, nt_in input triangles, and each
 * kept triangle's input number (strictly increasing, below nt_in: else
 * SL2_EFORMAT naming `name`). format: the mesh's format name (static), or
 * NULL to keep it. */
sl2_status sl2i_mesh_set_input_numbering(sl2_mesh *m, size_t nf_in, size_t nt_in, const uint64_t *tri_input,
                                         const char *format, const char *name, sl2_error *err);

#endif
