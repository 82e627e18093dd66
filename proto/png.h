/* shellmesh: cut-view pictures of a shell (issue 6, part 4): the sections of the tets on a
 * plane (or three orthogonal planes side by side) filled by layer, the surface outline, voids
 * and overlaps marked, with a small legend; RGB images encoded as PNG with libpng. */
#ifndef SM_PNG_H
#define SM_PNG_H
#include <stddef.h>
#include <stdint.h>
#include "../core/mesh.h"
#include "../core/report.h"
#include "write.h"

/* An RGB image, 3 bytes per pixel, rows top to bottom. */
typedef struct sm_image {
    int w, h;
    uint8_t *rgb;   /* 3 * w * h, owned */
} sm_image;

/* A white w x h image (1 <= w, h <= 16384). Sets *out = NULL first. */
sm_status sm_image_create(int w, int h, sm_image **out);
void sm_image_destroy(sm_image *img);

/* 8-bit RGB PNG through the sink (bounded chunks); SM_EIO when the sink fails. */
sm_status sm_png_write(const sm_image *img, const sm_sink *sink, sm_report *r);
/* The same into a file; a failed write removes the partial file. */
sm_status sm_png_write_file(const sm_image *img, const char *path, sm_report *r);

#define SM_PREVIEW_XYZ 3   /* axis value: three cuts, across x, y and z, side by side */

typedef struct sm_preview_opts {
    int axis;        /* 0 = x, 1 = y, 2 = z (default), or SM_PREVIEW_XYZ */
    double offset;   /* plane position as a fraction 0..1 of the bbox along the axis (0.5);
                      * for SM_PREVIEW_XYZ the same fraction on every axis */
    int size;        /* pixels on the image's long side, 64..4096 (800) */
    int legend;      /* 1: cut labels and the colour legend (default 1); left out when they
                      * would leave the drawing under a quarter of the long side */
    int tet_edges;   /* 1: outline every tet section thinly (default 1) */
} sm_preview_opts;

void sm_preview_opts_default(sm_preview_opts *o);
/* Parses a cut spec into o->axis / o->offset: "x", "y", "z" (offset kept), "z:0.5",
 * "x:0.3", "xyz" or "xyz:0.4". SM_EINVAL with the reason in r otherwise. */
sm_status sm_preview_parse_cut(const char *spec, sm_preview_opts *o, sm_report *r);

/* What the picture shows, in pixels summed over the panels. */
typedef struct sm_preview_stats {
    int width, height, panels;
    size_t inside;     /* pixels inside the surface */
    size_t voids;      /* inside, covered by no tet */
    size_t overlaps;   /* inside, covered by two or more tets */
    size_t strays;     /* outside the surface yet covered by a tet */
    size_t sections;   /* tet sections drawn */
} sm_preview_stats;

/* Draws the cut view. Colours: layer k fill from an 8-hue palette (repeating), section
 * outlines in a darker shade of it, the surface outline black (2 px), voids light pink with
 * red hatching, overlaps and strays magenta, overlap groups under 150 px ringed. The bbox
 * is the surface's (the tets' when the surface is NULL or empty), grown by up to a tenth of
 * its diagonal per side to show tets that stick out; either mesh may be NULL but not both.
 * The offset fraction refers to the surface's own bbox. Sets *out = NULL first;
 * st may be NULL. SM_EINVAL for bad options (named in r), out-of-range indices or non-finite
 * coordinates; SM_ENOMEM. */
sm_status sm_preview_render(const sm_mesh *surface, const sm_tetmesh *tets,
                            const sm_preview_opts *o, sm_image **out, sm_preview_stats *st,
                            sm_report *r);
/* Renders and streams the PNG through the sink. */
sm_status sm_preview_write_png(const sm_mesh *surface, const sm_tetmesh *tets,
                               const sm_preview_opts *o, const sm_sink *sink, sm_report *r);
/* Renders and writes the PNG to path (removed again on failure). */
sm_status sm_preview_write_png_file(const sm_mesh *surface, const sm_tetmesh *tets,
                                    const sm_preview_opts *o, const char *path,
                                    sm_report *r);

#endif
