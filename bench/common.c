/* Benchmark-only: the points reader shared by bench_main.c and record.c. */
#include <stdio.h>
#include <stdlib.h>

#include "bench.h"

static void need(int ok, const char *path, const char *what) {
  if (!ok) {
    fprintf(stderr, "bench: %s: %s\n", path, what);
    exit(2);
  }
}

void bench_read_points(const char *path, bench_points *pts) {
  FILE *f = fopen(path, "r");
  int i, j;
  need(f != NULL, path, "cannot open");
  need(fscanf(f, "%d %lf", &pts->n, &pts->dt) == 2 && pts->n > 0, path, "bad header");
  for (i = 0; i < HELI_NREFP; ++i) need(fscanf(f, "%lf", &pts->refp[i]) == 1, path, "bad refp");
  for (i = 0; i < HELI_NPC; ++i) need(fscanf(f, "%lf", &pts->pc[i]) == 1, path, "bad pc");
  for (i = 0; i < HELI_NPP; ++i) need(fscanf(f, "%lf", &pts->pp[i]) == 1, path, "bad pp");
  pts->t = malloc(sizeof(double) * (size_t)pts->n);
  pts->x = malloc(sizeof(double) * (size_t)pts->n * HELI_NX);
  pts->r = malloc(sizeof(double) * (size_t)pts->n * HELI_NREF);
  need(pts->t && pts->x && pts->r, path, "out of memory");
  for (i = 0; i < pts->n; ++i) {
    need(fscanf(f, "%lf", &pts->t[i]) == 1, path, "bad point");
    for (j = 0; j < HELI_NX; ++j) need(fscanf(f, "%lf", &pts->x[i * HELI_NX + j]) == 1, path, "bad point");
  }
  fclose(f);
}
