/* shellmesh: status codes shared by every module.
 * One X-macro table generates the enum and its message strings; 0 is success.
 * Details of a failure go into the caller's sm_report (report.h), never into globals. */
#ifndef SM_STATUS_H
#define SM_STATUS_H

#define SM_STATUS_LIST(X)                                                     \
    X(SM_OK, "ok")                                                            \
    X(SM_ENOMEM, "out of memory")                                             \
    X(SM_EINVAL, "invalid argument")                                          \
    X(SM_EIO, "input/output error")                                           \
    X(SM_EPARSE, "malformed input file")                                      \
    X(SM_EFORMAT, "unsupported file format")                                  \
    X(SM_ELIMIT, "input exceeds a configured limit")                          \
    X(SM_EEMPTY, "mesh has no triangles")                                     \
    X(SM_ENONFINITE, "mesh has NaN or infinite coordinates")                  \
    X(SM_EINDEX, "triangle index out of range")                               \
    X(SM_EDEGENERATE, "mesh is degenerate")                                   \
    X(SM_ENONMANIFOLD, "mesh has non-manifold edges")                         \
    X(SM_EOPEN, "mesh is not closed")                                         \
    X(SM_ENONORIENTABLE, "mesh is not orientable")                            \
    X(SM_EEMBREE, "ray engine error")                                         \
    X(SM_ECANCELED, "canceled")                                               \
    X(SM_EINVALIDSHELL, "no valid shell could be built")                      \
    X(SM_EINTERNAL, "internal error")

typedef enum sm_status {
#define SM__STATUS_ENUM(name, msg) name,
    SM_STATUS_LIST(SM__STATUS_ENUM)
#undef SM__STATUS_ENUM
    SM_STATUS_COUNT
} sm_status;

/* Static English message for a status; never NULL ("unknown status" if out of range). */
const char *sm_status_str(sm_status s);
/* Symbolic name, e.g. "SM_EOPEN"; never NULL. */
const char *sm_status_name(sm_status s);

#endif
