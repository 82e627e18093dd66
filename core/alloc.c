/* shellmesh: checked allocation and the fault-injection hook (see alloc.h). */
#include "alloc.h"
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>

static atomic_ulong sm__alloc_n;
static atomic_ulong sm__alloc_fail_at;

int sm_mul_size(size_t a, size_t b, size_t *out)
{
    if (a != 0 && b > SIZE_MAX / a)
        return -1;
    *out = a * b;
    return 0;
}

static int sm__alloc_should_fail(void)
{
    unsigned long k = atomic_fetch_add(&sm__alloc_n, 1) + 1;
    unsigned long at = atomic_load(&sm__alloc_fail_at);
    return at != 0 && k >= at;
}

void *sm_malloc_array(size_t n, size_t size)
{
    size_t bytes;
    if (sm_mul_size(n, size, &bytes) != 0 || sm__alloc_should_fail())
        return NULL;
    return malloc(bytes ? bytes : 1);
}

void *sm_calloc_array(size_t n, size_t size)
{
    size_t bytes;
    if (sm_mul_size(n, size, &bytes) != 0 || sm__alloc_should_fail())
        return NULL;
    return calloc(bytes ? n : 1, bytes ? size : 1);
}

void *sm_realloc_array(void *p, size_t n, size_t size)
{
    size_t bytes;
    if (sm_mul_size(n, size, &bytes) != 0 || sm__alloc_should_fail())
        return NULL;
    return realloc(p, bytes ? bytes : 1);
}

void sm_free(void *p) { free(p); }

void sm_alloc_fail_after(unsigned long n)
{
    atomic_store(&sm__alloc_n, 0);
    atomic_store(&sm__alloc_fail_at, n);
}

unsigned long sm_alloc_count(void) { return atomic_load(&sm__alloc_n); }
