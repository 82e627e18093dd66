/* shellmesh: the whole pipeline (see pipeline.h): repair -> SDF -> extrusion -> inversion
 * repair -> layers, split, weld -> diagnostics, timing every stage. */
#include "pipeline.h"
#include "alloc.h"
#include "aof.h"
#include "extrude.h"
#include "force.h"
#include "sdf.h"
#include "makevalid.h"
#include "potential.h"
#include "preprocess.h"
#include "shell.h"
#include "validate.h"
#include <stdio.h>
#include <stdlib.h>
#include <math.h>
#include <omp.h>
#include <string.h>
#include <time.h>

#define SM__SDF_OUTSIDE 6.0 /* cells */

/* an end point this many mean edge lengths off its neighbours' mean is rough */
#define SM__ROUGH_END 0.5

static double sm__now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void sm_params_default(sm_params *p)
{
    memset(p, 0, sizeof *p);
    p->method = SM_METHOD_FORCE;
    p->resolution = 128;
    p->rho = 0.9;
    p->layers = 1;
    p->spacing = SM_SPACING_UNIFORM;
    p->ratio = 1.5;
    p->max_length = 0.5;
    p->weld_tol = 1.0;
    p->weld_converge = 0.0;
    p->threads = 0;
    p->diag_samples = 128;
    p->keep_traces = 0;
    p->fix_overlaps = 1;
    p->allow_invalid = 0;
    p->slope = 2.0;
    p->delta = 0.1;
    p->jump = 1.0;
    p->gap = 0.1;
    p->unfold = 1;
    p->smooth = 50;
    p->stop_grad = 1e-3;
    p->stop_at_junction = 1;
    p->merge_tol = 0.5;
    p->exponent = 1;
    p->sphere_level = 2;
    p->step = 0.5;
    p->adaptive = 1;
    p->junction_tol = 1.0;
    p->critical = 2; /* auto */
    p->postprocess = 1;
    p->end_smooth = 10;
    p->preprocess = 0;
    p->split_area = 0.001;
    p->flip_angle = 0.001;
    p->preprocess_rounds = 2;
    p->medial = SM_MEDIAL_FILL;
    p->correction = SM_CORRECTION_BINARY;
    sm_repair_opts_default(&p->repair);
}

const char *sm_method_name(sm_method m)
{
    switch (m) {
    case SM_METHOD_SDF:
        return "sdf";
    case SM_METHOD_AOF:
        return "aof";
    case SM_METHOD_JUNCTIONS:
        return "junctions";
    case SM_METHOD_FORCE:
        return "force";
    case SM_METHOD_POTENTIAL:
        return "potential";
    }
    return "unknown";
}

int sm_method_from_name(const char *name, sm_method *out)
{
    static const sm_method all[] = {SM_METHOD_SDF, SM_METHOD_AOF, SM_METHOD_JUNCTIONS,
                                    SM_METHOD_FORCE, SM_METHOD_POTENTIAL};
    for (size_t i = 0; name && i < sizeof all / sizeof all[0]; i++)
        if (strcmp(name, sm_method_name(all[i])) == 0) {
            *out = all[i];
            return 0;
        }
    return -1;
}

const char *sm_medial_mode_name(sm_medial_mode m)
{
    switch (m) {
    case SM_MEDIAL_FILL:
        return "fill";
    case SM_MEDIAL_TRACE:
        return "trace";
    case SM_MEDIAL_IGNORE:
        return "ignore";
    }
    return "unknown";
}

int sm_medial_mode_from_name(const char *name, sm_medial_mode *out)
{
    static const sm_medial_mode all[] = {SM_MEDIAL_FILL, SM_MEDIAL_TRACE, SM_MEDIAL_IGNORE};
    for (size_t i = 0; name && i < sizeof all / sizeof all[0]; i++)
        if (strcmp(name, sm_medial_mode_name(all[i])) == 0) {
            *out = all[i];
            return 0;
        }
    return -1;
}

const char *sm_correction_name(sm_correction c)
{
    switch (c) {
    case SM_CORRECTION_BINARY:
        return "binary";
    case SM_CORRECTION_LINEAR:
        return "linear";
    case SM_CORRECTION_NONE:
        return "none";
    }
    return "unknown";
}

int sm_correction_from_name(const char *name, sm_correction *out)
{
    static const sm_correction all[] = {SM_CORRECTION_BINARY, SM_CORRECTION_LINEAR,
                                        SM_CORRECTION_NONE};
    for (size_t i = 0; name && i < sizeof all / sizeof all[0]; i++)
        if (strcmp(name, sm_correction_name(all[i])) == 0) {
            *out = all[i];
            return 0;
        }
    return -1;
}

#define SM__RANGE(cond, ...)                      \
    do {                                          \
        if (!(cond)) {                            \
            sm_report_error(r, __VA_ARGS__);      \
            return SM_EINVAL;                     \
        }                                         \
    } while (0)

