/*
 * Scenario reader: JSON (cJSON) validated against the generated schema table
 * generated/heli_scenario_schema.h, then converted to the SI vectors exactly
 * as models/scenario.py vectors() does (same floating-point expressions, so
 * the vectors are bit-identical to Python's).
 *
 * Order of checks (the same as models/scenario.py, so both readers report the
 * same first error): file readable and UTF-8, JSON syntax (strict: what
 * Python's json module accepts), top level an object, empty sections, unknown
 * keys, then every schema key in schema order (type, range, missing required),
 * then ts < tp, Xi1, Xi2 SPD, encoder signs.
 *
 * Heap: cJSON allocates the tree and the file text is read into a buffer, both
 * freed before returning; this runs once at start-up, never in a loop.
 */
#include "heli_scenario.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "common.h"
#include "heli_api.h"
#include "heli_scenario_schema.h"

#define HELI_MAX_FILE_BYTES (16L * 1024L * 1024L)
#define HELI_MAX_PATH 256

/* pi as a double literal; radians() below is Python's math.radians:
 * x * (pi / 180), with pi/180 rounded once. */
#define HELI_PI 3.14159265358979323846
static const double heli_deg2rad = HELI_PI / 180.0;

static double rad(double deg) { return deg * heli_deg2rad; }

/* The scenario's vectors are the ports of the generated conversion. */
HELI_STATIC_ASSERT(sizeof(((heli_scenario *)0)->pp) == sizeof(((heli_scenario_vectors_out *)0)->pp), pp_port);
HELI_STATIC_ASSERT(sizeof(((heli_scenario *)0)->x0) == sizeof(((heli_scenario_vectors_out *)0)->x0), x0_port);

/* ------------------------------------------------------------------------ */

static void seterr(char *err, size_t errlen, const char *fmt, ...) {
  va_list ap;
  if (!err || errlen == 0) return;
  va_start(ap, fmt);
  vsnprintf(err, errlen, fmt, ap);
  va_end(ap);
}

/* Python's type(v).__name__ for a JSON value, for "got ..." messages. */
static const char *pytype(const cJSON *v) {
  if (cJSON_IsBool(v)) return "bool";
  if (cJSON_IsNull(v)) return "NoneType";
  if (cJSON_IsString(v)) return "str";
  if (cJSON_IsArray(v)) return "list";
  if (cJSON_IsObject(v)) return "dict";
  if (cJSON_IsNumber(v)) {
    double d = v->valuedouble;
    return (isfinite(d) && d == floor(d)) ? "int" : "float";
  }
  return "?";
}

/* Short Python-like repr of a JSON value for messages. */
static void pyrepr(char *buf, size_t len, const cJSON *v) {
  if (cJSON_IsNumber(v)) {
    heli_fmt_repr(buf, len, v->valuedouble);
  } else if (cJSON_IsString(v)) {
    snprintf(buf, len, "'%.60s'", v->valuestring);
  } else if (cJSON_IsBool(v)) {
    snprintf(buf, len, "%s", cJSON_IsTrue(v) ? "True" : "False");
  } else if (cJSON_IsNull(v)) {
    snprintf(buf, len, "None");
  } else {
    snprintf(buf, len, "<%s>", pytype(v));
  }
}

/* ---- strict JSON pre-check ----------------------------------------------
 * cJSON is more lenient than JSON (and Python's json): it accepts "+1", ".5",
 * "01", "1.", control characters as white space and in strings, a leading
 * BOM, and does not check UTF-8. Reject those here so C and Python accept
 * exactly the same files. Returns 0 or -1 with *off and *why set. */

