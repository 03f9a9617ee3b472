/*
 * Scenario reader: JSON (harness/src/json_reader.c, the grammar and the
 * error reports of Python's json module) validated against the generated
 * schema table generated/heli_scenario_schema.h, then converted to the SI
 * vectors exactly as models/scenario.py vectors() does (same floating-point
 * expressions, so the vectors are bit-identical to Python's).
 *
 * Order of checks (the same as models/scenario.py read_json and validate, so
 * both readers give the same message for the same file):
 *   1. the file: readable, at most HELI_MAX_FILE_BYTES, UTF-8;
 *   2. JSON: syntax and nesting depth (first error in file order), then
 *      NaN/Infinity, escaped NUL and lone surrogates (first in file order);
 *   3. duplicate names in the top object or in an object directly in it
 *      (first in file order);
 *   4. top level an object; its members in file order: dotted names, unknown
 *      keys, sections that are not objects or are empty, the members of each
 *      section (dotted names, unknown keys);
 *   5. every schema key in schema order (type, range, missing required);
 *   6. ts < tp, sim.dt against sim.t_end (at least 1, at most
 *      HELI_MAX_STEPS steps), Xi1, Xi2 SPD, encoder signs;
 *   7. the parameter file plant.parameter_file (relative to the scenario
 *      file), models/scenario.py read_parameter_file: its values take the
 *      place of the set's where no plant.<name> is given.
 * Texts from the file (names, string values) appear in messages escaped as
 * Python's json.dumps does (ASCII only) and cut to 40 characters.
 *
 * Heap: the file text and the parsed tree, both freed before returning; this
 * runs once at start-up, never in a loop.
 */
#include "heli_scenario.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common.h"
#include "heli_api.h"
#include "heli_scenario_schema.h"
#include "json_reader.h"

#define HELI_MAX_FILE_BYTES (1L << 20) /* models/scenario.py MAX_FILE_BYTES */
#define HELI_MAX_STEPS 1e9             /* models/scenario.py MAX_STEPS: sim.t_end / sim.dt */
#define HELI_SHOW_CHARS 40             /* models/scenario.py _text */
#define HELI_MAX_PATH 256

/* pi as a double literal; radians() below is Python's math.radians:
 * x * (pi / 180), with pi/180 rounded once. */
#define HELI_PI 3.14159265358979323846
static const double heli_deg2rad = HELI_PI / 180.0;

static double rad(double deg) { return deg * heli_deg2rad; }

/* The scenario's vectors are the ports of the generated conversion. */
HELI_STATIC_ASSERT(sizeof(((heli_scenario *)0)->pp) == sizeof(((heli_scenario_vectors_out *)0)->pp), pp_port);
HELI_STATIC_ASSERT(sizeof(((heli_scenario *)0)->x0) == sizeof(((heli_scenario_vectors_out *)0)->x0), x0_port);
HELI_STATIC_ASSERT(sizeof(((heli_scenario *)0)->pp_true) == sizeof(((heli_scenario_vectors_out *)0)->pp_true),
                   pp_true_port);

/* ------------------------------------------------------------------------ */

static void seterr(char *err, size_t errlen, const char *fmt, ...) {
  va_list ap;
  if (!err || errlen == 0) return;
  va_start(ap, fmt);
  vsnprintf(err, errlen, fmt, ap);
  va_end(ap);
}

/* ---- texts from the file in messages (models/scenario.py _text, _show) ---- */

/* s (valid UTF-8 without surrogates, as the JSON reader decodes it) escaped as
 * json.dumps(ensure_ascii=True) escapes each character, whole escapes only,
 * at most HELI_SHOW_CHARS characters, then "..." if anything was left out.
 * buf: at least HELI_SHOW_CHARS + 4 bytes. */
static void put_text(char *buf, const char *s, size_t slen) {
  const unsigned char *u = (const unsigned char *)s;
  size_t i = 0, used = 0;
  buf[0] = '\0';
  while (i < slen) {
    char e[16];
    unsigned long cp = u[i];
    size_t cl = 1, el;
    if (cp >= 0xF0) {
      cp = ((cp & 0x07) << 18) | ((u[i + 1] & 0x3FUL) << 12) | ((u[i + 2] & 0x3FUL) << 6) | (u[i + 3] & 0x3FUL);
      cl = 4;
    } else if (cp >= 0xE0) {
      cp = ((cp & 0x0F) << 12) | ((u[i + 1] & 0x3FUL) << 6) | (u[i + 2] & 0x3FUL);
      cl = 3;
    } else if (cp >= 0xC0) {
      cp = ((cp & 0x1F) << 6) | (u[i + 1] & 0x3FUL);
      cl = 2;
    }
    if (cp >= ' ' && cp <= '~' && cp != '\\' && cp != '"') {
      e[0] = (char)cp;
      e[1] = '\0';
    } else if (cp == '\\' || cp == '"') {
      snprintf(e, sizeof e, "\\%c", (int)cp);
    } else if (cp == '\b' || cp == '\f' || cp == '\n' || cp == '\r' || cp == '\t') {
      snprintf(e, sizeof e, "\\%c", cp == '\b' ? 'b' : cp == '\f' ? 'f' : cp == '\n' ? 'n' : cp == '\r' ? 'r' : 't');
    } else if (cp >= 0x10000) {
      unsigned long v = cp - 0x10000;
      snprintf(e, sizeof e, "\\u%04lx\\u%04lx", 0xD800 + (v >> 10), 0xDC00 + (v & 0x3FF));
    } else {
      snprintf(e, sizeof e, "\\u%04lx", cp);
    }
    el = strlen(e);
    if (used + el > HELI_SHOW_CHARS) {
      memcpy(buf + used, "...", 4);
      return;
    }
    memcpy(buf + used, e, el + 1);
    used += el;
    i += cl;
  }
}

/* A JSON value in a "got ..." message: the number (Python repr), the string
 * (quoted, put_text), true/false/null, "an array", "an object". */