sm_status sm_params_validate(const sm_params *p, sm_report *r)
{
    SM__RANGE(p->method == SM_METHOD_SDF || p->method == SM_METHOD_AOF ||
                  p->method == SM_METHOD_JUNCTIONS || p->method == SM_METHOD_FORCE ||
                  p->method == SM_METHOD_POTENTIAL,
              "method: unknown method (allowed: sdf, aof, junctions, force, potential)");
    SM__RANGE(p->resolution >= 8 && p->resolution <= 512,
              "resolution: %d is out of range (allowed: 8 to 512)", p->resolution);
    SM__RANGE(p->rho > -1.0 && p->rho < 1.0, "rho: %g is out of range (allowed: -1 < rho < 1)",
              p->rho);
    SM__RANGE(p->layers >= 0 && p->layers <= 64,
              "layers: %d is out of range (allowed: 1 to 64, or 0 = auto)", p->layers);
    SM__RANGE(p->spacing == SM_SPACING_UNIFORM || p->spacing == SM_SPACING_GEOMETRIC,
              "spacing: unknown (allowed: uniform, geometric)");
    SM__RANGE(p->ratio > 0.01 && p->ratio < 100.0,
              "ratio: %g is out of range (allowed: 0.01 < ratio < 100)", p->ratio);
    SM__RANGE(p->max_length > 0.0 && p->max_length <= 1.0,
              "max_length: %g is out of range (allowed: 0 < max_length <= 1, relative to the "
              "bounding-box diagonal)", p->max_length);
    SM__RANGE(p->weld_converge >= 0.0 && p->weld_converge <= 0.5,
              "weld_converge: %g is out of range (allowed: 0 to 0.5)", p->weld_converge);
    SM__RANGE(p->weld_tol >= 0.0 && p->weld_tol <= 4.0,
              "weld_tol: %g is out of range (allowed: 0 to 4 grid cells)", p->weld_tol);
    SM__RANGE(p->threads >= 0 && p->threads <= 256,
              "threads: %d is out of range (allowed: 0 to 256)", p->threads);
    SM__RANGE(p->fix_overlaps == 0 || p->fix_overlaps == 1, "repair: must be true or false");
    SM__RANGE(p->allow_invalid == 0 || p->allow_invalid == 1,
              "allow_invalid: must be true or false");
    SM__RANGE(p->slope >= 0.0 && p->slope <= 100.0,
              "slope: %g is out of range (allowed: 0 to 100; 0 = no limit)", p->slope);
    SM__RANGE(p->delta > 0.0 && p->delta < 1.0,
              "delta: %g is out of range (allowed: 0 < delta < 1)", p->delta);
    SM__RANGE(p->jump > 0.0 && p->jump <= 100.0,
              "jump: %g is out of range (allowed: 0 < jump <= 100)", p->jump);
    SM__RANGE(p->gap >= 0.0 && p->gap <= 4.0,
              "gap: %g is out of range (allowed: 0 to 4 grid cells)", p->gap);
    SM__RANGE(p->medial == SM_MEDIAL_FILL || p->medial == SM_MEDIAL_TRACE ||
                  p->medial == SM_MEDIAL_IGNORE,
              "medial: unknown (allowed: fill, trace, ignore)");
    SM__RANGE(p->correction == SM_CORRECTION_BINARY || p->correction == SM_CORRECTION_LINEAR ||
                  p->correction == SM_CORRECTION_NONE,
              "correction: unknown (allowed: binary, linear, none)");
    SM__RANGE(p->unfold == 0 || p->unfold == 1, "unfold: must be true or false");
    SM__RANGE(p->smooth >= 0 && p->smooth <= 400,
              "smooth: %d is out of range (allowed: 0 to 400 iterations)", p->smooth);
    SM__RANGE(p->stop_grad > 0.0 && p->stop_grad < 1.0,
              "stop_grad: %g is out of range (allowed: 0 < stop_grad < 1)", p->stop_grad);
    SM__RANGE(p->stop_at_junction == 0 || p->stop_at_junction == 1,
              "stop_at_junction: must be true or false");
    SM__RANGE(p->merge_tol > 0.0 && p->merge_tol <= 8.0,
              "merge_tol: %g is out of range (allowed: 0 < merge_tol <= 8 steps)", p->merge_tol);
    SM__RANGE(p->exponent >= 1 && p->exponent <= 8,
              "exponent: %d is out of range (allowed: 1 to 8)", p->exponent);
    SM__RANGE(p->sphere_level >= 0 && p->sphere_level <= 5,
              "sphere_level: %d is out of range (allowed: 0 to 5)", p->sphere_level);
    SM__RANGE(p->step > 0.0 && p->step <= 8.0,
              "step: %g is out of range (allowed: 0 < step <= 8 grid cells)", p->step);
    SM__RANGE(p->adaptive == 0 || p->adaptive == 1, "adaptive: must be true or false");
    SM__RANGE(p->junction_tol >= 0.0 && p->junction_tol <= 8.0,
              "junction_tol: %g is out of range (allowed: 0 to 8 steps)", p->junction_tol);
    SM__RANGE(p->critical >= 0 && p->critical <= 2,
              "trace_end: unknown (allowed: auto, junction, critical)");
    SM__RANGE(p->postprocess == 0 || p->postprocess == 1, "postprocess: must be true or false");
    SM__RANGE(p->end_smooth >= 0 && p->end_smooth <= 100,
              "end_smooth: %d is out of range (allowed: 0 to 100 passes)", p->end_smooth);
    SM__RANGE(p->preprocess == 0 || p->preprocess == 1, "preprocess: must be true or false");
    SM__RANGE(p->split_area > 0.0 && p->split_area <= 1.0,
              "split_area: %g is out of range (allowed: 0 < split_area <= 1, relative to the "
              "squared bounding-box diagonal)", p->split_area);
    SM__RANGE(p->flip_angle >= 0.0 && p->flip_angle <= 10.0,
              "flip_angle: %g is out of range (allowed: 0 to 10 degrees)", p->flip_angle);
    SM__RANGE(p->preprocess_rounds >= 1 && p->preprocess_rounds <= 8,
              "preprocess_rounds: %d is out of range (allowed: 1 to 8)", p->preprocess_rounds);
    SM__RANGE(p->diag_samples >= 16 && p->diag_samples <= 1024,
              "diag_samples: %d is out of range (allowed: 16 to 1024)", p->diag_samples);
    return SM_OK;
}

