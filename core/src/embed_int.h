/* core/src/embed_int.h: the sl2_embed object, private to core. */
#ifndef SL2_EMBED_INT_H
#define SL2_EMBED_INT_H

#include "sl2/embed.h"

struct sl2_embed {
    int dim;          /* n */
    size_t nv, nf;
    double *points;   /* nv x dim, row-major */
    int32_t *faces;   /* 3*nf */
    double *weights;  /* nv, sum 1 */
    double scale;     /* max |coordinate| (1 if all zero); for rounding tolerances */
};

#endif