static void show(char *buf, size_t len, const heli_json *v) {
  char t[HELI_SHOW_CHARS + 4];
  switch (v->type) {
    case HELI_JSON_NUMBER:
      heli_fmt_repr(buf, len, v->num);
      return;
    case HELI_JSON_STRING:
      put_text(t, v->str, v->len);
      snprintf(buf, len, "\"%s\"", t);
      return;
    case HELI_JSON_TRUE:
      snprintf(buf, len, "true");
      return;
    case HELI_JSON_FALSE:
      snprintf(buf, len, "false");
      return;
    case HELI_JSON_NULL:
      snprintf(buf, len, "null");
      return;
    case HELI_JSON_ARRAY:
      snprintf(buf, len, "an array");
      return;
    case HELI_JSON_OBJECT:
      snprintf(buf, len, "an object");
      return;
  }
  snprintf(buf, len, "?");
}

/* ---- duplicates and the member walk -------------------------------------- */

static int schema_index(const char *path) {
  int i;
  for (i = 0; i < HELI_SCENARIO_NKEYS; ++i) {
    if (strcmp(heli_scenario_schema[i].path, path) == 0) return i;
  }
  return -1;
}

/* name is a section: some schema path starts with "name." */
static int is_section(const char *name, size_t len) {
  int i;
  for (i = 0; i < HELI_SCENARIO_NKEYS; ++i) {
    const char *p = heli_scenario_schema[i].path;
    if (strncmp(p, name, len) == 0 && p[len] == '.') return 1;
  }
  return 0;
}

typedef struct {
  const heli_json *m;
  long i;
} member_ref;

static int by_name_then_order(const void *a, const void *b) {
  const member_ref *x = (const member_ref *)a, *y = (const member_ref *)b;
  size_t n = x->m->key_len < y->m->key_len ? x->m->key_len : y->m->key_len;
  int c = memcmp(x->m->key, y->m->key, n);
  if (c != 0) return c;
  if (x->m->key_len != y->m->key_len) return x->m->key_len < y->m->key_len ? -1 : 1;
  return x->i < y->i ? -1 : x->i > y->i;
}

/* The first member of obj (in file order) whose name an earlier member has;
 * NULL if none. -1 in *oom when out of memory. */
static const heli_json *first_duplicate(const heli_json *obj, int *oom) {
  member_ref *r;
  const heli_json *m, *best = NULL;
  long i, n = obj->count, best_i = n;
  if (n < 2) return NULL;
  r = (member_ref *)malloc((size_t)n * sizeof *r);
  if (!r) {
    *oom = 1;
    return NULL;
  }
  for (m = obj->child, i = 0; m; m = m->next, ++i) {
    r[i].m = m;
    r[i].i = i;
  }
  qsort(r, (size_t)n, sizeof *r, by_name_then_order);
  for (i = 1; i < n; ++i) {
    /* the second of a run of equal names is that name's first duplicate */
    if (r[i].m->key_len == r[i - 1].m->key_len && memcmp(r[i].m->key, r[i - 1].m->key, r[i].m->key_len) == 0 &&
        (i < 2 || r[i - 2].m->key_len != r[i].m->key_len ||
         memcmp(r[i - 2].m->key, r[i].m->key, r[i].m->key_len) != 0) &&
        r[i].i < best_i) {
      best_i = r[i].i;
      best = r[i].m;
    }
  }
  free(r);
  return best;
}

/* Duplicate names in the top object or in an object directly in it, the first
 * in file order (models/scenario.py _check_duplicates). */
static int check_duplicates(const heli_json *root, char *err, size_t errlen) {
  const heli_json *d, *m;
  char a[HELI_SHOW_CHARS + 4], b[HELI_SHOW_CHARS + 4];
  int oom = 0;
  d = first_duplicate(root, &oom);
  for (m = root->child; m && !oom; m = m->next) {
    put_text(a, m->key, m->key_len);
    if (m == d) {
      seterr(err, errlen, "%s: duplicate key", a);
      return -1;
    }
    if (m->type == HELI_JSON_OBJECT) {
      const heli_json *d2 = first_duplicate(m, &oom);
      if (d2) {
        put_text(b, d2->key, d2->key_len);
        seterr(err, errlen, "%s.%s: duplicate key", a, b);
        return -1;
      }
    }
  }
  if (oom) {
    seterr(err, errlen, "scenario: out of memory");
    return -1;
  }
  return 0;
}

/* The members in file order (models/scenario.py _leaves): each schema key
 * found goes to found[]; dotted names, unknown keys and bad sections are
 * errors. */
static int collect(const heli_json *root, const heli_json **found, char *err, size_t errlen) {
  const heli_json *m, *c;
  char a[HELI_SHOW_CHARS + 4], b[HELI_SHOW_CHARS + 4], got[80], path[HELI_MAX_PATH];
  for (m = root->child; m; m = m->next) {
    int k;
    put_text(a, m->key, m->key_len);
    if (memchr(m->key, '.', m->key_len)) {
      seterr(err, errlen, "%s: dotted key name (write keys nested)", a);
      return -1;
    }
    k = schema_index(m->key);
    if (k >= 0) {
      found[k] = m;
      continue;
    }
    if (!is_section(m->key, m->key_len)) {
      seterr(err, errlen, "%s: unknown key", a);
      return -1;
    }
    if (m->type != HELI_JSON_OBJECT) {
      show(got, sizeof got, m);
      seterr(err, errlen, "%s: expected an object, got %s", m->key, got);
      return -1;
    }
    if (!m->child) {
      seterr(err, errlen, "%s: empty section", m->key);
      return -1;
    }
    for (c = m->child; c; c = c->next) {
      put_text(b, c->key, c->key_len);
      if (memchr(c->key, '.', c->key_len)) {
        seterr(err, errlen, "%s.%s: dotted key name (write keys nested)", m->key, b);
        return -1;
      }
      k = -1;
      if (m->key_len + 1 + c->key_len < sizeof path) {
        snprintf(path, sizeof path, "%s.%s", m->key, c->key);
        k = schema_index(path);
      }
      if (k < 0) {
        seterr(err, errlen, "%s.%s: unknown key", m->key, b);
        return -1;
      }
      found[k] = c;
    }
  }
  return 0;
}