void sm_result_destroy(sm_result *res)
{
    if (!res)
        return;
    sm_mesh_destroy(res->surface);
    sm_mesh_destroy(res->inner);
    sm_tetmesh_destroy(res->tets);
    sm_traces_destroy(res->traces);
    sm_free(res);
}

static sm_status sm__inner_surface(const sm_mesh *m, const sm_extrusion *e, sm_mesh **out)
{
    sm_status st = sm_mesh_create(m->nv, m->nt, out);
    if (st != SM_OK)
        return st;
    for (size_t i = 0; i < m->nv; i++)
        for (int k = 0; k < 3; k++)
            (*out)->v[3 * i + (size_t)k] = m->v[3 * i + (size_t)k] + e->len[i] * e->dir[3 * i + (size_t)k];
    memcpy((*out)->t, m->t, m->nt * 3 * sizeof(uint32_t));
    return SM_OK;
}

/* An open surface must enclose something: some point just behind it (off a triangle, against
 * its outward normal) with a generalized winding number of at least 0.5. Checks points off
 * up to 64 triangles spread over the surface, at 1e-3 of their size, and 0.1 of it. */
static sm_status sm__check_inside(const sm_mesh *m, sm_report *r)
{
    size_t step = m->nt > 64 ? m->nt / 64 : 1;
    double best = -1;
    for (size_t t = 0; t < m->nt; t += step) {
        const uint32_t *tv = m->t + 3 * t;
        const double *a = m->v + 3 * (size_t)tv[0], *b = m->v + 3 * (size_t)tv[1],
                     *c = m->v + 3 * (size_t)tv[2];
        double u[3], w[3], n[3], len, ctr[3];
        for (int k = 0; k < 3; k++) {
            u[k] = b[k] - a[k];
            w[k] = c[k] - a[k];
            ctr[k] = (a[k] + b[k] + c[k]) / 3.0;
        }
        n[0] = u[1] * w[2] - u[2] * w[1];
        n[1] = u[2] * w[0] - u[0] * w[2];
        n[2] = u[0] * w[1] - u[1] * w[0];
        len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        if (!(len > 0))
            continue;
        for (int s = 0; s < 2; s++) {
            double off = (s ? 0.1 : 1e-3) * sqrt(len), q[3], wn;
            for (int k = 0; k < 3; k++)
                q[k] = ctr[k] - off * n[k] / len;
            wn = sm_mesh_winding_number(m, q);
            best = fmax(best, wn);
            if (wn >= 0.5)
                return SM_OK;
        }
    }
    sm_report_error(r, "the surface encloses no inside: it is open and no point behind it has a "
                       "generalized winding number of at least 0.5 (largest found %.3f); an open "
                       "skin or sheet has no solid to fill: close it or give it thickness", best);
    return SM_EOPEN;
}

#define SM__AUTO_MAX_LAYERS 16

/* layers auto: from the valid one-layer shell's lengths, each vertex takes as many layers as
 * make each about as high as its mean incident edge (a right prism's best 3-tet split is best
 * near height = edge: notes), 1..SM__AUTO_MAX_LAYERS, and neighbours differ by at most one
 * layer (relaxed downward, so transitions are single collapsed layers). The shell is then
 * built again with those counts (sm_shell_opts.vlayers) and validated; it replaces the
 * one-layer shell only if valid (repair normally has nothing left to do: the inner surface is
 * the same one). */
