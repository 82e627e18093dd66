/* shellmesh: the command-line tool: surface mesh file in, layered shell tet mesh file out,
 * with diagnostics JSON, optional inner surface and traces, and a progress bar on stderr;
 * with --server URL the same run as a job on shelld (cli/remote.c). */
#include "cli/remote.h"
#include "core/alloc.h"
#include "core/pipeline.h"
#include "proto/diag_json.h"
#include "proto/params.h"
#include "proto/png.h"
#include "proto/read.h"
#include "proto/write.h"
#include <errno.h>
#include <getopt.h>
#include <omp.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

static atomic_int g_cancel;

static void on_signal(int sig)
{
    (void)sig;
    atomic_store(&g_cancel, 1);
}

typedef struct progress_state {
    int tty, quiet;
    char stage[32];
    int last_pct;
    double start;
} progress_state;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void on_progress(void *ud, const char *stage, double f)
{
    progress_state *ps = ud;
    int pct = (int)(f * 100.0 + 0.5), same = strcmp(ps->stage, stage) == 0;
    if (ps->quiet)
        return;
    if (pct < 0) pct = 0;
    if (pct > 100) pct = 100;
    if (ps->tty) {
        char bar[31];
        int n = pct * 30 / 100;
        if (same && pct == ps->last_pct)
            return;
        if (!same && ps->stage[0])
            fputc('\n', stderr);
        for (int i = 0; i < 30; i++)
            bar[i] = i < n ? '#' : '-';
        bar[30] = 0;
        fprintf(stderr, "\r%-12s [%s] %3d%%  %6.2f s", stage, bar, pct, now_s() - ps->start);
        fflush(stderr);
    } else {
        /* plain lines: each stage's start and end, and every quarter in between */
        if (same && pct / 25 == ps->last_pct / 25 && pct != 100)
            return;
        if (same && pct == ps->last_pct)
            return;
        fprintf(stderr, "progress: %s %d%% (%.2f s)\n", stage, pct, now_s() - ps->start);
    }
    snprintf(ps->stage, sizeof ps->stage, "%s", stage);
    ps->last_pct = pct;
}

