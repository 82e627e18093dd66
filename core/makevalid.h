/* shellmesh: building a shell that validates: positive tets and no crossing boundary faces,
 * hence no overlaps. Offending extrusions are shortened (bounded rounds, guaranteed end). */
#ifndef SM_MAKEVALID_H
#define SM_MAKEVALID_H
#include "extrude.h"
#include "progress.h"
#include "shell.h"
#include "validate.h"

typedef struct sm_makevalid_stats {
    int rounds;                 /* validate/shorten rounds used */
    size_t shortened_vertices;  /* vertices whose extrusion the overlap repair shortened */
    size_t initial_crossings;   /* crossing boundary-face pairs + wrapped components, raw */
    size_t final_crossings;     /* left after repair (0 unless the input itself intersects) */
    size_t initial_inverted;    /* inverted or flat tets of the raw shell */
    size_t final_inverted;
    size_t surface_crossings;   /* crossings within the input surface (cannot be repaired) */
    double raw_volume;          /* tet volume of the raw (unrepaired) shell */
    size_t nsites;              /* crossing face pairs of the raw shell, located */
    sm_overlap_site sites[SM_DIAG_MAX_OVERLAPS];
    double final_volume;
    int valid;                  /* 1: the returned shell passed every check */
    double fail_at[3];          /* not valid: a point of a failing element of the last shell */
    size_t redirected;          /* directions replaced by a direction inside the inward cone */
    size_t pinned;              /* vertices with an empty inward cone, kept on the surface */
    size_t lifted;              /* zero-length vertices given a length (so triangles keep tets) */
    size_t stuck_triangles;     /* triangles none of whose corners can move (no tet possible) */
    size_t first_stuck;
    size_t relocated;               /* vertices whose end point moved for quality (kept) */
    size_t smoothed;                /* interior points moved inside their stars for quality */
    size_t collapsed;               /* inner point pairs welded for quality after the repair */
    size_t collapses_undone;        /* ... whose weld was undone at a failed check (the rest kept) */
    size_t converge_welds;          /* inner points welded in all (kept shell, converging) */
    size_t diagonal_flips;          /* side diagonals changed for quality (kept) */
    size_t diagonal_flips_rejected; /* flips found but dropped: the re-split shell failed */
    int shrink_rounds, grow_steps;
    size_t flattened;               /* thin ends set to length 0 after the repair (sm__flatten_thin) */  /* of the repair: failed checks that shortened, growth steps */
    /* wall-clock seconds of the phases: repair (build, check, shorten, grow), relocation of
     * poor end points, free side diagonals, sliver collapse (with its diagonal rounds) */
    double sec_repair, sec_relocate, sec_diagonals, sec_collapse, sec_smooth;
} sm_makevalid_stats;

/* Builds the shell from e (lengths are shortened in place). repair = 0 builds the raw shell
 * once (still validating, to report crossings). Sets *out = NULL first. */
sm_status sm_shell_build_valid(const sm_mesh *m, sm_extrusion *e, const sm_shell_opts *o,
                               int repair, const sm_progress *p, sm_tetmesh **out,
                               sm_shell_stats *sst, sm_makevalid_stats *vst, sm_report *r);

#endif
