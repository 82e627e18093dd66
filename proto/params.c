/* shellmesh: request parameters as JSON and as name=value text (see params.h).
 * One table describes every parameter: its name, kind, range and where it lives in sm_params,
 * so JSON, query strings, checks and help text agree. */
#include "params.h"
#include <cJSON.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "../core/alloc.h"

typedef enum { K_INT, K_NUM, K_BOOL, K_METHOD, K_SPACING, K_MEDIAL, K_CORRECTION, K_TRACE_END,
               K_FORMAT, K_LAYERS /* K_INT, or the word "auto" stored as 0 */ } kind;

typedef struct pdef {
    const char *name;
    kind k;
    double lo, hi;
    int lo_open, hi_open; /* 1: the bound itself is excluded */
    size_t off;           /* offset of the int/double field in sm_params */
    int text_only;        /* 1: sm_params_set() only (CLI), not JSON or query strings */
} pdef;

#define OFF(f) offsetof(sm_params, f)
/* Ranges match sm_params_validate() (core/pipeline.c). */
static const pdef defs[] = {
    {"method", K_METHOD, 0, 0, 0, 0, 0, 0},
    {"resolution", K_INT, 8, 512, 0, 0, OFF(resolution), 0},
    {"rho", K_NUM, -1, 1, 1, 1, OFF(rho), 0},
    {"layers", K_LAYERS, 1, SM_DIAG_MAX_LAYERS, 0, 0, OFF(layers), 0},
    {"spacing", K_SPACING, 0, 0, 0, 0, 0, 0},
    {"ratio", K_NUM, 0.01, 100, 1, 1, OFF(ratio), 0},
    {"max_length", K_NUM, 0, 1, 1, 0, OFF(max_length), 0},
    {"weld_tol", K_NUM, 0, 4, 0, 0, OFF(weld_tol), 0},
    {"weld_converge", K_NUM, 0, 0.5, 0, 0, OFF(weld_converge), 0},
    {"diag_samples", K_INT, 16, 1024, 0, 0, OFF(diag_samples), 0},
    {"slope", K_NUM, 0, 100, 0, 0, OFF(slope), 0},
    {"repair", K_BOOL, 0, 1, 0, 0, OFF(fix_overlaps), 0},
    {"allow_open", K_BOOL, 0, 1, 0, 0, OFF(repair.allow_open), 0},
    {"allow_invalid", K_BOOL, 0, 1, 0, 0, OFF(allow_invalid), 0},
    {"delta", K_NUM, 0, 1, 1, 1, OFF(delta), 0},
    {"jump", K_NUM, 0, 100, 1, 0, OFF(jump), 0},
    {"gap", K_NUM, 0, 4, 0, 0, OFF(gap), 0},
    {"medial", K_MEDIAL, 0, 0, 0, 0, 0, 0},
    {"correction", K_CORRECTION, 0, 0, 0, 0, 0, 0},
    {"unfold", K_BOOL, 0, 1, 0, 0, OFF(unfold), 0},
    {"smooth", K_INT, 0, 400, 0, 0, OFF(smooth), 0},
    {"stop_grad", K_NUM, 0, 1, 1, 1, OFF(stop_grad), 0},
    {"stop_at_junction", K_BOOL, 0, 1, 0, 0, OFF(stop_at_junction), 0},
    {"merge_tol", K_NUM, 0, 8, 1, 0, OFF(merge_tol), 0},
    {"exponent", K_INT, 1, 8, 0, 0, OFF(exponent), 0},
    {"sphere_level", K_INT, 0, 5, 0, 0, OFF(sphere_level), 0},
    {"step", K_NUM, 0, 8, 1, 0, OFF(step), 0},
    {"adaptive", K_BOOL, 0, 1, 0, 0, OFF(adaptive), 0},
    {"junction_tol", K_NUM, 0, 8, 0, 0, OFF(junction_tol), 0},
    {"trace_end", K_TRACE_END, 0, 0, 0, 0, 0, 0},
    {"postprocess", K_BOOL, 0, 1, 0, 0, OFF(postprocess), 0},
    {"end_smooth", K_INT, 0, 100, 0, 0, OFF(end_smooth), 0},
    {"preprocess", K_BOOL, 0, 1, 0, 0, OFF(preprocess), 0},
    {"split_area", K_NUM, 0, 1, 1, 0, OFF(split_area), 0},
    {"flip_angle", K_NUM, 0, 10, 0, 0, OFF(flip_angle), 0},
    {"preprocess_rounds", K_INT, 1, 8, 0, 0, OFF(preprocess_rounds), 0},
    {"format", K_FORMAT, 0, 0, 0, 0, 0, 0},
    {"threads", K_INT, 0, 256, 0, 0, OFF(threads), 1},
};
#define NDEFS (sizeof defs / sizeof defs[0])