/* A validated value: numbers (vector/matrix row-major in v), or an enum choice. */
typedef struct {
  double v[9];
  int choice;            /* enum: index into the key's choices */
  const char *str;       /* string: points into the parsed tree or the schema */
  int given;             /* 1: the key is in the file (what an optional key's KV 'given' slot holds) */
} value;

/* i-th '|'-separated choice of an enum (the "=default" entry excluded). */
static int choice_index(const char *choices, const char *s, size_t slen) {
  const char *p = choices;
  int idx = 0;
  while (*p && *p != '=') {
    const char *e = strchr(p, '|');
    size_t len = e ? (size_t)(e - p) : strlen(p);
    if (len == slen && strncmp(p, s, len) == 0) return idx;
    ++idx;
    if (!e) break;
    p = e + 1;
  }
  return -1;
}

static void choices_text(const char *choices, char *buf, size_t len) {
  size_t o = 0;
  const char *p = choices;
  if (len == 0) return;
  while (*p && !(p[0] == '|' && p[1] == '=') && o + 3 < len) {
    if (*p == '|') {
      buf[o++] = ',';
      buf[o++] = ' ';
    } else {
      buf[o++] = *p;
    }
    ++p;
  }
  buf[o] = '\0';
}

/* x within k's range; messages name label (k->path when NULL). */
static int check_range_as(const heli_key *k, const char *label, double x, char *err, size_t errlen) {
  char r[40];
  int low_bad;
  const char *what = label ? label : k->path;
  if (!isfinite(x)) {
    heli_fmt_repr(r, sizeof r, x);
    seterr(err, errlen, "%s: must be finite, got %s", what, r);
    return -1;
  }
  low_bad = k->lo_open ? (x <= k->lo) : (x < k->lo);
  if (low_bad || x > k->hi) {
    heli_fmt_repr(r, sizeof r, x);
    seterr(err, errlen, "%s: %s is out of range %s%g, %g]", what, r, k->lo_open ? "(" : "[", k->lo, k->hi);
    return -1;
  }
  return 0;
}

static int check_range(const heli_key *k, double x, char *err, size_t errlen) {
  return check_range_as(k, NULL, x, err, errlen);
}

static int check_value(const heli_key *k, const heli_json *j, value *out, char *err, size_t errlen) {
  char got[80];
  int i, n = k->n;
  switch (k->kind) {
    case HELI_KEY_NUMBER:
      if (j->type != HELI_JSON_NUMBER) {
        show(got, sizeof got, j);
        seterr(err, errlen, "%s: expected a number, got %s", k->path, got);
        return -1;
      }
      out->v[0] = j->num;
      return check_range(k, out->v[0], err, errlen);
    case HELI_KEY_INTEGER:
      if (j->type != HELI_JSON_NUMBER || !isfinite(j->num) || j->num != floor(j->num)) {
        show(got, sizeof got, j);
        seterr(err, errlen, "%s: expected an integer, got %s", k->path, got);
        return -1;
      }
      out->v[0] = j->num;
      return check_range(k, out->v[0], err, errlen);
    case HELI_KEY_BOOL:
      if (j->type != HELI_JSON_TRUE && j->type != HELI_JSON_FALSE) {
        show(got, sizeof got, j);
        seterr(err, errlen, "%s: expected true or false, got %s", k->path, got);
        return -1;
      }
      out->v[0] = j->type == HELI_JSON_TRUE ? 1.0 : 0.0;
      return 0;
    case HELI_KEY_STRING:
      if (j->type != HELI_JSON_STRING) {
        show(got, sizeof got, j);
        seterr(err, errlen, "%s: expected a string, got %s", k->path, got);
        return -1;
      }
      out->str = j->str;
      return 0;
    case HELI_KEY_ENUM:
      out->choice = j->type == HELI_JSON_STRING ? choice_index(k->choices, j->str, j->len) : -1;
      if (out->choice < 0) {
        char ch[200];
        choices_text(k->choices, ch, sizeof ch);
        show(got, sizeof got, j);
        seterr(err, errlen, "%s: expected one of %s; got %s", k->path, ch, got);
        return -1;
      }
      out->str = j->str;
      return 0;
    case HELI_KEY_VECTOR: {
      const heli_json *e;
      if (j->type != HELI_JSON_ARRAY || j->count != n || n > 9) {
        seterr(err, errlen, "%s: expected an array of %d numbers", k->path, n);
        return -1;
      }
      for (e = j->child, i = 0; e; e = e->next) {
        if (e->type != HELI_JSON_NUMBER) {
          seterr(err, errlen, "%s: expected an array of %d numbers", k->path, n);
          return -1;
        }
        if (check_range(k, e->num, err, errlen) != 0) return -1;
        out->v[i++] = e->num;
      }
      return 0;
    }
    case HELI_KEY_MATRIX: {
      const heli_json *row, *e;
      int ok = j->type == HELI_JSON_ARRAY && j->count == n && n * n <= 9;
      for (row = ok ? j->child : NULL; row; row = row->next) {
        if (row->type != HELI_JSON_ARRAY || row->count != n) ok = 0;
      }
      if (!ok) {
        seterr(err, errlen, "%s: expected a %dx%d array of arrays of numbers", k->path, n, n);
        return -1;
      }
      i = 0;
      for (row = j->child; row; row = row->next) {
        for (e = row->child; e; e = e->next) {
          if (e->type != HELI_JSON_NUMBER) {
            seterr(err, errlen, "%s: expected a %dx%d array of arrays of numbers", k->path, n, n);
            return -1;
          }
          if (check_range(k, e->num, err, errlen) != 0) return -1;
          out->v[i++] = e->num;
        }
      }
      return 0;
    }
  }
  seterr(err, errlen, "%s: unsupported kind in the generated schema", k->path);
  return -1;
}

static void default_value(const heli_key *k, value *out) {
  int i;
  for (i = 0; i < 9; ++i) out->v[i] = k->def[i];
  out->str = NULL;
  out->choice = -1;
  if (k->kind == HELI_KEY_STRING) {
    out->str = k->choices;
  } else if (k->kind == HELI_KEY_ENUM) {
    const char *d = strstr(k->choices, "|=");
    if (d) {
      out->str = d + 2;
      out->choice = choice_index(k->choices, d + 2, strlen(d + 2));
    }
  }
}

