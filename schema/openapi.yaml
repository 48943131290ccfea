openapi: 3.0.3
info:
  title: specl2d
  version: 0.1.0
  description: |
    The specl2 shape database: upload triangle meshes once, then ask
    spectral l2-distances (Lai, Shi et al.), nearest shapes, direct surface
    maps and whole distance matrices.

    Every error, on every endpoint, is the envelope `Error`:
    400 malformed JSON or parameters (n > k_max, n0 > n, unknown fields or
    query parameters), 401/403 authentication, 404, 405 (with `Allow`),
    409 (a shape not ready or failed, a finished job), 413 (body, mesh or
    job over the limits), 415 (a JSON endpoint's body typed other than application/json, a
    +json type such as application/merge-patch+json, text/plain or a form:
    curl -d sends the form type, and the bytes are parsed as JSON either
    way; so multipart/form-data or application/xml is 415), 422 (a well-formed
    but unusable mesh: the reader's message), 503 (queue full, out of
    memory, stopping; with `Retry-After`), 504 (deadline passed), 500 only
    for bugs and a damaged database (details in the server log under the
    request id). Framing a proxy could split otherwise is refused and the
    connection closed: two differing Content-Length headers or
    Content-Length beside Transfer-Encoding (400 bad_request), a
    Transfer-Encoding other than chunked (501 not_implemented); so is an
    HTTP/1.1 request without Host (400). A query parameter without a value
    (?limit) is 400 where the endpoint takes parameters (/v1/health and
    /metrics ignore theirs). Every answer has Vary: Accept and Cache-Control:
    no-store.

    The one exception is a request that is not valid HTTP/1.1, which
    libmicrohttpd answers before specl2d sees it, with a short HTML body
    and no request id (414, 431, 400 for a malformed header line, chunk
    size or Content-Length, 505). A chunked body over max_body_bytes is
    read to its end and answered 413, unless it goes on past 4 x
    max_body_bytes: then the 413 is sent and the connection closed while
    the client still sends.

    HEAD works wherever GET does (the same status and headers, no body).
    OPTIONS of a known path answers 204 with `Allow` (no token needed);
    the `Allow` of a 405 lists the same methods, HEAD and OPTIONS included.

    An integer field takes any JSON number with an integral value below
    2^53 (10, 10.0 or 1e1), and a fraction is 400 `bad_parameter`.

    An integer in a JSON body past 64 bits is checked by its field like
    any other value (400 `bad_parameter` naming the field and its range;
    a number field such as `cutoff` takes it as a number), not refused as
    bad JSON.

    A query parameter an endpoint does not take is 400 `unknown_parameter`
    (except on /v1/health and /metrics, which ignore them all); one given
    twice (`k=2&k=3`) is 400 `bad_parameter` naming it.

    Answers are JSON unless `Accept` asks for the one other type an
    endpoint offers (text/csv of /v1/map, text/plain of /v1/sulci,
    application/octet-stream of /v1/shapes/{id}/eigen) more than for JSON:
    each takes the q-value of its most specific matching range (its own,
    its major type's wildcard, or `*/*`), and a tie is JSON's. So
    `text/csv`, `text/*` and `*/*, application/json;q=0.5` are CSV, while
    `text/csv;q=0, application/json`, `text/csv, application/json` and
    `*/*` are JSON.

    URLs are routed from their raw bytes: `%00` (a NUL byte) in the path
    is 400 `bad_request`, in a query parameter 400 `bad_parameter` naming
    it; `%2F` is part of a path segment, never a separator (so
    `/v1/shapes%2FID` is 404); other escapes are decoded.

    Authentication: once a token exists (`specl2d token create --db FILE
    --scope read|write|admin`), uploads, renames and relabels (PATCH),
    deletes and jobs need `Authorization: Bearer TOKEN` with scope write or
    admin; reads stay open unless `auth_reads = yes` (then read, write or
    admin). /v1/health is always open. The token is checked when the headers are in, before the
    body is read: a request without one gets 401/403 (not `100 Continue`)
    and need not send its body.
  license:
    name: MIT
servers:
  - url: http://127.0.0.1:8080
tags:
  - name: shapes
  - name: compute
  - name: jobs
  - name: surface
  - name: operations
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: "sl2_<16 hex id>_<64 hex secret>, printed by `specl2d token create`"
  parameters:
    ShapeId:
      name: id
      in: path
      required: true
      description: hex SHA-256 of the canonical mesh (64 lowercase hex digits)
      schema: {type: string, pattern: '^[0-9a-f]{64}$'}
    JobId:
      name: id
      in: path
      required: true
      schema: {type: string, pattern: '^[0-9a-f]{32}$'}
  headers:
    RequestId:
      description: 'the request id, also in every error body and the server log: the X-Request-Id the client sent when it is 1 to 64 characters of A-Z a-z 0-9 . _ : - (a tracer''s id), else one the server makes'
      schema: {type: string}
    RetryAfter:
      description: seconds to wait before retrying (503, 409 not ready)
      schema: {type: integer}
  responses:
    Error:
      description: the error envelope (any 4xx/5xx)
      headers:
        X-Request-Id: {$ref: '#/components/headers/RequestId'}
        Retry-After: {$ref: '#/components/headers/RetryAfter'}
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
  schemas:
    Error:
      type: object
      required: [error]
      additionalProperties: false
      properties:
        error:
          type: object
          required: [code, message, where, request_id]
          additionalProperties: false
          properties:
            code:
              type: string
              description: |
                stable snake_case identifier: bad_request, bad_json,
                unknown_field, unknown_parameter, missing_field,
                bad_parameter, empty_body, bad_format, unauthorized,
                forbidden, not_found, method_not_allowed, shape_not_ready,
                shape_failed, job_finished, job_not_done, too_few_shapes,
                unlabelled, payload_too_large, limit_exceeded,
                job_too_large, unsupported_media_type, mesh_invalid,
                numerical_failure, no_convergence, invalid_argument,
                overloaded, out_of_memory, unavailable, shutting_down,
                deadline_exceeded, not_implemented (501: a
                Transfer-Encoding other than chunked), internal_error. The library's own codes
                pass through as they are (server/errors.c): invalid_argument
                (400), bad_format (400), mesh_invalid (422), limit_exceeded
                (413), numerical_failure (422), no_convergence (422),
                out_of_memory (503); its io_error and internal_error are
                answered 500 internal_error and its canceled 504
                deadline_exceeded (503 shutting_down when the server's
                stop canceled it).
            message: {type: string, description: one sentence for a person}
            where: {type: string, description: 'the place: "body:12", "face 7", a field or parameter; "" if none'}
            request_id: {type: string}
    ShapeStatus:
      type: string
      enum: [queued, computing, ready, failed]
    Shape:
      type: object
      required: [id, name, label, format, input_vertices, vertices, faces, area, status, created, updated]
      properties:
        id: {type: string}
        name: {type: string}
        label: {type: string}
        format: {type: string, description: 'format the first upload of this surface was read as: off, obj, ply, stl, gifti, freesurfer, vtk (a later upload of the same surface in another format is the same shape and keeps it)'}
        input_vertices: {type: integer, description: vertices in the uploaded file}
        vertices: {type: integer, description: vertices used by faces}
        faces: {type: integer, description: triangles after fan triangulation}
        area: {type: number, description: file units squared}
        status: {$ref: '#/components/schemas/ShapeStatus'}
        error:
          type: object
          description: when failed
          properties:
            code: {type: string}
            message: {type: string}
        k: {type: integer, description: eigenpairs computed beyond lambda_0 (when ready)}
        count: {type: integer, description: 'eigenpairs held, at least k + 1 (when ready)'}
        eigenvalues: {type: array, items: {type: number}, description: 'ascending, of the unit-area surface (when ready)'}
        max_residual: {type: number}
        solve_s: {type: number}
        created: {type: number, description: unix seconds}
        updated: {type: number}
        mesh_warnings:
          type: array
          items: {type: string}
          description: 'what the reader reported when it accepted the mesh (boundaries and Neumann conditions, dropped unreferenced vertices, the largest component kept, non-manifold edges, ...); absent for shapes stored before schema 6'
        warnings:
          type: array
          items: {type: string}
          description: 'only in the 200 answer of an upload of a surface already stored: where this upload differs from the stored record, which keeps its first upload''s vertex numbering (so maps, labels and exports follow that file), name and label'
    Upload:
      type: object
      required: [id, status]
      properties:
        id: {type: string}
        status: {type: string, enum: [queued]}
        name: {type: string}
        label: {type: string}
        warnings: {type: array, items: {type: string}, description: "the reader's warnings (boundaries, orientation, ...)"}
    DistanceRequest:
      type: object
      required: [a, b]
      additionalProperties: false
      properties:
        a: {type: string, description: shape id}
        b: {type: string, description: shape id; the signs apply to its eigenfunctions}
        n: {type: integer, minimum: 1, maximum: 64, default: 20, description: 'embedding dimension, 1 <= n <= min(k_max, max_n) and the eigenpairs both shapes hold; method exhaustive needs n <= 16'}
        n0: {type: integer, minimum: 1, maximum: 16, default: 4, description: 'FBS band width, 1 <= n0 <= min(n, 16); with method exhaustive it is checked, then ignored (the band is all n)'}
        method: {type: string, enum: [fbs, exhaustive], default: fbs, description: 'exhaustive tries all 2^n sign vectors: n <= 16'}
        cutoff: {type: number, nullable: true, default: null, minimum: 0, description: 'a distance, so >= 0 (a negative one is 400 bad_parameter); decide against this value: a result <= cutoff is the same answer as without it; one proven above it ends the search early and answers `above_cutoff: true` with `distance` a certified lower bound (> cutoff) and `signs`, `ab`, `ba` null; such a bound is never cached. A cached value is answered exact, with its signs, `ab` and `ba`, and `above_cutoff: true` when it exceeds the cutoff.'}
    Distance:
      type: object
      required: [a, b, n, n0, method, distance, signs, ab, ba, cached, timings]
      properties:
        a: {type: string}
        b: {type: string}
        n: {type: integer}
        n0: {type: integer}
        method: {type: string}
        distance: {type: number, description: 'd_n = max(ab, ba) at the best signs; the same bits as `specl2 distance`; with `above_cutoff` a certified lower bound'}
        signs: {type: array, nullable: true, items: {type: integer, enum: [1, -1]}, description: 'for eigenfunctions 1..n of b; null with `above_cutoff`'}
        ab: {type: number, nullable: true}
        ba: {type: number, nullable: true}
        cached: {type: boolean}
        cutoff: {type: number, description: 'the request''s cutoff (only when one was given)'}
        above_cutoff: {type: boolean, description: 'only when a cutoff was given: true when the result exceeds it: the search stopped there (distance is then a lower bound, signs/ab/ba null), or a cached exact value is above it'}
        sign_vectors: {type: integer}
        timings:
          type: object
          description: 'this request''s: a cached answer''s load_s, build_s and search_s are 0, and computed_search_s is the search time of the request that computed the value'
          properties:
            load_s: {type: number}
            build_s: {type: number}
            search_s: {type: number}
            total_s: {type: number}
            computed_search_s: {type: number, description: 'cached answers only'}
    NearestRequest:
      type: object
      required: [shape]
      additionalProperties: false
      properties:
        shape: {type: string}
        k: {type: integer, minimum: 1, default: 5, description: 'results, 1 <= k <= max_results (configuration, default 100)'}
        n: {type: integer, minimum: 1, maximum: 64, default: 20, description: 'as in DistanceRequest: <= min(k_max, max_n); exhaustive: <= 16'}
        n0: {type: integer, minimum: 1, maximum: 16, default: 4, description: 'as in DistanceRequest: <= min(n, 16); ignored (after the check) with method exhaustive'}
        method: {type: string, enum: [fbs, exhaustive], default: fbs}
        label: {type: string, description: only shapes with this label}
        prune:
          type: boolean
          default: true
          description: prune with lower bounds (false computes every distance not cached; same answer)
    Nearest:
      type: object
      required: [query, results]
      properties:
        query: {type: string, description: id of the query shape (of the canonical mesh for a mesh body)}
        stored: {type: boolean, description: whether the query is a stored shape}
        n: {type: integer}
        n0: {type: integer}
        method: {type: string}
        candidates: {type: integer, description: 'shapes ranked (ready, label filter applied, query left out, holding at least n eigenfunctions)'}
        too_small: {type: integer, description: 'ready shapes (label filter applied, query left out) that hold fewer than n eigenfunctions beyond lambda_0 and so have no d_n: left out of the ranking (a mesh of V vertices keeps min(k_max, V - 2)); ask with a smaller n to rank them'}
        computed: {type: integer, description: full distances (the ranked quantity) computed by this request; the others came from the cache or were ruled out by a bound}
        cut: {type: integer, description: 'of `computed`, the calls that stopped at the cutoff (the current k-th best value): the search proved the value above it, so the candidate is out of the top k, and only a lower bound was computed (never cached)'}
        bounds_computed: {type: integer, description: 'lower bounds (folded bounds and exhaustive d_m; see bound_levels) computed by this request'}
        bounds_cut: {type: integer, description: 'of `bounds_computed`, the calls that stopped at the cutoff (a bound proven above the k-th best value rules the candidate out)'}
        bounds_ahead: {type: integer, description: 'of `bounds_computed`, the "fold 10/1" bounds that a second thread computed ahead of the staged search (nearest_threads >= 2); the same values and decisions as computed in turn'}
        stored_folds: {type: integer, description: 'of `bounds_computed`, the folded bounds (levels "fold 6/32" and "fold 8/8") read from the coarse folds stored in the database (config fold_store_n) instead of loading and folding the candidate; the same values either way'}
        bound_n:
          type: array
          items: {type: integer}
          description: the dimensions m of the exhaustive d_m bounds used (m < n, at most nearest_bound_max_n)
        bound_levels:
          type: array
          description: 'every bound level in the order the search tries them for a candidate, with the calls this request made of it: "fold D/L" (the sign-free folded bound at n, vertex clusters of depth D against groups of L triangles; nearest_fold_bounds), then "d_M" (the exhaustive d_M)'
          items:
            type: object
            properties:
              bound: {type: string}
              calls: {type: integer}
        pruned: {type: boolean, description: whether lower bounds were used (the request's prune)}
        results:
          type: array
          description: ascending distance (ties by id); the query itself is left out
          items:
            type: object
            required: [id, name, label, distance]
            properties:
              id: {type: string}
              name: {type: string}
              label: {type: string}
              distance: {type: number}
        timings:
          type: object
          properties:
            eigen_s: {type: number}
            bounds_s: {type: number, description: wall time computing bounds}
            distances_s: {type: number, description: wall time computing full distances}
            total_s: {type: number}
    MapRequest:
      type: object
      required: [source, target]
      additionalProperties: false
      properties:
        source: {type: string}
        target: {type: string}
        n: {type: integer, minimum: 1, maximum: 64, default: 30, description: 'as in DistanceRequest: <= min(k_max, max_n) and both shapes'' eigenpairs; exhaustive: <= 16'}
        n0: {type: integer, minimum: 1, maximum: 16, default: 4, description: 'as in DistanceRequest: <= min(n, 16); ignored (after the check) with method exhaustive'}
        method: {type: string, enum: [fbs, exhaustive], default: fbs}
    Map:
      type: object
      description: |
        For every vertex of the source that a face uses (vertices indexed as
        in the uploaded file; unused vertices are left out here and get an
        empty CSV row), the nearest point of the target's embedded surface
        with the minimising signs: its triangle (index in the target's
        triangle list after fan triangulation), barycentric weights w0, w1,
        w2 for the triangle's vertices in order, and the nearest target
        vertex (file numbering). Columns as parallel arrays.
      properties:
        source: {type: string}
        target: {type: string}
        n: {type: integer}
        n0: {type: integer}
        method: {type: string}
        distance: {type: number}
        signs: {type: array, items: {type: integer}}
        map:
          type: object
          properties:
            vertex: {type: array, items: {type: integer}}
            triangle: {type: array, items: {type: integer}}
            w0: {type: array, items: {type: number}}
            w1: {type: array, items: {type: number}}
            w2: {type: array, items: {type: number}}
            nearest_vertex: {type: array, items: {type: integer}}
    SulciRequest:
      type: object
      required: [template, labels, target]
      additionalProperties: false
      description: |
        The options of `specl2 sulci` (same defaults). Sulcal regions of the
        target: Chan-Vese segmentation (paper eq. 5.1) of its mean
        curvature, connected components of at least min_region of the area;
        each region takes the template label that covers most of its area in
        the optimal embedding of d_n (at least min_overlap, else 0).
      properties:
        template: {type: string, description: shape id of the labelled template}
        labels:
          type: array
          description: |
            one non-negative integer per vertex of the template, in the
            uploaded file's vertex order (0 = no label); the length must be
            the template's input_vertices (400 naming both counts otherwise),
            with at least one label > 0 (all 0 is 400: no region to transfer)
          items: {type: integer, minimum: 0, maximum: 2147483647}
        target: {type: string, description: shape id to label}
        n: {type: integer, minimum: 1, default: 20, description: 'embedding dimension, <= k_max, max_n and both shapes'' eigenpairs'}
        n0: {type: integer, minimum: 1, maximum: 16, default: 4, description: 'FBS band width, <= n'}
        mu: {type: number, exclusiveMinimum: true, minimum: 0, default: 100, description: 'Chan-Vese data weight (unit-area surface, standardised image)'}
        min_region: {type: number, minimum: 0, maximum: 1, default: 0.001, description: 'smallest target region kept, as a fraction of the area'}
        min_overlap: {type: number, minimum: 0, maximum: 1, default: 0.1, description: smallest covered fraction of a region for its label}
        per_vertex: {type: boolean, default: false, description: each sulcal vertex takes its own mapped label instead of the region vote}
    Sulci:
      type: object
      required: [template, target, n, n0, distance, signs, regions, labelled, labels, timings]
      properties:
        template: {type: string}
        target: {type: string}
        n: {type: integer}
        n0: {type: integer}
        distance: {type: number, description: 'd_n(template, target) of the optimal embedding used'}
        signs: {type: array, items: {type: integer}, description: '+1/-1 for eigenfunctions 1..n of the target'}
        regions: {type: integer, description: sulcal regions found on the target}
        labelled: {type: integer, description: regions that received a template label}
        labels: {type: array, items: {type: integer}, description: 'one per target vertex in file order, 0 = none (a vertex no face uses: 0)'}
        timings:
          type: object
          properties:
            embed_s: {type: number}
            segment_s: {type: number}
            search_s: {type: number}
            map_s: {type: number}
            total_s: {type: number}
    ExportRequest:
      type: object
      required: [color]
      additionalProperties: false
      description: |
        color positions, curvature or eigenfunction:K as in GET; labels
        (with labels: one non-negative integer per vertex in file order,
        distinct colours, 0 grey), scalar (with values: one number or null
        per vertex, blue-white-red when signed, else viridis; null grey) or
        map (with source, n, n0, method: the direct map source -> this
        shape of POST /v1/map; every vertex of this shape takes the mean
        colour of the source vertices that land on it, the source coloured
        by its own bounding-box position; unreached vertices take their
        nearest reached neighbour's colour). A field that the colour does
        not use is a 400.
      properties:
        color: {type: string, description: 'positions | curvature | eigenfunction:K | labels | scalar | map'}
        labels: {type: array, items: {type: integer, minimum: 0}}
        values: {type: array, items: {type: number, nullable: true}}
        source: {type: string, description: shape id (map)}
        n: {type: integer, default: 30, description: map embedding dimension}
        n0: {type: integer, default: 4}
        method: {type: string, enum: [fbs, exhaustive], default: fbs}
    JobRequest:
      type: object
      required: [type]
      additionalProperties: false
      description: exactly one of shapes and label
      properties:
        type: {type: string, enum: [matrix]}
        shapes: {type: array, items: {type: string}, minItems: 2}
        label: {type: string}
        n: {type: integer, minimum: 1, maximum: 64, default: 20, description: 'as in DistanceRequest: <= min(k_max, max_n); exhaustive: <= 16'}
        n0: {type: integer, minimum: 1, maximum: 16, default: 4, description: 'as in DistanceRequest: <= min(n, 16); ignored (after the check) with method exhaustive'}
        method: {type: string, enum: [fbs, exhaustive], default: fbs}
    Job:
      type: object
      required: [id, type, status, progress, params, created]
      properties:
        id: {type: string}
        type: {type: string}
        status: {type: string, enum: [queued, running, done, failed, canceled]}
        progress:
          type: object
          properties:
            done: {type: integer, description: 'pairs done, computed or taken from the distance cache'}
            total: {type: integer, description: 'pairs, m(m-1)/2'}
            elapsed_s: {type: number}
            computed: {type: integer, description: 'pairs this job computed itself (all its runs); the others came from the distance cache'}
            remaining_s: {type: number, nullable: true, description: 'estimate in seconds: the pairs left at the recent rate of the pairs the job computed (cached pairs cost nothing; an exponentially weighted mean over about the last 50, so a restart on a faster build or a quieter machine shows within minutes); null before the first computed pair'}
        params:
          type: object
          description: 'the job as accepted: the shape ids (a label job: its shapes when it was accepted, in upload order) and the search parameters with the defaults filled in'
          required: [shapes, n, n0, method]
          additionalProperties: false
          properties:
            shapes: {type: array, items: {type: string}}
            n: {type: integer}
            n0: {type: integer}
            method: {type: string, enum: [fbs, exhaustive]}
        error:
          type: object
          properties:
            code: {type: string}
            message: {type: string}
        ids: {type: array, items: {type: string}, description: when done}
        matrix:
          type: array
          description: when done; symmetric, zero diagonal, matrix[i][j] = d_n(ids[i], ids[j]) for i < j
          items: {type: array, items: {type: number}}
        created: {type: number}
        finished: {type: number}
paths:
  /v1/health:
    get:
      tags: [operations]
      summary: liveness, schema version, shape counts, queue depth
      description: Query parameters are ignored (probes add cache-busting ones).
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string, enum: [ok, degraded], description: 'degraded while writes to the database fail (see storage); reads are still answered'}
                  version: {type: string}
                  schema_version: {type: integer}
                  shapes:
                    type: object
                    description: shapes stored, by status
                    required: [queued, computing, ready, failed]
                    additionalProperties: false
                    properties:
                      queued: {type: integer}
                      computing: {type: integer}
                      ready: {type: integer}
                      failed: {type: integer}
                  queue_depth: {type: integer}
                  workers: {type: integer}
                  workers_busy: {type: integer}
                  k_max: {type: integer}
                  max_n: {type: integer}
                  folds:
                    type: object
                    description: 'the coarse folds stored for the nearest bounds (config fold_store_n): `stored` shapes have one at n (the background pass folds the others; compare with shapes.ready, less the shapes with fewer than n eigenfunctions, which get none)'
                    properties:
                      n: {type: integer}
                      stored: {type: integer}
                  storage:
                    type: object
                    description: 'writes_ok is false for a few seconds after a write to the database failed (the disk full, the database locked by another process past busy_timeout_ms, read-only, an I/O error) and while a shape or job waits to be put back to the queue; error names the last failure. damaged is true (and stays true until a restart) once SQLite found the database file damaged; damage says so and what to do; answers that read the damaged part are 500'
                    required: [writes_ok]
                    additionalProperties: false
                    properties:
                      writes_ok: {type: boolean}
                      error: {type: string}
                      seconds_ago: {type: number}
                      damaged: {type: boolean}
                      damage: {type: string}
        '503': {$ref: '#/components/responses/Error'}
  /metrics:
    get:
      tags: [operations]
      summary: Prometheus text exposition
      description: query parameters are ignored (scrapers may add cache-busting ones); requests by route, method and status; latency histograms; queue depth; cache hits; shapes stored by status; shapes with a stored fold (specl2d_folds_stored{n}); specl2d_database_damaged (1 once the database file was found damaged); eigen-system counters
      responses:
        '200':
          description: ok
          content:
            text/plain:
              schema: {type: string}
        default: {$ref: '#/components/responses/Error'}
  /v1/shapes:
    post:
      tags: [shapes]
      summary: upload a mesh (any format; sniffed from the bytes)
      security: [{bearer: []}, {}]
      parameters:
        - {name: name, in: query, description: 'at most 256 bytes of UTF-8 without control characters (256 ASCII characters; fewer where a character takes more bytes: maxLength is the bound in characters that follows)', schema: {type: string, maxLength: 256}}
        - {name: label, in: query, description: 'at most 256 bytes of UTF-8 without control characters (256 ASCII characters; fewer where a character takes more bytes: maxLength is the bound in characters that follows)', schema: {type: string, maxLength: 256}}
        - {name: largest_component, in: query, description: 'keep the largest connected component (by vertices) of a mesh with several, instead of answering 422; the shape is that component', schema: {type: string, enum: ['true', 'false'], default: 'false'}}
        - {name: drop_degenerate, in: query, description: 'drop the faces with a repeated vertex or zero area and the repeats of an earlier face, with a warning, instead of answering 422; the other triangles keep their input numbers', schema: {type: string, enum: ['true', 'false'], default: 'false'}}
      requestBody:
        required: true
        description: the mesh file itself, whatever the Content-Type (curl --data-binary sends application/x-www-form-urlencoded)
        content:
          application/octet-stream:
            schema: {type: string, format: binary}
      responses:
        '202':
          description: stored; the eigen-system is computed in the background
          headers:
            Location: {schema: {type: string}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Upload'}
        '200':
          description: 'the same surface (the same vertex positions to the last bit and the same triangles, unused vertices aside) is stored already; its record, with `warnings` where this upload differs from it'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Shape'}
        default: {$ref: '#/components/responses/Error'}
    get:
      tags: [shapes]
      summary: list shapes
      parameters:
        - {name: label, in: query, schema: {type: string}}
        - {name: status, in: query, schema: {$ref: '#/components/schemas/ShapeStatus'}}
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 1000, default: 100}}
        - {name: offset, in: query, description: 'shapes to skip, counted from the cursor when one is given (oldest first; a cursor page stays put when earlier shapes are deleted, an offset moves)', schema: {type: integer, minimum: 0, default: 0}}
        - {name: cursor, in: query, description: next_cursor of the previous page, schema: {type: string}}
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  shapes: {type: array, description: 'each record as GET /v1/shapes/{id} answers it, with k, count, max_residual and solve_s when ready but without the eigenvalues', items: {$ref: '#/components/schemas/Shape'}}
                  count: {type: integer, description: 'items on this page (not the total: follow next_cursor for more)'}
                  next_cursor: {type: string, nullable: true}
        default: {$ref: '#/components/responses/Error'}
  /v1/shapes/{id}:
    parameters: [{$ref: '#/components/parameters/ShapeId'}]
    get:
      tags: [shapes]
      summary: one shape (eigenvalues when ready)
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Shape'}
        default: {$ref: '#/components/responses/Error'}
    patch:
      tags: [shapes]
      summary: rename or relabel a shape (its mesh and everything computed from it stay)
      security: [{bearer: []}, {}]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              minProperties: 1
              properties:
                name: {type: string, maxLength: 256, description: 'at most 256 bytes of UTF-8 without control characters (256 ASCII characters; fewer where a character takes more bytes: maxLength is the bound in characters that follows)'}
                label: {type: string, maxLength: 256, description: 'at most 256 bytes of UTF-8 without control characters (256 ASCII characters; fewer where a character takes more bytes: maxLength is the bound in characters that follows)'}
      responses:
        '200':
          description: the updated record
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Shape'}
        default: {$ref: '#/components/responses/Error'}
    delete:
      tags: [shapes]
      summary: delete a shape with its eigen-system and cached distances
      description: 'An eigen-system being computed for it stops at the solver''s next progress point (within half a second while ARPACK iterates; a factorisation or inertia check runs to its end first). A matrix job that still needs the shape fails with code not_found, naming it (finished jobs keep their matrices).'
      security: [{bearer: []}, {}]
      responses:
        '200':
          description: deleted
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: string}
                  deleted: {type: boolean}
        default: {$ref: '#/components/responses/Error'}
  /v1/shapes/{id}/eigen:
    parameters: [{$ref: '#/components/parameters/ShapeId'}]
    get:
      tags: [shapes]
      summary: the eigen-system
      description: |
        JSON: eigenvalues lambda_0..lambda_k; with vectors=1 also the
        eigenvectors (one array per pair, rows in compact vertex order) and
        vertex_index (the file's index of each row). With
        `Accept: application/octet-stream`: raw little-endian doubles, the
        k+1 eigenvalues then the eigenvectors column-major (n x (k+1)), with
        headers X-Vertices and X-Eigenpairs.
      parameters:
        - {name: k, in: query, schema: {type: integer, minimum: 1}, description: 'default: all held'}
        - {name: vectors, in: query, schema: {type: integer, enum: [0, 1], default: 0}}
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: string}
                  k: {type: integer}
                  vertices: {type: integer}
                  eigenvalues: {type: array, items: {type: number}}
                  vertex_index: {type: array, items: {type: integer}}
                  eigenvectors: {type: array, items: {type: array, items: {type: number}}}
            application/octet-stream:
              schema: {type: string, format: binary}
        default: {$ref: '#/components/responses/Error'}
  /v1/shapes/{id}/spectrum:
    parameters: [{$ref: '#/components/parameters/ShapeId'}]
    get:
      tags: [shapes]
      summary: the spectrum file (sl2/store.h), readable by `specl2 distance` and `specl2 map`
      responses:
        '200':
          description: ok
          content:
            application/octet-stream:
              schema: {type: string, format: binary}
        default: {$ref: '#/components/responses/Error'}
  /v1/distance:
    post:
      tags: [compute]
      summary: spectral l2-distance d_n between two stored shapes (cached)
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/DistanceRequest'}
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Distance'}
        default: {$ref: '#/components/responses/Error'}
  /v1/nearest:
    post:
      tags: [compute]
      summary: the k nearest stored shapes to a stored shape or to a mesh body
      description: |
        A JSON body names a stored shape. Any other body is a mesh file (the
        parameters then come from the query string); if it is a stored
        surface its stored eigen-system is used and, as for a stored query,
        it is left out of its own results ("stored": true); else one is
        computed for the request and not stored.

        Exactness: the results are exactly the k smallest values of the
        ranked quantity among the candidates (ties by id), the same list as
        sorting every candidate's /v1/distance value for the request's n,
        n0 and method. With method "exhaustive" that quantity is the
        exhaustive spectral l2-distance d_n; with "fbs" (the default) it is
        the FBS value, an upper bound of d_n that depends on n0, so the
        answer is the exact top k of the FBS values, not necessarily the
        top k of d_n. Candidates are ruled out only by bounds proven below
        the ranked value: first the sign-free (folded) bound at n, at three
        levels from coarse to fine (|x - s.y| >= ||x| - |y|| for every sign
        vector s, so the mean distance between the folded surfaces bounds
        d_n and FBS_n; nearest_fold_bounds), then the exhaustive d_m for m < n (m = 2, 4, .. up to
        nearest_bound_max_n; d_m <= d_n <= FBS_n, since projecting onto fewer
        coordinates shrinks every nearest-point distance) and cached values.
        No triangle-inequality (pivot) bounds are used: the computed mean
        distance is not proven to satisfy it. `computed` counts the full
        distances this request computed, `bounds_computed` the bounds.
        Each such search gets the current k-th best value as a certified
        cutoff (with a margin far above rounding): it may stop as soon as it
        has proven its value above it, which rules the candidate out exactly
        as the full value would; `cut` and `bounds_cut` count those calls.
        A value at or below the cutoff is bit-identical to the one without.
        Such lower bounds are never cached as distances. With prune false
        no cutoff is used (every distance is computed and cached).

        A scan that outlives the request deadline answers 504, but the
        distances and bounds it computed for a stored query are cached: a
        retry continues where it stopped (for whole collections, a matrix
        job is the better tool).
      parameters:
        - {name: k, in: query, description: 'as in NearestRequest (1 <= k <= max_results)', schema: {type: integer, minimum: 1}}
        - {name: n, in: query, description: as in NearestRequest, schema: {type: integer, minimum: 1, maximum: 64}}
        - {name: n0, in: query, description: as in NearestRequest, schema: {type: integer, minimum: 1, maximum: 16}}
        - {name: method, in: query, schema: {type: string}}
        - {name: label, in: query, schema: {type: string}}
        - {name: prune, in: query, schema: {type: boolean, default: true}}
        - {name: largest_component, in: query, description: 'a mesh body only: keep its largest connected component, as for uploads', schema: {type: string, enum: ['true', 'false'], default: 'false'}}
        - {name: drop_degenerate, in: query, description: 'a mesh body only: drop its degenerate and repeated faces, as for uploads', schema: {type: string, enum: ['true', 'false'], default: 'false'}}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/NearestRequest'}
          application/octet-stream:
            schema: {type: string, format: binary}
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Nearest'}
        default: {$ref: '#/components/responses/Error'}
  /v1/map:
    post:
      tags: [compute]
      summary: direct surface map from source to target
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/MapRequest'}
      responses:
        '200':
          description: ok (JSON, or CSV with Accept text/csv)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Map'}
            text/csv:
              schema:
                type: string
                description: 'header vertex,triangle,w0,w1,w2,nearest_vertex; a row per vertex of the source file (byte-identical to `specl2 map -o`); a vertex no face uses has an empty row "i,,,,,"'
        default: {$ref: '#/components/responses/Error'}
  /v1/jobs:
    post:
      tags: [jobs]
      summary: start a distance-matrix job
      security: [{bearer: []}, {}]
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/JobRequest'}
      responses:
        '202':
          description: queued
          headers:
            Location: {schema: {type: string}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        default: {$ref: '#/components/responses/Error'}
    get:
      tags: [jobs]
      summary: list jobs, newest first (summaries without the result's ids and matrix)
      description: Each job as GET /v1/jobs/{id} gives it but without the result (no `ids`, no `matrix`); its `params` are included, with `params.shapes`, the shape ids the job covers.
      parameters:
        - {name: status, in: query, schema: {type: string, enum: [queued, running, done, failed, canceled]}}
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 1000, default: 100}}
        - {name: cursor, in: query, description: next_cursor of the previous page, schema: {type: string}}
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  jobs: {type: array, items: {$ref: '#/components/schemas/Job'}}
                  count: {type: integer, description: 'items on this page (not the total: follow next_cursor for more)'}
                  next_cursor: {type: string, nullable: true}
        default: {$ref: '#/components/responses/Error'}
  /v1/jobs/{id}:
    parameters: [{$ref: '#/components/parameters/JobId'}]
    get:
      tags: [jobs]
      summary: status, progress, and when done the ids and the matrix
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        default: {$ref: '#/components/responses/Error'}
    delete:
      tags: [jobs]
      summary: cancel a queued or running job (409 when it has finished)
      security: [{bearer: []}, {}]
      responses:
        '200':
          description: canceled
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        default: {$ref: '#/components/responses/Error'}
  /v1/jobs/{id}/mds:
    parameters: [{$ref: '#/components/parameters/JobId'}]
    get:
      tags: [jobs]
      summary: classical MDS coordinates of a finished matrix job (server/routes_retrieval.c)
      parameters:
        - {name: dims, in: query, schema: {type: integer, default: 2}}
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  job: {type: string}
                  dims: {type: integer}
                  count: {type: integer}
                  eigenvalues: {type: array, items: {type: number}}
                  points:
                    type: array
                    items:
                      type: object
                      properties:
                        id: {type: string}
                        name: {type: string}
                        label: {type: string}
                        coords: {type: array, items: {type: number}}
        default: {$ref: '#/components/responses/Error'}
  /v1/jobs/{id}/evaluation:
    parameters: [{$ref: '#/components/parameters/JobId'}]
    get:
      tags: [jobs]
      summary: retrieval evaluation of a finished matrix job with the shapes' labels (server/routes_retrieval.c)
      description: 1-NN leave-one-out accuracy, confusion matrix, nearest neighbour, first and second tier, mean average precision (Shilane et al.); 409 job_not_done or unlabelled
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  job: {type: string}
                  count: {type: integer}
                  queries: {type: integer}
                  correct: {type: integer}
                  accuracy: {type: number}
                  nearest_neighbor: {type: number, nullable: true}
                  first_tier: {type: number, nullable: true}
                  second_tier: {type: number, nullable: true}
                  mean_ap: {type: number, nullable: true}
                  classes: {type: array, items: {type: string}}
                  confusion: {type: array, items: {type: array, items: {type: integer}}}
                  shapes:
                    type: array
                    description: one per shape of the job, in its order, with the class its nearest neighbour predicts
                    items:
                      type: object
                      required: [id, name, label, predicted]
                      additionalProperties: false
                      properties:
                        id: {type: string}
                        name: {type: string}
                        label: {type: string}
                        predicted: {type: string}
        default: {$ref: '#/components/responses/Error'}
  /v1/sulci:
    post:
      tags: [surface]
      summary: template sulci transferred to a target in the optimal embedding (`specl2 sulci`)
      description: |
        The labels are the same integers as `specl2 sulci --template T
        --labels T_LABELS.txt TARGET -o LABELS.txt` on the spectrum files of
        both shapes; with `Accept: text/plain` the answer is that file (one
        integer per target vertex and line). 409 names the shape (template
        or target) that is still computing or failed. The work runs in the
        worker pool; the segmentation and the sign search stop with 504 when
        the request deadline (request_timeout_s) passes.
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/SulciRequest'}
      responses:
        '200':
          description: ok (JSON, or text with Accept text/plain)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Sulci'}
            text/plain:
              schema: {type: string, description: 'one integer per target vertex in file order, "%ld\n"'}
        default: {$ref: '#/components/responses/Error'}
  /v1/shapes/{id}/export:
    parameters: [{$ref: '#/components/parameters/ShapeId'}]
    get:
      tags: [surface]
      summary: the shape as a coloured PLY (`specl2 export`)
      parameters:
        - name: color
          in: query
          schema: {type: string, default: positions}
          description: 'positions (bounding-box position as RGB), curvature (mean curvature, FreeSurfer sign), or eigenfunction:K (K = 0..k, the stored eigenfunctions); labels, scalar and map need POST'
      responses:
        '200':
          description: ok; Content-Disposition names ID16.ply
          content:
            application/octet-stream:
              schema: {type: string, format: binary, description: 'binary little-endian PLY (float x y z, uchar red green blue; list uchar int vertex_indices) of the vertices faces use, in compact order; byte-identical to `specl2 export` on the same mesh or spectrum file'}
        default: {$ref: '#/components/responses/Error'}
    post:
      tags: [surface]
      summary: the shape as a coloured PLY, colours from the body (labels, scalars, a map)
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/ExportRequest'}
      responses:
        '200':
          description: ok
          content:
            application/octet-stream:
              schema: {type: string, format: binary, description: 'binary little-endian PLY (float x y z, uchar red green blue; list uchar int vertex_indices) of the vertices faces use, in compact order; byte-identical to `specl2 export` on the same mesh or spectrum file'}
        default: {$ref: '#/components/responses/Error'}
