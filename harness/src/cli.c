/*
 * The command line of the heli C programs (heli_cli.h): one option table
 * gives getopt_long's table, --help and --list-options.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "heli_build_info.h" /* configured by CMake from generated/manifest.json: only this file includes it */
#include "heli_cli.h"

#ifndef HELI_BUILD_NAME
#define HELI_BUILD_NAME "?"
#endif

/* the options every program has */
enum { ID_HELP = 'h', ID_VERSION = 0x7001, ID_LIST = 0x7002 };

static const heli_cli_option common_opts[] = {
    {"help", ID_HELP, HELI_CLI_FLAG, NULL, "print this help and exit", 0},
    {"version", ID_VERSION, HELI_CLI_FLAG, NULL,
     "print the generated/ this program was built from (manifest.json's input_hash) and exit", 0},
    {"list-options", ID_LIST, HELI_CLI_FLAG, NULL,
     "print every option the parser accepts, one a line (--NAME ARG|FLAG, -C), and exit", 0},
};
#define N_COMMON ((int)(sizeof common_opts / sizeof common_opts[0]))

/* The flags a table row may carry. TEST ONLY: HELI_CLI_TEST_HOOK exists only in a build with the
 * compile definition HELI_TEST_HOOKS (never the rig build); without it a row with any flag set is a
 * table error. */
#ifdef HELI_TEST_HOOKS
#define VALID_FLAGS HELI_CLI_TEST_HOOK
#define IS_TEST_HOOK(o) (((o)->flags & HELI_CLI_TEST_HOOK) != 0)
#else
#define VALID_FLAGS 0
#define IS_TEST_HOOK(o) 0
#endif

#define HELP_WIDTH 100 /* wrap help lines there */
#define HELP_COL 26    /* descriptions start in this column */

static void table_error(const char *prog, const char *what, const char *name) {
  fprintf(stderr, "%s: internal error: option table: %s: %s\n", prog, what, name ? name : "(null)");
  abort();
}

/* The option of index i over the program's table followed by the common options. */
static const heli_cli_option *opt_at(const heli_cli_spec *s, int i) {
  return i < s->n_opts ? &s->opts[i] : &common_opts[i - s->n_opts];
}

void heli_cli_init(heli_cli *c, const heli_cli_spec *spec, int argc, char **argv) {
  int i, j, ns = 0, n = spec->n_opts + N_COMMON;
  memset(c, 0, sizeof *c);
  c->spec = spec;
  c->argc = argc;
  c->argv = argv;
  c->rest = -1;
  if (spec->n_opts < 0 || spec->n_opts > HELI_CLI_MAX_OPTS) table_error(spec->prog, "too many options", "");
  /* '-': operands in order (whatever POSIXLY_CORRECT says); ':': a missing value returns ':' */
  c->shortopts[ns++] = '-';
  c->shortopts[ns++] = ':';
  for (i = 0; i < n; ++i) {
    const heli_cli_option *o = opt_at(spec, i);
    int letter = (o->id >= 'a' && o->id <= 'z') || (o->id >= 'A' && o->id <= 'Z');
    if (!o->name || !o->help || (!letter && o->id < 256) || (o->has_arg != HELI_CLI_FLAG) != (o->arg != NULL) ||
        (o->flags & ~VALID_FLAGS) != 0)
      table_error(spec->prog, "bad entry", o->name);
    for (j = 0; j < i; ++j)
      if (strcmp(opt_at(spec, j)->name, o->name) == 0 || opt_at(spec, j)->id == o->id)
        table_error(spec->prog, "duplicate", o->name);
    c->longopts[i].name = o->name;
    c->longopts[i].has_arg = o->has_arg == HELI_CLI_ARG ? required_argument : no_argument;
    c->longopts[i].flag = NULL;
    c->longopts[i].val = o->id;
    if (letter) {
      c->shortopts[ns++] = (char)o->id;
      if (o->has_arg == HELI_CLI_ARG) c->shortopts[ns++] = ':';
    }
  }
  memset(&c->longopts[n], 0, sizeof c->longopts[n]);
  c->shortopts[ns] = '\0';
  opterr = 0; /* our messages, one line each */
  optind = 1;
}

/* The option as typed, without "=VALUE", into buf. */
static const char *typed_name(const char *a, char *buf, size_t len) {
  size_t k = strcspn(a, "=");
  if (k >= len) k = len - 1;
  memcpy(buf, a, k);
  buf[k] = '\0';
  return buf;
}