static sm_status sm__auto_layers(sm_result *res, sm_extrusion *ex, sm_shell_opts *sho,
                                 int repair, const sm_progress *pr, uint8_t **vl_out,
                                 sm_shell_stats *sst, sm_makevalid_stats *mv, sm_report *r)
{
    const sm_mesh *m = res->surface;
    const size_t nv = m->nv;
    double *esum = sm_calloc_array(nv ? nv : 1, sizeof(double));
    uint32_t *ecnt = sm_calloc_array(nv ? nv : 1, sizeof(uint32_t));
    uint8_t *vl = sm_malloc_array(nv ? nv : 1, 1);
    int lmax = 1, changed = 1;
    sm_status st = SM_OK;
    if (!esum || !ecnt || !vl) {
        st = SM_ENOMEM;
        goto out;
    }
    for (size_t t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++) {
            uint32_t a = m->t[3 * t + (size_t)k], b = m->t[3 * t + (size_t)(k + 1) % 3];
            double d = 0;
            for (int c = 0; c < 3; c++)
                d += (m->v[3 * (size_t)a + (size_t)c] - m->v[3 * (size_t)b + (size_t)c]) *
                     (m->v[3 * (size_t)a + (size_t)c] - m->v[3 * (size_t)b + (size_t)c]);
            d = sqrt(d);
            esum[a] += d;
            esum[b] += d;
            ecnt[a]++;
            ecnt[b]++;
        }
    for (size_t v = 0; v < nv; v++) {
        double e = ecnt[v] ? esum[v] / ecnt[v] : 0, n = e > 0 ? floor(ex->len[v] / e + 0.5) : 1;
        vl[v] = (uint8_t)(n < 1 ? 1 : n > SM__AUTO_MAX_LAYERS ? SM__AUTO_MAX_LAYERS : n);
    }
    for (int it = 0; it < 64 && changed; it++) {
        changed = 0;
        for (size_t t = 0; t < m->nt; t++)
            for (int k = 0; k < 3; k++) {
                uint32_t a = m->t[3 * t + (size_t)k], b = m->t[3 * t + (size_t)(k + 1) % 3];
                if (vl[a] > vl[b] + 1) { vl[a] = (uint8_t)(vl[b] + 1); changed = 1; }
                if (vl[b] > vl[a] + 1) { vl[b] = (uint8_t)(vl[a] + 1); changed = 1; }
            }
    }
    for (size_t v = 0; v < nv; v++)
        lmax = vl[v] > lmax ? vl[v] : lmax;
    if (lmax > 1) {
        sm_shell_opts o2 = *sho;
        sm_shell_stats s2;
        sm_makevalid_stats m2;
        sm_tetmesh *t2 = NULL;
        memset(&s2, 0, sizeof s2);
        o2.layers = lmax;
        o2.vlayers = vl;
        o2.relocate = 1; /* the quality mode: poor tets' inner points move too */
        o2.smooth = 1;
        st = sm_shell_build_valid(m, ex, &o2, repair, pr, &t2, &s2, &m2, r);
        if (st != SM_OK)
            goto out;
        if (m2.valid) {
            sm_tetmesh_destroy(res->tets);
            res->tets = t2;
            *sho = o2;
            /* the raw figures stay those of the method's extrusion (the first pass) */
            m2.initial_crossings = mv->initial_crossings;
            m2.initial_inverted = mv->initial_inverted;
            m2.raw_volume = mv->raw_volume;
            m2.nsites = mv->nsites;
            memcpy(m2.sites, mv->sites, sizeof m2.sites);
            m2.rounds += mv->rounds;
            m2.shortened_vertices += mv->shortened_vertices;
            m2.redirected += mv->redirected;
            m2.pinned += mv->pinned;
            m2.lifted += mv->lifted;
            m2.relocated += mv->relocated;
            m2.collapsed += mv->collapsed;
            m2.collapses_undone += mv->collapses_undone;
            m2.shrink_rounds += mv->shrink_rounds;
            m2.flattened += mv->flattened;
            m2.grow_steps += mv->grow_steps;
            m2.sec_repair += mv->sec_repair;
            m2.sec_relocate += mv->sec_relocate;
            m2.sec_diagonals += mv->sec_diagonals;
            m2.sec_collapse += mv->sec_collapse;
            m2.sec_smooth += mv->sec_smooth;
            m2.smoothed += mv->smoothed;
            *mv = m2;
            *sst = s2;
        } else {
            sm_tetmesh_destroy(t2);
            sm_report_warn(r, "auto_layers_dropped", 1, -1,
                           "layers auto: the %d-layer shell did not validate; the one-layer "
                           "shell is kept", lmax);
        }
    }
    *vl_out = sho->vlayers ? vl : NULL;
    if (!sho->vlayers)
        sm_free(vl);
    vl = NULL;
out:
    sm_free(vl);
    sm_free(esum);
    sm_free(ecnt);
    return st;
}

/* The invariant of every shell handed out: every tet positive by the exact predicate, no
 * crossing boundary faces (the validator's checks), every input triangle the face of exactly
 * one tet, and at least one tet. Otherwise SM_EINVALIDSHELL naming what failed and where,
 * unless allow_invalid (then a warning; an empty shell fails either way). */
