/* Fuzz harness: the shell binary the Redis store keeps (proto/shellbin.h). The last 4 bytes
 * are replaced by the checksum of the rest, so inputs get past it to the counts and
 * indices. The meshes of a binary the reader accepts must write a binary that reads back to
 * the same meshes bit for bit (not necessarily the same bytes: a surface stored whole that
 * is the tets' first points is written as triangles only), and every tet format must write
 * from them (their indices and layers were checked). */
#include <stdlib.h>
#include <string.h>
#include "../../core/alloc.h"
#include "../../proto/shellbin.h"
#include "fuzz.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    return 0;
}

typedef struct mem_sink {
    unsigned char *p;
    size_t n, cap;
} mem_sink;

static int mem_write(void *ud, const void *p, size_t n)
{
    mem_sink *m = ud;
    if (n > m->cap - m->n) {
        size_t cap = m->cap ? 2 * m->cap : 4096;
        unsigned char *q;
        while (n > cap - m->n)
            cap *= 2;
        q = sm_realloc_array(m->p, cap, 1);
        if (!q)
            return -1;
        m->p = q;
        m->cap = cap;
    }
    memcpy(m->p + m->n, p, n);
    m->n += n;
    return 0;
}

static int same(const void *a, const void *b, size_t n)
{
    return n == 0 || (a && b && memcmp(a, b, n) == 0);
}

static int same_shell(const sm_mesh *s, const sm_tetmesh *t, const sm_mesh *s2,
                      const sm_tetmesh *t2)
{
    if (!t2 || (!s) != (!s2) || t->np != t2->np || t->ntet != t2->ntet ||
        t->nsurf != t2->nsurf || t->nlayers != t2->nlayers || (!t->layer) != (!t2->layer) ||
        (!t->tri) != (!t2->tri) || !same(t->p, t2->p, 24 * t->np) ||
        !same(t->tet, t2->tet, 16 * t->ntet) ||
        (t->layer && !same(t->layer, t2->layer, 4 * t->ntet)) ||
        (t->tri && !same(t->tri, t2->tri, 4 * t->ntet)))
        return 0;
    return !s || (s->nv == s2->nv && s->nt == s2->nt && same(s->v, s2->v, 24 * s->nv) &&
                  same(s->t, s2->t, 12 * s->nt));
}

static int null_write(void *ud, const void *p, size_t n)
{
    (void)ud;
    (void)p;
    (void)n;
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    unsigned char *b;
    sm_mesh *s = NULL;
    sm_tetmesh *t = NULL;
    sm_report r;
    sm_status st;
    if (size > (4u << 20))
        return 0;
    b = sm_malloc_array(size ? size : 1, 1);
    if (!b)
        return 0;
    memcpy(b, data, size);
    if (size >= 4) {
        uint32_t crc = sm_shellbin_crc32(0, b, size - 4);
        for (int k = 0; k < 4; k++)
            b[size - 4 + (size_t)k] = (unsigned char)(crc >> (8 * k));
    }
    sm_report_init(&r);
    st = sm_shellbin_read(b, size, &s, &t, &r);
    if (st != SM_OK) {
        if ((s || t) || r.error[0] == '\0')
            abort();   /* a refusal leaves nothing and says why */
    } else {
        mem_sink m = {NULL, 0, 0};
        sm_sink again = {mem_write, &m}, null = {null_write, NULL};
        sm_mesh *s2 = NULL;
        sm_tetmesh *t2 = NULL;
        if (!t || sm_shellbin_write(s, t, &again, NULL) != SM_OK ||
            sm_shellbin_read(m.p, m.n, &s2, &t2, NULL) != SM_OK || !same_shell(s, t, s2, t2))
            abort();   /* what was accepted writes and reads back bit for bit */
        sm_mesh_destroy(s2);
        sm_tetmesh_destroy(t2);
        sm_free(m.p);
        for (int f = SM_TET_MSH; f <= SM_TET_ELE; f++) {
            sm_status w = sm_write_tets(t, (sm_tet_format)f, &null);
            if (w != SM_OK && w != SM_ELIMIT && w != SM_ENOMEM)
                abort();
        }
    }
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
    sm_free(b);
    return 0;
}