static void usage(FILE *f)
{
    fprintf(f,
        "usage: shellmesh INPUT -o OUTPUT [options]\n"
        "       shellmesh --server URL INPUT... -o OUTPUT|DIR/ [--jobs N] [options]\n"
        "\n"
        "Turns a closed triangle surface mesh into a thick shell of tetrahedra: prism layers\n"
        "between the surface and its inward extrusion toward the medial surface, each prism\n"
        "split into 3 tetrahedra.\n"
        "\n"
        "INPUT   .obj .off .ply .stl .drc (format by extension, else sniffed)\n"
        "OUTPUT  .msh (Gmsh 4.1 binary; --ascii for ASCII) .vtu .vtk .mesh .node (+ .ele)\n"
        "\n"
        "options:\n"
        "  -o, --output FILE      tet mesh output (required)\n"
        "  -m, --method NAME      extrusion method: sdf (report 2), aof (report 3),\n"
        "                         junctions (report 4), force (report 5) or potential\n"
        "                         (report 5.1-5.2; accepts meshes with holes, with a warning)\n"
        "                         (force)\n"
        "  -r, --resolution N     distance field cells along the longest side, 8..512 (128)\n"
        "      --rho R            normal test threshold, cos of accepted angle, (-1, 1) (0.9)\n"
        "  -l, --layers L         prism layers, 1..64, or auto: per vertex, each layer about\n"
        "                         as high as the local edge length (1)\n"
        "      --spacing S        layer spacing: uniform or geometric (uniform)\n"
        "      --ratio R          geometric spacing ratio, (0.01, 100) (1.5)\n"
        "      --max-length F     longest extrusion, fraction of the bbox diagonal, (0, 1] (0.5)\n"
        "      --weld-tol C       weld distance in grid cells, [0, 4], 0 = off (1.0)\n"
        "      --weld-converge K  also weld inner points closer than K times their depth,\n"
        "                         [0, 0.5]: fewer slivers, a little less fill (0 = off)\n"
        "      --slope S          max extrusion length change per unit of surface distance,\n"
        "                         [0, 100], 0 = unlimited (2)\n"
        "      --diag-samples N   fill/overlap sampling cells along the longest side, 16..1024\n"
        "                         (128)\n"
        "      --delta D          aof: medial threshold on the flux, (0, 1) (0.1)\n"
        "      --jump J           aof: stop a medial trace at a flux change of J times its\n"
        "                         start value, (0, 100] (1)\n"
        "      --gap G            aof: distance kept from the medial surface, grid cells,\n"
        "                         [0, 4] (0.1)\n"
        "      --medial MODE      aof: vertices on the medial surface: fill (trace, then reach\n"
        "                         toward the neighbours' end points), trace, ignore (fill)\n"
        "      --correction C     aof: slip-off search: binary, linear, none (binary)\n"
        "      --no-unfold        aof: keep folded inner triangles (they are untangled by\n"
        "                         moving their vertices toward the neighbours' end points)\n"
        "      --smooth N         force: curvature-flow iterations on the SDF, 0..400 (50)\n"
        "      --stop-grad F      force: stop where |grad phi| < F times its start value,\n"
        "                         (0, 1) (0.001)\n"
        "      --no-junction-stop force: end at the trace's end, not at the first junction\n"
        "                         the trace meets\n"
        "      --merge-tol S      force: traces meet within S steps, (0, 8] (0.5)\n"
        "      --exponent M       potential: m of the potential 1/r^m, 1..8 (1)\n"
        "      --sphere-level K   potential: icosphere subdivisions, 10 4^K + 2 rays per\n"
        "                         evaluation, 0..5 (2: 162)\n"
        "      --step S           potential: trace step (or adaptive start step) in grid\n"
        "                         cells, (0, 8] (0.5)\n"
        "      --fixed-step       potential: fixed step as in the report (default adaptive)\n"
        "      --junction-tol T   potential: traces closer than T steps meet, [0, 8], 0 = use\n"
        "                         the trace ends (1)\n"
        "      --trace-end E      potential: extrusion point: junction (report 5.2: first\n"
        "                         junction on the own trace), critical (end of the trace\n"
        "                         it merged into) or auto (critical where the vertices\n"
        "                         sharing an end make a star around it, else junction)\n"
        "                         (auto)\n"
        "      --no-postprocess   potential: skip the report's post-processing of crossing\n"
        "                         segments (the validation still repairs)\n"
        "      --end-smooth N     potential: smoothing passes over rough end points (half an\n"
        "                         edge or more off their neighbours' mean), 0..100 (10)\n"
        "      --preprocess       split triangles above --split-area, then Delaunay flips of\n"
        "                         planar edges, --preprocess-rounds times (report 2.1)\n"
        "      --split-area A     preprocess: area threshold, fraction of the squared bbox\n"
        "                         diagonal, (0, 1] (0.001)\n"
        "      --flip-angle D     preprocess: edges flatter than D degrees may flip, [0, 10]\n"
        "                         (0.001)\n"
        "      --preprocess-rounds N  preprocess: split rounds, 1..8 (2)\n"
        "      --allow-open       accept meshes with holes (warning instead of error; potential\n"
        "                         always does)\n"
        "      --allow-invalid    write a shell that fails the exact validity checks (a\n"
        "                         warning names what failed) instead of exit status 7\n"
        "      --no-repair        keep the raw extrusion: do not shorten extrusions whose\n"
        "                         inner faces cross (overlaps are then reported, not fixed)\n"
        "  -d, --diagnostics FILE write the diagnostics JSON object to FILE ('-' = stdout)\n"
        "      --inner FILE       write the innermost extruded surface (.obj .ply .drc)\n"
        "      --surface FILE     write the surface the shell is built on (after repair and\n"
        "                         --preprocess; .obj .ply .drc)\n"
        "      --traces FILE      write each vertex's extrusion trace as OBJ polylines\n"
        "      --preview FILE     write a cut-view PNG: tet sections coloured by layer, surface\n"
        "                         outline, voids (pink, hatched) and overlaps (magenta)\n"
        "      --cut SPEC         preview plane: x|y|z[:fraction of the bbox] or xyz[:fraction]\n"
        "                         for three cuts side by side (z:0.5)\n"
        "      --preview-size N   preview pixels on the long side, 64..4096 (800)\n"
        "      --ascii            ASCII variant of the output format where there is one\n"
        "  -t, --threads T        worker threads, 0..256, 0 = all cores (0)\n"
        "  -q, --quiet            no progress output\n"
        "  -h, --help             this text\n"
        "      --params-json      print the parameter table (name, kind, range, accepted words,\n"
        "                         default of every parameter) as JSON and exit; for tools\n"
        "                         and tests\n"
        "\n"
        "on a shelld server (the same options; --inner, --surface, --traces are local only):\n"
        "      --server URL       run the job on shelld at URL (http:// or https://): the\n"
        "                         input's bytes are uploaded as they are, progress follows\n"
        "                         the job's events, the result comes back in -o's format;\n"
        "                         a busy server (503) is retried, Ctrl-C cancels the job\n"
        "      --token T          bearer token for the server\n"
        "      --token-file F     the token from the first line of F\n"
        "      --cacert FILE      https: trust the CA (or certificate) in this PEM file\n"
        "      --jobs N           several INPUTs with -o DIR/: N jobs in flight (4)\n"
        "      --output-format F  with -o DIR/: msh msh-ascii vtu vtk mesh node (msh);\n"
        "                         DIR/NAME.EXT per input, -d DIR/ and --preview DIR/ alike\n"
        "\n"
        "exit status: 0 ok, 2 bad arguments, 3 unreadable input, 4 mesh refused,\n"
        "             5 output not written, 6 internal error (or server unreachable),\n"
        "             7 no valid shell, 130 interrupted\n");
}