/* Sylvester's criterion, as models/scenario.py _check_spd. */
static int check_spd(const heli_key *k, const double *a, char *err, size_t errlen) {
  int n = k->n, i, j;
  double d1, d2, d3;
  for (i = 0; i < n; ++i) {
    for (j = 0; j < n; ++j) {
      if (a[i * n + j] != a[j * n + i]) {
        seterr(err, errlen, "%s: must be symmetric", k->path);
        return -1;
      }
    }
  }
  d1 = a[0];
  d2 = n >= 2 ? a[0] * a[n + 1] - a[1] * a[n] : 1.0;
  d3 = 1.0;
  if (n == 3) {
    d3 = a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) +
         a[2] * (a[3] * a[7] - a[4] * a[6]);
  }
  if (n > 3 || !(d1 > 0.0) || !(d2 > 0.0) || !(d3 > 0.0)) {
    seterr(err, errlen, "%s: must be positive definite", k->path);
    return -1;
  }
  return 0;
}

/* The enum orders of the schema must be the orders of the generated macros. */
static int schema_self_check(char *err, size_t errlen) {
  static const struct {
    int key;
    const char *name;
    int want;
  } ties[] = {
      {HELI_KEY_TIMING_PSI_KIND, "tp_over", HELI_PSI_KIND_TP_OVER},
      {HELI_KEY_TIMING_PSI_KIND, "inverse", HELI_PSI_KIND_INVERSE},
      {HELI_KEY_TIMING_PSI_KIND, "power", HELI_PSI_KIND_POWER},
      {HELI_KEY_INPUT_PATH, "torque", HELI_INPUT_PATH_TORQUE},
      {HELI_KEY_INPUT_PATH, "tanh_volts", HELI_INPUT_PATH_TANH_VOLTS},
      {HELI_KEY_INPUT_PATH, "u_volts", HELI_INPUT_PATH_U_VOLTS},
      {HELI_KEY_PLANT_YAW_INERTIA, "seed", HELI_YAW_INERTIA_SEED},
      {HELI_KEY_PLANT_YAW_INERTIA, "lagrangian", HELI_YAW_INERTIA_LAGRANGIAN},
      {HELI_KEY_RIG_BACKEND, "sim", HELI_BACKEND_SIM},
      {HELI_KEY_RIG_BACKEND, "udp", HELI_BACKEND_UDP},
      {HELI_KEY_RIG_BACKEND, "quanser", HELI_BACKEND_QUANSER},
  };
  size_t i;
  for (i = 0; i < sizeof ties / sizeof ties[0]; ++i) {
    const heli_key *k = &heli_scenario_schema[ties[i].key];
    if (choice_index(k->choices, ties[i].name, strlen(ties[i].name)) != ties[i].want) {
      seterr(err, errlen, "%s: generated schema and heli_layout.h disagree on '%s'; run make generate", k->path,
             ties[i].name);
      return -1;
    }
  }
  return 0;
}

/* Copy a UTF-8 string into buf, cut (when too long) at a character boundary, so the copy stays UTF-8. */
static void copy_utf8(char *buf, size_t len, const char *s) {
  size_t n = strlen(s);
  if (n >= len) {
    n = len - 1;
    while (n > 0 && ((unsigned char)s[n] & 0xC0) == 0x80) --n; /* s[n] would start the cut character */
  }
  memcpy(buf, s, n);
  buf[n] = '\0';
}

/* The vectors: every numeric key's value into KV (its offset in the generated schema table), then the
 * generated heli_scenario_vectors (models/scenario.py to_vectors), the one conversion both readers run. */