static const struct {
    const char *name;
    sm_tet_format f;
} formats[] = {
    {"msh", SM_TET_MSH}, {"msh-ascii", SM_TET_MSH_ASCII}, {"vtu", SM_TET_VTU},
    {"vtk", SM_TET_VTK}, {"mesh", SM_TET_MEDIT}, {"node", SM_TET_NODE}, {"ele", SM_TET_ELE},
};
#define NFORMATS (sizeof formats / sizeof formats[0])

static pthread_mutex_t parse_mu = PTHREAD_MUTEX_INITIALIZER;

cJSON *sm__json_parse(const char *json, size_t n, size_t *error_offset)
{
    const char *end = NULL;
    cJSON *root;
    pthread_mutex_lock(&parse_mu);
    root = cJSON_ParseWithLengthOpts(json, n, &end, 0);
    if (!root && error_offset) {
        const char *e = cJSON_GetErrorPtr();
        *error_offset = (e && e >= json && e <= json + n) ? (size_t)(e - json) : 0;
    }
    pthread_mutex_unlock(&parse_mu);
    /* Trailing non-space bytes after the value are an error too. */
    if (root && end) {
        while (end < json + n && (*end == ' ' || *end == '\t' || *end == '\r' || *end == '\n'))
            end++;
        if (end < json + n) {
            if (error_offset)
                *error_offset = (size_t)(end - json);
            cJSON_Delete(root);
            root = NULL;
        }
    }
    return root;
}

const char *sm__tet_format_name(sm_tet_format f)
{
    for (size_t i = 0; i < NFORMATS; i++)
        if (formats[i].f == f)
            return formats[i].name;
    return "unknown";
}

static const pdef *find_def(const char *name)
{
    for (size_t i = 0; i < NDEFS; i++)
        if (strcmp(defs[i].name, name) == 0)
            return &defs[i];
    return NULL;
}

/* The words of the word-valued kinds (NULL-terminated); what set_word() accepts, checked by
 * sm_params_table_json(). */
static const char *const w_method[] = {"sdf", "aof", "junctions", "force", "potential", NULL};
static const char *const w_medial[] = {"fill", "trace", "ignore", NULL};
static const char *const w_correction[] = {"binary", "linear", "none", NULL};
static const char *const w_trace_end[] = {"auto", "junction", "critical", NULL};
static const char *const w_spacing[] = {"uniform", "geometric", NULL};
static const char *const w_format[] = {"msh", "msh-ascii", "vtu", "vtk", "mesh", "node", "ele",
                                       NULL};
static const char *const w_layers[] = {"auto", NULL};

static const char *const *kind_words(kind k)
{
    switch (k) {
    case K_METHOD: return w_method;
    case K_MEDIAL: return w_medial;
    case K_CORRECTION: return w_correction;
    case K_TRACE_END: return w_trace_end;
    case K_SPACING: return w_spacing;
    case K_FORMAT: return w_format;
    case K_LAYERS: return w_layers;
    default: return NULL;
    }
}