/* '?': an unknown or ambiguous option, or a value given to a flag. */
static int bad_option(heli_cli *c) {
  const char *a = optind > 1 && optind - 1 < c->argc ? c->argv[optind - 1] : "";
  char name[128];
  int i, n = c->spec->n_opts + N_COMMON, matches = 0;
  /* an unknown letter (optind still on its cluster, so argv[optind - 1] may be another argument) */
  if (optopt > 0 && optopt < 256 && !strchr(c->shortopts + 2, optopt))
    return heli_cli_usage_error(c, "unknown option '-%c'", optopt);
  if (strncmp(a, "--", 2) != 0) return heli_cli_usage_error(c, "unknown option '%s'", a);
  typed_name(a, name, sizeof name);
  if (optopt != 0) return heli_cli_usage_error(c, "option '%s' takes no value", name); /* a flag's val */
  for (i = 0; i < n; ++i)
    if (strncmp(opt_at(c->spec, i)->name, name + 2, strlen(name + 2)) == 0) ++matches;
  if (matches > 1) return heli_cli_usage_error(c, "ambiguous option '%s' (%d options start so)", name, matches);
  return heli_cli_usage_error(c, "unknown option '%s'", name);
}

static int missing_value(heli_cli *c) {
  const char *a = optind > 1 && optind - 1 < c->argc ? c->argv[optind - 1] : "";
  char name[128];
  if (strncmp(a, "--", 2) == 0) return heli_cli_usage_error(c, "option '%s' needs a value", typed_name(a, name, sizeof name));
  return heli_cli_usage_error(c, "option '-%c' needs a value", optopt);
}

static void list_options(FILE *f, const heli_cli *c) {
  const struct option *o;
  const char *s;
  for (o = c->longopts; o->name; ++o) fprintf(f, "--%s %s\n", o->name, o->has_arg == no_argument ? "FLAG" : "ARG");
  for (s = c->shortopts; *s; ++s)
    if (*s != '-' && *s != ':') fprintf(f, "-%c\n", *s);
}

/* getopt_long matched long option li: refuse it when typed abbreviated ("--allow" for
 * "--allow-unsafe-gain"): every option is spelt out, so adding an option never changes what an old
 * command line means, and no safety override is switched on by a prefix. 0, or the usage status. */
static int spelt_out(heli_cli *c, int li) {
  const char *name = c->longopts[li].name, *typed = optind >= 1 && optind - 1 < c->argc ? c->argv[optind - 1] : "";
  char buf[128];
  if ((strncmp(typed, "--", 2) != 0 || optarg == typed) && optind >= 2) typed = c->argv[optind - 2];
  typed_name(typed, buf, sizeof buf);
  if (strncmp(buf, "--", 2) == 0 && strcmp(buf + 2, name) == 0) return 0;
  return heli_cli_usage_error(c, "option '%s': write it out, '--%s'", buf, name);
}

int heli_cli_next(heli_cli *c) {
  int id, li = -1;
  c->arg = NULL;
  if (c->rest >= 0) { /* after "--": the remaining operands */
    if (c->rest >= c->argc) return HELI_CLI_DONE;
    c->arg = c->argv[c->rest++];
    return HELI_CLI_OPERAND;
  }
  id = getopt_long(c->argc, c->argv, c->shortopts, c->longopts, &li);
  c->arg = optarg;
  if (li >= 0 && id != '?' && id != ':' && (c->status = spelt_out(c, li)) != 0) return HELI_CLI_EXIT;
  switch (id) {
    case -1:
      c->rest = optind;
      return heli_cli_next(c);
    case '?':
      c->status = bad_option(c);
      return HELI_CLI_EXIT;
    case ':':
      c->status = missing_value(c);
      return HELI_CLI_EXIT;
    case ID_HELP:
      heli_cli_print_help(stdout, c->spec);
      break;
    case ID_VERSION:
      heli_cli_print_version(stdout, c->spec);
      break;
    case ID_LIST:
      list_options(stdout, c);
      break;
    default:
      return id; /* an operand (HELI_CLI_OPERAND) or one of the program's options */
  }
  c->status = fflush(stdout) == 0 ? HELI_EXIT_OK : HELI_EXIT_FAILURE;
  return HELI_CLI_EXIT;
}

