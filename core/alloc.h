/* shellmesh: checked allocation. Every allocation in core/ and proto/ goes through here so
 * that size overflow is checked in one place and tests can make the Nth allocation fail. */
#ifndef SM_ALLOC_H
#define SM_ALLOC_H
#include <stddef.h>

/* malloc(n * size); NULL on overflow or exhaustion. n == 0 returns a valid 1-byte block. */
void *sm_malloc_array(size_t n, size_t size);
/* calloc(n, size) with the same rules. */
void *sm_calloc_array(size_t n, size_t size);
/* realloc(p, n * size); on failure p is untouched and NULL is returned. */
void *sm_realloc_array(void *p, size_t n, size_t size);
void sm_free(void *p);

/* Sets *out = a * b; returns 0 on success, -1 on overflow. */
int sm_mul_size(size_t a, size_t b, size_t *out);

/* Test hook: make allocation number n (1-based, counted from this call) and every later one
 * fail; 0 disables. Process-wide and meant only for single-threaded fault-injection tests. */
void sm_alloc_fail_after(unsigned long n);
/* Number of allocations made since the last sm_alloc_fail_after() call. */
unsigned long sm_alloc_count(void);

#endif
