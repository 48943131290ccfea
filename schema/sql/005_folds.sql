-- schema/sql/005_folds.sql: the coarse part of each shape's fold.
-- /v1/nearest bounds every candidate from below by its folded (sign-free)
-- bound first (sl2/match.h). Folding a candidate needs its eigen-system
-- unpacked, embedded and folded: 30-50 ms for 5k vertices, against 1-4 ms
-- for the bound itself, and most of a query's time on a collection larger
-- than the shape cache. This table keeps what the first bound levels read
-- (sl2_fold_pack: cluster levels 0..depth, the box tree down to `leaf`
-- triangles), written with the eigen-system and by a background pass over
-- older shapes, so that a query reads it instead. Rows belong to the
-- current eigen row: replacing an eigen-system deletes its folds.
CREATE TABLE folds (
    shape_id  TEXT NOT NULL REFERENCES eigen (shape_id) ON DELETE CASCADE,
    n         INTEGER NOT NULL,              -- dimensions of the embedding folded
    version   INTEGER NOT NULL,              -- SL2_FOLD_VERSION of the blob
    depth     INTEGER NOT NULL,              -- cluster levels kept: 0 .. depth
    leaf      INTEGER NOT NULL,              -- tree kept down to nodes of <= leaf triangles
    data      BLOB NOT NULL,                 -- sl2_fold_pack()
    created   REAL NOT NULL,
    PRIMARY KEY (shape_id, n)
);
