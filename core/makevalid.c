/* shellmesh: building a shell that validates (no inverted or flat tets, no crossing boundary
 * faces, no wrapped boundary components, hence no overlaps) while keeping as much thickness
 * as possible: a per-vertex bisection on the extrusion length.
 *   shrink: vertices of offending elements are shortened (x 0.9) until the shell validates;
 *   grow:   every shortened vertex then tries the midpoint between its last valid length
 *           and the shortest length known to fail; failures revert, successes stay.
 * Guaranteed end: the rounds are bounded; after SM__MV_SHRINK rounds offending lengths drop
 * to a tiny fraction of the original (a thin offset along directions inside each vertex's
 * inward cone), and a failed growth round can always revert to the last valid shell. */
#include "makevalid.h"
#include "alloc.h"
#include <math.h>
#include <string.h>

#define SM__MV_SHRINK 40      /* shrink rounds before the fallback length */
#define SM__MV_FACTOR 0.9
#define SM__MV_FLOOR 1e-4     /* fallback length, relative to the original length */
#define SM__MV_GROW 12         /* bisection steps of the growth phase */
#define SM__MV_MAX_ROUNDS 96  /* hard bound on build/validate rounds */

static double sm__tet_volume(const sm_tetmesh *t)
{
    double v = 0;
    for (size_t i = 0; i < t->ntet; i++)
        v += sm_det3(t->p + 3 * (size_t)t->tet[4 * i], t->p + 3 * (size_t)t->tet[4 * i + 1],
                     t->p + 3 * (size_t)t->tet[4 * i + 2], t->p + 3 * (size_t)t->tet[4 * i + 3]);
    return v / 6.0;
}

