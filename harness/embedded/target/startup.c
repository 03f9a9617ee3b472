/*
 * Start-up of the Cortex-M4F image (QEMU mps2-an386): the vector table, the
 * reset handler (copy .data from flash, zero .bss, enable the FPU, run the
 * program, exit through semihosting) and fault handlers that report and
 * exit instead of hanging. Symbols from target/mps2_an386.ld.
 */
#include <stddef.h>
#include <stdint.h>

#include "semihost.h"

/* linker script symbols (target/mps2_an386.ld): the bounds of the regions, as arrays of words */
extern uint32_t __data_start__[];
extern uint32_t __data_end__[];
extern uint32_t __data_load__[];
extern uint32_t __bss_start__[];
extern uint32_t __bss_end__[];
extern uint32_t __stack_top__[];

int heli_target_main(void);
void Reset_Handler(void);
void heli_fault_handler(void);
void SysTick_Handler(void); /* defined by the program (target/pil_port_m4.c, the probes) */

/* SCB->CPACR, the coprocessor access control register (Armv7-M ARM B3.2.20) */
#define HELI_SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

/* Words between two linker symbols (their addresses, as integers: they are not one object). */
static size_t words_between(const uint32_t *from, const uint32_t *to) {
  return (size_t)(((uintptr_t)to - (uintptr_t)from) / sizeof(uint32_t));
}

void Reset_Handler(void) {
  size_t i;
  size_t n = words_between(__data_start__, __data_end__);
  for (i = 0u; i < n; ++i) {
    __data_start__[i] = __data_load__[i];
  }
  n = words_between(__bss_start__, __bss_end__);
  for (i = 0u; i < n; ++i) {
    __bss_start__[i] = 0u;
  }
  /* CP10 and CP11 full access: the FPU (fpv4-sp-d16); before any floating-point instruction */
  HELI_SCB_CPACR |= ((uint32_t)0xFu << 20u);
  __asm__ volatile("dsb\n\tisb" ::: "memory");
  heli_sh_exit(heli_target_main());
}

/* SAFETY (of the test run): a fault ends the emulation with status 3 instead of hanging it. */
void heli_fault_handler(void) {
  heli_sh_puts("heli_pil: processor fault (HardFault/MemManage/BusFault/UsageFault)\n");
  heli_sh_exit(3);
}

typedef void (*heli_vector)(void);

/* Cortex-M vector table: initial stack pointer, then the system exceptions 1..15. */
__attribute__((section(".isr_vector"), used)) static const heli_vector heli_vectors[16] = {
    (heli_vector)(uintptr_t)__stack_top__,
    Reset_Handler,
    heli_fault_handler, /* NMI */
    heli_fault_handler, /* HardFault */
    heli_fault_handler, /* MemManage */
    heli_fault_handler, /* BusFault */
    heli_fault_handler, /* UsageFault */
    NULL, NULL, NULL, NULL,
    heli_fault_handler, /* SVCall */
    heli_fault_handler, /* DebugMonitor */
    NULL,
    heli_fault_handler, /* PendSV */
    SysTick_Handler,
};