static int write_traces(const char *path, const sm_result *res)
{
    FILE *f = fopen(path, "w");
    const sm_traces *t = res->traces;
    if (!f)
        return -1;
    fprintf(f, "# shellmesh extrusion traces: one polyline per surface vertex\n");
    for (size_t i = 0; t && i < t->off[t->nv]; i++)
        fprintf(f, "v %.9g %.9g %.9g\n", t->pts[3 * i], t->pts[3 * i + 1], t->pts[3 * i + 2]);
    for (size_t v = 0; t && v < t->nv; v++) {
        if (t->off[v + 1] - t->off[v] < 2)
            continue;
        fputc('l', f);
        for (size_t i = t->off[v]; i < t->off[v + 1]; i++)
            fprintf(f, " %zu", i + 1);
        fputc('\n', f);
    }
    return fclose(f) == 0 ? 0 : -1;
}

static void print_warnings(const sm_report *r)
{
    for (size_t i = 0; i < r->nwarnings; i++)
        fprintf(stderr, "shellmesh: warning: %s\n", r->warnings[i].message);
}

static int is_dir_arg(const char *p)
{
    size_t n = p ? strlen(p) : 0;
    struct stat sb;
    return n > 0 && (p[n - 1] == '/' || (stat(p, &sb) == 0 && S_ISDIR(sb.st_mode)));
}

/* DIR/NAME.EXT for an input: NAME its file name without the extension (malloc'ed). */
static char *path_in_dir(const char *dir, const char *input, const char *ext)
{
    const char *base = strrchr(input, '/'), *dot;
    size_t nd = strlen(dir), nb;
    char *out;
    base = base ? base + 1 : input;
    dot = strrchr(base, '.');
    nb = dot && dot != base ? (size_t)(dot - base) : strlen(base);
    out = sm_malloc_array(nd + nb + strlen(ext) + 3, 1);
    if (out)
        sprintf(out, "%s%s%.*s.%s", dir, nd && dir[nd - 1] == '/' ? "" : "/", (int)nb, base,
                ext);
    return out;
}

