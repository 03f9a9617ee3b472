/*
 * heli_alloc_probe: an LD_PRELOAD library that counts heap calls (malloc,
 * calloc, realloc, free, posix_memalign, aligned_alloc) of a whole process
 * and writes the counts to $HELI_ALLOC_PROBE_OUT at exit:
 *
 *   malloc N calloc N realloc N free N memalign N
 *
 * Used by tests/test_hardening_sanitizers.py: heli_rig run for 1 s and for
 * 3 s (2000 more periods) must make exactly the same number of calls, which
 * shows that no period of the loop (nor the log writer thread) allocates.
 * Forwards to glibc's __libc_* entry points (no dlsym: dlsym itself calls
 * calloc).
 */
#define _GNU_SOURCE
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>

extern void *__libc_malloc(size_t n);
extern void *__libc_calloc(size_t n, size_t m);
extern void *__libc_realloc(void *p, size_t n);
extern void __libc_free(void *p);
extern void *__libc_memalign(size_t a, size_t n);

static unsigned long n_malloc, n_calloc, n_realloc, n_free, n_memalign;

#define COUNT(c) __atomic_fetch_add(&(c), 1UL, __ATOMIC_RELAXED)

void *malloc(size_t n) {
  COUNT(n_malloc);
  return __libc_malloc(n);
}
void *calloc(size_t n, size_t m) {
  COUNT(n_calloc);
  return __libc_calloc(n, m);
}
void *realloc(void *p, size_t n) {
  COUNT(n_realloc);
  return __libc_realloc(p, n);
}
void free(void *p) {
  if (p) COUNT(n_free);
  __libc_free(p);
}
int posix_memalign(void **out, size_t a, size_t n) {
  void *p;
  COUNT(n_memalign);
  p = __libc_memalign(a, n);
  if (!p) return 12; /* ENOMEM */
  *out = p;
  return 0;
}
void *aligned_alloc(size_t a, size_t n) {
  COUNT(n_memalign);
  return __libc_memalign(a, n);
}

__attribute__((destructor)) static void heli_alloc_probe_report(void) {
  const char *path = getenv("HELI_ALLOC_PROBE_OUT");
  FILE *f;
  if (!path) return;
  f = fopen(path, "w"); /* its own allocation is after the snapshot below */
  if (!f) return;
  {
    unsigned long m = n_malloc, c = n_calloc, r = n_realloc, fr = n_free, a = n_memalign;
    fprintf(f, "malloc %lu calloc %lu realloc %lu free %lu memalign %lu\n", m, c, r, fr, a);
  }
  fclose(f);
}