static int build_vectors(const value *v, heli_scenario *out, char *err, size_t errlen) {
  heli_scenario_vectors_in in;
  heli_scenario_vectors_out o;
  int k, i;
  memset(out, 0, sizeof *out);
  memset(&in, 0, sizeof in);
  copy_utf8(out->name, sizeof out->name, v[HELI_KEY_NAME].str ? v[HELI_KEY_NAME].str : "");
  for (k = 0; k < HELI_SCENARIO_NKEYS; ++k) {
    const heli_key *key = &heli_scenario_schema[k];
    int n = key->kind == HELI_KEY_VECTOR ? key->n : key->kind == HELI_KEY_MATRIX ? key->n * key->n : 1;
    if (key->kv < 0) continue; /* strings */
    if (key->kv_given >= 0) {  /* optional: absent leaves its value 0 and 'given' 0 */
      in.kv[key->kv_given] = v[k].given ? 1.0 : 0.0;
      if (!v[k].given) continue;
    }
    if (key->kind == HELI_KEY_ENUM) in.kv[key->kv] = (double)v[k].choice;
    else
      for (i = 0; i < n; ++i) in.kv[key->kv + i] = v[k].v[i];
  }
  if (heli_scenario_vectors_eval(&in, &o) != 0 || heli_scenario_vectors_out_nonfinite(&o) >= 0) {
    seterr(err, errlen, "scenario: the generated conversion heli_scenario_vectors failed; run make generate");
    return -1;
  }
  memcpy(out->refp, o.refp, sizeof out->refp);
  memcpy(out->pc, o.pc, sizeof out->pc);
  memcpy(out->pp, o.pp, sizeof out->pp);
  memcpy(out->x0, o.x0, sizeof out->x0);
  memcpy(out->pp_true, o.pp_true, sizeof out->pp_true);
  /* the plant's K after the overrides (models/scenario.py vectors(): the same check, same order) */
  {
    const double *pp = out->pp;
    double det = pp[HELI_PP_K_PP] * pp[HELI_PP_K_YY] - pp[HELI_PP_K_PY] * pp[HELI_PP_K_YP];
    if (!(det != 0.0)) {
      seterr(err, errlen, "plant: det K = K_pp K_yy - K_py K_yp must not be 0 (the input path inverts K)");
      return -1;
    }
  }
  out->param_set = v[HELI_KEY_PLANT_PARAMETER_SET].choice;

  out->t_end = v[HELI_KEY_SIM_T_END].v[0];
  out->dt = v[HELI_KEY_SIM_DT].v[0];
  out->sampled = v[HELI_KEY_SIM_MODE].choice == 1;
  out->decimate = (long)v[HELI_KEY_SIM_DECIMATE].v[0];
  out->integrator = v[HELI_KEY_SIM_INTEGRATOR].choice;
  out->rtol = v[HELI_KEY_SIM_RTOL].v[0];
  out->atol = v[HELI_KEY_SIM_ATOL].v[0];

  out->rig.sample_rate_hz = v[HELI_KEY_RIG_SAMPLE_RATE_HZ].v[0];
  out->rig.run_time_s = v[HELI_KEY_RIG_RUN_TIME_S].v[0];
  out->rig.backend = v[HELI_KEY_RIG_BACKEND].choice;
  out->rig.theta_limit = rad(v[HELI_KEY_RIG_THETA_LIMIT_DEG].v[0]);
  out->rig.psi_limit = rad(v[HELI_KEY_RIG_PSI_LIMIT_DEG].v[0]);
  out->rig.rate_limit = rad(v[HELI_KEY_RIG_RATE_LIMIT_DEG_S].v[0]);
  out->rig.theta_rest = rad(v[HELI_KEY_RIG_THETA_REST_DEG].v[0]);
  out->rig.enc_counts_p = v[HELI_KEY_RIG_ENC_COUNTS_P].v[0];
  out->rig.enc_counts_y = v[HELI_KEY_RIG_ENC_COUNTS_Y].v[0];
  out->rig.enc_sign_p = v[HELI_KEY_RIG_ENC_SIGN_P].v[0];
  out->rig.enc_sign_y = v[HELI_KEY_RIG_ENC_SIGN_Y].v[0];
  out->rig.vel_wc = v[HELI_KEY_RIG_VEL_FILTER_WC].v[0];
  out->rig.vel_zeta = v[HELI_KEY_RIG_VEL_FILTER_ZETA].v[0];
  out->rig.udp_port = (int)v[HELI_KEY_RIG_UDP_PORT].v[0];
  out->rig.udp_timeout_s = v[HELI_KEY_RIG_UDP_TIMEOUT_MS].v[0] / 1000.0;
  out->rig.udp_max_lost = (int)v[HELI_KEY_RIG_UDP_MAX_LOST].v[0];
  out->rig.max_overrun_streak = (int)v[HELI_KEY_RIG_MAX_OVERRUN_STREAK].v[0];
  out->rig.lock_memory = v[HELI_KEY_RIG_LOCK_MEMORY].v[0] != 0.0;
  out->rig.realtime = v[HELI_KEY_RIG_REALTIME].v[0] != 0.0;
  out->rig.estimator = v[HELI_KEY_RIG_ESTIMATOR].choice;
  out->rig.delay_samples = (int)v[HELI_KEY_RIG_DELAY_SAMPLES].v[0];
  out->est.q_acc = v[HELI_KEY_ESTIMATOR_Q_ACC].v[0];
  out->est.q_dist = v[HELI_KEY_ESTIMATOR_Q_DIST].v[0];
  out->est.substeps = (int)v[HELI_KEY_ESTIMATOR_SUBSTEPS].v[0];
  out->est.innov_limit_counts = v[HELI_KEY_ESTIMATOR_INNOV_LIMIT_COUNTS].v[0];
  out->est.innov_periods = (int)v[HELI_KEY_ESTIMATOR_INNOV_PERIODS].v[0];
  out->est.innov_model_error = v[HELI_KEY_ESTIMATOR_INNOV_MODEL_ERROR].v[0];
  return 0;
}

static int load_parameter_file(const char *path, value *v, char *err, size_t errlen);

static int validate_tree(const heli_json *root, const char *base, heli_scenario *out, char *err, size_t errlen) {
  const heli_json *found[HELI_SCENARIO_NKEYS];
  value v[HELI_SCENARIO_NKEYS];
  double t_end, dt;
  int i;
  if (schema_self_check(err, errlen) != 0) return -1;
  if (root->type != HELI_JSON_OBJECT) {
    seterr(err, errlen, "scenario: the top level must be a JSON object");
    return -1;
  }
  if (check_duplicates(root, err, errlen) != 0) return -1;
  for (i = 0; i < HELI_SCENARIO_NKEYS; ++i) found[i] = NULL;
  if (collect(root, found, err, errlen) != 0) return -1;
  for (i = 0; i < HELI_SCENARIO_NKEYS; ++i) {
    const heli_key *k = &heli_scenario_schema[i];
    default_value(k, &v[i]);
    v[i].given = found[i] != NULL;
    if (found[i]) {
      if (check_value(k, found[i], &v[i], err, errlen) != 0) return -1;
    } else if (k->required) {
      seterr(err, errlen, "%s: required key is missing", k->path);
      return -1;
    }
  }
  if (!(v[HELI_KEY_TIMING_TS].v[0] < v[HELI_KEY_TIMING_TP].v[0])) {
    char a[40], b[40];
    heli_fmt_repr(a, sizeof a, v[HELI_KEY_TIMING_TS].v[0]);
    heli_fmt_repr(b, sizeof b, v[HELI_KEY_TIMING_TP].v[0]);
    seterr(err, errlen, "timing.ts: must be < timing.tp (got ts=%s, tp=%s)", a, b);
    return -1;
  }
  t_end = v[HELI_KEY_SIM_T_END].v[0];
  dt = v[HELI_KEY_SIM_DT].v[0];
  if (!(dt <= t_end) || !(t_end / dt <= HELI_MAX_STEPS)) {
    char a[40], b[40], c[40];
    heli_fmt_repr(a, sizeof a, dt);
    heli_fmt_repr(b, sizeof b, t_end);
    heli_fmt_repr(c, sizeof c, t_end / dt);
    if (!(dt <= t_end))
      seterr(err, errlen, "sim.dt: must be <= sim.t_end (got dt=%s, t_end=%s)", a, b);
    else
      seterr(err, errlen, "sim.dt: sim.t_end / sim.dt = %s steps, more than 1e9 (got dt=%s, t_end=%s)", c, a, b);
    return -1;
  }
  if (check_spd(&heli_scenario_schema[HELI_KEY_GAINS_XI1], v[HELI_KEY_GAINS_XI1].v, err, errlen) != 0) return -1;
  if (check_spd(&heli_scenario_schema[HELI_KEY_GAINS_XI2], v[HELI_KEY_GAINS_XI2].v, err, errlen) != 0) return -1;
  if (fabs(v[HELI_KEY_RIG_ENC_SIGN_P].v[0]) != 1.0) {
    seterr(err, errlen, "rig.enc_sign_p: must be +1 or -1");
    return -1;
  }
  if (fabs(v[HELI_KEY_RIG_ENC_SIGN_Y].v[0]) != 1.0) {
    seterr(err, errlen, "rig.enc_sign_y: must be +1 or -1");
    return -1;
  }
  if (v[HELI_KEY_PLANT_PARAMETER_FILE].given) {
    /* relative to the scenario's directory (models/scenario.py parameter_file_path) */
    static char path[4096];
    const char *name = v[HELI_KEY_PLANT_PARAMETER_FILE].str, *slash = strrchr(base, '/');
    size_t nb = name[0] == '/' || !slash ? 0 : (size_t)(slash - base) + 1, nn = strlen(name);
    if (nb + nn + 1 > sizeof path) {
      seterr(err, errlen, "plant.parameter_file: path longer than %lu bytes", (unsigned long)(sizeof path - 1));
      return -1;
    }
    memcpy(path, base, nb);
    memcpy(path + nb, name, nn + 1);
    if (load_parameter_file(path, v, err, errlen) != 0) return -1;
  }
  return build_vectors(v, out, err, errlen);
}