static void range_text(const pdef *d, char *buf, size_t n)
{
    const char *const *w = kind_words(d->k);
    size_t used;
    switch (d->k) {
    case K_INT:
        snprintf(buf, n, "an integer in %g..%g", d->lo, d->hi);
        return;
    case K_LAYERS:
        snprintf(buf, n, "an integer in %g..%g or \"%s\"", d->lo, d->hi, w[0]);
        return;
    case K_NUM:
        snprintf(buf, n, "a number in %s%g, %g%s", d->lo_open ? "(" : "[", d->lo, d->hi,
                 d->hi_open ? ")" : "]");
        return;
    case K_BOOL:
        snprintf(buf, n, "true or false");
        return;
    default:
        break;
    }
    snprintf(buf, n, "one of");
    used = strlen(buf);
    for (size_t i = 0; w && w[i] && used + 1 < n; i++) {
        int k = snprintf(buf + used, n - used, "%s \"%s\"", i ? "," : "", w[i]);
        if (k < 0)
            break;
        used += (size_t)k;
    }
}

static sm_status bad(const pdef *d, const char *got, sm_report *r)
{
    char range[128];
    range_text(d, range, sizeof range);
    sm_report_error(r, "parameter '%s' must be %s (got %.64s)", d->name, range, got);
    return SM_EINVAL;
}

static int in_range(const pdef *d, double v)
{
    if (!isfinite(v))
        return 0;
    if (d->hi_open ? v >= d->hi : v > d->hi)
        return 0;
    return d->lo_open ? v > d->lo : v >= d->lo;
}

static int *int_field(sm_params *p, const pdef *d)
{
    return (int *)(void *)((char *)p + d->off);
}

static double *num_field(sm_params *p, const pdef *d)
{
    return (double *)(void *)((char *)p + d->off);
}

static double field_value(const sm_params *p, const pdef *d)
{
    const char *f = (const char *)p + d->off;
    return d->k == K_NUM ? *(const double *)(const void *)f : *(const int *)(const void *)f;
}

/* Stores a numeric value after its range check; got is its text for the message. */
static sm_status set_number(const pdef *d, double v, const char *got, sm_params *p,
                            sm_report *r)
{
    if (!in_range(d, v) || (d->k != K_NUM && v != floor(v)))
        return bad(d, got, r);
    if (d->k == K_NUM)
        *num_field(p, d) = v;
    else
        *int_field(p, d) = (int)v;
    return SM_OK;
}

static sm_status set_word(const pdef *d, const char *s, sm_params *p, sm_tet_format *fmt,
                          sm_report *r)
{
    char got[80];
    snprintf(got, sizeof got, "\"%.64s\"", s);
    if (d->k == K_BOOL) {
        if (strcmp(s, "true") == 0 || strcmp(s, "1") == 0)
            *int_field(p, d) = 1;
        else if (strcmp(s, "false") == 0 || strcmp(s, "0") == 0)
            *int_field(p, d) = 0;
        else
            return bad(d, got, r);
        return SM_OK;
    }
    if (d->k == K_METHOD) {
        sm_method m;
        if (sm_method_from_name(s, &m) != 0)
            return bad(d, got, r);
        p->method = m;
        return SM_OK;
    }
    if (d->k == K_MEDIAL) {
        sm_medial_mode m;
        if (sm_medial_mode_from_name(s, &m) != 0)
            return bad(d, got, r);
        p->medial = m;
        return SM_OK;
    }
    if (d->k == K_CORRECTION) {
        sm_correction c;
        if (sm_correction_from_name(s, &c) != 0)
            return bad(d, got, r);
        p->correction = c;
        return SM_OK;
    }
    if (d->k == K_TRACE_END) {
        if (strcmp(s, "junction") == 0)
            p->critical = 0;
        else if (strcmp(s, "critical") == 0)
            p->critical = 1;
        else if (strcmp(s, "auto") == 0)
            p->critical = 2;
        else
            return bad(d, got, r);
        return SM_OK;
    }
    if (d->k == K_SPACING) {
        if (strcmp(s, "uniform") == 0)
            p->spacing = SM_SPACING_UNIFORM;
        else if (strcmp(s, "geometric") == 0)
            p->spacing = SM_SPACING_GEOMETRIC;
        else
            return bad(d, got, r);
        return SM_OK;
    }
    for (size_t i = 0; i < NFORMATS; i++) {
        if (strcmp(formats[i].name, s) == 0) {
            *fmt = formats[i].f;
            return SM_OK;
        }
    }
    return bad(d, got, r);
}