static sm_status sm__check_valid(sm_result *res, const sm_makevalid_stats *mv,
                                 int allow_invalid, sm_report *r)
{
    const sm_diag *d = &res->diag;
    char where[160] = "", why[200] = "";
    if (res->tets->ntet == 0) {
        sm_report_error(r, "no valid shell: no tet could be built (every vertex has an empty "
                           "inward cone)");
        return SM_EINVALIDSHELL;
    }
    if (mv->valid && d->inverted_tets == 0 && d->boundary_faces_missing == 0)
        return SM_OK;
    {
        /* why: most often the input surface crosses itself (no thickness can fix that) */
        size_t pairs = 0;
        double at[3] = {0, 0, 0};
        sm_status st = sm_mesh_self_crossings(res->surface, 1000000, &pairs, at);
        if (st != SM_OK)
            return st;
        if (pairs) {
            res->diag.surface_crossings = pairs;
            snprintf(why, sizeof why, "; the input surface crosses or touches itself at %zu%s "
                     "triangle pairs, the first near (%.9g, %.9g, %.9g)", pairs,
                     pairs >= 1000000 ? " or more" : "", at[0], at[1], at[2]);
        }
    }
    if (!mv->valid)
        snprintf(where, sizeof where, "; a failing element is at (%.9g, %.9g, %.9g)",
                 mv->fail_at[0], mv->fail_at[1], mv->fail_at[2]);
    else if (mv->stuck_triangles) {
        const uint32_t *tv = res->surface->t + 3 * mv->first_stuck;
        double c[3];
        for (int k = 0; k < 3; k++)
            c[k] = (res->surface->v[3 * (size_t)tv[0] + (size_t)k] +
                    res->surface->v[3 * (size_t)tv[1] + (size_t)k] +
                    res->surface->v[3 * (size_t)tv[2] + (size_t)k]) / 3.0;
        snprintf(where, sizeof where, "; triangle %zu at (%.9g, %.9g, %.9g) has no corner "
                 "that can move inward", mv->first_stuck, c[0], c[1], c[2]);
    }
    if (allow_invalid) {
        sm_report_warn(r, "invalid_shell", mv->final_crossings + d->inverted_tets +
                       d->boundary_faces_missing, -1,
                       "the shell is NOT valid (kept because allow_invalid is set): %zu crossing "
                       "boundary-face pairs or folds, %zu inverted tets, %zu input triangles "
                       "without exactly one tet%s%s", mv->final_crossings, d->inverted_tets,
                       d->boundary_faces_missing, where, why);
        return SM_OK;
    }
    sm_report_error(r, "no valid shell: %zu crossing boundary-face pairs or folds, %zu inverted "
                       "or flat tets, %zu input triangles without exactly one tet remain%s%s "
                       "(allow_invalid keeps such a shell)",
                    mv->final_crossings, mv->final_inverted > d->inverted_tets
                                             ? mv->final_inverted : d->inverted_tets,
                    d->boundary_faces_missing, where, why);
    return SM_EINVALIDSHELL;
}

