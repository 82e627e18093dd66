/* shellmesh: diagnostics of a finished shell: counts, volumes, measured fill and overlap,
 * element quality. fill and overlap are measured by sampling: the points of a regular grid
 * (samples cells along the longest bbox side, cell-centred) that lie inside the surface are
 * tested against every tet that could contain them. Inside: crossing parity along rows for a
 * closed surface; the generalized winding number >= 0.5 for an open one. */
#ifndef SM_DIAG_H
#define SM_DIAG_H
#include <stddef.h>
#include "mesh.h"
#include "progress.h"
#include "report.h"

#define SM_DIAG_MAX_LAYERS 64
#define SM_DIAG_MAX_STAGES 16
#define SM_DIAG_HIST_BINS 18   /* dihedral histogram: 10-degree bins over [0, 180] */

typedef struct sm_stage_time {
    char name[24];
    double seconds;
} sm_stage_time;

#define SM_DIAG_MAX_VOIDS 8      /* largest void regions reported */
#define SM_DIAG_MAX_OVERLAPS 16  /* overlap locations reported */

typedef struct sm_void_region {
    double volume;               /* samples * spacing^3 */
    double centroid[3];
    double lo[3], hi[3];         /* bounding box of the region's samples */
} sm_void_region;

typedef struct sm_overlap_site {
    uint32_t tet_a, tet_b;       /* tets of the two offending boundary faces (raw shell) */
    double at[3];                /* midpoint of the two tets' centroids */
} sm_overlap_site;

typedef struct sm_layer_thickness {
    double min, mean, max;       /* mesh units */
} sm_layer_thickness;
/* What an extrusion method did (core/aof.h); 0 for the fields a method does not use. */
typedef struct sm_method_stats {
    size_t medial;          /* vertices that start on the medial surface (F(p) >= delta) */
    size_t hit_medial;      /* non-medial traces that reached the medial surface */
    size_t crossed;         /* traces stopped because phi stopped decreasing */
    size_t corrected;       /* slip-off direction corrections that kept a trace on (3.1) */
    size_t slipped_off;     /* medial traces stopped because they slipped off */
    size_t discontinuity;   /* medial traces stopped at an AOF discontinuity */
    size_t ignored;         /* medial vertices left at length 0 (medial = ignore) */
    size_t filled;          /* medial vertices given their neighbours' end points */
    size_t unfolded;        /* moves of vertices of folded inner triangles */
    size_t junctions;       /* junction points found (method junctions) */
    size_t snapped;         /* medial vertices that took a point of E u J */
    size_t merged;          /* traces that met another trace (method force) */
    size_t reversed;        /* traces stopped where the gradient reversed (method force) */
    size_t stalled;         /* traces stopped where |grad phi| faded (method force) */
    /* method potential (core/potential.h); junctions above counts its junction sites */
    size_t rays;            /* rays cast: evaluations x directions + one per step test */
    size_t evaluations;     /* potential gradient evaluations */
    size_t steps;           /* accepted trace steps */
    size_t escapes;         /* steps that would have crossed the surface, shortened */
    size_t outside;         /* steps refused because their end point was outside (holes) */
    size_t missed_rays;     /* evaluation rays that hit nothing (holes, open input) */
    size_t reversals;       /* traces that ended at a gradient reversal (eq. 35) */
    size_t junction_vertices; /* vertices whose extrusion point is a junction (5.2) */
    size_t critical_vertices; /* trace_end auto: those that took the critical end (a star) */
    size_t post_shortened;  /* extrusion segments shortened by the post-processing (5.2) */
    size_t end_smoothed;    /* rough end points moved toward their neighbours' (end_smooth) */
    double trace_seconds;   /* wall time of the tracing (rays / trace_seconds = rays/s) */
} sm_method_stats;

