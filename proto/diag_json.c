/* shellmesh: diagnostics as JSON (see diag_json.h). Numbers read back bit-identical (counts
 * are exact below 2^53); NaN and infinities become null. */
#include "diag_json.h"
#include <cJSON.h>
#include <math.h>
#include <string.h>
#include "../core/alloc.h"
#include "params.h"

/* Adds a number, or null when it is not finite; returns 0 on allocation failure. */
static int add_num(cJSON *o, const char *k, double v)
{
    cJSON *it = sm__json_number(v);
    if (!it || !cJSON_AddItemToObject(o, k, it)) {
        cJSON_Delete(it);
        return 0;
    }
    return 1;
}

static cJSON *size_array(const size_t *v, size_t n)
{
    cJSON *a = cJSON_CreateArray();
    for (size_t i = 0; a && i < n; i++) {
        cJSON *it = cJSON_CreateNumber((double)v[i]);
        if (!it || !cJSON_AddItemToArray(a, it)) {
            cJSON_Delete(it);
            cJSON_Delete(a);
            return NULL;
        }
    }
    return a;
}

static cJSON *vec3(const double v[3])
{
    cJSON *a = cJSON_CreateArray();
    for (int k = 0; a && k < 3; k++) {
        cJSON *it = sm__json_number(v[k]);
        if (!it || !cJSON_AddItemToArray(a, it)) {
            cJSON_Delete(it);
            cJSON_Delete(a);
            return NULL;
        }
    }
    return a;
}

static int add_obj(cJSON *o, const char *k, cJSON *child)
{
    if (!child)
        return 0;
    if (!cJSON_AddItemToObject(o, k, child)) {
        cJSON_Delete(child);
        return 0;
    }
    return 1;
}

static cJSON *repair_json(const sm_repair_stats *s)
{
    cJSON *o = cJSON_CreateObject();
    int ok = o != NULL;
    ok = ok && add_num(o, "welded_vertices", (double)s->welded_vertices);
    ok = ok && add_num(o, "unused_vertices", (double)s->unused_vertices);
    ok = ok && add_num(o, "degenerate_triangles", (double)s->degenerate_triangles);
    ok = ok && add_num(o, "degenerate_flips", (double)s->degenerate_flips);
    ok = ok && add_num(o, "duplicate_triangles", (double)s->duplicate_triangles);
    ok = ok && add_num(o, "flipped_triangles", (double)s->flipped_triangles);
    ok = ok && add_num(o, "components", (double)s->components);
    ok = ok && add_num(o, "inverted_components", (double)s->inverted_components);
    ok = ok && add_num(o, "boundary_edges", (double)s->boundary_edges);
    ok = ok && add_num(o, "nonmanifold_edges", (double)s->nonmanifold_edges);
    ok = ok && cJSON_AddBoolToObject(o, "closed", s->closed != 0);
    if (!ok) {
        cJSON_Delete(o);
        return NULL;
    }
    return o;
}

static cJSON *warnings_json(const sm_report *rep)
{
    cJSON *a = cJSON_CreateArray();
    size_t n = rep ? rep->nwarnings : 0;
    if (n > SM_REPORT_MAX_WARNINGS)
        n = SM_REPORT_MAX_WARNINGS;
    for (size_t i = 0; a && i < n; i++) {
        const sm_warning *w = &rep->warnings[i];
        cJSON *o = cJSON_CreateObject();
        int ok = o && cJSON_AddItemToArray(a, o);
        if (!ok)
            cJSON_Delete(o);
        ok = ok && cJSON_AddStringToObject(o, "code", w->code);
        ok = ok && add_num(o, "count", (double)w->count);
        ok = ok && add_num(o, "first", (double)w->first);
        ok = ok && cJSON_AddStringToObject(o, "message", w->message);
        if (!ok) {
            cJSON_Delete(a);
            return NULL;
        }
    }
    return a;
}