static const pdef *lookup(const char *name, const sm_tet_format *fmt, int text, sm_report *r)
{
    const pdef *d = find_def(name);
    if (!d || (d->k == K_FORMAT && !fmt) || (d->text_only && !text)) {
        /* the known names, from the table */
        char known[1024];
        size_t used = 0;
        known[0] = 0;
        for (size_t i = 0; i < NDEFS && used + 1 < sizeof known; i++) {
            int w;
            if ((defs[i].k == K_FORMAT && !fmt) || (defs[i].text_only && !text))
                continue;
            w = snprintf(known + used, sizeof known - used, "%s%s", used ? ", " : "",
                         defs[i].name);
            if (w < 0)
                break;
            used += (size_t)w;
        }
        sm_report_error(r, "unknown parameter '%.64s' (known: %s)", name, known);
        return NULL;
    }
    return d;
}

sm_status sm_params_set(sm_params *p, sm_tet_format *fmt, const char *name, const char *value,
                        sm_report *r)
{
    const pdef *d = lookup(name, fmt, 1, r);
    char *end = NULL;
    double v;
    if (!d)
        return SM_EINVAL;
    if (d->k == K_LAYERS && strcmp(value, "auto") == 0) {
        *int_field(p, d) = 0;
        return SM_OK;
    }
    if (d->k != K_INT && d->k != K_NUM && d->k != K_LAYERS)
        return set_word(d, value, p, fmt, r);
    errno = 0;
    v = strtod(value, &end);
    if (value[0] == '\0' || value[0] == ' ' || *end != '\0' || errno == ERANGE) {
        char got[80];
        snprintf(got, sizeof got, "\"%.64s\"", value);
        return bad(d, got, r);
    }
    return set_number(d, v, value, p, r);
}

static sm_status set_json(const pdef *d, const cJSON *it, sm_params *p, sm_tet_format *fmt,
                          sm_report *r)
{
    char got[80];
    if (d->k == K_BOOL) {
        if (cJSON_IsBool(it)) {
            *int_field(p, d) = cJSON_IsTrue(it) ? 1 : 0;
            return SM_OK;
        }
    } else if (d->k == K_METHOD || d->k == K_SPACING || d->k == K_MEDIAL ||
               d->k == K_CORRECTION || d->k == K_TRACE_END || d->k == K_FORMAT) {
        if (cJSON_IsString(it))
            return set_word(d, it->valuestring, p, fmt, r);
    } else if (d->k == K_LAYERS && cJSON_IsString(it) && strcmp(it->valuestring, "auto") == 0) {
        *int_field(p, d) = 0;
        return SM_OK;
    } else if (cJSON_IsNumber(it)) {
        snprintf(got, sizeof got, "%.17g", it->valuedouble);
        return set_number(d, it->valuedouble, got, p, r);
    }
    snprintf(got, sizeof got, "%s",
             cJSON_IsString(it)   ? "a string"
             : cJSON_IsNumber(it) ? "a number"
             : cJSON_IsBool(it)   ? "a boolean"
             : cJSON_IsNull(it)   ? "null"
             : cJSON_IsArray(it)  ? "an array"
                                  : "an object");
    return bad(d, got, r);
}

