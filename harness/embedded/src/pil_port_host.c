/* The host platform of the PIL program (pil_port.h): stdio and clock_gettime. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>

#include "pil_port.h"

int heli_pil_main(int argc, char **argv);

#define PIL_MAX_FILES 4
static FILE *files[PIL_MAX_FILES];

int pil_open(const char *name, int write) {
  int h;
  for (h = 0; h < PIL_MAX_FILES; ++h)
    if (!files[h]) {
      files[h] = fopen(name, write ? "wb" : "rb");
      return files[h] ? h : -1;
    }
  return -1;
}

size_t pil_read(int handle, void *buf, size_t n) {
  return (handle >= 0 && handle < PIL_MAX_FILES && files[handle]) ? fread(buf, 1, n, files[handle]) : 0u;
}

size_t pil_write(int handle, const void *buf, size_t n) {
  return (handle >= 0 && handle < PIL_MAX_FILES && files[handle]) ? fwrite(buf, 1, n, files[handle]) : 0u;
}

int pil_close(int handle) {
  int rc;
  if (handle < 0 || handle >= PIL_MAX_FILES || !files[handle]) return -1;
  rc = fclose(files[handle]);
  files[handle] = NULL;
  return rc == 0 ? 0 : -1;
}

void pil_puts(const char *s) {
  fputs(s, stdout);
  fputc('\n', stdout);
  fflush(stdout);
}

const char *pil_tick_unit(void) { return "ns"; }

uint32_t pil_ticks(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (uint32_t)((uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec);
}

void pil_stack_paint(void) {}
size_t pil_stack_used_below(uintptr_t sp_ref) {
  (void)sp_ref;
  return 0u;
}
uintptr_t pil_sp(void) { return 0u; }

int main(int argc, char **argv) { return heli_pil_main(argc, argv); }