int heli_cli_remaining(const heli_cli *c) { return c->rest >= 0 ? c->rest : optind; }

int heli_cli_usage_error(const heli_cli *c, const char *fmt, ...) {
  va_list ap;
  fprintf(stderr, "%s: ", c->spec->prog);
  va_start(ap, fmt);
  vfprintf(stderr, fmt, ap);
  va_end(ap);
  fprintf(stderr, " (see %s --help)\n", c->spec->prog);
  return HELI_EXIT_USAGE;
}

/* text from column col (the cursor is there), lines broken at '\n' and wrapped at HELP_WIDTH */
static void print_wrapped(FILE *f, const char *text, int col) {
  int at = col;
  while (*text) {
    size_t word = strcspn(text, " \n");
    if (at > col && at + 1 + (int)word > HELP_WIDTH) {
      fprintf(f, "\n%*s", col, "");
      at = col;
    } else if (at > col) {
      fputc(' ', f);
      ++at;
    }
    fwrite(text, 1, word, f);
    at += (int)word;
    text += word;
    if (*text == '\n') {
      fprintf(f, "\n%*s", col, "");
      at = col;
    }
    if (*text) ++text;
  }
  fputc('\n', f);
}

static void print_option(FILE *f, const heli_cli_option *o) {
  char left[128];
  int letter = o->id < 256;
  int n = snprintf(left, sizeof left, "  %s%c%s --%s%s%s", letter ? "-" : " ", letter ? o->id : ' ',
                   letter ? "," : " ", o->name, o->arg ? "=" : "", o->arg ? o->arg : "");
  if (n + 2 > HELP_COL) fprintf(f, "%s\n%*s", left, HELP_COL, "");
  else fprintf(f, "%-*s", HELP_COL, left);
  print_wrapped(f, o->help, HELP_COL);
}

#define X_ROW(prog, status, meaning) {prog, status, meaning},
static const struct {
  const char *prog;
  int status;
  const char *meaning;
} exit_rows[] = {HELI_EXIT_TABLE(X_ROW)};
#undef X_ROW

void heli_cli_print_help(FILE *f, const heli_cli_spec *s) {
  int i, hooks = 0;
  size_t r;
  fprintf(f, "usage: %s %s\n\n", s->prog, s->synopsis);
  if (s->about && *s->about) {
    print_wrapped(f, s->about, 0);
    fputc('\n', f);
  }
  fputs("Options (a value as --opt VALUE or --opt=VALUE):\n", f);
  for (i = 0; i < s->n_opts + N_COMMON; ++i) {
    const heli_cli_option *o = opt_at(s, i);
    if (IS_TEST_HOOK(o)) ++hooks;
    else print_option(f, o);
  }
  if (hooks) { /* TEST ONLY: a build with HELI_TEST_HOOKS */
    fputs("\nTest hooks (for the tests; never for a real run):\n", f);
    for (i = 0; i < s->n_opts; ++i)
      if (IS_TEST_HOOK(&s->opts[i])) print_option(f, &s->opts[i]);
  }
  fputs("\nExit status:\n", f);
  for (r = 0; r < sizeof exit_rows / sizeof exit_rows[0]; ++r) {
    char code[16];
    if (strcmp(exit_rows[r].prog, s->prog) != 0) continue;
    if (exit_rows[r].status == HELI_EXIT_SIGNAL_BASE) snprintf(code, sizeof code, "%d+N", exit_rows[r].status);
    else snprintf(code, sizeof code, "%d", exit_rows[r].status);
    fprintf(f, "  %-7s", code);
    print_wrapped(f, exit_rows[r].meaning, 9);
  }
}

void heli_cli_print_version(FILE *f, const heli_cli_spec *s) {
#ifdef HELI_TEST_HOOKS
  fprintf(f, "%s (heli-ptc), build %s with test hooks (HELI_TEST_HOOKS: for the tests, never for the real rig)\n",
          s->prog, HELI_BUILD_NAME);
#else
  fprintf(f, "%s (heli-ptc), build %s\n", s->prog, HELI_BUILD_NAME);
#endif
  fprintf(f, "generated/ input_hash %s (%s)\n", HELI_MANIFEST_INPUT_HASH, HELI_MANIFEST_GENERATOR);
  fprintf(f, "casadi %s, sympy %s\n", HELI_MANIFEST_CASADI, HELI_MANIFEST_SYMPY);
}
