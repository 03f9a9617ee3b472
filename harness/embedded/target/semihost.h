/*
 * Arm semihosting (the "Semihosting for AArch32 and AArch64" specification,
 * version 2), the few operations the PIL program needs: console output,
 * host files, the command line, the exit status. On QEMU:
 * -semihosting-config enable=on,target=native.
 *
 * Why not newlib's librdimon: its syscalls are one object with one .text
 * section that also defines _sbrk and references the stdio start-up (which
 * pulls malloc), so an image linked with it cannot show the absence of a heap
 * in its map. These calls are the same traps librdimon makes (bkpt 0xAB).
 */
#ifndef HELI_SEMIHOST_H
#define HELI_SEMIHOST_H

#include <stddef.h>

/* Host file modes of SYS_OPEN (the fopen() strings "rb" and "wb"). */
#define HELI_SH_MODE_RB 1
#define HELI_SH_MODE_WB 5

/* Write a NUL-terminated string to the host console (SYS_WRITE0). */
void heli_sh_puts(const char *s);

/* Open a host file; returns a handle >= 0 or -1 (SYS_OPEN). */
int heli_sh_open(const char *name, int mode);

/* Read/write n bytes; return the number of bytes transferred (SYS_READ/SYS_WRITE). */
size_t heli_sh_read(int handle, void *buf, size_t n);
size_t heli_sh_write(int handle, const void *buf, size_t n);

/* Close a host file (SYS_CLOSE); returns 0 or -1. */
int heli_sh_close(int handle);

/* The command line QEMU passes (-semihosting-config arg=...), NUL-terminated
 * in buf; returns 0 or -1 (SYS_GET_CMDLINE). */
int heli_sh_cmdline(char *buf, size_t len);

/* End the program with this exit status (SYS_EXIT_EXTENDED); does not return. */
void heli_sh_exit(int status) __attribute__((noreturn));

#endif /* HELI_SEMIHOST_H */