/* --server: the parameters are checked here, the jobs run on shelld (cli/remote.c). */
static int run_remote(const char *server, const char *token, const char *token_file,
                      const char *cacert, int jobs,
                      const char *out_format, const char *cut, int preview_size,
                      int threads_set, int quiet, int ascii, int local_only,
                      const sm_params *params, const char *out_path, const char *diag_path,
                      const char *preview_path, char **inputs, size_t n)
{
    static const struct { const char *name, *ext; sm_tet_format f; } fmts[] = {
        {"msh", "msh", SM_TET_MSH}, {"msh-ascii", "msh", SM_TET_MSH_ASCII},
        {"vtu", "vtu", SM_TET_VTU}, {"vtk", "vtk", SM_TET_VTK}, {"mesh", "mesh", SM_TET_MEDIT},
        {"node", "node", SM_TET_NODE}};
    char tok[512];
    sm_remote_opts o;
    sm_remote_item *items = NULL;
    sm_tet_format fmt = SM_TET_UNKNOWN;
    sm_report rep;
    int dir, rc = EXIT_OK;
    const char *ext = "msh";
    sm_report_init(&rep);
    if (n == 0 || !out_path) {
        fprintf(stderr, "shellmesh: %s\n", n == 0 ? "missing INPUT" : "missing -o OUTPUT");
        usage(stderr);
        return EXIT_USAGE;
    }
    if (strncmp(server, "http://", 7) != 0 && strncmp(server, "https://", 8) != 0) {
        fprintf(stderr, "shellmesh: --server: '%s' is not an http:// or https:// URL\n", server);
        return EXIT_USAGE;
    }
    if (local_only) {
        fprintf(stderr, "shellmesh: --inner, --surface and --traces are not available with "
                        "--server (the server keeps only the tets)\n");
        return EXIT_USAGE;
    }
    if (threads_set && !quiet)
        fprintf(stderr, "shellmesh: warning: --threads is ignored with --server (the server's "
                        "--threads applies)\n");
    if (token_file) {
        FILE *f = fopen(token_file, "r");
        size_t k;
        if (!f || !fgets(tok, sizeof tok, f)) {
            fprintf(stderr, "shellmesh: --token-file: cannot read '%s': %s\n", token_file,
                    f ? "empty file" : strerror(errno));
            if (f)
                fclose(f);
            return EXIT_USAGE;
        }
        fclose(f);
        k = strcspn(tok, "\r\n");
        tok[k] = '\0';
        token = tok;
    }
    if (sm_params_validate(params, &rep) != SM_OK) {
        fprintf(stderr, "shellmesh: %s\n", rep.error);
        return EXIT_USAGE;
    }
    dir = is_dir_arg(out_path);
    if (!dir && n > 1) {
        fprintf(stderr, "shellmesh: several inputs need -o DIR/ (one output per input)\n");
        return EXIT_USAGE;
    }
    if (dir) {
        fmt = SM_TET_UNKNOWN;
        for (size_t i = 0; i < sizeof fmts / sizeof fmts[0]; i++)
            if (strcmp(out_format ? out_format : (ascii ? "msh-ascii" : "msh"),
                       fmts[i].name) == 0) {
                fmt = fmts[i].f;
                ext = fmts[i].ext;
            }
        if (fmt == SM_TET_UNKNOWN) {
            fprintf(stderr, "shellmesh: --output-format: '%s' is not one of msh msh-ascii vtu "
                            "vtk mesh node\n", out_format);
            return EXIT_USAGE;
        }
        if ((diag_path && strcmp(diag_path, "-") != 0 && !is_dir_arg(diag_path)) ||
            (preview_path && !is_dir_arg(preview_path))) {
            fprintf(stderr, "shellmesh: with -o DIR/, -d and --preview name directories too\n");
            return EXIT_USAGE;
        }
        if (mkdir(out_path, 0777) != 0 && errno != EEXIST) {
            fprintf(stderr, "shellmesh: %s: %s\n", out_path, strerror(errno));
            return EXIT_OUTPUT;
        }
    } else {
        fmt = sm_tet_format_from_path(out_path, ascii);
        if (fmt == SM_TET_UNKNOWN) {
            fprintf(stderr, "shellmesh: %s: unknown output format (use .msh .vtu .vtk .mesh "
                            ".node)\n", out_path);
            return EXIT_USAGE;
        }
    }
    items = sm_calloc_array(n, sizeof *items);
    if (!items)
        return EXIT_INTERNAL;
    for (size_t i = 0; i < n && rc == EXIT_OK; i++) {
        items[i].input = inputs[i];
        if (!dir) {
            items[i].output = out_path;
            items[i].diagnostics = diag_path;
            items[i].preview = preview_path;
            continue;
        }
        items[i].output = path_in_dir(out_path, inputs[i], ext);
        if (diag_path)
            items[i].diagnostics = strcmp(diag_path, "-") == 0
                                       ? diag_path : path_in_dir(diag_path, inputs[i], "json");
        if (preview_path)
            items[i].preview = path_in_dir(preview_path, inputs[i], "png");
        if (!items[i].output || (diag_path && !items[i].diagnostics) ||
            (preview_path && !items[i].preview))
            rc = EXIT_INTERNAL;
        for (size_t j = 0; j < i && rc == EXIT_OK; j++)
            if (strcmp(items[i].output, items[j].output) == 0) {
                fprintf(stderr, "shellmesh: %s and %s would both write %s\n", inputs[j],
                        inputs[i], items[i].output);
                rc = EXIT_USAGE;
            }
    }
    if (rc == EXIT_OK) {
        progress_state ps;
        memset(&ps, 0, sizeof ps);
        ps.tty = isatty(STDERR_FILENO);
        ps.quiet = quiet;
        ps.last_pct = -1;
        ps.start = now_s();
        memset(&o, 0, sizeof o);
        o.server = server;
        o.token = token;
        o.cacert = cacert;
        o.jobs = jobs;
        o.quiet = quiet;
        o.cut = cut;
        o.preview_size = preview_size;
        o.cancel = &g_cancel;
        o.progress = on_progress;
        o.progress_ud = &ps;
        signal(SIGINT, on_signal);
        signal(SIGTERM, on_signal);
        rc = sm_remote_run(&o, params, fmt, items, n);
    }
    if (dir)
        for (size_t i = 0; i < n; i++) {
            sm_free((char *)items[i].output);
            if (items[i].diagnostics != diag_path)
                sm_free((char *)items[i].diagnostics);
            sm_free((char *)items[i].preview);
        }
    sm_free(items);
    return rc;
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {
        {"output", required_argument, 0, 'o'},   {"method", required_argument, 0, 'm'},
        {"resolution", required_argument, 0, 'r'}, {"rho", required_argument, 0, 1},
        {"layers", required_argument, 0, 'l'},   {"spacing", required_argument, 0, 2},
        {"ratio", required_argument, 0, 3},      {"max-length", required_argument, 0, 4},
        {"weld-tol", required_argument, 0, 5},   {"diag-samples", required_argument, 0, 6},
        {"allow-open", no_argument, 0, 7},       {"diagnostics", required_argument, 0, 'd'},
        {"inner", required_argument, 0, 8},      {"traces", required_argument, 0, 9},
        {"ascii", no_argument, 0, 10},           {"threads", required_argument, 0, 't'},
        {"quiet", no_argument, 0, 'q'},          {"help", no_argument, 0, 'h'},
        {"no-repair", no_argument, 0, 11},
        {"preview", required_argument, 0, 12},   {"cut", required_argument, 0, 13},
        {"preview-size", required_argument, 0, 14},
        {"delta", required_argument, 0, 15},     {"jump", required_argument, 0, 16},
        {"medial", required_argument, 0, 17},    {"correction", required_argument, 0, 18},
        {"slope", required_argument, 0, 19},     {"gap", required_argument, 0, 20},
        {"preprocess", no_argument, 0, 21},      {"split-area", required_argument, 0, 22},
        {"flip-angle", required_argument, 0, 23}, {"preprocess-rounds", required_argument, 0, 24},
        {"surface", required_argument, 0, 25},   {"no-unfold", no_argument, 0, 26},
        {"smooth", required_argument, 0, 27},    {"stop-grad", required_argument, 0, 28},
        {"no-junction-stop", no_argument, 0, 29}, {"merge-tol", required_argument, 0, 30},
        {"exponent", required_argument, 0, 31},  {"sphere-level", required_argument, 0, 32},
        {"step", required_argument, 0, 33},      {"fixed-step", no_argument, 0, 34},
        {"junction-tol", required_argument, 0, 35}, {"no-postprocess", no_argument, 0, 36},
        {"trace-end", required_argument, 0, 37}, {"allow-invalid", no_argument, 0, 38},
        {"weld-converge", required_argument, 0, 39},
        {"server", required_argument, 0, 40},    {"token", required_argument, 0, 41},
        {"token-file", required_argument, 0, 42}, {"jobs", required_argument, 0, 43},
        {"output-format", required_argument, 0, 44}, {"cacert", required_argument, 0, 45},
        {"params-json", no_argument, 0, 46},     {"end-smooth", required_argument, 0, 47},
        {0, 0, 0, 0}};
    const char *server = NULL, *token = NULL, *token_file = NULL, *cut = NULL, *cacert = NULL;
    const char *out_format = NULL;
    int jobs = 4, preview_size = 0, threads_set = 0;
    const char *out_path = NULL, *diag_path = NULL, *inner_path = NULL, *traces_path = NULL;
    const char *preview_path = NULL, *surface_path = NULL;
    sm_preview_opts popts;
    int ascii = 0, quiet = 0, c, rc = EXIT_OK;
    sm_params params;
    sm_tet_format fmt;
    sm_report rep;
    sm_mesh *mesh = NULL;
    sm_result *res = NULL;
    sm_status st;
    progress_state ps;
    sm_progress prog;
    char *json = NULL;

    sm_params_default(&params);
    sm_preview_opts_default(&popts);
    sm_report_init(&rep);
    while ((c = getopt_long(argc, argv, "o:m:r:l:d:t:qh", opts, NULL)) != -1) {
        const char *name = NULL;
        switch (c) {
        case 'o': out_path = optarg; break;
        case 'm': name = "method"; break;
        case 'r': name = "resolution"; break;
        case 1: name = "rho"; break;
        case 'l': name = "layers"; break;
        case 2: name = "spacing"; break;
        case 3: name = "ratio"; break;
        case 4: name = "max_length"; break;
        case 5: name = "weld_tol"; break;
        case 39: name = "weld_converge"; break;
        case 6: name = "diag_samples"; break;
        case 7: params.repair.allow_open = 1; break;
        case 38: params.allow_invalid = 1; break;
        case 'd': diag_path = optarg; break;
        case 8: inner_path = optarg; break;
        case 9: traces_path = optarg; params.keep_traces = 1; break;
        case 10: ascii = 1; break;
        case 11: params.fix_overlaps = 0; break;
        case 12: preview_path = optarg; break;
        case 13:
            cut = optarg;
            if (sm_preview_parse_cut(optarg, &popts, &rep) != SM_OK) {
                fprintf(stderr, "shellmesh: --cut: %s\n", rep.error);
                return EXIT_USAGE;
            }
            break;
        case 14: {
            char *end = NULL;
            long v = strtol(optarg, &end, 10);
            if (end == optarg || *end || v < 64 || v > 4096) {
                fprintf(stderr, "shellmesh: --preview-size: must be an integer in 64..4096\n");
                return EXIT_USAGE;
            }
            popts.size = (int)v;
            preview_size = (int)v;
            break;
        }
        case 40: server = optarg; break;
        case 41: token = optarg; break;
        case 42: token_file = optarg; break;
        case 43: {
            char *end = NULL;
            long v = strtol(optarg, &end, 10);
            if (end == optarg || *end || v < 1 || v > 64) {
                fprintf(stderr, "shellmesh: --jobs: must be an integer in 1..64\n");
                return EXIT_USAGE;
            }
            jobs = (int)v;
            break;
        }
        case 44: out_format = optarg; break;
        case 45: cacert = optarg; break;
        case 15: name = "delta"; break;
        case 16: name = "jump"; break;
        case 17: name = "medial"; break;
        case 18: name = "correction"; break;
        case 19: name = "slope"; break;
        case 20: name = "gap"; break;
        case 21: params.preprocess = 1; break;
        case 22: name = "split_area"; break;
        case 23: name = "flip_angle"; break;
        case 24: name = "preprocess_rounds"; break;
        case 25: surface_path = optarg; break;
        case 26: params.unfold = 0; break;
        case 27: name = "smooth"; break;
        case 28: name = "stop_grad"; break;
        case 29: params.stop_at_junction = 0; break;
        case 30: name = "merge_tol"; break;
        case 31: name = "exponent"; break;
        case 32: name = "sphere_level"; break;
        case 33: name = "step"; break;
        case 34: params.adaptive = 0; break;
        case 35: name = "junction_tol"; break;
        case 36: params.postprocess = 0; break;
        case 37: name = "trace_end"; break;
        case 47: name = "end_smooth"; break;
        case 't': name = "threads"; threads_set = 1; break;
        case 'q': quiet = 1; break;
        case 'h': usage(stdout); return EXIT_OK;
        case 46:
            if (sm_params_table_json(&json) != SM_OK) {
                fprintf(stderr, "shellmesh: --params-json: cannot build the parameter table\n");
                return EXIT_INTERNAL;
            }
            fputs(json, stdout);
            fputc('\n', stdout);
            sm_free(json);
            return EXIT_OK;
        default: usage(stderr); return EXIT_USAGE;
        }
        if (name && sm_params_set(&params, NULL, name, optarg, &rep) != SM_OK) {
            char flag[64];
            size_t i = 0;
            /* the option as spelled on the command line: weld_tol -> --weld-tol */
            for (; name[i] && i + 1 < sizeof flag; i++)
                flag[i] = name[i] == '_' ? '-' : name[i];
            flag[i] = 0;
            fprintf(stderr, "shellmesh: --%s: %s\n", flag, rep.error);
            return EXIT_USAGE;
        }
    }
    if (server)
        return run_remote(server, token, token_file, cacert, jobs, out_format, cut, preview_size,
                          threads_set, quiet, ascii, inner_path || surface_path || traces_path,
                          &params, out_path, diag_path, preview_path, argv + optind,
                          (size_t)(argc - optind));
    if (optind != argc - 1 || !out_path) {
        fprintf(stderr, "shellmesh: %s\n", optind >= argc ? "missing INPUT" :
                        optind < argc - 1 ? "more than one INPUT" : "missing -o OUTPUT");
        usage(stderr);
        return EXIT_USAGE;
    }
    fmt = sm_tet_format_from_path(out_path, ascii);
    if (fmt == SM_TET_UNKNOWN) {
        fprintf(stderr, "shellmesh: %s: unknown output format (use .msh .vtu .vtk .mesh .node)\n",
                out_path);
        return EXIT_USAGE;
    }
    if (sm_params_validate(&params, &rep) != SM_OK) {
        fprintf(stderr, "shellmesh: %s\n", rep.error);
        return EXIT_USAGE;
    }
    if (params.threads > 0)
        omp_set_num_threads(params.threads);

    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    memset(&ps, 0, sizeof ps);
    ps.tty = isatty(STDERR_FILENO);
    ps.quiet = quiet;
    ps.last_pct = -1;
    ps.start = now_s();
    prog.fn = on_progress;
    prog.ud = &ps;
    prog.cancel = &g_cancel;

    on_progress(&ps, "read", 0.0);
    st = sm_read_mesh_file(argv[optind], NULL, &mesh, &rep);
    if (st != SM_OK) {
        if (ps.tty && !quiet) fputc('\n', stderr);
        fprintf(stderr, "shellmesh: %s: %s\n", argv[optind], rep.error[0] ? rep.error : sm_status_str(st));
        rc = sm_cli_exit_for(st);
        goto done;
    }
    on_progress(&ps, "read", 1.0);
    st = sm_pipeline_run(mesh, &params, &prog, &res, &rep);
    if (ps.tty && !quiet)
        fputc('\n', stderr);
    if (st != SM_OK) {
        if (!quiet)
            print_warnings(&rep);
        fprintf(stderr, "shellmesh: %s: %s\n", argv[optind],
                st == SM_ECANCELED ? "interrupted" : (rep.error[0] ? rep.error : sm_status_str(st)));
        rc = sm_cli_exit_for(st);
        goto done;
    }
    if (!quiet)
        print_warnings(&rep);
    {
        double t0 = now_s();
        st = sm_write_tets_file(res->tets, out_path, fmt, &rep);
        sm_diag_add_time(&res->diag, "write", now_s() - t0);
    }
    if (st != SM_OK) {
        fprintf(stderr, "shellmesh: %s: %s\n", out_path, rep.error[0] ? rep.error : strerror(errno));
        rc = EXIT_OUTPUT;
        goto done;
    }
    if (inner_path && sm_write_surface_file(res->inner, inner_path, &rep) != SM_OK) {
        fprintf(stderr, "shellmesh: %s: %s\n", inner_path, rep.error[0] ? rep.error : "cannot write");
        rc = EXIT_OUTPUT;
        goto done;
    }
    if (surface_path && sm_write_surface_file(res->surface, surface_path, &rep) != SM_OK) {
        fprintf(stderr, "shellmesh: %s: %s\n", surface_path, rep.error[0] ? rep.error : "cannot write");
        rc = EXIT_OUTPUT;
        goto done;
    }
    if (traces_path && write_traces(traces_path, res) != 0) {
        fprintf(stderr, "shellmesh: %s: %s\n", traces_path, strerror(errno));
        rc = EXIT_OUTPUT;
        goto done;
    }
    if (preview_path) {
        double t0 = now_s();
        st = sm_preview_write_png_file(res->surface, res->tets, &popts, preview_path, &rep);
        sm_diag_add_time(&res->diag, "preview", now_s() - t0);
        if (st != SM_OK) {
            fprintf(stderr, "shellmesh: %s: %s\n", preview_path,
                    rep.error[0] ? rep.error : sm_status_str(st));
            rc = st == SM_ENOMEM ? EXIT_INTERNAL : EXIT_OUTPUT;
            goto done;
        }
    }
    if (diag_path) {
        FILE *f;
        if (sm_diag_to_json(res, &rep, &params, fmt, 1, &json) != SM_OK) {
            rc = EXIT_INTERNAL;
            goto done;
        }
        f = strcmp(diag_path, "-") == 0 ? stdout : fopen(diag_path, "w");
        if (!f || fputs(json, f) < 0 || fputc('\n', f) < 0 || (f != stdout && fclose(f) != 0)) {
            fprintf(stderr, "shellmesh: %s: %s\n", diag_path, strerror(errno));
            rc = EXIT_OUTPUT;
            goto done;
        }
    }
    if (!quiet)
        fprintf(stderr,
                "shellmesh: %zu tets, %zu points, fill %.1f %%, overlap %.2f %%, inverted %zu, "
                "tets below 1/5/10 deg %.2f/%.2f/%.2f %%, median min dihedral %.1f deg, "
                "%.2f s\n",
                res->diag.tets, res->diag.points, 100.0 * res->diag.fill, 100.0 * res->diag.overlap,
                res->diag.inverted_tets, 100.0 * res->diag.below_1_deg,
                100.0 * res->diag.below_5_deg, 100.0 * res->diag.below_10_deg,
                res->diag.median_min_dihedral_deg, now_s() - ps.start);
done:
    sm_free(json);
    sm_result_destroy(res);
    sm_mesh_destroy(mesh);
    return rc;
}