sm_status sm_shell_build_valid(const sm_mesh *m, sm_extrusion *e, const sm_shell_opts *o,
                               int repair, const sm_progress *p, sm_tetmesh **out,
                               sm_shell_stats *sst, sm_makevalid_stats *vst, sm_report *r)
{
    const size_t nv = m->nv, nl = ((size_t)o->layers + 1) * nv;
    sm_status st = SM_OK;
    uint32_t *label_point = NULL;
    unsigned char *bad = NULL, *vbad = NULL, *ever = NULL, *tried = NULL;
    double *len0 = NULL, *good = NULL, *fail = NULL;
    sm_tetmesh *tm = NULL, *best = NULL;
    sm_validate_result vr;
    size_t pairs[2 * SM_DIAG_MAX_OVERLAPS];
    int have_good = 0, grow_steps = 0, shrink_rounds = 0;

    *out = NULL;
    memset(vst, 0, sizeof *vst);
    label_point = sm_malloc_array(nl, sizeof(uint32_t));
    vbad = sm_malloc_array(nv, 1);
    ever = sm_calloc_array(nv, 1);
    tried = sm_calloc_array(nv, 1);
    len0 = sm_malloc_array(nv, sizeof(double));
    good = sm_malloc_array(nv, sizeof(double));
    fail = sm_malloc_array(nv, sizeof(double));
    if (!label_point || !vbad || !ever || !tried || !len0 || !good || !fail) {
        st = SM_ENOMEM;
        goto done;
    }
    memcpy(len0, e->len, nv * sizeof(double));
    for (size_t v = 0; v < nv; v++)
        fail[v] = INFINITY;
    for (int round = 0; round < SM__MV_MAX_ROUNDS; round++) {
        sm_shell_stats tmp;
        int valid, any_untried = 0;
        memset(&tmp, 0, sizeof tmp);
        sm_tetmesh_destroy(tm);
        tm = NULL;
        st = sm_shell_build(m, e, o, &tm, label_point, &tmp, NULL);
        if (st != SM_OK)
            goto done;
        if (sst) {
            sst->welded_points = tmp.welded_points;
            sst->unwelded_points = tmp.unwelded_points;
            sst->dropped_tets = tmp.dropped_tets;
        }
        sm_free(bad);
        bad = sm_calloc_array(tm->np, 1);
        if (!bad) {
            st = SM_ENOMEM;
            goto done;
        }
        st = sm_validate_shell(tm, bad, &vr, round == 0 ? pairs : NULL,
                               round == 0 ? SM_DIAG_MAX_OVERLAPS : 0);
        if (st != SM_OK)
            goto done;
        vst->rounds = round + 1;
        valid = vr.crossing_pairs == 0 && vr.inverted_tets == 0 && vr.flat_tets == 0 &&
                vr.wrapped_components == 0 && vr.folded_edges == 0 && vr.folded_points == 0;
        if (round == 0) {
            vst->nsites = vr.crossing_pairs < SM_DIAG_MAX_OVERLAPS ? vr.crossing_pairs
                                                                   : SM_DIAG_MAX_OVERLAPS;
            for (size_t k = 0; k < vst->nsites; k++) {
                sm_overlap_site *o2 = &vst->sites[k];
                o2->tet_a = (uint32_t)pairs[2 * k];
                o2->tet_b = (uint32_t)pairs[2 * k + 1];
                for (int c = 0; c < 3; c++) {
                    double sa = 0, sb = 0;
                    for (int q = 0; q < 4; q++) {
                        sa += tm->p[3 * (size_t)tm->tet[4 * (size_t)o2->tet_a + (size_t)q] + (size_t)c];
                        sb += tm->p[3 * (size_t)tm->tet[4 * (size_t)o2->tet_b + (size_t)q] + (size_t)c];
                    }
                    o2->at[c] = (sa + sb) / 8.0;
                }
            }
            vst->initial_crossings = vr.crossing_pairs + vr.wrapped_components +
                                     vr.folded_edges + vr.folded_points;
            vst->initial_inverted = vr.inverted_tets + vr.flat_tets;
            vst->raw_volume = sm__tet_volume(tm);
        }
        vst->final_crossings = vr.crossing_pairs + vr.wrapped_components + vr.folded_edges +
                               vr.folded_points;
        vst->final_inverted = vr.inverted_tets + vr.flat_tets;
        vst->surface_crossings = vr.surface_pairs;
        if (!repair)
            break;
        if (sm_progress_canceled(p)) {
            st = SM_ECANCELED;
            goto done;
        }
        sm_progress_update(p, "validate", fmin(1.0, (double)(round + 1) / (SM__MV_SHRINK + SM__MV_GROW)));
        if (valid) {
            /* the current lengths are valid: keep the shell, then try to grow back */
            int grew = 0;
            memcpy(good, e->len, nv * sizeof(double));
            have_good = 1;
            sm_tetmesh_destroy(best);
            best = tm;
            tm = NULL;
            if (grow_steps >= SM__MV_GROW)
                break;
            grow_steps++;
            memset(tried, 0, nv);
            for (size_t v = 0; v < nv; v++) {
                double hi = fmin(fail[v], len0[v]);
                if (hi > e->len[v] * (1.0 + 1e-3) && hi - e->len[v] > 1e-12) {
                    e->len[v] = 0.5 * (e->len[v] + hi);
                    tried[v] = 1;
                    grew = 1;
                }
            }
            if (!grew)
                break;
            continue;
        }
        /* offending vertices: any inner label of theirs maps to a flagged point */
        memset(vbad, 0, nv);
        for (size_t l = 1; l <= (size_t)o->layers; l++)
            for (size_t v = 0; v < nv; v++) {
                uint32_t pt = label_point[l * nv + v];
                if (pt != UINT32_MAX && bad[pt] && e->len[v] > 0)
                    vbad[v] = 1;
            }
        if (have_good) {
            /* a growth step failed: flagged tried vertices keep their last valid length and
             * remember the failing one; if an untried vertex is involved the interplay is
             * unclear, so every tried vertex reverts (the last valid shell comes back) */
            for (size_t v = 0; v < nv; v++)
                if (vbad[v] && !tried[v])
                    any_untried = 1;
            for (size_t v = 0; v < nv; v++) {
                if (!tried[v])
                    continue;
                if (vbad[v] || any_untried) {
                    /* with an unclear interplay every tried length counts as failing, so
                     * the next growth step is smaller (bisection still converges) */
                    fail[v] = e->len[v];
                    e->len[v] = good[v];
                }
            }
            memset(tried, 0, nv);
            grow_steps++;
            if (grow_steps >= SM__MV_GROW) {
                memcpy(e->len, good, nv * sizeof(double));
                break; /* best holds the last valid shell */
            }
            continue;
        }
        {
            size_t nbad = 0;
            shrink_rounds++;
            for (size_t v = 0; v < nv; v++) {
                if (!vbad[v])
                    continue;
                nbad++;
                if (!ever[v]) {
                    ever[v] = 1;
                    vst->shortened_vertices++;
                }
                fail[v] = fmin(fail[v], e->len[v]);
                if (shrink_rounds >= SM__MV_SHRINK)
                    e->len[v] = fmin(e->len[v] * SM__MV_FACTOR, len0[v] * SM__MV_FLOOR);
                else
                    e->len[v] *= SM__MV_FACTOR;
            }
            if (nbad == 0)
                break; /* nothing movable is involved: the input surface crosses itself */
        }
    }
    if (best) {
        sm_tetmesh_destroy(tm);
        tm = best;
        best = NULL;
        memcpy(e->len, good, nv * sizeof(double));
        vst->final_crossings = 0;
        vst->final_inverted = 0;
    }
    vst->final_volume = sm__tet_volume(tm);
    {
        size_t shorter = 0;
        for (size_t v = 0; v < nv; v++)
            shorter += e->len[v] < len0[v];
        vst->shortened_vertices = shorter;
    }
    if (vst->shortened_vertices)
        sm_report_warn(r, "overlap_repair", vst->shortened_vertices, -1,
                       "%zu extrusions were shortened to remove %zu crossing face pairs and "
                       "%zu inverted or flat tets (%d rounds; tet volume %.6g -> %.6g)",
                       vst->shortened_vertices, vst->initial_crossings, vst->initial_inverted,
                       vst->rounds, vst->raw_volume, vst->final_volume);
    if (vst->final_crossings || vst->final_inverted)
        sm_report_warn(r, "invalid_left", vst->final_crossings + vst->final_inverted, -1,
                       "%zu crossing boundary-face pairs and %zu inverted or flat tets remain%s",
                       vst->final_crossings, vst->final_inverted,
                       repair ? " after repair" : " (repair is off)");
    if (vst->surface_crossings)
        sm_report_warn(r, "surface_self_intersections", vst->surface_crossings, -1,
                       "the input surface crosses itself at %zu face pairs",
                       vst->surface_crossings);
    *out = tm;
    tm = NULL;
done:
    sm_tetmesh_destroy(tm);
    sm_tetmesh_destroy(best);
    sm_free(label_point);
    sm_free(bad);
    sm_free(vbad);
    sm_free(ever);
    sm_free(tried);
    sm_free(len0);
    sm_free(good);
    sm_free(fail);
    return st;
}