typedef struct sm_diag {
    size_t surface_vertices, surface_triangles;
    size_t points, tets;
    int layers;
    size_t tets_per_layer[SM_DIAG_MAX_LAYERS];
    size_t inverted_tets;       /* det <= 0 in the canonical prism orientation */
    size_t boundary_faces_missing; /* input triangles that are not a boundary face */
    double surface_volume, tet_volume;
    double fill, overlap, void_share;   /* shares of the interior, measured by sampling */
    size_t samples_inside;              /* interior samples used */
    double sample_spacing;              /* mesh units */
    double fill_error_bound;            /* bound on |fill error| from boundary cells */
    size_t boundary_edges;              /* > 0: the surface is open; inside means generalized
                                           winding number >= 0.5, volumes are those of the
                                           surface with its holes capped */
    double min_dihedral_deg, mean_dihedral_deg, max_dihedral_deg;
    size_t dihedral_hist[SM_DIAG_HIST_BINS];
    double min_radius_ratio, mean_radius_ratio;  /* 3 r_in / R_circ, 1 = regular */
    size_t radius_ratio_below_01;
    size_t radius_ratio_hist[10];       /* 10 bins of 0.1 over [0, 1] */
    /* element quality for simulation: each tet's smallest dihedral angle; shares of tets
     * below 1, 5 and 10 degrees, its median (0.01-degree bins), and the smallest angle of
     * the input triangles (a prism over a triangle can never be better than its base) */
    double below_1_deg, below_5_deg, below_10_deg;
    double median_min_dihedral_deg;
    double surface_min_angle_deg;
    /* extrusion */
    double min_extrusion, mean_extrusion, max_extrusion;   /* mesh units */
    size_t zero_extrusions;
    size_t welded_points, dropped_tets, shortened_vertices;
    size_t welds_undone;        /* welds the kept shell's build gave back (a tet flat or
                                   inverted) */
    size_t weld_orders;         /* prism orders that build changed so that its welds stay */
    size_t slope_limited;       /* lengths reduced by the slope limit */
    sm_method_stats method;
    /* pre-processing (core/preprocess.h) */
    int preprocess_enabled;
    size_t preprocess_splits, preprocess_flips;
    /* validation and overlap repair (core/makevalid.h) */
    int repair_enabled, repair_rounds;
    size_t crossings_initial, crossings_final, surface_crossings, repair_shortened;
    int valid;                  /* 1: the shell passed every exact check */
    double invalid_at[3];       /* not valid: a point of a failing element */
    size_t redirected, pinned, lifted;  /* see sm_makevalid_stats */
    size_t diagonal_flips, diagonal_flips_rejected, relocated;
    size_t collapsed; /* close inner points welded after the repair (slivers removed) */
    size_t collapses_undone; /* welds of the collapse undone where a check failed */
    int shrink_rounds, grow_steps; /* see sm_makevalid_stats */
    size_t flattened; /* thin ends set to length 0 after the repair */
    size_t smoothed;  /* interior points moved inside their stars for quality */
    double sec_repair, sec_relocate, sec_diagonals, sec_collapse, sec_smooth;
    double raw_tet_volume;      /* before the overlap repair */
    size_t noverlap_sites;      /* <= SM_DIAG_MAX_OVERLAPS, found in the raw shell */
    sm_overlap_site overlap_sites[SM_DIAG_MAX_OVERLAPS];
    /* voids: 6-connected regions of interior samples covered by no tet */
    size_t void_regions;
    size_t nvoids;              /* <= SM_DIAG_MAX_VOIDS, largest first */
    sm_void_region voids[SM_DIAG_MAX_VOIDS];
    /* thickness per layer, and the kept share of the method's own extrusion length (its
     * estimate of the distance to the medial structure) after the slope limit and repair */
    sm_layer_thickness layer_thickness[SM_DIAG_MAX_LAYERS];
    double kept_min, kept_mean;
    int nstages;
    sm_stage_time stages[SM_DIAG_MAX_STAGES];
} sm_diag;

/* Adds (or accumulates into) a named stage time. */
void sm_diag_add_time(sm_diag *d, const char *stage, double seconds);

/* Counts the samples of the grid (first sample at lo + h/2, n[k] per axis) strictly inside
 * the tet q (exact orientations; shared faces count for neither tet) into cover, row by row
 * with exact tests only near the faces (exact != 0: every sample of the bounding box tested
 * exactly). Returns how many it counted. */
size_t sm_diag_tet_cover(const double *const q[4], const double lo[3], double h, const int n[3],
                         uint16_t *cover, int exact);

/* Computes counts, volumes, quality and the sampled fill/overlap of tets against surface.
 * samples: cells along the longest bbox side (e.g. 128). Leaves extrusion/weld/stage fields
 * untouched. */
sm_status sm_diag_compute(const sm_mesh *surface, const sm_tetmesh *tets, int samples,
                          const sm_progress *p, sm_diag *d, sm_report *r);

#endif
