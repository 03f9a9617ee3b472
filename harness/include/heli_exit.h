/*
 * heli_exit.h: the exit statuses of the heli C programs -- their ONE home.
 *
 * HELI_EXIT_* are the numbers; HELI_EXIT_TABLE lists, for each program, the
 * statuses it can end with and what each means. Every program's --help prints
 * its rows ("Exit status:", heli_cli.h), and Python reads this file
 * (tools/exit_codes.py), so neither the numbers nor the meanings are retyped.
 * Keep the table to one X(...) per line, each meaning a plain string (no
 * escapes): tools/exit_codes.py parses exactly that.
 */
#ifndef HELI_EXIT_H
#define HELI_EXIT_H

enum {
  HELI_EXIT_OK = 0,            /* success */
  HELI_EXIT_FAILURE = 1,       /* the program ran and failed (runtime failure, fault, failed check) */
  HELI_EXIT_USAGE = 2,         /* bad command line or input, refused to start */
  HELI_EXIT_SIGNAL_BASE = 128  /* + N: stopped by signal N (the shell's convention) */
};

/* X(program, status, meaning): the status HELI_EXIT_SIGNAL_BASE stands for 128 + N. */
#define HELI_EXIT_TABLE(X) \
  X("heli_sim", HELI_EXIT_OK, "success: the CSV or the JSON was written") \
  X("heli_sim", HELI_EXIT_FAILURE, "runtime failure: a non-finite state, estimate or law output, a rig-mode safe stop, a --limit search that failed or ran out of budget, an estimator gain that did not converge, a write error") \
  X("heli_sim", HELI_EXIT_USAGE, "bad command line, scenario or output file; rig mode: the gain check refused (or ran out of --gain-check-seconds); nothing simulated") \
  X("heli_rig", HELI_EXIT_OK, "the run time was reached; safe stop done") \
  X("heli_rig", HELI_EXIT_FAILURE, "a fault ended the run, or the backend could not be opened (the cause: stderr and LOG.stats.json); safe stop done") \
  X("heli_rig", HELI_EXIT_USAGE, "bad command line or configuration, log not writable, backend not compiled in, or the gain check refused or could not finish; no period run") \
  X("heli_rig", HELI_EXIT_SIGNAL_BASE, "stopped by stop signal N (SIGINT, SIGTERM, ...: harness/README-rig.md); safe stop done") \
  X("heli_plant_server", HELI_EXIT_OK, "stopped by SIGINT or SIGTERM, or --once and the first run with samples ended") \
  X("heli_plant_server", HELI_EXIT_FAILURE, "socket failure: bind, poll or recvfrom") \
  X("heli_plant_server", HELI_EXIT_USAGE, "bad command line or scenario; nothing served") \
  X("heli_test_scenario", HELI_EXIT_OK, "every check passed (--repr, --batch: the output was written)") \
  X("heli_test_scenario", HELI_EXIT_FAILURE, "a check failed (FAIL lines on standard output)") \
  X("heli_test_scenario", HELI_EXIT_USAGE, "bad command line")

#endif /* HELI_EXIT_H */