sm_status sm_params_from_json(const char *json, size_t n, sm_params *p, sm_tet_format *fmt,
                              sm_report *r)
{
    sm_status st = SM_OK;
    size_t eoff = 0;
    const cJSON *it;
    cJSON *root = sm__json_parse(json, n, &eoff);
    if (!root) {
        sm_report_error(r, "params: malformed JSON at byte %zu", eoff);
        return SM_EPARSE;
    }
    if (!cJSON_IsObject(root)) {
        sm_report_error(r, "params: expected a JSON object");
        st = SM_EPARSE;
        goto done;
    }
    for (it = root->child; it; it = it->next) {
        const pdef *d = lookup(it->string ? it->string : "", fmt, 0, r);
        if (!d) {
            st = SM_EINVAL;
            goto done;
        }
        for (const cJSON *prev = root->child; prev != it; prev = prev->next) {
            if (strcmp(prev->string, it->string) == 0) {
                sm_report_error(r, "parameter '%s' is given twice", d->name);
                st = SM_EINVAL;
                goto done;
            }
        }
        st = set_json(d, it, p, fmt, r);
        if (st != SM_OK)
            goto done;
    }
done:
    cJSON_Delete(root);
    return st;
}

sm_status sm_params_check(const sm_params *p, sm_report *r)
{
    char got[64];
    if (strcmp(sm_method_name(p->method), "unknown") == 0) {
        snprintf(got, sizeof got, "%d", (int)p->method);
        return bad(find_def("method"), got, r);
    }
    if (p->spacing != SM_SPACING_UNIFORM && p->spacing != SM_SPACING_GEOMETRIC) {
        snprintf(got, sizeof got, "%d", (int)p->spacing);
        return bad(find_def("spacing"), got, r);
    }
    if (strcmp(sm_medial_mode_name(p->medial), "unknown") == 0) {
        snprintf(got, sizeof got, "%d", (int)p->medial);
        return bad(find_def("medial"), got, r);
    }
    if (strcmp(sm_correction_name(p->correction), "unknown") == 0) {
        snprintf(got, sizeof got, "%d", (int)p->correction);
        return bad(find_def("correction"), got, r);
    }
    if (p->critical < 0 || p->critical > 2) {
        snprintf(got, sizeof got, "%d", p->critical);
        return bad(find_def("trace_end"), got, r);
    }
    for (size_t i = 0; i < NDEFS; i++) {
        const pdef *d = &defs[i];
        double v;
        if (d->k != K_INT && d->k != K_BOOL && d->k != K_NUM && d->k != K_LAYERS)
            continue;
        v = field_value(p, d);
        if (!in_range(d, v) && !(d->k == K_LAYERS && v == 0)) {
            snprintf(got, sizeof got, "%.17g", v);
            return bad(d, got, r);
        }
    }
    return SM_OK;
}