static int utf8_seq_len(const unsigned char *s, size_t n) {
  unsigned c = s[0];
  size_t len, i;
  unsigned long cp;
  if (c < 0x80) return 1;
  if (c >= 0xC2 && c <= 0xDF) {
    len = 2;
    cp = c & 0x1F;
  } else if (c >= 0xE0 && c <= 0xEF) {
    len = 3;
    cp = c & 0x0F;
  } else if (c >= 0xF0 && c <= 0xF4) {
    len = 4;
    cp = c & 0x07;
  } else {
    return -1;
  }
  if (n < len) return -1;
  for (i = 1; i < len; ++i) {
    if ((s[i] & 0xC0) != 0x80) return -1;
    cp = (cp << 6) | (s[i] & 0x3F);
  }
  if ((len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000) || cp > 0x10FFFF ||
      (cp >= 0xD800 && cp <= 0xDFFF))
    return -1;
  return (int)len;
}

static int json_number_ok(const char *s, size_t len) {
  size_t i = 0;
  if (i < len && s[i] == '-') ++i;
  if (i >= len) return 0;
  if (s[i] == '0') {
    ++i;
  } else if (s[i] >= '1' && s[i] <= '9') {
    while (i < len && s[i] >= '0' && s[i] <= '9') ++i;
  } else {
    return 0;
  }
  if (i < len && s[i] == '.') {
    size_t d0 = ++i;
    while (i < len && s[i] >= '0' && s[i] <= '9') ++i;
    if (i == d0) return 0;
  }
  if (i < len && (s[i] == 'e' || s[i] == 'E')) {
    size_t d0;
    ++i;
    if (i < len && (s[i] == '+' || s[i] == '-')) ++i;
    d0 = i;
    while (i < len && s[i] >= '0' && s[i] <= '9') ++i;
    if (i == d0) return 0;
  }
  return i == len;
}

static int strict_precheck(const char *text, size_t n, size_t *off, const char **why) {
  size_t i = 0;
  int in_str = 0;
  const unsigned char *u = (const unsigned char *)text;
  if (n >= 3 && u[0] == 0xEF && u[1] == 0xBB && u[2] == 0xBF) {
    *off = 0;
    *why = "unexpected UTF-8 BOM";
    return -1;
  }
  while (i < n) {
    unsigned c = u[i];
    if (c >= 0x80) {
      int l = utf8_seq_len(u + i, n - i);
      if (l < 0) {
        *off = i;
        *why = "not UTF-8 text";
        return -2;
      }
      if (!in_str) {
        *off = i;
        *why = "unexpected character";
        return -1;
      }
      i += (size_t)l;
      continue;
    }
    if (c == 0) {
      *off = i;
      *why = "NUL byte";
      return -1;
    }
    if (in_str) {
      if (c < 0x20) {
        *off = i;
        *why = "control character in a string";
        return -1;
      }
      if (c == '\\') {
        /* cJSON strings end at a NUL: an escaped NUL would silently cut a key or value short */
        if (i + 5 < n && u[i + 1] == 'u' && u[i + 2] == '0' && u[i + 3] == '0' && u[i + 4] == '0' &&
            u[i + 5] == '0') {
          *off = i;
          *why = "NUL character (\\u0000) in a string";
          return -1;
        }
        i += 2;
        continue;
      }
      if (c == '"') in_str = 0;
      ++i;
      continue;
    }
    if (c == '"') {
      in_str = 1;
      ++i;
      continue;
    }
    if (c < 0x20 && c != '\t' && c != '\n' && c != '\r') {
      *off = i;
      *why = "control character outside a string";
      return -1;
    }
    if ((c == 'N' && n - i >= 3 && strncmp(text + i, "NaN", 3) == 0) ||
        (c == 'I' && n - i >= 8 && strncmp(text + i, "Infinity", 8) == 0) ||
        (c == '-' && n - i >= 9 && strncmp(text + i, "-Infinity", 9) == 0)) {
      *off = i;
      *why = c == 'N' ? "NaN is not valid JSON" : "Infinity is not valid JSON";
      return -1;
    }
    if (c == '-' || c == '+' || c == '.' || (c >= '0' && c <= '9')) {
      size_t j = i;
      while (j < n && (u[j] == '-' || u[j] == '+' || u[j] == '.' || u[j] == 'e' || u[j] == 'E' ||
                       (u[j] >= '0' && u[j] <= '9')))
        ++j;
      if (!json_number_ok(text + i, j - i)) {
        *off = i;
        *why = "invalid number";
        return -1;
      }
      i = j;
      continue;
    }
    ++i;
  }
  return 0;
}

