openapi: 3.1.0
info:
  title: shelld
  version: 1.0.0
  summary: Shell meshing over HTTP
  description: |
    `shelld` turns a closed triangle surface mesh (Draco-compressed) into a thick volumetric
    shell of tetrahedra. Submit a mesh with `POST /shell`, follow the job with
    `GET /jobs/{id}` or the Server-Sent Events of `GET /jobs/{id}/events`, then download the
    tet mesh from `GET /jobs/{id}/result` (and a cut-view picture of it from
    `GET /jobs/{id}/preview.png`). `POST /shell?wait=true` does it in one request.

    Every error is an RFC 9457 problem document (`application/problem+json`) whose `type`
    is `urn:shellmesh:problem:<slug>` and whose `detail` says precisely what was wrong
    (for parameters: the field and its allowed range).

    When the server runs with `--token`, every route except `/healthz` needs
    `Authorization: Bearer <token>`.

    Framing rules (checked before any body byte is read): several `Content-Length`
    headers, `Content-Length` together with `Transfer-Encoding`, or a `Transfer-Encoding`
    other than `chunked` give 400 on every route; `POST /shell` needs a `Content-Length`
    (411 without one, chunked uploads included) and answers 413 when it exceeds
    `--max-upload`. A method a route does not support gives 405 with an `Allow` header.

    Early refusals of `POST /shell` (401, 405, 411, 413, 415, 422 for a query parameter,
    503) are sent before the body is read when the client sent `Expect: 100-continue`
    (it then sends no body). A client that sends its body without waiting has it read and
    discarded first (at most `--linger-bytes`, 64M, for `--linger-seconds`, 10 s; a larger
    declared body is answered at once), then gets the answer with `Connection: close`.

    Connection limits (see `shelld --help`): at most `--max-conns` connections in all
    (1024) and `--max-conns-per-ip` from one address (64), the last `--conn-reserve` (64)
    only for addresses that hold none; a connection over a limit is closed at accept,
    without an answer. A request header (also the next one on a kept-alive connection)
    must be complete within `--header-timeout` (10 s) and a body must average
    `--min-upload-rate` bytes/s (1K) once it has had `--header-timeout`; else the
    connection is closed. All counted in `/metrics`.

    Shared queue (`shelld --queue redis://host:port/db`): several nodes behind a load
    balancer share one job queue and result store on Redis, so every route answers for
    every job on any node, with the same documents and the same result bytes (the shared
    result store keeps each finished shell, from which every `format` and the preview are
    written as the in-process store writes them). The differences: the job carries `node`
    and `attempts`, and while Redis is unreachable the job routes, `POST /shell` and `/readyz`
    answer 503 `queue-unavailable` with `Retry-After`. A job whose node died is taken over
    by another node (`attempts` grows, its event stream shows a second `started`); after
    `--max-attempts` lost starts it fails with 500 `attempts-exhausted`.
  license:
    name: MIT
    identifier: MIT
servers:
  - url: http://127.0.0.1:8080
    description: "`make run` (defaults)"
security:
  - {}
  - bearer: []
tags:
  - name: jobs
    description: Submitting, following, downloading and canceling meshing jobs
  - name: operations
    description: Health, readiness, metrics and the route index
