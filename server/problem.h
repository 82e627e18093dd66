/* shelld: RFC 9457 problem details (application/problem+json). Every error the daemon sends
 * is one of these kinds; the kind fixes the HTTP status, the type URI and the title. */
#ifndef SM_PROBLEM_H
#define SM_PROBLEM_H

#define SM_PROBLEM_LIST(X)                                                                \
    X(SM_PB_BAD_REQUEST, 400, "bad-request", "Malformed request")                         \
    X(SM_PB_BAD_FRAMING, 400, "bad-framing", "Ambiguous or unsupported message framing")  \
    X(SM_PB_MALFORMED_JSON, 400, "malformed-json", "Malformed JSON")                      \
    X(SM_PB_MALFORMED_MULTIPART, 400, "malformed-multipart", "Malformed multipart body")  \
    X(SM_PB_UNAUTHORIZED, 401, "unauthorized", "Missing or wrong bearer token")           \
    X(SM_PB_NOT_FOUND, 404, "not-found", "Not found")                                     \
    X(SM_PB_METHOD, 405, "method-not-allowed", "Method not allowed")                      \
    X(SM_PB_NOT_FINISHED, 409, "not-finished", "Job has not succeeded")                   \
    X(SM_PB_CANCELED, 409, "job-canceled", "Job was canceled")                            \
    X(SM_PB_LENGTH, 411, "length-required", "Content-Length required")                    \
    X(SM_PB_TOO_LARGE, 413, "too-large", "Request body too large")                        \
    X(SM_PB_MEDIA, 415, "unsupported-media-type", "Unsupported media type")               \
    X(SM_PB_PARAMS, 422, "invalid-parameters", "Invalid parameters")                      \
    X(SM_PB_MESH, 422, "invalid-mesh", "Mesh refused")                                    \
    X(SM_PB_INVALID_SHELL, 422, "invalid-shell", "No valid shell could be built")         \
    X(SM_PB_TIME_LIMIT, 422, "time-limit", "Job exceeded its time limit")                 \
    X(SM_PB_RESULT_LIMIT, 422, "result-limit", "Result larger than the result store")     \
    X(SM_PB_TOO_MANY, 429, "too-many-streams", "Too many concurrent result downloads")    \
    X(SM_PB_INTERNAL, 500, "internal", "Internal error")                                  \
    X(SM_PB_ATTEMPTS, 500, "attempts-exhausted", "Job lost by its workers too often")     \
    X(SM_PB_QUEUE_FULL, 503, "queue-full", "Job queue is full")                           \
    X(SM_PB_DRAINING, 503, "shutting-down", "Server is shutting down")                    \
    X(SM_PB_QUEUE_DOWN, 503, "queue-unavailable", "Shared job queue unreachable")

typedef enum sm_problem {
#define SM__PB_ENUM(name, status, slug, title) name,
    SM_PROBLEM_LIST(SM__PB_ENUM)
#undef SM__PB_ENUM
    SM_PB_COUNT
} sm_problem;

#define SM_PROBLEM_TYPE_PREFIX "urn:shellmesh:problem:"

int sm_problem_status(sm_problem p);
/* The kind of a job that failed with core status st (a meshing failure; never SM_OK):
 * invalid-parameters, invalid-shell, internal, or invalid-mesh for the rest. Both stores'
 * runners use it, so a status maps to one problem type everywhere. */
sm_problem sm_problem_for_status(int st);
const char *sm_problem_slug(sm_problem p);
/* The problem of a slug (SM_PB_INTERNAL if none): the shared store keeps a job's problem by
 * its slug, so that nodes agree on it whatever the order of the table. */
sm_problem sm_problem_from_slug(const char *slug);
const char *sm_problem_title(sm_problem p);
/* Compact JSON object {"type","title","status","detail"[,"instance"][,"job"]} in a malloc'ed
 * string (free with sm_free()); NULL on allocation failure. instance, job may be NULL. */
char *sm_problem_json(sm_problem p, const char *detail, const char *instance, const char *job);

#endif
