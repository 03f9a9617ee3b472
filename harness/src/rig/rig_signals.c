/*
 * heli_rig's signal policy (heli_rig.h, harness/README-rig.md "Signals").
 *
 * SAFETY: every catchable signal whose default action ends the process is a
 * request to stop: its handler records the signal (the first one wins) and the
 * loop turns it into the ONE safe stop (0 V written last, log flushed, stats
 * written, cause named). Caught: SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1,
 * SIGUSR2, SIGALRM, SIGVTALRM, SIGPROF, SIGXCPU, SIGIO (= SIGPOLL), SIGPWR,
 * SIGSTKFLT and SIGRTMIN..SIGRTMAX.
 * Ignored, so that the failing call returns an error the program handles:
 * SIGPIPE (EPIPE: a log FIFO or stderr whose reader left) and SIGXFSZ (EFBIG:
 * RLIMIT_FSIZE reached).
 * Left at their default on purpose: the crash signals SIGSEGV, SIGBUS, SIGILL,
 * SIGFPE, SIGABRT, SIGSYS (the process state is not to be trusted, a handler
 * that returns re-runs the faulting instruction, a core dump is wanted) and
 * SIGTRAP (debuggers); there the hardware watchdog (quanser) or the plant
 * server's watchdog (udp) brings the motors to 0 V. SIGKILL and SIGSTOP
 * cannot be caught; the stop signals SIGTSTP/SIGTTIN/SIGTTOU stop, not end,
 * the process (the watchdogs act, and on SIGCONT the overrun check stops it).
 */
#define _POSIX_C_SOURCE 200809L
#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "heli_rig.h"
#include "rig_internal.h"

static volatile sig_atomic_t stop_sig = 0;

/* SAFETY: async-signal-safe: one read and one write of a sig_atomic_t. The
 * handler runs with every caught signal blocked (sa_mask), so the first
 * signal is the one recorded. */
static void on_stop_signal(int sig) {
  if (!stop_sig) stop_sig = sig;
}

static const int named_stop_signals[] = {SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1, SIGUSR2, SIGALRM,
                                         SIGVTALRM, SIGPROF, SIGXCPU, SIGPOLL, SIGPWR, SIGSTKFLT};
#define N_NAMED ((int)(sizeof named_stop_signals / sizeof named_stop_signals[0]))

void heli_rig_stop_signal_set(sigset_t *set) {
  int i;
  sigemptyset(set);
  for (i = 0; i < N_NAMED; ++i) sigaddset(set, named_stop_signals[i]);
  for (i = SIGRTMIN; i <= SIGRTMAX; ++i) sigaddset(set, i);
}

int heli_rig_is_stop_signal(int sig) {
  sigset_t set;
  if (sig <= 0) return 0;
  heli_rig_stop_signal_set(&set);
  return sigismember(&set, sig) == 1;
}

void heli_rig_install_signals(void) {
  struct sigaction sa, ign;
  sigset_t set;
  int i;
  heli_rig_stop_signal_set(&set);
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_stop_signal; /* no SA_RESTART: sleeps return EINTR, the loop sees the flag */
  sa.sa_mask = set;
  for (i = 1; i <= SIGRTMAX; ++i)
    if (sigismember(&set, i) == 1) sigaction(i, &sa, NULL);
  memset(&ign, 0, sizeof ign);
  ign.sa_handler = SIG_IGN;
  sigemptyset(&ign.sa_mask);
  sigaction(SIGPIPE, &ign, NULL); /* SAFETY: EPIPE instead of death (log FIFO, closed stderr) */
  sigaction(SIGXFSZ, &ign, NULL); /* SAFETY: EFBIG instead of death (RLIMIT_FSIZE) */
  /* SAFETY: an inherited signal mask must not hold back a stop request */
  pthread_sigmask(SIG_UNBLOCK, &set, NULL);
}

int heli_rig_stop_signal(void) { return (int)stop_sig; }

const volatile sig_atomic_t *heli_rig_stop_flag(void) { return &stop_sig; }

int heli_rig_thread_create(pthread_t *t, void *(*fn)(void *), void *arg) {
  /* The new thread inherits the mask: the stop signals then reach the loop's thread,
   * whose sleeps they interrupt. */
  sigset_t set, old;
  int rc;
  heli_rig_stop_signal_set(&set);
  pthread_sigmask(SIG_BLOCK, &set, &old);
  rc = pthread_create(t, NULL, fn, arg);
  pthread_sigmask(SIG_SETMASK, &old, NULL);
  return rc;
}

void heli_rig_guard_std_fds(void) {
  /* A program started with fd 0, 1 or 2 closed would get its log file as
   * "stderr": keep them taken (by /dev/null) so that messages never land in a file. */
  int fd;
  do {
    fd = open("/dev/null", O_RDWR);
  } while (fd >= 0 && fd <= 2);
  if (fd > 2) close(fd);
}

const char *heli_rig_signal_name(int sig, char *buf, size_t len) {
  static const struct { int sig; const char *name; } names[] = {
      {SIGHUP, "SIGHUP"},       {SIGINT, "SIGINT"},       {SIGQUIT, "SIGQUIT"},   {SIGTERM, "SIGTERM"},
      {SIGUSR1, "SIGUSR1"},     {SIGUSR2, "SIGUSR2"},     {SIGALRM, "SIGALRM"},   {SIGVTALRM, "SIGVTALRM"},
      {SIGPROF, "SIGPROF"},     {SIGXCPU, "SIGXCPU"},     {SIGPOLL, "SIGIO"},   {SIGPWR, "SIGPWR"},
      {SIGSTKFLT, "SIGSTKFLT"}, {SIGPIPE, "SIGPIPE"},     {SIGXFSZ, "SIGXFSZ"}};
  size_t i;
  for (i = 0; i < sizeof names / sizeof names[0]; ++i)
    if (names[i].sig == sig) {
      snprintf(buf, len, "%s", names[i].name);
      return buf;
    }
  if (sig >= SIGRTMIN && sig <= SIGRTMAX) snprintf(buf, len, "SIGRTMIN+%d", sig - SIGRTMIN);
  else snprintf(buf, len, "signal %d", sig);
  return buf;
}