/* UTF-8 and JSON checks of text[0..n) (models/scenario.py _parse_text); *doc on success. */
static int parse_doc(const char *text, size_t n, const char *src, heli_json_doc **doc, char *err, size_t errlen) {
  size_t pos = 0;
  const char *why = NULL;
  int rc;
  if (!heli_json_utf8_ok(text, n)) {
    seterr(err, errlen, "%s: not UTF-8 text", src);
    return -1;
  }
  rc = heli_json_parse(text, n, doc, &pos, &why);
  if (rc == -2) {
    seterr(err, errlen, "%s: out of memory", src);
    return -1;
  }
  if (rc != 0) {
    long line, col;
    heli_json_line_col(text, pos, &line, &col);
    seterr(err, errlen, "%s: invalid JSON at line %ld column %ld: %s", src, line, col, why);
    return -1;
  }
  return 0;
}

static int parse_text(const char *text, size_t n, const char *src, const char *base, heli_scenario *out,
                      char *err, size_t errlen) {
  heli_json_doc *doc = NULL;
  int rc;
  if (parse_doc(text, n, src, &doc, err, errlen) != 0) return -1;
  rc = validate_tree(heli_json_root(doc), base, out, err, errlen);
  heli_json_free(doc);
  return rc;
}

int heli_scenario_parse(const char *json, heli_scenario *out, char *err, size_t errlen) {
  if (!json || !out) {
    seterr(err, errlen, "scenario: no text");
    return -1;
  }
  return parse_text(json, strlen(json), "scenario", "", out, err, errlen);
}

/* The file's bytes (at most HELI_MAX_FILE_BYTES, NUL-terminated, *buf to free) or -1 and the message of
 * models/scenario.py _read_text. */
static int read_file(const char *path, char **bufp, size_t *np, char *err, size_t errlen) {
  FILE *f;
  char *buf = NULL;
  size_t n = 0, cap = 0;
  errno = 0;
  f = fopen(path, "rb");
  if (!f) {
    seterr(err, errlen, "%s: cannot read: %s", path, strerror(errno));
    return -1;
  }
  /* read at most HELI_MAX_FILE_BYTES + 1 bytes: one more says the file is too large */
  for (;;) {
    size_t got, want;
    if (n == cap) {
      size_t ncap = cap ? 2 * cap : 8192;
      char *nb;
      if (ncap > (size_t)HELI_MAX_FILE_BYTES + 1) ncap = (size_t)HELI_MAX_FILE_BYTES + 1;
      nb = (char *)realloc(buf, ncap + 1);
      if (!nb) {
        seterr(err, errlen, "%s: cannot read: out of memory", path);
        free(buf);
        fclose(f);
        return -1;
      }
      buf = nb;
      cap = ncap;
    }
    want = cap - n;
    errno = 0;
    got = fread(buf + n, 1, want, f);
    n += got;
    if (n > (size_t)HELI_MAX_FILE_BYTES) {
      seterr(err, errlen, "%s: cannot read: larger than %ld bytes", path, HELI_MAX_FILE_BYTES);
      free(buf);
      fclose(f);
      return -1;
    }
    if (got < want) {
      if (ferror(f)) {
        seterr(err, errlen, "%s: cannot read: %s", path, strerror(errno ? errno : EIO));
        free(buf);
        fclose(f);
        return -1;
      }
      break;
    }
  }
  fclose(f);
  buf[n] = '\0';
  *bufp = buf;
  *np = n;
  return 0;
}

int heli_scenario_load(const char *path, heli_scenario *out, char *err, size_t errlen) {
  char *buf = NULL;
  size_t n = 0;
  int rc;
  if (!path || !out) {
    seterr(err, errlen, "scenario: no file name");
    return -1;
  }
  if (read_file(path, &buf, &n, err, errlen) != 0) return -1;
  rc = parse_text(buf, n, path, path, out, err, errlen);
  free(buf);
  return rc;
}

/* ---- the parameter file (models/scenario.py read_parameter_file, same checks, same order) ---- */

static const heli_json *member(const heli_json *obj, const char *name) {
  const heli_json *m;
  for (m = obj->child; m; m = m->next)
    if (strlen(name) == m->key_len && memcmp(m->key, name, m->key_len) == 0) return m;
  return NULL;
}

static int is_one_of(const heli_json *m, const char *const *names, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (strlen(names[i]) == m->key_len && memcmp(m->key, names[i], m->key_len) == 0) return 1;
  return 0;
}

