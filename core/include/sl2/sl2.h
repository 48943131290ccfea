/* sl2/sl2.h: the whole public API of libspecl2, in pipeline order.
 *
 *   mesh.h      read + validate a surface                 sl2_mesh
 *   operator.h  FEM stiffness A and mass B (unit area)    sl2_operator
 *   eigen.h     A x = lambda B x, CHOLMOD + ARPACK        sl2_eigen
 *   store.h     the spectrum file (mesh + eigen-system)
 *   embed.h     w(v) = (phi_i(v)/sqrt(lambda_i))          sl2_embed
 *   match.h     d_n, optimal signs, direct surface maps, folded bounds
 *   surface.h   geodesics, curvature, Chan-Vese, sulci, map quality, PLY
 *   retrieval.h exact k-nearest, classical MDS, retrieval metrics
 *
 * Link: `pkg-config --cflags --libs specl2` (a static library; the
 * installed specl2.pc lists what it needs). Objects are created by the
 * library and freed by their sl2_*_destroy() (or sl2_*_free()); a created
 * object that borrows another says so in its header, and the one it
 * borrows must outlive it. Pointers returned by accessors are borrowed
 * from their object. Accessors (sl2_mesh_vertex_count(), ...) take a valid
 * object: NULL there is a caller bug and is not checked; fallible calls
 * check their arguments and report through sl2_error (sl2/error.h says how
 * to initialise and reuse it).
 */
#ifndef SL2_SL2_H
#define SL2_SL2_H

#define SL2_VERSION_STRING "0.1.0"

#include "sl2/error.h"
#include "sl2/mesh.h"
#include "sl2/operator.h"
#include "sl2/eigen.h"
#include "sl2/store.h"
#include "sl2/embed.h"
#include "sl2/match.h"
#include "sl2/surface.h"
#include "sl2/retrieval.h"

#endif
