/* shellmesh: the overlap repair loop: build, validate, shorten the extrusions of vertices
 * whose inner faces cross (factor 0.7 per round), until the shell validates. After
 * SM__MV_ROUNDS rounds the offending extrusions are cut to a tiny positive length, where
 * the shell is a thin offset of the surface along directions inside each vertex's cone. */
#include "makevalid.h"
#include "alloc.h"
#include <string.h>

#define SM__MV_ROUNDS 24
#define SM__MV_FACTOR 0.7
#define SM__MV_FLOOR 1e-4   /* final fallback length, relative to the original length */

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
    unsigned char *bad = NULL, *vbad = NULL, *ever = NULL;
    double *len0 = NULL;
    sm_tetmesh *tm = NULL;
    sm_validate_result vr;

    *out = NULL;
    memset(vst, 0, sizeof *vst);
    label_point = sm_malloc_array(nl, sizeof(uint32_t));
    vbad = sm_malloc_array(nv, 1);
    ever = sm_calloc_array(nv, 1);
    len0 = sm_malloc_array(nv, sizeof(double));
    if (!label_point || !vbad || !ever || !len0) {
        st = SM_ENOMEM;
        goto done;
    }
    memcpy(len0, e->len, nv * sizeof(double));
    for (int round = 0;; round++) {
        size_t nbad = 0;
        sm_shell_stats tmp;
        memset(&tmp, 0, sizeof tmp);
        st = sm_shell_fix_inverted(m, o, e, &tmp);
        if (st != SM_OK)
            goto done;
        sm_tetmesh_destroy(tm);
        tm = NULL;
        st = sm_shell_build(m, e, o, &tm, label_point, &tmp, NULL);
        if (st != SM_OK)
            goto done;
        if (sst && round == 0) {
            sst->shortened_vertices += tmp.shortened_vertices;
            sst->collapsed_vertices += tmp.collapsed_vertices;
        }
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
        st = sm_validate_shell(tm, bad, &vr, NULL, 0);
        if (st != SM_OK)
            goto done;
        vst->rounds = round + 1;
        if (round == 0) {
            vst->initial_crossings = vr.crossing_pairs + vr.wrapped_components;
            vst->raw_volume = sm__tet_volume(tm);
        }
        vst->final_crossings = vr.crossing_pairs + vr.wrapped_components;
        vst->surface_crossings = vr.surface_pairs;
        if (!repair || (vr.crossing_pairs == 0 && vr.inverted_tets == 0 &&
                        vr.wrapped_components == 0))
            break;
        if (sm_progress_canceled(p)) {
            st = SM_ECANCELED;
            goto done;
        }
        sm_progress_update(p, "validate", (double)(round + 1) / SM__MV_ROUNDS);
        /* a vertex is offending when any of its inner labels maps to a flagged point */
        memset(vbad, 0, nv);
        for (size_t l = 1; l <= (size_t)o->layers; l++)
            for (size_t v = 0; v < nv; v++) {
                uint32_t pt = label_point[l * nv + v];
                if (pt != UINT32_MAX && bad[pt])
                    vbad[v] = 1;
            }
        for (size_t v = 0; v < nv; v++) {
            if (!vbad[v] || e->len[v] <= 0)
                continue;
            nbad++;
            if (!ever[v]) {
                ever[v] = 1;
                vst->shortened_vertices++;
            }
            if (round + 1 >= SM__MV_ROUNDS)
                e->len[v] = len0[v] * SM__MV_FLOOR < e->len[v] ? len0[v] * SM__MV_FLOOR
                                                                : e->len[v] * SM__MV_FACTOR;
            else
                e->len[v] *= SM__MV_FACTOR;
        }
        if (nbad == 0 || round + 1 >= SM__MV_ROUNDS + 8)
            break; /* nothing movable is involved (the input surface crosses itself) */
    }
    vst->final_volume = sm__tet_volume(tm);
    if (vst->shortened_vertices)
        sm_report_warn(r, "overlap_repair", vst->shortened_vertices, -1,
                       "%zu extrusions were shortened to remove %zu crossing face pairs "
                       "(%d rounds; tet volume %.6g -> %.6g)",
                       vst->shortened_vertices, vst->initial_crossings, vst->rounds,
                       vst->raw_volume, vst->final_volume);
    if (vst->final_crossings)
        sm_report_warn(r, "overlaps_left", vst->final_crossings, -1,
                       "%zu crossing boundary-face pairs remain%s", vst->final_crossings,
                       repair ? " after repair" : " (repair is off)");
    if (vst->surface_crossings)
        sm_report_warn(r, "surface_self_intersections", vst->surface_crossings, -1,
                       "the input surface crosses itself at %zu face pairs",
                       vst->surface_crossings);
    *out = tm;
    tm = NULL;
done:
    sm_tetmesh_destroy(tm);
    sm_free(label_point);
    sm_free(bad);
    sm_free(vbad);
    sm_free(ever);
    sm_free(len0);
    return st;
}