paths:
  /:
    get:
      tags: [operations]
      operationId: getIndex
      summary: Route index
      responses:
        "200":
          description: The routes of this service.
          content:
            application/json:
              schema:
                type: object
                required: [service, routes]
                properties:
                  service: {type: string, const: shelld}
                  description: {type: string}
                  openapi: {type: string}
                  routes:
                    type: object
                    additionalProperties: {type: string}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /shell:
    post:
      tags: [jobs]
      operationId: submitShell
      summary: Submit a surface mesh for shell meshing
      description: |
        Two forms of body:

        * `multipart/form-data` with a part `mesh` (the mesh file) and an optional part
          `params` (a JSON object with the parameters below, e.g.
          `curl -F mesh=@bunny.drc -F 'params={"layers":2};type=application/json' .../shell`);
          the part's format is its media type when that is one of the mesh types below,
          else its file name's extension (`.drc .obj .off .ply .stl`), else sniffed from
          its bytes; a part typed otherwise (except `application/octet-stream` and
          `text/plain`) is refused (415);
        * a raw body with the parameters in the query string
          (`.../shell?layers=2&format=vtu`), typed `application/x-draco` (Draco),
          `model/obj` (Wavefront OBJ), `model/stl` (STL, ASCII or binary), `model/x-ply`
          or `model/ply` (PLY: ASCII, binary little or big endian), `model/x-off` or
          `model/off` (OFF), or `application/octet-stream` (the format sniffed from the
          bytes: magic numbers and keywords).

        Every format is parsed like Draco: the bytes are untrusted, so the parser runs in
        the job, in the sandboxed decoding child (`--decode-memory`, `--decode-cpu`, the
        same size and vertex limits), and the mesh it hands back (positions bit for bit as
        double precision) is validated. Polygons are fan-triangulated; only positions and
        faces are read.

        Query parameters apply in both forms; the `params` part is applied after them.
        Unknown parameter names, form fields other than `mesh`/`params`, or a field given
        twice are refused (422). Header-deep checks are made at once (422): a Draco stream
        that is not a triangle mesh or claims implausible sizes, a body whose magic bytes
        name another format than its media type (Draco or PLY sent as OBJ, ...), a PLY
        without its `ply` line, a binary STL claiming more triangles than the server
        allows, bytes of no recognisable format; the parsing itself runs in a sandboxed
        child process in the job, so a mesh that fails to parse (the detail names the line
        or byte) makes the job fail with a 422 problem.

        Without `wait` the answer is 202 with the job. With `wait=true` the connection is
        held until the job ends: 200 with the tet mesh (the job stays reachable through
        `Location` / `X-Job-Id` for its diagnostics), or the job's problem (422 for a mesh
        or parameters the core refuses or a job over its time limit, 409 if it was
        canceled, 500, or 503 if the server shut down meanwhile).
      parameters:
        - name: wait
          in: query
          description: Hold the request until the job ends and answer with the mesh.
          schema: {type: boolean, default: false}
        - {$ref: "#/components/parameters/method"}
        - {$ref: "#/components/parameters/resolution"}
        - {$ref: "#/components/parameters/rho"}
        - {$ref: "#/components/parameters/layers"}
        - {$ref: "#/components/parameters/spacing"}
        - {$ref: "#/components/parameters/ratio"}
        - {$ref: "#/components/parameters/max_length"}
        - {$ref: "#/components/parameters/weld_tol"}
        - {$ref: "#/components/parameters/weld_converge"}
        - {$ref: "#/components/parameters/diag_samples"}
        - {$ref: "#/components/parameters/slope"}
        - {$ref: "#/components/parameters/repair"}
        - {$ref: "#/components/parameters/allow_open"}
        - {$ref: "#/components/parameters/allow_invalid"}
        - {$ref: "#/components/parameters/delta"}
        - {$ref: "#/components/parameters/jump"}
        - {$ref: "#/components/parameters/gap"}
        - {$ref: "#/components/parameters/medial"}
        - {$ref: "#/components/parameters/correction"}
        - {$ref: "#/components/parameters/unfold"}
        - {$ref: "#/components/parameters/preprocess"}
        - {$ref: "#/components/parameters/split_area"}
        - {$ref: "#/components/parameters/flip_angle"}
        - {$ref: "#/components/parameters/preprocess_rounds"}
        - {$ref: "#/components/parameters/exponent"}
        - {$ref: "#/components/parameters/sphere_level"}
        - {$ref: "#/components/parameters/step"}
        - {$ref: "#/components/parameters/adaptive"}
        - {$ref: "#/components/parameters/junction_tol"}
        - {$ref: "#/components/parameters/trace_end"}
        - {$ref: "#/components/parameters/postprocess"}
        - {$ref: "#/components/parameters/end_smooth"}
        - {$ref: "#/components/parameters/format"}
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              type: object
              required: [mesh]
              properties:
                mesh:
                  type: string
                  contentMediaType: application/octet-stream
                  description: |
                    Closed triangle mesh: Draco, OBJ, PLY, STL or OFF (format from the
                    part's media type, its file name, or its bytes).
                params:
                  $ref: "#/components/schemas/Params"
            encoding:
              mesh:
                contentType: application/x-draco, model/obj, model/stl, model/x-ply, model/ply, model/x-off, model/off, application/octet-stream
              params:
                contentType: application/json
          application/x-draco:
            schema:
              type: string
              contentMediaType: application/x-draco
          model/obj:
            schema:
              type: string
              contentMediaType: model/obj
          model/stl:
            schema:
              type: string
              contentMediaType: model/stl
          model/x-ply:
            schema:
              type: string
              contentMediaType: model/x-ply
          model/ply:
            schema:
              type: string
              contentMediaType: model/ply
          model/x-off:
            schema:
              type: string
              contentMediaType: model/x-off
          model/off:
            schema:
              type: string
              contentMediaType: model/off
          application/octet-stream:
            schema:
              type: string
              description: Any of the formats above, recognised from its bytes.
      responses:
        "200":
          description: "`wait=true`: the finished tet mesh, streamed (chunked)."
          headers:
            Location: {$ref: "#/components/headers/JobLocation"}
            X-Job-Id: {$ref: "#/components/headers/XJobId"}
            Content-Disposition: {$ref: "#/components/headers/ContentDisposition"}
          content:
            application/octet-stream:
              schema: {$ref: "#/components/schemas/BinaryMesh"}
            application/xml:
              schema: {$ref: "#/components/schemas/VtuMesh"}
            text/plain:
              schema: {$ref: "#/components/schemas/TextMesh"}
        "202":
          description: Accepted; the job is queued (or already running).
          headers:
            Location: {$ref: "#/components/headers/JobLocation"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409":
          description: "`wait=true`: the job was canceled (DELETE) before it finished."
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
        "411":
          description: No `Content-Length` (chunked uploads are refused too).
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
        "413":
          description: >-
            `Content-Length` above `--max-upload`; answered before the upload with
            `Expect: 100-continue`, else after reading and discarding the body (up to
            `--linger-bytes`), with `Connection: close`.
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
        "415":
          description: |
            A body that is neither multipart/form-data nor one of the mesh media types, or
            a multipart `mesh` part typed as something else.
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
        "422":
          description: |
            Parameters out of range or unknown (the detail names the field and its allowed
            range), a missing or unknown form field, a body that is not an acceptable
            triangle mesh (not Draco, not of its declared format, malformed), or (`wait=true`) a job the core refused, over its time limit or with a
            result too large for the result store.
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
        "429": {$ref: "#/components/responses/TooManyStreams"}
        "500": {$ref: "#/components/responses/Internal"}
        "503":
          description: |
            The queue is full (`Retry-After` given), the server is shutting down, or (shared
            queue) Redis is unreachable (`queue-unavailable`, `Retry-After` given).
          headers:
            Retry-After: {$ref: "#/components/headers/RetryAfter"}
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
  /jobs/{id}:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      tags: [jobs]
      operationId: getJob
      summary: Job status, progress, timings and (when finished) diagnostics or error
      responses:
        "200":
          description: The job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "503": {$ref: "#/components/responses/QueueUnavailable"}
    delete:
      tags: [jobs]
      operationId: deleteJob
      summary: Cancel a queued or running job, or delete a finished one
      description: |
        A queued job is canceled at once (200, status `canceled`). A running job gets its
        cancel flag set (202, `cancel_requested: true`); the core stops within its current
        step and the job ends `canceled`, its event stream with a `canceled` event. A
        finished job is deleted with its result (204). On the shared queue any node takes
        the request; the node running the job sees the flag within a heartbeat (0.25 s).
      responses:
        "200":
          description: The queued job was canceled.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "202":
          description: Cancellation of the running job was requested.
          headers:
            Location: {$ref: "#/components/headers/JobLocation"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "204":
          description: The finished job and its result were deleted.
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "503": {$ref: "#/components/responses/QueueUnavailable"}
  /jobs/{id}/events:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      tags: [jobs]
      operationId: getJobEvents
      summary: Server-Sent Events of the job
      description: |
        The whole history, then live events until the job ends, then the stream closes:
        `queued`, `started`, `progress` (`{"stage","fraction"}`, repeated), `diagnostics`
        (the diagnostics object), then one of `succeeded`, `failed` (`{"error": problem}`)
        or `canceled` (`{"reason"}`). Event ids count from 1; a `Last-Event-ID` header
        resumes after that id. A client that connects after the end gets the whole
        history. While nothing happens a comment line `: heartbeat` is sent every
        `--heartbeat` seconds (15).
      parameters:
        - name: Last-Event-ID
          in: header
          description: Resume after this event id.
          schema: {type: integer, minimum: 0}
      responses:
        "200":
          description: The event stream.
          content:
            text/event-stream:
              schema:
                type: string
                description: |
                  Frames of the form `id: N\nevent: TYPE\ndata: JSON\n\n`.
              example: |
                id: 1
                event: queued
                data: {"id":"6f88ff59f7770a6f12bee3adf25833fd","status":"queued"}

                id: 2
                event: started
                data: {"status":"running","worker":0,"queued_seconds":0.000069}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "429": {$ref: "#/components/responses/TooManyStreams"}
        "503": {$ref: "#/components/responses/QueueUnavailable"}
  /jobs/{id}/result:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      tags: [jobs]
      operationId: getJobResult
      summary: The tet mesh of a succeeded job, streamed (chunked)
      description: |
        Written straight from the mesh to the connection in chunks (no second copy is held).
        `format` overrides the job's output format. Gmsh MSH 4.1 carries one volume entity
        per layer (physical tag = layer + 1); VTU/VTK carry `layer` and `triangle` cell
        arrays; MEDIT references are layer + 1; `.ele` attributes are layers.
      parameters:
        - {$ref: "#/components/parameters/format"}
      responses:
        "200":
          description: The mesh.
          headers:
            Location: {$ref: "#/components/headers/JobLocation"}
            X-Job-Id: {$ref: "#/components/headers/XJobId"}
            Content-Disposition: {$ref: "#/components/headers/ContentDisposition"}
          content:
            application/octet-stream:
              schema: {$ref: "#/components/schemas/BinaryMesh"}
            application/xml:
              schema: {$ref: "#/components/schemas/VtuMesh"}
            text/plain:
              schema: {$ref: "#/components/schemas/TextMesh"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409":
          description: |
            The job is queued, running, failed or canceled (no result, `not-finished`).
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
        "422":
          description: Unknown `format` or another query parameter.
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
        "429": {$ref: "#/components/responses/TooManyStreams"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/QueueUnavailable"}
  /jobs/{id}/preview.png:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      tags: [jobs]
      operationId: getJobPreview
      summary: A cut-view picture of a succeeded job's shell (PNG, streamed)
      description: |
        The sections of the tets on a plane through the repaired surface's bounding box
        (or three planes, across x, y and z, side by side), filled by layer, with the
        surface outline in black, voids light pink with red hatching, overlaps magenta,
        cut labels and a colour legend (left out on pictures too small for them). The
        same picture as `shellmesh --preview`. Rendered from the stored result by a
        writer thread (at most `--workers` pictures render at once, others wait their
        turn), then streamed in chunks; it counts as a download for `--max-streams`.
        A picture is at most `3 * size^2` bytes of pixels before compression.
      parameters:
        - name: cut
          in: query
          description: |
            Plane: `x`, `y` or `z`, optionally `:fraction` of the bounding box along that
            axis in [0, 1]; or `xyz[:fraction]` for three cuts at the same fraction.
          schema:
            type: string
            pattern: "^(x|y|z|xyz)(:[0-9.eE+-]+)?$"
            default: "z:0.5"
          examples:
            middle: {value: "z:0.5"}
            three: {value: xyz}
            side: {value: "x:0.3"}
        - name: size
          in: query
          description: Pixels on the picture's long side.
          schema: {type: integer, minimum: 64, maximum: 2048, default: 800}
      responses:
        "200":
          description: The picture, 8-bit RGB PNG, its long side `size` pixels.
          headers:
            Location: {$ref: "#/components/headers/JobLocation"}
            X-Job-Id: {$ref: "#/components/headers/XJobId"}
            Content-Disposition:
              description: "`inline; filename=\"<id>.png\"`"
              schema: {type: string}
          content:
            image/png:
              schema:
                type: string
                contentMediaType: image/png
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409":
          description: |
            The job is queued, running, failed or canceled (no result, `not-finished`).
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
        "422":
          description: |
            `cut` or `size` out of range (the detail names the parameter and its allowed
            values, e.g. `parameter 'size' must be an integer in 64..2048 (got "4096")`),
            or another query parameter.
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
        "429": {$ref: "#/components/responses/TooManyStreams"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/QueueUnavailable"}
  /healthz:
    get:
      tags: [operations]
      operationId: getHealth
      summary: Liveness (never needs the token)
      security:
        - {}
      responses:
        "200":
          description: The process serves requests.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status: {type: string, const: ok}
        "400": {$ref: "#/components/responses/BadRequest"}
  /readyz:
    get:
      tags: [operations]
      operationId: getReady
      summary: Readiness (503 while draining for shutdown, or while Redis is unreachable)
      responses:
        "200":
          description: Accepting jobs.
          content:
            application/json:
              schema:
                type: object
                required: [status, queued, running, workers, queue_capacity]
                properties:
                  status: {type: string, const: ready}
                  queue:
                    type: string
                    const: redis
                    description: Only on the shared queue; `queued` then counts the shared queue.
                  queued: {type: integer, minimum: 0}
                  running: {type: integer, minimum: 0}
                  workers: {type: integer, minimum: 1}
                  queue_capacity: {type: integer, minimum: 1}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "503":
          description: Draining after SIGTERM/SIGINT, or (shared queue) Redis unreachable.
          headers:
            Retry-After: {$ref: "#/components/headers/RetryAfter"}
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
  /metrics:
    get:
      tags: [operations]
      operationId: getMetrics
      summary: Prometheus metrics
      description: |
        `shelld_jobs{state}`, `shelld_jobs_submitted_total`,
        `shelld_jobs_finished_total{outcome}`, `shelld_queue_depth`,
        `shelld_queue_capacity`, `shelld_workers`, `shelld_workers_busy`,
        `shelld_job_duration_seconds` (histogram), `shelld_received_bytes_total`,
        `shelld_sent_bytes_total`, `shelld_http_requests_total`,
        `shelld_rejects_total{reason,status}`, `shelld_result_bytes`,
        `shelld_result_bytes_limit`, `shelld_streams`, `shelld_connections`,
        `shelld_connections_refused_total{limit}` (`per-ip`, `total`, `reserve`: closed at
        accept), `shelld_connections_closed_total{reason}` (`header-timeout`,
        `slow-upload`), `shelld_lingering_total{outcome}` (`answered`: an early refusal
        answered after its body was read; `cut`: closed at `--linger-bytes` or
        `--linger-seconds`), `shelld_draining`.
      responses:
        "200":
          description: Text exposition format 0.0.4.
          content:
            text/plain:
              schema: {type: string}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: Required on every route but /healthz when shelld runs with --token.
  headers:
    JobLocation:
      description: The job's status URL, `/jobs/{id}`.
      schema: {type: string}
    XJobId:
      description: The job id.
      schema: {type: string, pattern: "^[0-9a-f]{32}$"}
    ContentDisposition:
      description: "`attachment; filename=\"<id>.<ext>\"`"
      schema: {type: string}
    RetryAfter:
      description: Seconds to wait before retrying.
      schema: {type: integer, minimum: 1}
  parameters:
    id:
      name: id
      in: path
      required: true
      description: Job id, 128 random bits as 32 lowercase hex digits.
      schema: {type: string, pattern: "^[0-9a-f]{32}$"}
    method:
      name: method
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/method"}
    resolution:
      name: resolution
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/resolution"}
    rho:
      name: rho
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/rho"}
    layers:
      name: layers
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/layers"}
    spacing:
      name: spacing
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/spacing"}
    ratio:
      name: ratio
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/ratio"}
    max_length:
      name: max_length
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/max_length"}
    weld_tol:
      name: weld_tol
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/weld_tol"}
    weld_converge:
      name: weld_converge
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/weld_converge"}
    diag_samples:
      name: diag_samples
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/diag_samples"}
    slope:
      name: slope
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/slope"}
    repair:
      name: repair
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/repair"}
    allow_open:
      name: allow_open
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/allow_open"}
    allow_invalid:
      name: allow_invalid
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/allow_invalid"}
    delta:
      name: delta
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/delta"}
    jump:
      name: jump
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/jump"}
    gap:
      name: gap
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/gap"}
    medial:
      name: medial
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/medial"}
    correction:
      name: correction
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/correction"}
    unfold:
      name: unfold
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/unfold"}
    preprocess:
      name: preprocess
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/preprocess"}
    split_area:
      name: split_area
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/split_area"}
    flip_angle:
      name: flip_angle
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/flip_angle"}
    preprocess_rounds:
      name: preprocess_rounds
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/preprocess_rounds"}
    exponent:
      name: exponent
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/exponent"}
    sphere_level:
      name: sphere_level
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/sphere_level"}
    step:
      name: step
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/step"}
    adaptive:
      name: adaptive
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/adaptive"}
    junction_tol:
      name: junction_tol
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/junction_tol"}
    trace_end:
      name: trace_end
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/trace_end"}
    postprocess:
      name: postprocess
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/postprocess"}
    end_smooth:
      name: end_smooth
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/end_smooth"}
    format:
      name: format
      in: query
      schema: {$ref: "#/components/schemas/Params/properties/format"}
  responses:
    BadRequest:
      description: Ambiguous framing, malformed JSON or multipart body.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    Unauthorized:
      description: Missing or wrong bearer token (only with --token).
      headers:
        WWW-Authenticate:
          description: "`Bearer realm=\"shelld\"`"
          schema: {type: string}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    NotFound:
      description: Unknown route, or a job that is unknown, deleted, evicted or expired.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    MethodNotAllowed:
      description: Wrong method for the route; `Allow` lists the right ones.
      headers:
        Allow:
          description: Allowed methods.
          schema: {type: string}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    TooManyStreams:
      description: Too many concurrent downloads or event streams (`--max-streams`).
      headers:
        Retry-After: {$ref: "#/components/headers/RetryAfter"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    QueueUnavailable:
      description: "Shared queue only: Redis is unreachable (`queue-unavailable`); retry after `Retry-After` seconds."
      headers:
        Retry-After: {$ref: "#/components/headers/RetryAfter"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    Internal:
      description: Out of memory or another server-side failure.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
  schemas:
    Params:
      type: object
      description: Meshing parameters; the same names as the `shellmesh` CLI flags.
      additionalProperties: false
      properties:
        method:
          type: string
          enum: [sdf, aof, junctions, force, potential]
          default: force
          description: |
            Extrusion method: `sdf` line-stepping in the signed distance field (report
            section 2), `aof` line-stepping to the maximum of the average outward flux of
            grad phi (section 3), `junctions` aof for the non-medial vertices and, for the
            medial ones, the closest reachable point of their end points and the medial
            surface's junction points (section 4), `force` (the default) force-following of
            every vertex in the curvature-flow-smoothed distance field, each vertex ending
            at the first junction its own trace meets (section 5), `potential` tracing of
            the generalized potential field estimated with rays (sections 5.1, 5.2; no
            distance field, so open input is accepted, with the warning `boundary_edges`; a surface
            that encloses nothing, e.g. an open sheet, is refused with `invalid-mesh`).
        resolution:
          type: integer
          minimum: 8
          maximum: 512
          default: 128
          description: Distance-field cells along the longest side of the padded bounding box.
        rho:
          type: number
          exclusiveMinimum: -1
          exclusiveMaximum: 1
          default: 0.9
          description: Normal test threshold (cosine of the accepted angle).
        layers:
          oneOf:
            - {type: integer, minimum: 1, maximum: 64}
            - {type: string, enum: [auto]}
          default: 1
          description: |
            Prism layers, or `auto`: each vertex gets as many layers as make each about as
            high as its mean incident edge (1 to 16, neighbours differing by at most one; the
            layers a vertex has fewer than its neighbours have no height there, so those
            prisms become pyramids and tets). More tets, far better elements.
        spacing:
          type: string
          enum: [uniform, geometric]
          default: uniform
        ratio:
          type: number
          exclusiveMinimum: 0.01
          exclusiveMaximum: 100
          default: 1.5
          description: Geometric spacing ratio between neighbouring layers.
        max_length:
          type: number
          exclusiveMinimum: 0
          maximum: 1
          default: 0.5
          description: Longest extrusion as a fraction of the bounding-box diagonal.
        weld_tol:
          type: number
          minimum: 0
          maximum: 4
          default: 1
          description: Weld inner points closer than this many grid cells; 0 disables.
        weld_converge:
          type: number
          minimum: 0
          maximum: 0.5
          default: 0
          description: |
            Also weld inner points closer than this share of their depth (distance from the
            surface): where traces converge, prisms with tiny tops become pyramids and tets
            instead of slivers, at some cost in fill; 0 disables.
        diag_samples:
          type: integer
          minimum: 16
          maximum: 1024
          default: 128
          description: Fill/overlap sampling cells along the longest side.
        slope:
          type: number
          minimum: 0
          maximum: 100
          default: 2
          description: |
            Largest change of extrusion length per unit of distance along the surface
            (neighbouring vertices cannot differ by more); 0 = unlimited.
        repair:
          type: boolean
          default: true
          description: Shorten extrusions until the shell validates (no overlaps).
        allow_open:
          type: boolean
          default: false
          description: Accept meshes with holes (a warning instead of an error).
        allow_invalid:
          type: boolean
          default: false
          description: |
            Keep a shell that fails the exact validity checks (a tet not positive, crossing
            boundary faces, an input triangle without exactly one tet): the job succeeds with
            the warning `invalid_shell` and the diagnostics say where. Without it such a job
            fails with the problem type `invalid-shell`.
        delta:
          type: number
          exclusiveMinimum: 0
          exclusiveMaximum: 1
          default: 0.1
          description: |
            `aof`, `junctions`: medial threshold on the flux F (F >= delta means on the medial surface;
            a slab's mid-plane gives 0.35..0.47, an axis 0.73, smooth regions ~0).
        jump:
          type: number
          exclusiveMinimum: 0
          maximum: 100
          default: 1
          description: |
            `aof`: a medial trace stops where |F(q) - F(p)| / F(p) exceeds this
            (discontinuity: a seam or junction).
        gap:
          type: number
          minimum: 0
          maximum: 4
          default: 0.1
          description: |
            `aof`: distance, in grid cells, that end points keep from the medial surface so
            that the two sides of a sheet do not touch.
        medial:
          type: string
          enum: [fill, trace, ignore]
          default: fill
          description: |
            `aof`: vertices that start on the medial surface (convex and saddle vertices):
            `fill` takes the harmonic interpolation of the other vertices' end points,
            `trace` follows the medial surface with the slip-off correction, `ignore` leaves
            them unextruded (report section 3.2).
        correction:
          type: string
          enum: [binary, linear, none]
          default: binary
          description: "`aof`: search for the flux maximum after a slip-off (report section 3.1)."
        unfold:
          type: boolean
          default: true
          description: |
            `aof`, `junctions`: untangle folded inner triangles (vertices of an inner
            triangle turned over against its surface triangle move to the mean of their
            neighbours' end points).
        smooth:
          type: integer
          minimum: 0
          maximum: 400
          default: 50
          description: |
            `force`: iterations of mean-curvature flow on the distance field before tracing
            (rounds the level sets' creases at the medial surface so that traces run along
            its sheets).
        stop_grad:
          type: number
          exclusiveMinimum: 0
          exclusiveMaximum: 1
          default: 0.001
          description: "`force`: a trace stops where |grad phi| falls below this fraction of its start value."
        stop_at_junction:
          type: boolean
          default: true
          description: |
            `force`: end each vertex at the first junction (meeting with another trace) along
            its own trace; false ends it at its trace's end.
        merge_tol:
          type: number
          exclusiveMinimum: 0
          maximum: 8
          default: 0.5
          description: "`force`: two traces meet when closer than this many steps (a step is half a grid cell)."
        preprocess:
          type: boolean
          default: false
          description: |
            Pre-process the surface first (report section 2.1): split triangles above
            `split_area` at their edge midpoints, then Delaunay-flip planar edges, iterated.
            The shell is then built on the pre-processed surface.
        split_area:
          type: number
          exclusiveMinimum: 0
          maximum: 1
          default: 0.001
          description: Split triangles larger than this times the squared bounding-box diagonal.
        flip_angle:
          type: number
          minimum: 0
          maximum: 10
          default: 0.001
          description: Degrees; only edges whose triangles are this close to coplanar flip.
        preprocess_rounds:
          type: integer
          minimum: 1
          maximum: 8
          default: 2
          description: Split rounds, each followed by flips to a fixpoint.
        exponent:
          type: integer
          minimum: 1
          maximum: 8
          default: 1
          description: "`potential`: m of the generalized potential, integral of 1 / r^m over the surface."
        sphere_level:
          type: integer
          minimum: 0
          maximum: 5
          default: 2
          description: |
            `potential`: subdivisions of the icosahedron whose vertices are the ray
            directions, 10 4^k + 2 rays per gradient evaluation (default 2: 162
            directions; 3 is the report's 642, the same fill on the test meshes for 4 times
            the rays).
        step:
          type: number
          exclusiveMinimum: 0
          maximum: 8
          default: 0.5
          description: "`potential`: trace step (fixed) or start step (adaptive), in grid cells."
        adaptive:
          type: boolean
          default: true
          description: |
            `potential`: adaptive step (doubled while the direction is steady, halved where it
            turns, bisected at the gradient reversal); false = the report's fixed step.
        junction_tol:
          type: number
          minimum: 0
          maximum: 8
          default: 1
          description: |
            `potential`: traces closer than this many steps meet (junctions); 0 = every
            vertex runs to its trace's end.
        trace_end:
          type: string
          enum: [auto, junction, critical]
          default: auto
          description: |
            `potential`: the extrusion point: `junction` the first junction along the
            vertex's own trace (report 5.2), `critical` the end of the trace it merged into
            (traces that merged share their future, so they stop at the junction and share
            that trace's critical point), `auto` critical for the vertices that share an
            end (a basin) when every triangle of the basin sees that point on its inner
            side and every vertex reaches it in a straight line, the first junction
            elsewhere.
        postprocess:
          type: boolean
          default: true
          description: |
            `potential`: shorten extrusion segments that cross extruded faces other than
            their own (report 5.2 post-processing) before the exact validation.
        end_smooth:
          type: integer
          minimum: 0
          maximum: 100
          default: 10
          description: |
            `potential`: smoothing passes over rough end points before the repair: an end
            point half a mean edge length or more off its neighbours' mean end point moves
            toward it (half way from one edge length on); smooth inner surfaces are left as
            they are, lengths never grow. 0 = off.
        format:
          type: string
          enum: [msh, msh-ascii, vtu, vtk, mesh, node, ele]
          default: msh
          description: |
            Output: Gmsh MSH 4.1 binary / ASCII, VTU, legacy VTK 4.2 (binary), MEDIT
            .mesh, TetGen .node or .ele.
    Job:
      type: object
      required: [id, status, stage, fraction, progress, cancel_requested, created_at,
                 started_at, finished_at, queued_seconds, run_seconds, input_bytes, format,
                 params, events, links]
      properties:
        id: {type: string, pattern: "^[0-9a-f]{32}$"}
        status:
          type: string
          enum: [queued, running, succeeded, failed, canceled]
        stage:
          type: [string, "null"]
          description: Current stage (decode, repair, sdf, extrude, shell, validate,
            diagnostics; done when finished).
        fraction: {type: number, minimum: 0, maximum: 1, description: Progress within the stage.}
        progress: {type: number, minimum: 0, maximum: 1, description: Estimated overall progress.}
        cancel_requested: {type: boolean}
        created_at: {type: string, format: date-time}
        started_at: {type: [string, "null"], format: date-time}
        finished_at: {type: [string, "null"], format: date-time}
        queued_seconds: {type: number}
        run_seconds: {type: number}
        input_bytes: {type: integer}
        format: {$ref: "#/components/schemas/Params/properties/format"}
        params: {$ref: "#/components/schemas/Params"}
        events: {type: integer, description: Number of events so far.}
        node:
          type: [string, "null"]
          description: "Shared queue only: the node that runs or ran the job (`host-pid-random`)."
        attempts:
          type: integer
          description: Shared queue only. Starts of the job (more than 1 when a node died).
        diagnostics: {$ref: "#/components/schemas/Diagnostics"}
        error: {$ref: "#/components/schemas/Problem"}
        links:
          type: object
          required: [self, events, result, preview]
          properties:
            self: {type: string}
            events: {type: string}
            result: {type: string}
            preview: {type: string, description: "`/jobs/{id}/preview.png`"}
    Diagnostics:
      type: object
      description: |
        Measured properties of the shell (the same object as `shellmesh --diagnostics`).
        `fill`, `overlap` and `void` are shares of the interior volume measured by
        sampling; `sampling.error_bound` bounds the sampling error of `fill`.
      properties:
        surface_vertices: {type: integer}
        surface_triangles: {type: integer}
        points: {type: integer}
        tets: {type: integer}
        tets_per_layer: {type: array, items: {type: integer}}
        inverted_tets: {type: integer}
        surface_volume: {type: [number, "null"]}
        tet_volume: {type: [number, "null"]}
        fill: {type: [number, "null"]}
        overlap: {type: [number, "null"]}
        void: {type: [number, "null"]}
        min_dihedral_deg: {type: [number, "null"]}
        mean_dihedral_deg: {type: [number, "null"]}
        max_dihedral_deg: {type: [number, "null"]}
        dihedral_histogram:
          type: array
          items: {type: integer}
          description: 18 bins of 10 degrees over [0, 180].
        radius_ratio:
          type: object
          properties:
            min: {type: [number, "null"]}
            mean: {type: [number, "null"]}
            below_0_1: {type: integer}
        extrusion:
          type: object
          properties:
            min: {type: [number, "null"]}
            mean: {type: [number, "null"]}
            max: {type: [number, "null"]}
            zero: {type: integer}
            shortened: {type: integer}
            slope_limited: {type: integer}
        method_stats:
          type: object
          description: What the extrusion method did (0 where it does not apply).
          properties:
            medial_vertices: {type: integer}
            hit_medial: {type: integer}
            crossed: {type: integer}
            corrected: {type: integer}
            slipped_off: {type: integer}
            discontinuity: {type: integer}
            ignored: {type: integer}
            filled: {type: integer}
            unfolded: {type: integer}
            junctions: {type: integer}
            snapped: {type: integer}
            merged: {type: integer}
            reversed: {type: integer}
            stalled: {type: integer}
            rays: {type: integer}
            evaluations: {type: integer}
            steps: {type: integer}
            escapes: {type: integer}
            outside: {type: integer}
            missed_rays: {type: integer}
            reversals: {type: integer}
            junction_vertices: {type: integer}
            critical_vertices:
              type: integer
              description: potential, trace_end auto - vertices that took the critical end of their basin (a star around it).
            post_shortened: {type: integer}
            end_smoothed: {type: integer}
            trace_seconds: {type: number}
            rays_per_second: {type: number}
        preprocess:
          type: object
          description: Surface pre-processing (report section 2.1).
          properties:
            enabled: {type: boolean}
            splits: {type: integer}
            flips: {type: integer}
        weld:
          type: object
          properties:
            merged_points: {type: integer}
            dropped_tets: {type: integer}
            undone:
              type: integer
              description: welds the shell's build gave back because a tet would be flat or inverted
            orders_changed:
              type: integer
              description: prisms whose split (corner order) the build changed so that a weld keeps every tet positive
        boundary_faces_missing: {type: integer}
        validation:
          type: object
          properties:
            overlap_repair: {type: boolean}
            rounds: {type: integer}
            crossings_initial: {type: integer}
            crossings_final: {type: integer}
            surface_crossings: {type: integer}
            shortened_vertices: {type: integer}
            relocated_vertices:
              type: integer
              description: |
                Vertices whose inner end point moved after the repair where its tets had
                a dihedral angle below 10 degrees (toward its neighbours' end points, or
                shortened), each move validated: method force with a fixed layer count,
                and the second pass of layers auto.
            collapsed_points:
              type: integer
              description: |
                Inner points welded after the repair because they lay within the weld
                distance of another and made slivers (every changed tet positive, the
                shell validated again).
            collapses_undone:
              type: integer
              description: |
                Points of that collapse whose weld was undone because the shell with
                it failed validation (the other welds of the pass were kept).
            flattened_vertices:
              type: integer
              description: |
                Vertices the repair cut to a length below a tenth of their shortest edge and
                a quarter of the method's (its thin fallback), set to length 0 after it: their prisms become pyramids
                and tets on the surface vertex instead of needles (validated; every triangle
                keeps a vertex with a length).
            smoothed_points:
              type: integer
              description: |
                Inner points moved inside their stars where their tets were poor (below 5
                degrees with one layer, 10 with several), to where the smallest angle
                around them is no lower and no more tets fall below 1 and 5 degrees: interior points (the middle layer points of a shell with
                several layers) anywhere their tets stay positive, points on the inner
                boundary only where their star loses no volume (the shell only thickens).
                Validated; moves at failing elements undone.
            shrink_rounds:
              type: integer
              description: Checks of the repair that failed and shortened extrusions.
            growth_steps:
              type: integer
              description: Growth steps of the repair (bisection back toward the method's lengths).
            seconds:
              type: object
              description: |
                Wall-clock seconds of the shell stage's phases: repair (build, exact
                checks, shortening and growth), relocate (poor end points moved),
                diagonals (free side diagonals), collapse (sliver collapse with its
                diagonal rounds), smooth (inner points moved inside their stars).
                Summed over both passes of layers auto.
              properties:
                repair: {type: number}
                relocate: {type: number}
                diagonals: {type: number}
                collapse: {type: number}
                smooth: {type: number}
            raw_tet_volume: {type: [number, "null"]}
        sampling:
          type: object
          properties:
            samples_inside: {type: integer}
            spacing: {type: [number, "null"]}
            error_bound: {type: [number, "null"]}
            inside:
              type: string
              enum: [parity, winding_number]
              description: |
                How samples are classified inside: crossing parity (closed surface) or the
                generalized winding number >= 0.5 (open surface).
            boundary_edges: {type: integer}
        repair:
          type: object
          description: Input surface checks and repairs.
          properties:
            welded_vertices: {type: integer}
            unused_vertices: {type: integer}
            degenerate_triangles: {type: integer}
            degenerate_flips: {type: integer, description: "edges flipped so that zero-area triangles (a corner on the opposite edge) become two proper ones instead of being removed"}
            duplicate_triangles: {type: integer}
            flipped_triangles: {type: integer}
            components: {type: integer}
            inverted_components: {type: integer}
            boundary_edges: {type: integer}
            nonmanifold_edges: {type: integer}
            closed: {type: boolean}
        warnings:
          type: array
          items:
            type: object
            properties:
              code: {type: string}
              count: {type: integer}
              first: {type: integer}
              message: {type: string}
        seconds:
          type: object
          description: Seconds per stage (decode, repair, sdf, ...) and their total.
          additionalProperties: {type: number}
        method: {type: string}
        params: {$ref: "#/components/schemas/Params"}
    Problem:
      type: object
      description: RFC 9457 problem details.
      required: [type, title, status, detail]
      properties:
        type:
          type: string
          format: uri
          description: |
            `urn:shellmesh:problem:` + one of bad-request, bad-framing, malformed-json,
            malformed-multipart, unauthorized, not-found, method-not-allowed, not-finished,
            job-canceled, length-required, too-large, unsupported-media-type,
            invalid-parameters, invalid-mesh, invalid-shell, time-limit, result-limit, too-many-streams,
            internal, attempts-exhausted, queue-full, shutting-down, queue-unavailable.
        title: {type: string}
        status: {type: integer, minimum: 400, maximum: 599}
        detail: {type: string}
        instance: {type: string}
        job: {type: string, description: "The job concerned, when there is one."}
    BinaryMesh:
      type: string
      contentMediaType: application/octet-stream
      description: Gmsh MSH 4.1 binary (`msh`) or legacy VTK 4.2 binary (`vtk`).
    VtuMesh:
      type: string
      contentMediaType: application/xml
      description: VTK XML unstructured grid (`vtu`).
    TextMesh:
      type: string
      contentMediaType: text/plain
      description: "`msh-ascii`, MEDIT `mesh`, TetGen `node` or `ele` (charset us-ascii)."