static void line_col(const char *text, size_t off, long *line, long *col) {
  size_t i;
  *line = 1;
  *col = 1;
  for (i = 0; i < off && text[i]; ++i) {
    if (text[i] == '\n') {
      ++*line;
      *col = 1;
    } else {
      ++*col;
    }
  }
}

/* ---- the tree walk -------------------------------------------------------- */

static int schema_index(const char *path) {
  int i;
  for (i = 0; i < HELI_SCENARIO_NKEYS; ++i) {
    if (strcmp(heli_scenario_schema[i].path, path) == 0) return i;
  }
  return -1;
}

/* JSON objects with duplicate names: Python's json keeps the last value;
 * skip every member that has a later sibling of the same name. */
static int shadowed(const cJSON *item) {
  const cJSON *s;
  for (s = item->next; s; s = s->next) {
    if (s->string && item->string && strcmp(s->string, item->string) == 0) return 1;
  }
  return 0;
}

/* pass 0: empty sections; pass 1: unknown keys and collect the leaves. */
static int walk(const cJSON *obj, const char *prefix, int pass, const cJSON **found, char *err,
                size_t errlen) {
  const cJSON *c;
  for (c = obj->child; c; c = c->next) {
    char path[HELI_MAX_PATH];
    if (shadowed(c)) continue;
    snprintf(path, sizeof path, "%s%s", prefix, c->string ? c->string : "");
    if (cJSON_IsObject(c)) {
      size_t pl;
      if (!c->child) {
        if (pass == 0) {
          seterr(err, errlen, "%s: empty section", path);
          return -1;
        }
        continue;
      }
      pl = strlen(path);
      if (pl + 1 < sizeof path) {
        path[pl] = '.';
        path[pl + 1] = '\0';
      }
      if (walk(c, path, pass, found, err, errlen) != 0) return -1;
    } else if (pass == 1) {
      int k = schema_index(path);
      if (k < 0) {
        seterr(err, errlen, "%s: unknown key", path);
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
  const char *str;       /* string: points into the cJSON tree or the schema */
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

static int check_range(const heli_key *k, double x, char *err, size_t errlen) {
  char r[40];
  int low_bad;
  if (!isfinite(x)) {
    heli_fmt_repr(r, sizeof r, x);
    seterr(err, errlen, "%s: must be finite, got %s", k->path, r);
    return -1;
  }
  low_bad = k->lo_open ? (x <= k->lo) : (x < k->lo);
  if (low_bad || x > k->hi) {
    heli_fmt_repr(r, sizeof r, x);
    seterr(err, errlen, "%s: %s is out of range %s%g, %g]", k->path, r, k->lo_open ? "(" : "[", k->lo,
           k->hi);
    return -1;
  }
  return 0;
}

static int check_value(const heli_key *k, const cJSON *j, value *out, char *err, size_t errlen) {
  char r[80];
  int i, n = k->n;
  switch (k->kind) {
    case HELI_KEY_NUMBER:
      if (!cJSON_IsNumber(j)) {
        seterr(err, errlen, "%s: expected a number, got %s", k->path, pytype(j));
        return -1;
      }
      out->v[0] = j->valuedouble;
      return check_range(k, out->v[0], err, errlen);
    case HELI_KEY_INTEGER:
      if (!cJSON_IsNumber(j) || !isfinite(j->valuedouble) || j->valuedouble != floor(j->valuedouble)) {
        pyrepr(r, sizeof r, j);
        seterr(err, errlen, "%s: expected an integer, got %s", k->path, r);
        return -1;
      }
      out->v[0] = j->valuedouble;
      return check_range(k, out->v[0], err, errlen);
    case HELI_KEY_BOOL:
      if (!cJSON_IsBool(j)) {
        pyrepr(r, sizeof r, j);
        seterr(err, errlen, "%s: expected true or false, got %s", k->path, r);
        return -1;
      }
      out->v[0] = cJSON_IsTrue(j) ? 1.0 : 0.0;
      return 0;
    case HELI_KEY_STRING:
      if (!cJSON_IsString(j)) {
        seterr(err, errlen, "%s: expected a string, got %s", k->path, pytype(j));
        return -1;
      }
      out->str = j->valuestring;
      return 0;
    case HELI_KEY_ENUM:
      out->choice = cJSON_IsString(j) ? choice_index(k->choices, j->valuestring, strlen(j->valuestring)) : -1;
      if (out->choice < 0) {
        char ch[200];
        choices_text(k->choices, ch, sizeof ch);
        pyrepr(r, sizeof r, j);
        seterr(err, errlen, "%s: expected one of %s; got %s", k->path, ch, r);
        return -1;
      }
      out->str = j->valuestring;
      return 0;
    case HELI_KEY_VECTOR: {
      const cJSON *e;
      if (!cJSON_IsArray(j) || cJSON_GetArraySize(j) != n || n > 9) {
        seterr(err, errlen, "%s: expected an array of %d numbers", k->path, n);
        return -1;
      }
      i = 0;
      cJSON_ArrayForEach(e, j) {
        if (!cJSON_IsNumber(e)) {
          seterr(err, errlen, "%s: expected an array of %d numbers", k->path, n);
          return -1;
        }
        if (check_range(k, e->valuedouble, err, errlen) != 0) return -1;
        out->v[i++] = e->valuedouble;
      }
      return 0;
    }
    case HELI_KEY_MATRIX: {
      const cJSON *row, *e;
      int ok = cJSON_IsArray(j) && cJSON_GetArraySize(j) == n && n * n <= 9;
      if (ok) {
        cJSON_ArrayForEach(row, j) {
          if (!cJSON_IsArray(row) || cJSON_GetArraySize(row) != n) ok = 0;
        }
      }
      if (!ok) {
        seterr(err, errlen, "%s: expected a %dx%d array of arrays of numbers", k->path, n, n);
        return -1;
      }
      i = 0;
      cJSON_ArrayForEach(row, j) {
        cJSON_ArrayForEach(e, row) {
          if (!cJSON_IsNumber(e)) {
            seterr(err, errlen, "%s: expected a %dx%d array of arrays of numbers", k->path, n, n);
            return -1;
          }
          if (check_range(k, e->valuedouble, err, errlen) != 0) return -1;
          out->v[i++] = e->valuedouble;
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

/* The vectors: every numeric key's value into KV (its offset in the generated schema table), then the
 * generated heli_scenario_vectors (models/scenario.py to_vectors), the one conversion both readers run. */
static int build_vectors(const value *v, heli_scenario *out, char *err, size_t errlen) {
  heli_scenario_vectors_in in;
  heli_scenario_vectors_out o;
  int k, i;
  memset(out, 0, sizeof *out);
  memset(&in, 0, sizeof in);
  snprintf(out->name, sizeof out->name, "%s", v[HELI_KEY_NAME].str ? v[HELI_KEY_NAME].str : "");
  for (k = 0; k < HELI_SCENARIO_NKEYS; ++k) {
    const heli_key *key = &heli_scenario_schema[k];
    int n = key->kind == HELI_KEY_VECTOR ? key->n : key->kind == HELI_KEY_MATRIX ? key->n * key->n : 1;
    if (key->kv < 0) continue; /* strings */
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
  out->param_set = v[HELI_KEY_PLANT_PARAMETER_SET].choice;

  out->t_end = v[HELI_KEY_SIM_T_END].v[0];
  out->dt = v[HELI_KEY_SIM_DT].v[0];
  out->sampled = v[HELI_KEY_SIM_MODE].choice == 1;
  out->decimate = (long)v[HELI_KEY_SIM_DECIMATE].v[0];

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
  return 0;
}

static int validate_tree(const cJSON *root, heli_scenario *out, char *err, size_t errlen) {
  const cJSON *found[HELI_SCENARIO_NKEYS];
  value v[HELI_SCENARIO_NKEYS];
  int i;
  if (schema_self_check(err, errlen) != 0) return -1;
  if (!cJSON_IsObject(root)) {
    seterr(err, errlen, "scenario: the top level must be a JSON object");
    return -1;
  }
  for (i = 0; i < HELI_SCENARIO_NKEYS; ++i) found[i] = NULL;
  if (walk(root, "", 0, found, err, errlen) != 0) return -1;
  if (walk(root, "", 1, found, err, errlen) != 0) return -1;
  for (i = 0; i < HELI_SCENARIO_NKEYS; ++i) {
    const heli_key *k = &heli_scenario_schema[i];
    default_value(k, &v[i]);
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
  return build_vectors(v, out, err, errlen);
}

static int parse_text(const char *text, size_t n, const char *src, heli_scenario *out, char *err,
                      size_t errlen) {
  size_t off = 0;
  const char *why = NULL;
  const char *end = NULL;
  cJSON *root;
  long line, col;
  int rc = strict_precheck(text, n, &off, &why);
  if (rc == -2) {
    seterr(err, errlen, "%s: not UTF-8 text", src);
    return -1;
  }
  if (rc != 0) {
    line_col(text, off, &line, &col);
    seterr(err, errlen, "%s: invalid JSON at line %ld column %ld: %s", src, line, col, why);
    return -1;
  }
  /* n + 1: cJSON wants the terminating NUL inside the buffer to check for trailing text. */
  root = cJSON_ParseWithLengthOpts(text, n + 1, &end, 1);
  if (!root) {
    off = (end && end >= text) ? (size_t)(end - text) : 0;
    line_col(text, off, &line, &col);
    seterr(err, errlen, "%s: invalid JSON at line %ld column %ld", src, line, col);
    return -1;
  }
  rc = validate_tree(root, out, err, errlen);
  cJSON_Delete(root);
  return rc;
}

int heli_scenario_parse(const char *json, heli_scenario *out, char *err, size_t errlen) {
  if (!json || !out) {
    seterr(err, errlen, "scenario: no text");
    return -1;
  }
  return parse_text(json, strlen(json), "scenario", out, err, errlen);
}

int heli_scenario_load(const char *path, heli_scenario *out, char *err, size_t errlen) {
  FILE *f;
  char *buf = NULL;
  size_t n = 0, cap = 0;
  int rc;
  if (!path || !out) {
    seterr(err, errlen, "scenario: no file name");
    return -1;
  }
  errno = 0;
  f = fopen(path, "rb");
  if (!f) {
    seterr(err, errlen, "%s: cannot read: %s", path, strerror(errno));
    return -1;
  }
  for (;;) {
    size_t got;
    if (n + 4096 + 1 > cap) {
      size_t ncap = cap ? 2 * cap : 8192;
      char *nb;
      if ((long)ncap > HELI_MAX_FILE_BYTES + 8192) {
        seterr(err, errlen, "%s: cannot read: larger than %ld bytes", path, HELI_MAX_FILE_BYTES);
        free(buf);
        fclose(f);
        return -1;
      }
      nb = (char *)realloc(buf, ncap);
      if (!nb) {
        seterr(err, errlen, "%s: cannot read: out of memory", path);
        free(buf);
        fclose(f);
        return -1;
      }
      buf = nb;
      cap = ncap;
    }
    errno = 0;
    got = fread(buf + n, 1, cap - n - 1, f);
    n += got;
    if (got == 0) {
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
  rc = parse_text(buf, n, path, out, err, errlen);
  free(buf);
  return rc;
}
