/* shellmesh (internal): edge table (see edges.h). Half-edges are counting-sorted into
 * buckets by their lower vertex, then each bucket is sorted by (higher vertex, half-edge). */
#include "edges.h"
#include "alloc.h"
#include <stdlib.h>
#include <string.h>

static int cmp_u64(const void *pa, const void *pb)
{
    uint64_t a = *(const uint64_t *)pa, b = *(const uint64_t *)pb;
    return (a > b) - (a < b);
}

/* Buckets are small (about three half-edges per vertex on a closed surface), so insertion
 * sort; high-valence fans fall back to qsort. */
static void sort_bucket(uint64_t *k, size_t n)
{
    if (n > 32) {
        qsort(k, n, sizeof *k, cmp_u64);
        return;
    }
    for (size_t i = 1; i < n; i++) {
        uint64_t x = k[i];
        size_t j = i;
        for (; j > 0 && k[j - 1] > x; j--)
            k[j] = k[j - 1];
        k[j] = x;
    }
}

void sm__edges_free(sm__edges *e)
{
    sm_free(e->he_edge);
    sm_free(e->off);
    sm_free(e->he);
    memset(e, 0, sizeof *e);
}

sm_status sm__edges_build(const uint32_t *t, size_t nt, size_t nv, sm__edges *e)
{
    sm_status st = SM_ENOMEM;
    size_t nh = 3 * nt, i, ne = 0;
    uint32_t *start = NULL;
    uint64_t *key = NULL;

    memset(e, 0, sizeof *e);
    start = sm_calloc_array(nv + 1, sizeof *start);
    key = sm_malloc_array(nh, sizeof *key);
    e->he_edge = sm_malloc_array(nh, sizeof *e->he_edge);
    e->off = sm_malloc_array(nh + 1, sizeof *e->off);
    e->he = sm_malloc_array(nh, sizeof *e->he);
    if (!start || !key || !e->he_edge || !e->off || !e->he)
        goto cleanup;

    /* start[v + 1] counts half-edges whose lower vertex is v; then prefix sums. */
    for (i = 0; i < nh; i++) {
        uint32_t a = t[i], b = t[i % 3 == 2 ? i - 2 : i + 1];
        start[(a < b ? a : b) + 1]++;
    }
    for (i = 0; i < nv; i++)
        start[i + 1] += start[i];
    for (i = 0; i < nh; i++) {
        uint32_t a = t[i], b = t[i % 3 == 2 ? i - 2 : i + 1];
        uint32_t lo = a < b ? a : b, hi = a < b ? b : a;
        key[start[lo]++] = (uint64_t)hi << 32 | (uint64_t)i;
    }
    /* start[v] is now the end of bucket v, i.e. the beginning of bucket v + 1. */
    for (size_t v = 0, b0 = 0; v < nv; v++) {
        size_t b1 = start[v];
        sort_bucket(key + b0, b1 - b0);
        for (i = b0; i < b1; i++) {
            uint32_t h = (uint32_t)key[i];
            if (i == b0 || key[i] >> 32 != key[i - 1] >> 32)
                e->off[ne++] = (uint32_t)i;
            e->he[i] = h;
            e->he_edge[h] = (uint32_t)(ne - 1);
        }
        b0 = b1;
    }
    e->off[ne] = (uint32_t)nh;
    e->ne = ne;
    st = SM_OK;

cleanup:
    sm_free(start);
    sm_free(key);
    if (st != SM_OK)
        sm__edges_free(e);
    return st;
}
