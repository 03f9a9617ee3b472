/* Arm semihosting calls (semihost.h). */
#include "semihost.h"

#include <stdint.h>

/* operation numbers (the semihosting specification, chapter 6) */
#define SYS_OPEN 0x01
#define SYS_CLOSE 0x02
#define SYS_WRITE0 0x04
#define SYS_WRITE 0x05
#define SYS_READ 0x06
#define SYS_GET_CMDLINE 0x15
#define SYS_EXIT 0x18
#define SYS_EXIT_EXTENDED 0x20

#define ADP_STOPPED_APPLICATION_EXIT 0x20026u

/* One semihosting trap: operation in r0, argument block in r1, result in r0. */
static int sh_call(int op, const void *arg) {
  register int r0 __asm__("r0") = op;
  register const void *r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

static size_t cstrlen(const char *s) {
  size_t n = 0u;
  while (s[n] != '\0') {
    ++n;
  }
  return n;
}

void heli_sh_puts(const char *s) { (void)sh_call(SYS_WRITE0, s); }

int heli_sh_open(const char *name, int mode) {
  uintptr_t blk[3];
  blk[0] = (uintptr_t)name;
  blk[1] = (uintptr_t)mode;
  blk[2] = (uintptr_t)cstrlen(name);
  return sh_call(SYS_OPEN, blk);
}

size_t heli_sh_read(int handle, void *buf, size_t n) {
  uintptr_t blk[3];
  int left;
  blk[0] = (uintptr_t)handle;
  blk[1] = (uintptr_t)buf;
  blk[2] = (uintptr_t)n;
  left = sh_call(SYS_READ, blk); /* bytes NOT read */
  return ((left < 0) || ((size_t)left > n)) ? 0u : (n - (size_t)left);
}

size_t heli_sh_write(int handle, const void *buf, size_t n) {
  uintptr_t blk[3];
  int left;
  blk[0] = (uintptr_t)handle;
  blk[1] = (uintptr_t)buf;
  blk[2] = (uintptr_t)n;
  left = sh_call(SYS_WRITE, blk); /* bytes NOT written */
  return ((left < 0) || ((size_t)left > n)) ? 0u : (n - (size_t)left);
}

int heli_sh_close(int handle) {
  uintptr_t blk[1];
  blk[0] = (uintptr_t)handle;
  return (sh_call(SYS_CLOSE, blk) == 0) ? 0 : -1;
}

int heli_sh_cmdline(char *buf, size_t len) {
  uintptr_t blk[2];
  blk[0] = (uintptr_t)buf;
  blk[1] = (uintptr_t)len;
  return (sh_call(SYS_GET_CMDLINE, blk) == 0) ? 0 : -1;
}

void heli_sh_exit(int status) {
  uintptr_t blk[2];
  blk[0] = ADP_STOPPED_APPLICATION_EXIT;
  blk[1] = (uintptr_t)status;
  (void)sh_call(SYS_EXIT_EXTENDED, blk);
  /* a host without the extension: the 32-bit SYS_EXIT (status 0 only) */
  (void)sh_call(SYS_EXIT, (const void *)(uintptr_t)ADP_STOPPED_APPLICATION_EXIT);
  for (;;) {
  }
}
