/*
 * Start-up of the Cortex-M4F image (QEMU mps2-an386): the vector table, the
 * reset handler (copy .data from flash, zero .bss, enable the FPU, run the
 * program, exit through semihosting) and fault handlers that report and
 * exit instead of hanging. Symbols from target/mps2_an386.ld.
 */
#include <stdint.h>

#include "semihost.h"

extern uint32_t __data_start__, __data_end__, __data_load__, __bss_start__, __bss_end__, __stack_top__;

int heli_target_main(void);
void Reset_Handler(void);
void heli_fault_handler(void);
void SysTick_Handler(void);

#define HELI_SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

void Reset_Handler(void) {
  uint32_t *src = &__data_load__, *dst = &__data_start__;
  while (dst < &__data_end__) *dst++ = *src++;
  for (dst = &__bss_start__; dst < &__bss_end__;) *dst++ = 0u;
  /* CP10 and CP11 full access: the FPU (fpv4-sp-d16); before any floating-point instruction */
  HELI_SCB_CPACR |= (0xFu << 20);
  __asm__ volatile("dsb\n\tisb" ::: "memory");
  heli_sh_exit(heli_target_main());
}

/* SysTick: a program that counts ticks defines its own (target/pil_port_m4.c). */
__attribute__((weak)) void SysTick_Handler(void) {}

/* SAFETY (of the test run): a fault ends the emulation with status 3 instead of hanging it. */
void heli_fault_handler(void) {
  heli_sh_puts("heli_pil: processor fault (HardFault/MemManage/BusFault/UsageFault)\n");
  heli_sh_exit(3);
}

typedef void (*heli_vector)(void);

/* Cortex-M vector table: initial stack pointer, then the system exceptions 1..15. */
__attribute__((section(".isr_vector"), used)) static const heli_vector heli_vectors[16] = {
    (heli_vector)(uintptr_t)&__stack_top__,
    Reset_Handler,
    heli_fault_handler, /* NMI */
    heli_fault_handler, /* HardFault */
    heli_fault_handler, /* MemManage */
    heli_fault_handler, /* BusFault */
    heli_fault_handler, /* UsageFault */
    0, 0, 0, 0,
    heli_fault_handler, /* SVCall */
    heli_fault_handler, /* DebugMonitor */
    0,
    heli_fault_handler, /* PendSV */
    SysTick_Handler,
};