/* The plant.<name> key of a parameter name (len bytes), or -1. */
static int plant_key(const char *name, size_t len) {
  char path[HELI_MAX_PATH];
  if (len + 7 > sizeof path || memchr(name, '\0', len)) return -1;
  memcpy(path, "plant.", 6);
  memcpy(path + 6, name, len);
  path[6 + len] = '\0';
  return schema_index(path);
}

/* A plant-parameter override key: plant.<name>, an optional number. */
static int is_param_key(int k) {
  const heli_key *key = &heli_scenario_schema[k];
  return strncmp(key->path, "plant.", 6) == 0 && key->kind == HELI_KEY_NUMBER && key->kv_given >= 0;
}

/* det K of the built-in set with choice index c, through the generated conversion (its only home in C). */
static double set_det_k(int c) {
  static heli_scenario_vectors_in in;
  static heli_scenario_vectors_out o;
  memset(&in, 0, sizeof in);
  in.kv[heli_scenario_schema[HELI_KEY_PLANT_PARAMETER_SET].kv] = (double)c;
  if (heli_scenario_vectors_eval(&in, &o) != 0) return NAN;
  return o.pp[HELI_PP_K_PP] * o.pp[HELI_PP_K_YY] - o.pp[HELI_PP_K_PY] * o.pp[HELI_PP_K_YP];
}

/* the member names: models/params.py PARAMETER_FILE_TOP / _ENTRY, through heli_scenario_schema.h */
static const char *const pf_top[HELI_PF_NTOP] = HELI_PF_TOP_NAMES;
static const char *const pf_entry[HELI_PF_NENTRY] = HELI_PF_ENTRY_NAMES;

static int check_parameters(const char *pre, const heli_json *root, value *v, int set_choice, char *err,
                            size_t errlen) {
  static const heli_key std_key = {HELI_PF_KEY_STD_ERROR, HELI_KEY_NUMBER, 0, 0.0, HUGE_VAL, 0, 0, "", {0.0}, "", "", -1, -1};
  const heli_json *m, *f, *ps, *e;
  static char what[4300], label[4320]; /* pre (at most 4200 bytes) and a parameter's name */
  char a[HELI_SHOW_CHARS + 4], b[HELI_SHOW_CHARS + 4], got[80];
  double file_v[HELI_SCENARIO_NKEYS], kpp = 0, kpy = 0, kyp = 0, kyy = 0, det, det_set;
  int have[HELI_SCENARIO_NKEYS], k, i;
  for (k = 0; k < HELI_SCENARIO_NKEYS; ++k) file_v[k] = 0.0;
  for (m = root->child; m; m = m->next) {
    if (!is_one_of(m, pf_top, HELI_PF_NTOP)) {
      put_text(a, m->key, m->key_len);
      seterr(err, errlen, "%s: %s: unknown key", pre, a);
      return -1;
    }
  }
  f = member(root, HELI_PF_KEY_FORMAT);
  if (!f) {
    seterr(err, errlen, "%s: " HELI_PF_KEY_FORMAT ": required key is missing", pre);
    return -1;
  }
  if (f->type != HELI_JSON_STRING || strcmp(f->str, HELI_PARAMETER_FILE_FORMAT) != 0 ||
      f->len != strlen(HELI_PARAMETER_FILE_FORMAT)) {
    show(got, sizeof got, f);
    seterr(err, errlen, "%s: " HELI_PF_KEY_FORMAT ": expected \"%s\", got %s", pre, HELI_PARAMETER_FILE_FORMAT, got);
    return -1;
  }
  f = member(root, HELI_PF_KEY_NAME);
  if (f && f->type != HELI_JSON_STRING) {
    show(got, sizeof got, f);
    seterr(err, errlen, "%s: " HELI_PF_KEY_NAME ": expected a string, got %s", pre, got);
    return -1;
  }
  ps = member(root, HELI_PF_KEY_PARAMETERS);
  if (!ps) {
    seterr(err, errlen, "%s: " HELI_PF_KEY_PARAMETERS ": required key is missing", pre);
    return -1;
  }
  if (ps->type != HELI_JSON_OBJECT) {
    show(got, sizeof got, ps);
    seterr(err, errlen, "%s: " HELI_PF_KEY_PARAMETERS ": expected an object, got %s", pre, got);
    return -1;
  }
  for (k = 0; k < HELI_SCENARIO_NKEYS; ++k) have[k] = 0;
  for (m = ps->child; m; m = m->next) {
    const heli_json *val, *unit, *src, *se, *doc;
    put_text(a, m->key, m->key_len);
    snprintf(what, sizeof what, "%s: " HELI_PF_KEY_PARAMETERS ".%s", pre, a);
    k = plant_key(m->key, m->key_len);
    if (k < 0 || !is_param_key(k)) {
      char known[400];
      size_t o = 0;
      known[0] = '\0';
      for (i = 0; i < HELI_SCENARIO_NKEYS; ++i)
        if (is_param_key(i) && o + 40 < sizeof known)
          o += (size_t)snprintf(known + o, sizeof known - o, "%s%s", o ? ", " : "", heli_scenario_schema[i].path + 6);
      seterr(err, errlen, "%s: unknown parameter (known: %s)", what, known);
      return -1;
    }
    if (m->type != HELI_JSON_OBJECT) {
      show(got, sizeof got, m);
      seterr(err, errlen, "%s: expected an object, got %s", what, got);
      return -1;
    }
    for (e = m->child; e; e = e->next) {
      if (!is_one_of(e, pf_entry, HELI_PF_NENTRY)) {
        put_text(b, e->key, e->key_len);
        seterr(err, errlen, "%s.%s: unknown key", what, b);
        return -1;
      }
    }
    val = member(m, HELI_PF_KEY_VALUE);
    unit = member(m, HELI_PF_KEY_UNIT);
    src = member(m, HELI_PF_KEY_SOURCE);
    se = member(m, HELI_PF_KEY_STD_ERROR);
    doc = member(m, HELI_PF_KEY_DOC);
    if (!val || !unit || !src) {
      seterr(err, errlen, "%s.%s: required key is missing", what, !val ? HELI_PF_KEY_VALUE : !unit ? HELI_PF_KEY_UNIT : HELI_PF_KEY_SOURCE);
      return -1;
    }
    if (val->type != HELI_JSON_NUMBER) {
      show(got, sizeof got, val);
      seterr(err, errlen, "%s." HELI_PF_KEY_VALUE ": expected a number, got %s", what, got);
      return -1;
    }
    snprintf(label, sizeof label, "%s.value", what);
    if (check_range_as(&heli_scenario_schema[k], label, val->num, err, errlen) != 0) return -1;
    if (unit->type != HELI_JSON_STRING || strcmp(unit->str, heli_scenario_schema[k].unit) != 0 ||
        unit->len != strlen(heli_scenario_schema[k].unit)) {
      show(got, sizeof got, unit);
      seterr(err, errlen, "%s." HELI_PF_KEY_UNIT ": expected \"%s\", got %s", what, heli_scenario_schema[k].unit, got);
      return -1;
    }
    if (src->type != HELI_JSON_STRING) {
      show(got, sizeof got, src);
      seterr(err, errlen, "%s." HELI_PF_KEY_SOURCE ": expected a string, got %s", what, got);
      return -1;
    }
    if (src->len == 0) {
      seterr(err, errlen, "%s." HELI_PF_KEY_SOURCE ": must not be empty", what);
      return -1;
    }
    if (se) {
      if (se->type != HELI_JSON_NUMBER) {
        show(got, sizeof got, se);
        seterr(err, errlen, "%s." HELI_PF_KEY_STD_ERROR ": expected a number, got %s", what, got);
        return -1;
      }
      snprintf(label, sizeof label, "%s." HELI_PF_KEY_STD_ERROR, what);
      if (check_range_as(&std_key, label, se->num, err, errlen) != 0) return -1;
    }
    if (doc && doc->type != HELI_JSON_STRING) {
      show(got, sizeof got, doc);
      seterr(err, errlen, "%s." HELI_PF_KEY_DOC ": expected a string, got %s", what, got);
      return -1;
    }
    file_v[k] = val->num;
    have[k] = 1;
  }
  for (k = 0; k < HELI_SCENARIO_NKEYS; ++k) {
    if (is_param_key(k) && !have[k]) {
      seterr(err, errlen, "%s: " HELI_PF_KEY_PARAMETERS ".%s: missing (a parameter file gives every parameter)", pre,
             heli_scenario_schema[k].path + 6);
      return -1;
    }
  }
  kpp = file_v[HELI_KEY_PLANT_K_PP];
  kpy = file_v[HELI_KEY_PLANT_K_PY];
  kyp = file_v[HELI_KEY_PLANT_K_YP];
  kyy = file_v[HELI_KEY_PLANT_K_YY];
  det = kpp * kyy - kpy * kyp;
  if (!(det != 0.0)) {
    seterr(err, errlen, "%s: det K = K_pp K_yy - K_py K_yp must not be 0 (the input path inverts K)", pre);
    return -1;
  }
  det_set = set_det_k(set_choice);
  if ((det > 0.0) != (det_set > 0.0)) {
    char r1[40], r2[40], setname[200];
    const char *ch = heli_scenario_schema[HELI_KEY_PLANT_PARAMETER_SET].choices, *p = ch;
    for (i = 0; i < set_choice && p; ++i) {
      p = strchr(p, '|');
      if (p) ++p;
    }
    if (!p) p = "?";
    snprintf(setname, sizeof setname, "%.*s", (int)strcspn(p, "|"), p);
    heli_fmt_repr(r1, sizeof r1, det);
    heli_fmt_repr(r2, sizeof r2, det_set);
    seterr(err, errlen, "%s: det K = %s has the sign opposite to parameter set %s's (%s): check which motor each K "
           "belongs to", pre, r1, setname, r2);
    return -1;
  }
  for (k = 0; k < HELI_SCENARIO_NKEYS; ++k) { /* plant.<name> apply on top of the file */
    if (have[k] && !v[k].given) {
      v[k].v[0] = file_v[k];
      v[k].given = 1;
    }
  }
  return 0;
}

