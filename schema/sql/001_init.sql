-- schema/sql/001_init.sql: shapes, their eigen-systems, cached distances, tokens.
-- Applied by specl2d at startup when PRAGMA user_version < 1 (server/db.c);
-- each file runs in one transaction and then sets user_version to its number.

-- One row per distinct surface. id = hex SHA-256 of the canonical mesh
-- (vertex and face counts, compact positions as little-endian doubles,
-- faces as little-endian int32; server/pipeline.c), so the same surface
-- uploaded twice, in any file format, is one shape.
CREATE TABLE shapes (
    id             TEXT PRIMARY KEY,
    name           TEXT NOT NULL DEFAULT '',
    label          TEXT NOT NULL DEFAULT '',
    format         TEXT NOT NULL,            -- format the upload was read as (off, ply, ...)
    input_vertices INTEGER NOT NULL,         -- vertices in the uploaded file
    vertices       INTEGER NOT NULL,         -- vertices used by faces (the spectrum's n)
    faces          INTEGER NOT NULL,         -- triangles after fan triangulation
    area           REAL NOT NULL,            -- file units squared
    mesh           BLOB NOT NULL,            -- canonical mesh (pipeline_mesh_pack, version 1)
    status         TEXT NOT NULL DEFAULT 'queued'
                   CHECK (status IN ('queued', 'computing', 'ready', 'failed')),
    error_code     TEXT,                     -- when failed: sl2_status_name()
    error_message  TEXT,
    created        REAL NOT NULL,            -- unix seconds
    updated        REAL NOT NULL
);
CREATE INDEX shapes_by_status ON shapes (status, created);
CREATE INDEX shapes_by_label ON shapes (label, status);

-- The eigen-system of a ready shape: the spectrum file of sl2/store.h
-- (mesh + eigenvalues + eigenvectors) as one BLOB, with the solver
-- parameters that produced it.
CREATE TABLE eigen (
    shape_id       TEXT PRIMARY KEY REFERENCES shapes (id) ON DELETE CASCADE,
    format_version INTEGER NOT NULL,         -- SL2_SPECTRUM_VERSION of the blob
    k              INTEGER NOT NULL,         -- eigenpairs asked beyond lambda_0
    count          INTEGER NOT NULL,         -- eigenpairs held (>= k + 1)
    sigma          REAL NOT NULL,
    tol            REAL NOT NULL,
    lumped         INTEGER NOT NULL,         -- 1: lumped mass matrix
    max_residual   REAL NOT NULL,
    solve_s        REAL NOT NULL,            -- wall time of the solve
    eigenvalues    BLOB NOT NULL,            -- count little-endian doubles
    spectrum       BLOB NOT NULL,            -- sl2_spectrum_pack()
    created        REAL NOT NULL
);

-- Cached spectral l2-distances, per ordered pair and parameters. version is
-- DISTANCE_VERSION (server/specl2d.h): bumped when the numbers change.
CREATE TABLE distances (
    a            TEXT NOT NULL REFERENCES shapes (id) ON DELETE CASCADE,
    b            TEXT NOT NULL REFERENCES shapes (id) ON DELETE CASCADE,
    n            INTEGER NOT NULL,
    n0           INTEGER NOT NULL,
    method       TEXT NOT NULL,              -- 'fbs' or 'exhaustive'
    version      INTEGER NOT NULL,
    distance     REAL NOT NULL,
    ab           REAL NOT NULL,
    ba           REAL NOT NULL,
    signs        INTEGER NOT NULL,           -- bit i: eigenfunction i+1 of b negated (uint64 as int64)
    sign_vectors INTEGER NOT NULL,
    search_s     REAL NOT NULL,
    created      REAL NOT NULL,
    PRIMARY KEY (a, b, n, n0, method, version)
) WITHOUT ROWID;
CREATE INDEX distances_by_b ON distances (b);

-- API tokens. Never stored in clear: `hash` is SHA-256 of the whole token
-- text, `id` the public part of the token used to find the row; the hash is
-- then compared in constant time.
CREATE TABLE tokens (
    id       TEXT PRIMARY KEY,
    hash     BLOB NOT NULL,
    scope    TEXT NOT NULL CHECK (scope IN ('read', 'write', 'admin')),
    created  REAL NOT NULL
);