static sm_status sm__pipeline_run(const sm_mesh *input, const sm_params *p,
                                  const sm_progress *pr, sm_result **out, sm_report *r)
{
    sm_status st;
    sm_result *res = NULL;
    sm_grid *grid = NULL, *flux = NULL;
    sm_extrusion *ex = NULL;
    sm_sdf_opts so;
    sm_extrude_opts eo;
    sm_shell_opts sho;
    sm_shell_stats sst;
    sm_makevalid_stats mv;
    double *len_method = NULL; /* the method's own lengths, before the slope limit */
    uint8_t *vlayers = NULL;   /* layers auto: per-vertex layer counts */
    double t0, lo[3], hi[3], diag, h;

    *out = NULL;
    st = sm_params_validate(p, r);
    if (st != SM_OK)
        return st;
    res = sm_calloc_array(1, sizeof *res);
    if (!res) {
        if (r)
            sm_report_error(r, "%s", sm_status_str(SM_ENOMEM));
        return SM_ENOMEM;
    }
    memset(&sst, 0, sizeof sst);

#define SM__CHECK_CANCEL()             \
    do {                               \
        if (sm_progress_canceled(pr)) { \
            st = SM_ECANCELED;         \
            goto done;                 \
        }                              \
    } while (0)

    t0 = sm__now();
    sm_progress_update(pr, "repair", 0.0);
    st = sm_mesh_clone(input, &res->surface);
    if (st != SM_OK)
        goto done;
    {
        /* the potential method needs no inside/outside field: holes are accepted (with the
         * warning boundary_edges); the other methods refuse open input unless allow_open */
        sm_repair_opts ro = p->repair;
        if (p->method == SM_METHOD_POTENTIAL)
            ro.allow_open = 1;
        st = sm_repair(res->surface, &ro, &res->repair, r);
    }
    if (st != SM_OK)
        goto done;
    if (!res->repair.closed) {
        st = sm__check_inside(res->surface, r);
        if (st != SM_OK)
            goto done;
    }
    sm_progress_update(pr, "repair", 1.0);
    sm_diag_add_time(&res->diag, "repair", sm__now() - t0);
    SM__CHECK_CANCEL();

    if (p->preprocess) {
        sm_preprocess_opts po;
        sm_preprocess_stats ps;
        t0 = sm__now();
        sm_progress_update(pr, "preprocess", 0.0);
        sm_mesh_bbox(res->surface, lo, hi);
        diag = (hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
               (hi[2] - lo[2]) * (hi[2] - lo[2]);
        po.max_area = p->split_area * diag;
        po.flip_angle = p->flip_angle * M_PI / 180.0;
        po.rounds = p->preprocess_rounds;
        st = sm_preprocess(res->surface, &po, &ps, r);
        if (st != SM_OK)
            goto done;
        res->diag.preprocess_enabled = 1;
        res->diag.preprocess_splits = ps.splits;
        res->diag.preprocess_flips = ps.flips;
        sm_progress_update(pr, "preprocess", 1.0);
        sm_diag_add_time(&res->diag, "preprocess", sm__now() - t0);
        SM__CHECK_CANCEL();
    }

    sm_sdf_opts_default(&so);
    sm_mesh_bbox(res->surface, lo, hi);
    diag = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                (hi[2] - lo[2]) * (hi[2] - lo[2]));
    if (p->method == SM_METHOD_POTENTIAL) {
        /* no distance field: the same length scale as its cells (longest side over the
         * cells left after padding) sets steps, weld tolerance and tolerances */
        double ext = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
        h = ext / (double)(p->resolution - 2 * so.padding);
    } else {
        t0 = sm__now();
        so.resolution = p->resolution;
        so.threads = p->threads;
        /* the methods read the field inside and within a few cells outside (gradients at
         * the surface, the force flow's band): exact there, the sweeps' estimate beyond */
        so.outside = SM__SDF_OUTSIDE;
        st = sm_sdf_build(res->surface, &so, pr, &grid, r);
        if (st != SM_OK)
            goto done;
        h = grid->h;
        sm_diag_add_time(&res->diag, "sdf", sm__now() - t0);
        SM__CHECK_CANCEL();
    }

    t0 = sm__now();
    if (p->method == SM_METHOD_POTENTIAL) {
        sm_potential_opts po;
        sm_potential_opts_default(&po);
        po.m = p->exponent;
        po.level = p->sphere_level;
        po.step = p->step * h;
        po.adaptive = p->adaptive;
        po.junction_tol = p->junction_tol * po.step;
        po.critical = p->critical;
        po.max_length = p->max_length * diag;
        po.keep_traces = p->keep_traces;
        po.threads = p->threads;
        if (!res->repair.closed)
            sm_report_warn(r, "open_input", res->repair.boundary_edges, -1,
                           "the surface is not closed (%zu boundary edges): the potential "
                           "method traces it anyway; fill is measured against the "
                           "generalized winding number", res->repair.boundary_edges);
        st = sm_extrude_potential(res->surface, &po, pr, &ex, &res->diag.method, r);
    } else if (p->method == SM_METHOD_SDF) {
        memset(&eo, 0, sizeof eo);
        eo.rho = p->rho;
        eo.step = 0.5 * grid->h;
        eo.max_length = p->max_length * diag;
        eo.keep_traces = p->keep_traces;
        st = sm_extrude_sdf(res->surface, grid, &eo, pr, &ex, r);
    } else if (p->method == SM_METHOD_FORCE) {
        sm_force_opts fo;
        sm_force_opts_default(&fo);
        fo.smooth = p->smooth;
        fo.stop_grad = p->stop_grad;
        fo.stop_at_junction = p->stop_at_junction;
        fo.merge_tol = p->merge_tol;
        fo.step = 0.5 * grid->h;
        fo.max_length = p->max_length * diag;
        fo.unfold = p->unfold;
        fo.keep_traces = p->keep_traces;
        fo.threads = p->threads;
        st = sm_extrude_force(res->surface, grid, &fo, pr, &ex, &res->diag.method, r);
    } else {
        sm_aof_opts ao;
        st = sm_aof_build(grid, p->threads, pr, &flux, r);
        if (st != SM_OK)
            goto done;
        sm_diag_add_time(&res->diag, "aof", sm__now() - t0);
        t0 = sm__now();
        sm_aof_opts_default(&ao);
        ao.delta = p->delta;
        ao.jump = p->jump;
        ao.medial = p->medial;
        ao.correction = p->correction;
        ao.step = 0.5 * grid->h;
        ao.max_length = p->max_length * diag;
        ao.keep_traces = p->keep_traces;
        ao.gap = p->gap * grid->h;
        ao.unfold = p->unfold;
        if (p->method == SM_METHOD_JUNCTIONS)
            st = sm_extrude_junctions(res->surface, grid, flux, &ao, pr, &ex, &res->diag.method,
                                      r);
        else
            st = sm_extrude_aof(res->surface, grid, flux, &ao, pr, &ex, &res->diag.method, r);
    }
    if (st != SM_OK)
        goto done;
    sm_diag_add_time(&res->diag, "extrude", sm__now() - t0);
    SM__CHECK_CANCEL();

    t0 = sm__now();
    sm_progress_update(pr, "shell", 0.0);
    sho.layers = p->layers > 0 ? p->layers : 1;
    sho.spacing = p->spacing;
    sho.ratio = p->ratio;
    sho.weld_tol = p->weld_tol * h;
    sho.order = NULL;
    sho.vlayers = NULL;
    sho.weld_converge = p->weld_converge;
    sho.weld_block = NULL;
    /* force with a fixed layer count: inner points of poor tets move too (sm__relocate,
     * before the side diagonals and the collapse). Measured on 10 meshes (N = 128, one
     * layer): below 1 degree lower on 8 (bunny 0.39 -> 0.16 %, box 0.55 -> 0.11, pointy
     * and tube to 0), below 5 degrees lower on 8 (bunny 6.5 -> 4.2 %), fill -0.22 .. +0.10
     * points; three layers: box 0.93 -> 0.06 %, bunny 0.10 -> 0.03 %. With sdf, aof and
     * junctions it costs up to 1.3 points of fill (their end points lie on the medial
     * sheets), with potential it does not help; in the first pass of layers auto it cost
     * the box 0.7 points for nothing (that pass relocates anyway): off there
     * (docs/RESULTS.md) */
    sho.relocate = p->method == SM_METHOD_FORCE && p->layers > 0;
    /* inner edges of slivers collapse after the repair: 10 meshes x 5 methods, fill within
     * -0.4 .. +0.2 points, tets below 1 degree lower or equal on 49 of the 50 runs (bunny
     * force 4.6 -> 0.4 %; docs/RESULTS.md, "Slivers collapsed") */
    sho.collapse = 1;
    /* inner points of poor tets smoothed last (sm__smooth), but not in the first pass of
     * layers auto: its end points would become the second pass's directions (rocker-arm:
     * 15 % more repair rounds there, 7.6 -> 10.9 s of shell stage) and it smooths anyway */
    sho.smooth = p->layers != 0;
    /* growth back after the repair stops within a tenth of a cell (the traces' step is
     * half a cell): 10-25 % fewer repair rounds on the larger meshes, fill within 0.4
     * points on 10 meshes x 5 methods (a quarter cell cost the tube 0.8) */
    sho.grow_tol = 0.1 * h;
    /* layers auto (the quality mode): growth back may not make new tets below 1 degree.
     * Auto on 10 meshes: below 1 degree lower on every one (bunny 0.12 -> 0.04 %, box 5.5 ->
     * 0.9 %), fill -0.4 .. +1.6 points. At one layer it halves the share on the small meshes
     * (bunny 4.5 -> 1.7 %) but costs the bunny subdivided to 59k triangles 30-70 % more shell
     * time (7.7 -> 6.6-6.8 % there): off (docs/RESULTS.md) */
    sho.grow_min_deg = p->layers == 0 ? 1.0 : 0.0;
    len_method = sm_malloc_array(ex->nv, sizeof(double));
    if (!len_method) {
        st = SM_ENOMEM;
        goto done;
    }
    memcpy(len_method, ex->len, ex->nv * sizeof(double));
    if (p->method == SM_METHOD_POTENTIAL && p->end_smooth > 0) {
        /* rough end points (a half edge or more off their neighbours' mean) smoothed first.
         * Measured (10 passes, 10 meshes): fill +3.5 .. +7.5 points on bunny, spot,
         * cheburashka and rocker-arm, the six smooth shapes unchanged bit for bit; the other
         * methods' end points are not rough (fill within +-1.1, so they skip it) */
        st = sm_extrusion_smooth_rough(res->surface, ex, p->end_smooth, SM__ROUGH_END,
                                       &res->diag.method.end_smoothed);
        if (st != SM_OK)
            goto done;
    }
    {
        size_t limited = sm_extrusion_limit_slope(res->surface, ex, p->slope);
        res->diag.slope_limited = limited;
    }
    if (p->method == SM_METHOD_POTENTIAL && p->postprocess) {
        /* report 5.2: segments crossing other extruded faces are shortened before the exact
         * validation below (which then only has what this test misses left to repair) */
        st = sm_potential_postprocess(res->surface, ex, sho.weld_tol, 8, p->threads,
                                      &res->diag.method.post_shortened, r);
        if (st != SM_OK)
            goto done;
    }
    st = sm_shell_build_valid(res->surface, ex, &sho, p->fix_overlaps, pr, &res->tets, &sst, &mv, r);
    if (st != SM_OK)
        goto done;
    if (p->layers == 0 && mv.valid) {
        st = sm__auto_layers(res, ex, &sho, p->fix_overlaps, pr, &vlayers, &sst, &mv, r);
        if (st != SM_OK)
            goto done;
    }
    if (sst.shortened_vertices)
        sm_report_warn(r, "shortened_extrusions", sst.shortened_vertices, -1,
                       "%zu extrusions were shortened so that no tet is inverted (%zu to zero "
                       "length)",
                       sst.shortened_vertices, sst.collapsed_vertices);
    res->diag.repair_enabled = p->fix_overlaps;
    res->diag.repair_rounds = mv.rounds;
    res->diag.crossings_initial = mv.initial_crossings;
    res->diag.crossings_final = mv.final_crossings;
    res->diag.surface_crossings = mv.surface_crossings;
    res->diag.repair_shortened = mv.shortened_vertices;
    res->diag.valid = mv.valid;
    memcpy(res->diag.invalid_at, mv.fail_at, sizeof mv.fail_at);
    res->diag.redirected = mv.redirected;
    res->diag.pinned = mv.pinned;
    res->diag.lifted = mv.lifted;
    res->diag.diagonal_flips = mv.diagonal_flips;
    res->diag.relocated = mv.relocated;
    res->diag.collapsed = mv.collapsed;
    res->diag.collapses_undone = mv.collapses_undone;
    res->diag.shrink_rounds = mv.shrink_rounds;
    res->diag.flattened = mv.flattened;
    res->diag.grow_steps = mv.grow_steps;
    res->diag.sec_repair = mv.sec_repair;
    res->diag.sec_relocate = mv.sec_relocate;
    res->diag.sec_diagonals = mv.sec_diagonals;
    res->diag.sec_collapse = mv.sec_collapse;
    res->diag.sec_smooth = mv.sec_smooth;
    res->diag.smoothed = mv.smoothed;
    res->diag.diagonal_flips_rejected = mv.diagonal_flips_rejected;
    res->diag.raw_tet_volume = mv.raw_volume;
    res->diag.noverlap_sites = mv.nsites;
    memcpy(res->diag.overlap_sites, mv.sites, sizeof mv.sites);
    {
        /* thickness per layer, and the share of the method's own length that was kept */
        double s[SM_DIAG_MAX_LAYERS + 1], kmin = 1e300, ksum = 0;
        size_t kn = 0;
        sm_shell_layer_fractions(sho.layers, p->spacing, p->ratio, s);
        for (int l = 0; l < sho.layers && l < SM_DIAG_MAX_LAYERS; l++) {
            sm_layer_thickness *lt = &res->diag.layer_thickness[l];
            double sum = 0;
            lt->min = 1e300;
            lt->max = 0;
            for (size_t i = 0; i < ex->nv; i++) {
                /* layers auto: vertex i's own layers, none past its count */
                double th = (sm_shell_frac(&sho, s, (size_t)l + 1, i) -
                             sm_shell_frac(&sho, s, (size_t)l, i)) * ex->len[i];
                sum += th;
                lt->min = fmin(lt->min, th);
                lt->max = fmax(lt->max, th);
            }
            lt->mean = ex->nv ? sum / (double)ex->nv : 0;
        }
        for (size_t i = 0; i < ex->nv; i++)
            if (len_method[i] > 0) {
                double k = ex->len[i] / len_method[i];
                kmin = fmin(kmin, k);
                ksum += k;
                kn++;
            }
        res->diag.kept_min = kn ? kmin : 1.0;
        res->diag.kept_mean = kn ? ksum / (double)kn : 1.0;
    }
    st = sm__inner_surface(res->surface, ex, &res->inner);
    if (st != SM_OK)
        goto done;
    sm_progress_update(pr, "shell", 1.0);
    sm_diag_add_time(&res->diag, "shell", sm__now() - t0);
    SM__CHECK_CANCEL();

    {
        double lsum = 0, lmin = 1e300, lmax = 0;
        size_t zero = 0;
        for (size_t i = 0; i < ex->nv; i++) {
            double l = ex->len[i];
            lsum += l;
            if (l < lmin) lmin = l;
            if (l > lmax) lmax = l;
            zero += l <= 0.0;
        }
        res->diag.min_extrusion = ex->nv ? lmin : 0;
        res->diag.max_extrusion = lmax;
        res->diag.mean_extrusion = ex->nv ? lsum / (double)ex->nv : 0;
        res->diag.zero_extrusions = zero;
        res->diag.welded_points = sst.welded_points;
        res->diag.dropped_tets = sst.dropped_tets;
        res->diag.welds_undone = sst.unwelded_points;
        res->diag.weld_orders = sst.weld_orders;
        res->diag.shortened_vertices = sst.shortened_vertices;
    }

    t0 = sm__now();
    st = sm_diag_compute(res->surface, res->tets, p->diag_samples, pr, &res->diag, r);
    if (st != SM_OK)
        goto done;
    sm_diag_add_time(&res->diag, "diagnostics", sm__now() - t0);
    st = sm__check_valid(res, &mv, p->allow_invalid, r);
    if (st != SM_OK)
        goto done;
    if (p->keep_traces) {
        res->traces = ex->traces;
        ex->traces = NULL;
    }
    *out = res;
    res = NULL;
done:
    if (st != SM_OK && st != SM_ECANCELED && r && !r->error[0])
        sm_report_error(r, "%s", sm_status_str(st));
    sm_grid_destroy(grid);
    sm_free(len_method);
    sm_free(vlayers);
    sm_grid_destroy(flux);
    sm_extrusion_destroy(ex);
    sm_result_destroy(res);
    return st;
#undef SM__CHECK_CANCEL
}

/* The stages that take no thread count of their own (validation, diagnostics, the shell's
 * checks) use the calling thread's OpenMP default; p->threads caps them too for the length
 * of the run (a per-thread setting in OpenMP, so other jobs' threads are not touched). With
 * one thread every run of the same input makes the same allocations in the same order,
 * which the fault-injection tests rely on. */
sm_status sm_pipeline_run(const sm_mesh *input, const sm_params *p, const sm_progress *pr,
                          sm_result **out, sm_report *r)
{
    const int saved = omp_get_max_threads();
    sm_status st;
    if (p && p->threads > 0)
        omp_set_num_threads(p->threads);
    st = sm__pipeline_run(input, p, pr, out, r);
    if (p && p->threads > 0)
        omp_set_num_threads(saved);
    return st;
}
