/* The Cortex-M4F platform of the PIL program (pil_port.h): semihosting, SysTick, stack painting. */
#include <stddef.h>
#include <stdint.h>

#include "pil_port.h"
#include "semihost.h"

int heli_pil_main(int argc, char **argv);
int heli_target_main(void);
void SysTick_Handler(void);

/* linker script symbol (target/mps2_an386.ld): the lowest address of the stack */
extern uint32_t __stack_limit__[];

/* ---- files and console ---------------------------------------------------- */

int pil_open(const char *name, int write) { return heli_sh_open(name, (write != 0) ? HELI_SH_MODE_WB : HELI_SH_MODE_RB); }
size_t pil_read(int handle, void *buf, size_t n) { return heli_sh_read(handle, buf, n); }
size_t pil_write(int handle, const void *buf, size_t n) { return heli_sh_write(handle, buf, n); }
int pil_close(int handle) { return heli_sh_close(handle); }

void pil_puts(const char *s) {
  heli_sh_puts(s);
  heli_sh_puts("\n");
}

/* ---- ticks: SysTick, core clock, 24 bits + wrap count ---------------------- */

/* SysTick registers (Armv7-M ARM B3.3) */
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define SYST_MASK 0x00FFFFFFu

const char *pil_tick_unit(void) { return "systick"; }

static volatile uint32_t systick_wraps;

void SysTick_Handler(void) { systick_wraps++; }

static void systick_start(void) {
  SYST_RVR = SYST_MASK;
  SYST_CVR = 0u;
  SYST_CSR = 0x7u; /* CLKSOURCE = core clock, TICKINT, ENABLE */
}

uint32_t pil_ticks(void) {
  uint32_t w;
  uint32_t v;
  do {
    w = systick_wraps;
    v = SYST_CVR;
  } while (w != systick_wraps);
  return (w << 24) + (SYST_MASK - (v & SYST_MASK));
}

/* ---- stack ------------------------------------------------------------------ */

#define PIL_STACK_PATTERN 0xC5AC5AC5u

uintptr_t pil_sp(void) {
  uintptr_t sp;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  return sp;
}

/* A leaf without a frame (checked by its -fstack-usage entry, 0 bytes): its sp is the caller's. */
void pil_stack_paint(void) {
  volatile uint32_t *p = __stack_limit__;
  uintptr_t stop;
  __asm__ volatile("mov %0, sp" : "=r"(stop));
  while ((uintptr_t)p < stop) {
    *p = PIL_STACK_PATTERN;
    ++p;
  }
}

size_t pil_stack_used_below(uintptr_t sp_ref) {
  const volatile uint32_t *p = __stack_limit__;
  while (((uintptr_t)p < sp_ref) && (*p == PIL_STACK_PATTERN)) {
    ++p;
  }
  return ((uintptr_t)p < sp_ref) ? (size_t)(sp_ref - (uintptr_t)p) : 0u;
}

/* ---- entry: argv from the semihosting command line ---------------------------- */

#define PIL_CMDLINE_MAX 512
#define PIL_ARGV_MAX 16

int heli_target_main(void) {
  static char cmdline[PIL_CMDLINE_MAX];
  int rc = 2;
  systick_start();
  if (heli_sh_cmdline(cmdline, sizeof cmdline) != 0) {
    pil_puts("heli_pil: no semihosting command line (run with -semihosting-config enable=on,arg=...)");
  } else {
    static char *argv[PIL_ARGV_MAX + 1];
    int argc = 0;
    size_t i = 0u;
    /* split at spaces (no quoting: file names without spaces) */
    while ((cmdline[i] != '\0') && (argc < PIL_ARGV_MAX)) {
      while (cmdline[i] == ' ') {
        cmdline[i] = '\0';
        ++i;
      }
      if (cmdline[i] != '\0') {
        argv[argc] = &cmdline[i];
        ++argc;
        while ((cmdline[i] != '\0') && (cmdline[i] != ' ')) {
          ++i;
        }
      }
    }
    argv[argc] = NULL;
    rc = heli_pil_main(argc, argv);
  }
  return rc;
}
