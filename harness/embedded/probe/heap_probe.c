/*
 * Negative test of the no-heap link (tests/test_embedded_qemu.py): this
 * program calls malloc and must FAIL to link with the target's link line
 * (no libgloss, so no _sbrk). Built only on request (EXCLUDE_FROM_ALL).
 */
#include <stdlib.h>

int heli_target_main(void);
void SysTick_Handler(void);

void SysTick_Handler(void) {}

int heli_target_main(void) {
  void *p = malloc(16);
  free(p);
  return p != NULL;
}
