/*
 * heli_cli.h: the command line of the heli C programs (getopt_long).
 *
 * A program describes its options once, in a table of heli_cli_option; from
 * that table come the getopt_long table, the --help text (with the program's
 * rows of heli_exit.h as "Exit status:") and --list-options. Every program
 * also gets -h/--help, --version (the generated/ it was built from:
 * manifest.json's input_hash, the CasADi and sympy versions, the build) and
 * --list-options (every option getopt_long accepts, one a line; for the
 * tests). Options take their value as "--opt VALUE" or "--opt=VALUE" (short
 * ones "-o VALUE" or "-oVALUE"); operands may come before, between or after
 * the options; "--" ends the options. Long options are written out in full
 * (getopt_long's abbreviations are refused: a new option never changes what
 * an old command line means, and no prefix switches on a safety override).
 * An unknown or abbreviated option, a missing value or a value given to an
 * option without one: one line on stderr naming the option, exit
 * HELI_EXIT_USAGE.
 *
 *   static const heli_cli_option opts[] = {
 *     {"output", 'o', HELI_CLI_ARG, "FILE", "CSV file (default: standard output)", 0}, ...};
 *   static const heli_cli_spec spec = {"heli_sim", "[OPTION]... SCENARIO.json", "Simulate ...", opts, N};
 *   heli_cli c;
 *   heli_cli_init(&c, &spec, argc, argv);
 *   while ((id = heli_cli_next(&c)) != HELI_CLI_DONE) switch (id) { ... c.arg is the value ...
 *     case HELI_CLI_OPERAND: ... c.arg is the operand ...
 *     case HELI_CLI_EXIT: return c.status; }
 *
 * Not thread-safe (getopt_long's globals); call from main only.
 */
#ifndef HELI_CLI_H
#define HELI_CLI_H

#include <getopt.h>
#include <stdio.h>

#include "heli_exit.h"

/* heli_cli_option.has_arg */
#define HELI_CLI_FLAG 0 /* no value */
#define HELI_CLI_ARG 1  /* a required value */

/* heli_cli_option.flags. TEST ONLY: HELI_CLI_TEST_HOOK exists only in a build with the compile
 * definition HELI_TEST_HOOKS (CMake -DHELI_TEST_HOOKS=ON; never the rig build), so a test hook's row
 * outside its program's #ifdef HELI_TEST_HOOKS does not compile. */
#ifdef HELI_TEST_HOOKS
#define HELI_CLI_TEST_HOOK 1 /* listed under "Test hooks (for the tests; never for a real run):" */
#endif

typedef struct {
  const char *name; /* the long option without "--" */
  int id;           /* what heli_cli_next returns: a letter for an option with a short form
                       (-o = 'o'), else a number >= 256 */
  int has_arg;      /* HELI_CLI_FLAG or HELI_CLI_ARG */
  const char *arg;  /* the value's name in --help ("FILE"); NULL for a flag */
  const char *help; /* the description, with its default; '\n' starts a new help line */
  int flags;        /* 0 or (test build only) HELI_CLI_TEST_HOOK */
} heli_cli_option;

typedef struct {
  const char *prog;     /* the program's name, as in heli_exit.h's table */
  const char *synopsis; /* after "usage: PROG " */
  const char *about;    /* the paragraph after the usage line ('\n' separated lines) */
  const heli_cli_option *opts;
  int n_opts;
} heli_cli_spec;

/* heli_cli_next's returns besides an option's id */
#define HELI_CLI_DONE (-1)   /* no more arguments */
#define HELI_CLI_OPERAND 1   /* an operand: c->arg */
#define HELI_CLI_EXIT (-2)   /* stop with exit status c->status (help/version/list printed: 0; or usage
                                error, its line printed: HELI_EXIT_USAGE) */

#define HELI_CLI_MAX_OPTS 48

/* A macro's value as a string literal, for help texts that name a default or a bound whose home is
 * a macro ("default " HELI_CLI_STR(HELI_IO_SIM_SUBSTEPS)): the number is not retyped. */
#define HELI_CLI_STR(x) HELI_CLI_STR_(x)
#define HELI_CLI_STR_(x) #x

typedef struct {
  const heli_cli_spec *spec;
  int argc;
  char **argv;
  const char *arg; /* the value of the option (or the operand) just returned */
  int status;      /* after HELI_CLI_EXIT */
  int rest;        /* after getopt_long's end ("--"): the next operand's index in argv */
  int n_long;
  char shortopts[2 * HELI_CLI_MAX_OPTS + 8];
  struct option longopts[HELI_CLI_MAX_OPTS + 4]; /* the getopt_long table built from spec */
} heli_cli;

/* Prepare c for argv; the options are checked (a table error aborts: a programming error). */
void heli_cli_init(heli_cli *c, const heli_cli_spec *spec, int argc, char **argv);

/* The next option's id (its value in c->arg), HELI_CLI_OPERAND, HELI_CLI_EXIT or HELI_CLI_DONE. */
int heli_cli_next(heli_cli *c);

/* The index in argv of the first argument not yet returned (for a mode that takes every remaining
 * argument as an operand, even one that starts with '-'); heli_cli_next must not be called after. */
int heli_cli_remaining(const heli_cli *c);

/* "PROG: MESSAGE (see PROG --help)" on stderr; returns HELI_EXIT_USAGE. */
int heli_cli_usage_error(const heli_cli *c, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* The --help text (usage, about, options, test hooks in a build with them, exit statuses). */
void heli_cli_print_help(FILE *f, const heli_cli_spec *spec);

/* The --version text (names the build, and the test hooks when compiled in). */
void heli_cli_print_version(FILE *f, const heli_cli_spec *spec);

#endif /* HELI_CLI_H */