const char *sm_params_help(void)
{
    return "  method        \"sdf\" (line-stepping, report 2), \"aof\" (flux, report 3),\n"
           "                \"junctions\" (aof plus junction points, report 4), \"force\"\n"
           "                (force-following in the smoothed SDF, report 5) or \"potential\"\n"
           "                (potential field traced with rays, report 5.1-5.2) (force)\n"
           "  resolution    SDF cells along the longest side, integer 8..512 (128)\n"
           "  rho           normal test threshold, cosine of the accepted angle, (-1, 1) (0.9)\n"
           "  layers        prism layers, integer 1..64, or \"auto\": per vertex, so that each\n"
           "                layer is about as high as the local edge length (1)\n"
           "  spacing       \"uniform\" or \"geometric\" (uniform)\n"
           "  ratio         geometric spacing ratio, (0.01, 100) (1.5)\n"
           "  max_length    longest extrusion relative to the bbox diagonal, (0, 1] (0.5)\n"
           "  weld_tol      weld tolerance in grid cells, [0, 4], 0 = off (1)\n"
           "  weld_converge also weld inner points closer than this share of their depth,\n"
           "                [0, 0.5], 0 = off: fewer slivers, a little less fill (0)\n"
           "  diag_samples  fill/overlap sampling cells, integer 16..1024 (128)\n"
           "  slope         max extrusion length change per unit of surface distance,\n"
           "                [0, 100], 0 = unlimited (2)\n"
           "  repair        shorten extrusions until the shell validates, boolean (true)\n"
           "  allow_open    accept meshes with holes, boolean (false)\n"
           "  allow_invalid keep a shell that fails the exact checks (warning), boolean (false)\n"
           "  delta         aof: medial threshold on the flux, (0, 1) (0.1)\n"
           "  jump          aof: stop a medial trace where the flux changes by more than\n"
           "                jump times its start value, (0, 100] (1)\n"
           "  gap           aof: distance kept from the medial surface in grid cells,\n"
           "                [0, 4] (0.1)\n"
           "  medial        aof: vertices on the medial surface: \"fill\" (trace, then reach\n"
           "                toward the neighbours' end points), \"trace\", \"ignore\" (fill)\n"
           "  correction    aof: slip-off search: \"binary\", \"linear\", \"none\" (binary)\n"
           "  unfold        aof: untangle folded inner triangles, boolean (true)\n"
           "  smooth        force: curvature-flow iterations on the SDF, integer 0..400 (50)\n"
           "  stop_grad     force: stop where |grad phi| falls below this times its start\n"
           "                value, (0, 1) (0.001)\n"
           "  stop_at_junction  force: end at the first junction the trace meets (else at\n"
           "                the trace's end), boolean (true)\n"
           "  merge_tol     force: traces meet within this many steps, (0, 8] (0.5)\n"
           "  exponent      potential: m of the potential 1/r^m, integer 1..8 (1)\n"
           "  sphere_level  potential: icosphere subdivisions for the rays, integer 0..5,\n"
           "                10 4^k + 2 rays per evaluation (2: 162)\n"
           "  step          potential: trace step (fixed) or start step (adaptive) in grid\n"
           "                cells, (0, 8] (0.5)\n"
           "  adaptive      potential: adaptive step, boolean (true)\n"
           "  junction_tol  potential: traces closer than this many steps meet, [0, 8],\n"
           "                0 = use the trace ends (1)\n"
           "  trace_end     potential: extrusion point: \"junction\" (report 5.2: the first\n"
           "                junction along the own trace), \"critical\" (the end of the\n"
           "                trace it merged into) or \"auto\" (critical where the vertices\n"
           "                sharing an end make a star around it, else junction) (auto)\n"
           "  postprocess   potential: shorten segments that cross other extruded faces\n"
           "                (report 5.2), boolean (true)\n"
           "  end_smooth    potential: smoothing passes over rough end points (half an edge\n"
           "                or more off their neighbours' mean), 0..100, 0 = off (10)\n"
           "  preprocess    split big triangles, flip planar edges first, boolean (false)\n"
           "  split_area    preprocess: split triangles larger than this times the squared\n"
           "                bbox diagonal, (0, 1] (0.001)\n"
           "  flip_angle    preprocess: planarity of flippable edges in degrees, [0, 10]\n"
           "                (0.001)\n"
           "  preprocess_rounds  preprocess: split rounds, integer 1..8 (2)\n"
           "  format        msh msh-ascii vtu vtk mesh node ele (msh)\n";
}

cJSON *sm__json_number(double v)
{
    char buf[40];
    if (!isfinite(v))
        return cJSON_CreateNull();
    for (int prec = 15; prec <= 17; prec++) {
        snprintf(buf, sizeof buf, "%.*g", prec, v);
        if (strtod(buf, NULL) == v)
            break;
    }
    return cJSON_CreateRaw(buf);
}

static int add_number(cJSON *o, const char *k, double v)
{
    cJSON *it = sm__json_number(v);
    if (!it || !cJSON_AddItemToObject(o, k, it)) {
        cJSON_Delete(it);
        return 0;
    }
    return 1;
}

