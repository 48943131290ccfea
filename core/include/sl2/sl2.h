/* sl2/sl2.h: the whole public API of libspecl2, in pipeline order.
 *
 *   mesh.h      read + validate a surface                 sl2_mesh
 *   operator.h  FEM stiffness A and mass B (unit area)    sl2_operator
 *   eigen.h     A x = lambda B x, CHOLMOD + ARPACK        sl2_eigen
 *   store.h     the spectrum file (mesh + eigen-system)
 *   embed.h     w(v) = (phi_i(v)/sqrt(lambda_i))          sl2_embed
 *   match.h     d_n, optimal signs, direct surface maps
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

#endif
