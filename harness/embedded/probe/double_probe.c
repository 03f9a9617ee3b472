/*
 * Positive control of the float32 image's "no double" check
 * (tests/test_embedded_qemu.py): this program calls the double sin and
 * multiplies doubles, so its image must show sin and __aeabi_dmul. Built only
 * on request (EXCLUDE_FROM_ALL).
 */
#include <math.h>

int heli_target_main(void);
void SysTick_Handler(void);

void SysTick_Handler(void) {}

int heli_target_main(void) {
  volatile double x = 0.5;
  return sin(x) * x > 0.0;
}