cJSON *sm__params_cjson(const sm_params *p, sm_tet_format fmt)
{
    cJSON *o = cJSON_CreateObject();
    const char *m = sm_method_name(p->method);
    int ok = o != NULL;
    ok = ok && cJSON_AddStringToObject(o, "method", m ? m : "unknown");
    ok = ok && cJSON_AddNumberToObject(o, "resolution", p->resolution);
    ok = ok && add_number(o, "rho", p->rho);
    ok = ok && (p->layers == 0 ? cJSON_AddStringToObject(o, "layers", "auto") != NULL
                               : cJSON_AddNumberToObject(o, "layers", p->layers) != NULL);
    ok = ok && cJSON_AddStringToObject(o, "spacing", p->spacing == SM_SPACING_GEOMETRIC
                                                         ? "geometric" : "uniform");
    ok = ok && add_number(o, "ratio", p->ratio);
    ok = ok && add_number(o, "max_length", p->max_length);
    ok = ok && add_number(o, "weld_tol", p->weld_tol);
    ok = ok && add_number(o, "weld_converge", p->weld_converge);
    ok = ok && cJSON_AddNumberToObject(o, "diag_samples", p->diag_samples);
    ok = ok && add_number(o, "slope", p->slope);
    ok = ok && cJSON_AddBoolToObject(o, "repair", p->fix_overlaps != 0);
    ok = ok && cJSON_AddBoolToObject(o, "allow_open", p->repair.allow_open != 0);
    ok = ok && cJSON_AddBoolToObject(o, "allow_invalid", p->allow_invalid != 0);
    ok = ok && add_number(o, "delta", p->delta);
    ok = ok && add_number(o, "jump", p->jump);
    ok = ok && add_number(o, "gap", p->gap);
    ok = ok && cJSON_AddStringToObject(o, "medial", sm_medial_mode_name(p->medial));
    ok = ok && cJSON_AddStringToObject(o, "correction", sm_correction_name(p->correction));
    ok = ok && cJSON_AddBoolToObject(o, "unfold", p->unfold != 0);
    ok = ok && cJSON_AddNumberToObject(o, "smooth", p->smooth);
    ok = ok && add_number(o, "stop_grad", p->stop_grad);
    ok = ok && cJSON_AddBoolToObject(o, "stop_at_junction", p->stop_at_junction != 0);
    ok = ok && add_number(o, "merge_tol", p->merge_tol);
    ok = ok && cJSON_AddNumberToObject(o, "exponent", p->exponent);
    ok = ok && cJSON_AddNumberToObject(o, "sphere_level", p->sphere_level);
    ok = ok && add_number(o, "step", p->step);
    ok = ok && cJSON_AddBoolToObject(o, "adaptive", p->adaptive != 0);
    ok = ok && add_number(o, "junction_tol", p->junction_tol);
    ok = ok && cJSON_AddStringToObject(o, "trace_end", p->critical == 2   ? "auto"
                                                              : p->critical ? "critical"
                                                                            : "junction");
    ok = ok && cJSON_AddBoolToObject(o, "postprocess", p->postprocess != 0);
    ok = ok && cJSON_AddNumberToObject(o, "end_smooth", p->end_smooth);
    ok = ok && cJSON_AddBoolToObject(o, "preprocess", p->preprocess != 0);
    ok = ok && add_number(o, "split_area", p->split_area);
    ok = ok && add_number(o, "flip_angle", p->flip_angle);
    ok = ok && cJSON_AddNumberToObject(o, "preprocess_rounds", p->preprocess_rounds);
    if (fmt != SM_TET_UNKNOWN)
        ok = ok && cJSON_AddStringToObject(o, "format", sm__tet_format_name(fmt));
    if (!ok) {
        cJSON_Delete(o);
        return NULL;
    }
    return o;
}

