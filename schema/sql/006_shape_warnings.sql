-- schema/sql/006_shape_warnings.sql: what the reader reported about a mesh
-- it accepted (boundaries, dropped unreferenced vertices, the largest
-- component kept, non-manifold edges, ...), as a JSON array of strings, so
-- that GET /v1/shapes/{id} shows them, not only the upload's answer.
-- Shapes stored before this version have NULL (not known).
ALTER TABLE shapes ADD COLUMN warnings TEXT;