cJSON *sm__diag_cjson(const sm_result *res, const sm_report *rep, const sm_params *p,
                      sm_tet_format fmt)
{
    const sm_diag *d = &res->diag;
    cJSON *o = cJSON_CreateObject(), *sub;
    int nl = d->layers < 0 ? 0 : d->layers > SM_DIAG_MAX_LAYERS ? SM_DIAG_MAX_LAYERS : d->layers;
    int ns = d->nstages < 0 ? 0 : d->nstages > SM_DIAG_MAX_STAGES ? SM_DIAG_MAX_STAGES : d->nstages;
    double total = 0;
    int ok = o != NULL;

    ok = ok && add_num(o, "surface_vertices", (double)d->surface_vertices);
    ok = ok && add_num(o, "surface_triangles", (double)d->surface_triangles);
    ok = ok && add_num(o, "points", (double)d->points);
    ok = ok && add_num(o, "tets", (double)d->tets);
    ok = ok && add_obj(o, "tets_per_layer", size_array(d->tets_per_layer, (size_t)nl));
    ok = ok && add_num(o, "inverted_tets", (double)d->inverted_tets);
    ok = ok && add_num(o, "surface_volume", d->surface_volume);
    ok = ok && add_num(o, "tet_volume", d->tet_volume);
    ok = ok && add_num(o, "fill", d->fill);
    ok = ok && add_num(o, "overlap", d->overlap);
    ok = ok && add_num(o, "void", d->void_share);
    ok = ok && add_num(o, "min_dihedral_deg", d->min_dihedral_deg);
    ok = ok && add_num(o, "mean_dihedral_deg", d->mean_dihedral_deg);
    ok = ok && add_num(o, "max_dihedral_deg", d->max_dihedral_deg);
    ok = ok && add_obj(o, "dihedral_histogram", size_array(d->dihedral_hist, SM_DIAG_HIST_BINS));

    ok = ok && add_obj(o, "quality", sub = cJSON_CreateObject());
    ok = ok && add_num(sub, "below_1_deg", d->below_1_deg);
    ok = ok && add_num(sub, "below_5_deg", d->below_5_deg);
    ok = ok && add_num(sub, "below_10_deg", d->below_10_deg);
    ok = ok && add_num(sub, "median_min_dihedral_deg", d->median_min_dihedral_deg);
    ok = ok && add_num(sub, "surface_min_angle_deg", d->surface_min_angle_deg);
    ok = ok && add_obj(o, "radius_ratio", sub = cJSON_CreateObject());
    ok = ok && add_num(sub, "min", d->min_radius_ratio);
    ok = ok && add_num(sub, "mean", d->mean_radius_ratio);
    ok = ok && add_num(sub, "below_0_1", (double)d->radius_ratio_below_01);
    ok = ok && add_obj(sub, "histogram", size_array(d->radius_ratio_hist, 10));

    ok = ok && add_obj(o, "extrusion", sub = cJSON_CreateObject());
    ok = ok && add_num(sub, "min", d->min_extrusion);
    ok = ok && add_num(sub, "mean", d->mean_extrusion);
    ok = ok && add_num(sub, "max", d->max_extrusion);
    ok = ok && add_num(sub, "zero", (double)d->zero_extrusions);
    ok = ok && add_num(sub, "shortened", (double)d->shortened_vertices);
    ok = ok && add_num(sub, "slope_limited", (double)d->slope_limited);

    ok = ok && add_obj(o, "method_stats", sub = cJSON_CreateObject());
    ok = ok && add_num(sub, "medial_vertices", (double)d->method.medial);
    ok = ok && add_num(sub, "hit_medial", (double)d->method.hit_medial);
    ok = ok && add_num(sub, "crossed", (double)d->method.crossed);
    ok = ok && add_num(sub, "corrected", (double)d->method.corrected);
    ok = ok && add_num(sub, "slipped_off", (double)d->method.slipped_off);
    ok = ok && add_num(sub, "discontinuity", (double)d->method.discontinuity);
    ok = ok && add_num(sub, "ignored", (double)d->method.ignored);
    ok = ok && add_num(sub, "filled", (double)d->method.filled);
    ok = ok && add_num(sub, "unfolded", (double)d->method.unfolded);
    ok = ok && add_num(sub, "junctions", (double)d->method.junctions);
    ok = ok && add_num(sub, "snapped", (double)d->method.snapped);
    ok = ok && add_num(sub, "merged", (double)d->method.merged);
    ok = ok && add_num(sub, "reversed", (double)d->method.reversed);
    ok = ok && add_num(sub, "stalled", (double)d->method.stalled);
    ok = ok && add_num(sub, "rays", (double)d->method.rays);
    ok = ok && add_num(sub, "evaluations", (double)d->method.evaluations);
    ok = ok && add_num(sub, "steps", (double)d->method.steps);
    ok = ok && add_num(sub, "escapes", (double)d->method.escapes);
    ok = ok && add_num(sub, "outside", (double)d->method.outside);
    ok = ok && add_num(sub, "missed_rays", (double)d->method.missed_rays);
    ok = ok && add_num(sub, "reversals", (double)d->method.reversals);
    ok = ok && add_num(sub, "junction_vertices", (double)d->method.junction_vertices);
    ok = ok && add_num(sub, "critical_vertices", (double)d->method.critical_vertices);
    ok = ok && add_num(sub, "post_shortened", (double)d->method.post_shortened);
    ok = ok && add_num(sub, "end_smoothed", (double)d->method.end_smoothed);
    ok = ok && add_num(sub, "trace_seconds", d->method.trace_seconds);
    ok = ok && add_num(sub, "rays_per_second",
                       d->method.trace_seconds > 0
                           ? (double)d->method.rays / d->method.trace_seconds : 0.0);

    ok = ok && add_obj(o, "preprocess", sub = cJSON_CreateObject());
    ok = ok && cJSON_AddBoolToObject(sub, "enabled", d->preprocess_enabled != 0);
    ok = ok && add_num(sub, "splits", (double)d->preprocess_splits);
    ok = ok && add_num(sub, "flips", (double)d->preprocess_flips);

    ok = ok && add_obj(o, "weld", sub = cJSON_CreateObject());
    ok = ok && add_num(sub, "merged_points", (double)d->welded_points);
    ok = ok && add_num(sub, "dropped_tets", (double)d->dropped_tets);
    ok = ok && add_num(sub, "undone", (double)d->welds_undone);
    ok = ok && add_num(sub, "orders_changed", (double)d->weld_orders);

    ok = ok && add_num(o, "boundary_faces_missing", (double)d->boundary_faces_missing);

    ok = ok && add_obj(o, "validation", sub = cJSON_CreateObject());
    ok = ok && cJSON_AddBoolToObject(sub, "overlap_repair", d->repair_enabled != 0);
    ok = ok && add_num(sub, "rounds", d->repair_rounds);
    ok = ok && add_num(sub, "crossings_initial", (double)d->crossings_initial);
    ok = ok && add_num(sub, "crossings_final", (double)d->crossings_final);
    ok = ok && add_num(sub, "surface_crossings", (double)d->surface_crossings);
    ok = ok && add_num(sub, "shortened_vertices", (double)d->repair_shortened);
    ok = ok && cJSON_AddBoolToObject(sub, "valid", d->valid != 0) != NULL;
    if (!d->valid)
        ok = ok && add_obj(sub, "invalid_at", vec3(d->invalid_at));
    ok = ok && add_num(sub, "redirected_vertices", (double)d->redirected);
    ok = ok && add_num(sub, "pinned_vertices", (double)d->pinned);
    ok = ok && add_num(sub, "lifted_vertices", (double)d->lifted);
    ok = ok && add_num(sub, "diagonal_flips", (double)d->diagonal_flips);
    ok = ok && add_num(sub, "relocated_vertices", (double)d->relocated);
    ok = ok && add_num(sub, "collapsed_points", (double)d->collapsed);
    ok = ok && add_num(sub, "collapses_undone", (double)d->collapses_undone);
    ok = ok && add_num(sub, "flattened_vertices", (double)d->flattened);
    ok = ok && add_num(sub, "smoothed_points", (double)d->smoothed);
    ok = ok && add_num(sub, "diagonal_flips_rejected", (double)d->diagonal_flips_rejected);
    ok = ok && add_num(sub, "shrink_rounds", d->shrink_rounds);
    ok = ok && add_num(sub, "growth_steps", d->grow_steps);
    {
        cJSON *ph = NULL;
        ok = ok && add_obj(sub, "seconds", ph = cJSON_CreateObject());
        ok = ok && add_num(ph, "repair", floor(d->sec_repair * 1e6 + 0.5) / 1e6);
        ok = ok && add_num(ph, "relocate", floor(d->sec_relocate * 1e6 + 0.5) / 1e6);
        ok = ok && add_num(ph, "diagonals", floor(d->sec_diagonals * 1e6 + 0.5) / 1e6);
        ok = ok && add_num(ph, "collapse", floor(d->sec_collapse * 1e6 + 0.5) / 1e6);
        ok = ok && add_num(ph, "smooth", floor(d->sec_smooth * 1e6 + 0.5) / 1e6);
    }
    ok = ok && add_num(sub, "raw_tet_volume", d->raw_tet_volume);
    {
        cJSON *arr = cJSON_CreateArray();
        ok = ok && add_obj(sub, "overlap_sites", arr);
        for (size_t i = 0; ok && i < d->noverlap_sites; i++) {
            cJSON *it = cJSON_CreateObject();
            ok = it && cJSON_AddItemToArray(arr, it);
            if (!ok) {
                cJSON_Delete(it);
                break;
            }
            ok = add_num(it, "tet_a", (double)d->overlap_sites[i].tet_a);
            ok = ok && add_num(it, "tet_b", (double)d->overlap_sites[i].tet_b);
            ok = ok && add_obj(it, "at", vec3(d->overlap_sites[i].at));
        }
    }

    ok = ok && add_obj(o, "voids", sub = cJSON_CreateObject());
    ok = ok && add_num(sub, "regions", (double)d->void_regions);
    {
        cJSON *arr = cJSON_CreateArray();
        ok = ok && add_obj(sub, "largest", arr);
        for (size_t i = 0; ok && i < d->nvoids; i++) {
            cJSON *it = cJSON_CreateObject();
            ok = it && cJSON_AddItemToArray(arr, it);
            if (!ok) {
                cJSON_Delete(it);
                break;
            }
            ok = add_num(it, "volume", d->voids[i].volume);
            ok = ok && add_obj(it, "centroid", vec3(d->voids[i].centroid));
            ok = ok && add_obj(it, "bbox_min", vec3(d->voids[i].lo));
            ok = ok && add_obj(it, "bbox_max", vec3(d->voids[i].hi));
        }
    }

    ok = ok && add_obj(o, "thickness", sub = cJSON_CreateObject());
    ok = ok && add_num(sub, "kept_min", d->kept_min);
    ok = ok && add_num(sub, "kept_mean", d->kept_mean);
    {
        cJSON *arr = cJSON_CreateArray();
        ok = ok && add_obj(sub, "per_layer", arr);
        for (int l = 0; ok && l < d->layers && l < SM_DIAG_MAX_LAYERS; l++) {
            cJSON *it = cJSON_CreateObject();
            ok = it && cJSON_AddItemToArray(arr, it);
            if (!ok) {
                cJSON_Delete(it);
                break;
            }
            ok = add_num(it, "min", d->layer_thickness[l].min);
            ok = ok && add_num(it, "mean", d->layer_thickness[l].mean);
            ok = ok && add_num(it, "max", d->layer_thickness[l].max);
        }
    }

    ok = ok && add_obj(o, "sampling", sub = cJSON_CreateObject());
    ok = ok && add_num(sub, "samples_inside", (double)d->samples_inside);
    ok = ok && add_num(sub, "spacing", d->sample_spacing);
    ok = ok && add_num(sub, "error_bound", d->fill_error_bound);
    ok = ok && cJSON_AddStringToObject(sub, "inside",
                                       d->boundary_edges ? "winding_number" : "parity") != NULL;
    ok = ok && add_num(sub, "boundary_edges", (double)d->boundary_edges);

    ok = ok && add_obj(o, "repair", repair_json(&res->repair));
    ok = ok && add_obj(o, "warnings", warnings_json(rep));
    if (ok && rep && rep->dropped)
        ok = add_num(o, "warnings_dropped", (double)rep->dropped);

    ok = ok && add_obj(o, "seconds", sub = cJSON_CreateObject());
    for (int i = 0; ok && i < ns; i++) {
        char name[sizeof d->stages[i].name + 1];
        memcpy(name, d->stages[i].name, sizeof d->stages[i].name);
        name[sizeof d->stages[i].name] = '\0';
        ok = add_num(sub, name, floor(d->stages[i].seconds * 1e6 + 0.5) / 1e6);
        total += d->stages[i].seconds;
    }
    ok = ok && add_num(sub, "total", floor(total * 1e6 + 0.5) / 1e6);

    if (ok && p) {
        const char *m = sm_method_name(p->method);
        ok = cJSON_AddStringToObject(o, "method", m ? m : "unknown") != NULL;
        ok = ok && add_obj(o, "params", sm__params_cjson(p, fmt));
    }
    if (!ok) {
        cJSON_Delete(o);
        return NULL;
    }
    return o;
}

sm_status sm_diag_to_json(const sm_result *res, const sm_report *rep, const sm_params *p,
                          sm_tet_format fmt, int pretty, char **out)
{
    cJSON *o = sm__diag_cjson(res, rep, p, fmt);
    char *s = NULL;
    size_t n;
    *out = NULL;
    if (o)
        s = pretty ? cJSON_Print(o) : cJSON_PrintUnformatted(o);
    cJSON_Delete(o);
    if (!s)
        return SM_ENOMEM;
    n = strlen(s) + 1;
    *out = sm_malloc_array(n, 1);
    if (*out)
        memcpy(*out, s, n);
    cJSON_free(s);
    return *out ? SM_OK : SM_ENOMEM;
}