/* *out = an sm_malloc'ed copy of cJSON's string s (freed here; NULL s: out of memory). */
static sm_status own_json(char *s, char **out)
{
    size_t n;
    *out = NULL;
    if (!s)
        return SM_ENOMEM;
    n = strlen(s) + 1;
    *out = sm_malloc_array(n, 1);
    if (*out)
        memcpy(*out, s, n);
    cJSON_free(s);
    return *out ? SM_OK : SM_ENOMEM;
}

sm_status sm_params_to_json(const sm_params *p, sm_tet_format fmt, char **out)
{
    cJSON *o = sm__params_cjson(p, fmt);
    char *s = o ? cJSON_PrintUnformatted(o) : NULL;
    cJSON_Delete(o);
    return own_json(s, out);
}

static const char *kind_name(kind k)
{
    switch (k) {
    case K_INT: case K_LAYERS: return "integer";
    case K_NUM: return "number";
    case K_BOOL: return "boolean";
    default: return "enum";
    }
}

/* 1 if the parser takes every word the table lists for d (the table describes the parser). */
static int words_parse(const pdef *d, const sm_params *p)
{
    const char *const *words = kind_words(d->k);
    for (size_t i = 0; words && words[i]; i++) {
        sm_params q = *p;
        sm_tet_format f = SM_TET_MSH;
        sm_report r;
        sm_report_init(&r);
        if (sm_params_set(&q, &f, d->name, words[i], &r) != SM_OK)
            return 0;
    }
    return 1;
}

/* One entry of the table: name, kind, range, words, default (taken from defaults, the
 * parameters' JSON object, or from *p for the CLI-only "threads"). */
static cJSON *table_entry(const pdef *d, const cJSON *defaults, const sm_params *p)
{
    cJSON *e = cJSON_CreateObject(), *it;
    const char *const *words = kind_words(d->k);
    const cJSON *src = cJSON_GetObjectItemCaseSensitive(defaults, d->name);
    int ok = e && cJSON_AddStringToObject(e, "name", d->name) &&
             cJSON_AddStringToObject(e, "kind", kind_name(d->k));
    if (ok && (d->k == K_INT || d->k == K_NUM || d->k == K_LAYERS))
        ok = add_number(e, d->lo_open ? "exclusiveMinimum" : "minimum", d->lo) &&
             add_number(e, d->hi_open ? "exclusiveMaximum" : "maximum", d->hi);
    if (ok && words) {
        int nw = 0;
        while (words[nw])
            nw++;
        it = cJSON_CreateStringArray(words, nw);
        ok = it && cJSON_AddItemToObject(e, "enum", it);
        if (!ok)
            cJSON_Delete(it);
    }
    if (ok && d->text_only)
        ok = cJSON_AddBoolToObject(e, "json", 0) != NULL;
    if (ok) {
        it = src ? cJSON_Duplicate(src, 1) : sm__json_number(field_value(p, d));
        ok = it && cJSON_AddItemToObject(e, "default", it);
        if (!ok)
            cJSON_Delete(it);
    }
    if (!ok) {
        cJSON_Delete(e);
        return NULL;
    }
    return e;
}

sm_status sm_params_table_json(char **out)
{
    sm_params p;
    cJSON *defaults, *arr;
    char *s = NULL;
    int ok;
    *out = NULL;
    sm_params_default(&p);
    defaults = sm__params_cjson(&p, SM_TET_MSH);
    arr = cJSON_CreateArray();
    ok = defaults && arr;
    for (size_t i = 0; ok && i < NDEFS; i++) {
        if (!words_parse(&defs[i], &p)) {
            cJSON_Delete(arr);
            cJSON_Delete(defaults);
            return SM_EINTERNAL;
        }
        cJSON *e = table_entry(&defs[i], defaults, &p);
        ok = e && cJSON_AddItemToArray(arr, e);
        if (!ok)
            cJSON_Delete(e);
    }
    if (ok)
        s = cJSON_Print(arr);
    cJSON_Delete(arr);
    cJSON_Delete(defaults);
    return own_json(s, out);
}