/* A name given twice in an object of parameters (models/scenario.py read_parameter_file). */
static int check_entry_duplicates(const char *pre, const heli_json *root, char *err, size_t errlen) {
  const heli_json *ps = member(root, HELI_PF_KEY_PARAMETERS), *m, *d;
  char a[HELI_SHOW_CHARS + 4], b[HELI_SHOW_CHARS + 4];
  int oom = 0;
  if (!ps || ps->type != HELI_JSON_OBJECT) return 0;
  for (m = ps->child; m; m = m->next) {
    if (m->type != HELI_JSON_OBJECT) continue;
    d = first_duplicate(m, &oom);
    if (oom) {
      seterr(err, errlen, "%s: out of memory", pre);
      return -1;
    }
    if (d) {
      put_text(a, m->key, m->key_len);
      put_text(b, d->key, d->key_len);
      seterr(err, errlen, "%s: " HELI_PF_KEY_PARAMETERS ".%s.%s: duplicate key", pre, a, b);
      return -1;
    }
  }
  return 0;
}

static int load_parameter_file(const char *path, value *v, char *err, size_t errlen) {
  static char pre[4200];
  char inner[512];
  char *buf = NULL;
  size_t n = 0;
  heli_json_doc *doc = NULL;
  const heli_json *root;
  int rc = -1;
  snprintf(pre, sizeof pre, "plant.parameter_file: %s", path);
  if (read_file(path, &buf, &n, inner, sizeof inner) != 0 || parse_doc(buf, n, path, &doc, inner, sizeof inner) != 0) {
    seterr(err, errlen, "plant.parameter_file: %s", inner);
    free(buf);
    return -1;
  }
  root = heli_json_root(doc);
  if (root->type != HELI_JSON_OBJECT) {
    seterr(err, errlen, "%s: the top level must be a JSON object", pre);
  } else if (check_duplicates(root, inner, sizeof inner) != 0) {
    seterr(err, errlen, "%s: %s", pre, inner);
  } else if (check_entry_duplicates(pre, root, err, errlen) == 0) {
    rc = check_parameters(pre, root, v, v[HELI_KEY_PLANT_PARAMETER_SET].choice, err, errlen);
  }
  heli_json_free(doc);
  free(buf);
  return rc;
}
