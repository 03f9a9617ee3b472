/*
 * Strict JSON reader (see json_reader.h): a recursive-descent scanner that
 * follows the structure of CPython's json scanner (scan_once, parse_object,
 * parse_array, scanstring, match_number) step by step, so that every check
 * happens in the same order at the same position with the same reason.
 * Positions are byte offsets here and character offsets in Python; the two
 * agree because every position is converted with heli_json_line_col.
 *
 * Heap: nodes in blocks of 256, decoded strings in one pool of n + 1 bytes
 * (a decoded string plus its NUL is never longer than its quoted source);
 * all freed by heli_json_free. Numbers are converted with strtod, which is
 * correctly rounded (glibc) like Python's float(); it assumes the "C"
 * LC_NUMERIC locale, which no harness program changes.
 */
#include "json_reader.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define HELI_STR2(x) #x
#define HELI_STR(x) HELI_STR2(x)

#define NODES_PER_BLOCK 256

typedef struct block {
  struct block *prev;
  size_t used;
  heli_json node[NODES_PER_BLOCK];
} block;

struct heli_json_doc {
  block *blocks;
  char *pool;
  heli_json *root;
};

typedef struct {
  const unsigned char *s;
  size_t n;
  heli_json_doc *doc;
  size_t pool_used;
  int depth;
  int oom;
  size_t pos; /* first hard error */
  const char *why;
  size_t soft_pos; /* first NaN/Infinity, escaped NUL or lone surrogate */
  const char *soft_why;
} parser;

#define IS_WS(c) ((c) == ' ' || (c) == '\t' || (c) == '\n' || (c) == '\r')
#define IS_DIGIT(c) ((c) >= '0' && (c) <= '9')

static int fail(parser *p, size_t pos, const char *why) {
  p->pos = pos;
  p->why = why;
  return -1;
}

static void soft(parser *p, size_t pos, const char *why) {
  if (!p->soft_why) {
    p->soft_pos = pos;
    p->soft_why = why;
  }
}

static size_t skip_ws(const parser *p, size_t i) {
  while (i < p->n && IS_WS(p->s[i])) ++i;
  return i;
}

static heli_json *new_node(parser *p, heli_json_type type) {
  block *b = p->doc->blocks;
  heli_json *j;
  if (!b || b->used == NODES_PER_BLOCK) {
    b = (block *)malloc(sizeof *b);
    if (!b) {
      p->oom = 1;
      return NULL;
    }
    b->prev = p->doc->blocks;
    b->used = 0;
    p->doc->blocks = b;
  }
  j = &b->node[b->used++];
  memset(j, 0, sizeof *j);
  j->type = type;
  return j;
}

static void append(heli_json *parent, heli_json **last, heli_json *child) {
  if (*last)
    (*last)->next = child;
  else
    parent->child = child;
  *last = child;
  ++parent->count;
}

/* ---- strings (CPython scanstring_unicode) ---------------------------------- */

static int hex4(const unsigned char *s, unsigned long *u) {
  int i;
  *u = 0;
  for (i = 0; i < 4; ++i) {
    unsigned c = s[i], d;
    if (IS_DIGIT(c))
      d = c - '0';
    else if (c >= 'a' && c <= 'f')
      d = c - 'a' + 10;
    else if (c >= 'A' && c <= 'F')
      d = c - 'A' + 10;
    else
      return -1;
    *u = (*u << 4) | d;
  }
  return 0;
}

static char *put_utf8(char *o, unsigned long u) {
  if (u < 0x80) {
    *o++ = (char)u;
  } else if (u < 0x800) {
    *o++ = (char)(0xC0 | (u >> 6));
    *o++ = (char)(0x80 | (u & 0x3F));
  } else if (u < 0x10000) {
    *o++ = (char)(0xE0 | (u >> 12));
    *o++ = (char)(0x80 | ((u >> 6) & 0x3F));
    *o++ = (char)(0x80 | (u & 0x3F));
  } else {
    *o++ = (char)(0xF0 | (u >> 18));
    *o++ = (char)(0x80 | ((u >> 12) & 0x3F));
    *o++ = (char)(0x80 | ((u >> 6) & 0x3F));
    *o++ = (char)(0x80 | (u & 0x3F));
  }
  return o;
}

/* idx: just after the opening quote. Decodes into the pool. */
static int scan_string(parser *p, size_t idx, size_t *next, const char **out, size_t *out_len) {
  const unsigned char *s = p->s;
  size_t n = p->n, begin = idx - 1, end = idx, i;
  char *start = p->doc->pool + p->pool_used, *o = start;
  for (;;) {
    size_t bs;
    unsigned c;
    for (i = end; i < n; ++i) {
      c = s[i];
      if (c == '"' || c == '\\') break;
      if (c <= 0x1F) return fail(p, i, "Invalid control character");
    }
    if (i == n) return fail(p, begin, "Unterminated string");
    memcpy(o, s + end, i - end);
    o += i - end;
    if (s[i] == '"') {
      end = i + 1;
      break;
    }
    bs = i++; /* the backslash; i: the escape letter */
    if (i == n) return fail(p, begin, "Unterminated string");
    c = s[i];
    if (c != 'u') {
      end = i + 1;
      switch (c) {
        case '"':
        case '\\':
        case '/':
          break;
        case 'b':
          c = '\b';
          break;
        case 'f':
          c = '\f';
          break;
        case 'n':
          c = '\n';
          break;
        case 'r':
          c = '\r';
          break;
        case 't':
          c = '\t';
          break;
        default:
          return fail(p, bs, "Invalid \\escape");
      }
      *o++ = (char)c;
    } else {
      unsigned long u, u2;
      ++i; /* first hex digit */
      end = i + 4;
      if (end >= n || hex4(s + i, &u) != 0) return fail(p, bs + 1, "Invalid \\uXXXX escape");
      /* a high surrogate directly followed by a \u escape: a pair if that is a low one */
      if (u >= 0xD800 && u <= 0xDBFF && end + 6 < n && s[end] == '\\' && s[end + 1] == 'u') {
        if (hex4(s + end + 2, &u2) != 0) return fail(p, end + 1, "Invalid \\uXXXX escape");
        if (u2 >= 0xDC00 && u2 <= 0xDFFF) {
          u = 0x10000 + (((u - 0xD800) << 10) | (u2 - 0xDC00));
          end += 6;
        }
      }
      if (u == 0)
        soft(p, bs, "NUL character (\\u0000) in a string");
      else if (u >= 0xD800 && u <= 0xDFFF)
        soft(p, bs, "Lone surrogate escape (\\ud800 to \\udfff) in a string");
      else
        o = put_utf8(o, u);
    }
  }
  *o++ = '\0';
  p->pool_used += (size_t)(o - start);
  *out = start;
  *out_len = (size_t)(o - start) - 1;
  *next = end;
  return 0;
}

/* ---- numbers (CPython _match_number_unicode) --------------------------------- */

/* Returns 1 when no number starts at idx ("Expecting value" for the caller). */
static int scan_number(parser *p, size_t start, size_t *next, double *x) {
  const unsigned char *s = p->s;
  size_t n = p->n, idx = start, len;
  char small[64], *buf = small;
  if (s[idx] == '-') {
    ++idx;
    if (idx >= n) return 1;
  }
  if (s[idx] >= '1' && s[idx] <= '9') {
    ++idx;
    while (idx < n && IS_DIGIT(s[idx])) ++idx;
  } else if (s[idx] == '0') {
    ++idx;
  } else {
    return 1;
  }
  if (idx + 1 < n && s[idx] == '.' && IS_DIGIT(s[idx + 1])) {
    idx += 2;
    while (idx < n && IS_DIGIT(s[idx])) ++idx;
  }
  if (idx + 1 < n && (s[idx] == 'e' || s[idx] == 'E')) {
    size_t e_start = idx++;
    if (idx + 1 < n && (s[idx] == '-' || s[idx] == '+')) ++idx;
    while (idx < n && IS_DIGIT(s[idx])) ++idx;
    if (!IS_DIGIT(s[idx - 1])) idx = e_start;
  }
  len = idx - start;
  if (len >= sizeof small) {
    buf = (char *)malloc(len + 1);
    if (!buf) {
      p->oom = 1;
      return -1;
    }
  }
  memcpy(buf, s + start, len);
  buf[len] = '\0';
  *x = strtod(buf, NULL);
  if (buf != small) free(buf);
  *next = idx;
  return 0;
}

/* ---- values, arrays, objects (CPython scan_once_unicode and friends) -------- */

static int scan_value(parser *p, size_t idx, size_t *next, heli_json **out);

static int parse_object(parser *p, size_t idx, size_t *next, heli_json *obj) {
  const unsigned char *s = p->s;
  size_t n = p->n;
  heli_json *last = NULL;
  idx = skip_ws(p, idx);
  if (idx >= n || s[idx] != '}') {
    for (;;) {
      const char *key;
      size_t key_len, comma;
      heli_json *val;
      if (idx >= n || s[idx] != '"') return fail(p, idx, "Expecting property name enclosed in double quotes");
      if (scan_string(p, idx + 1, &idx, &key, &key_len) != 0) return -1;
      idx = skip_ws(p, idx);
      if (idx >= n || s[idx] != ':') return fail(p, idx, "Expecting ':' delimiter");
      idx = skip_ws(p, idx + 1);
      if (scan_value(p, idx, &idx, &val) != 0) return -1;
      val->key = key;
      val->key_len = key_len;
      append(obj, &last, val);
      idx = skip_ws(p, idx);
      if (idx < n && s[idx] == '}') break;
      if (idx >= n || s[idx] != ',') return fail(p, idx, "Expecting ',' delimiter");
      comma = idx;
      idx = skip_ws(p, idx + 1);
      if (idx < n && s[idx] == '}') return fail(p, comma, "Illegal trailing comma before end of object");
    }
  }
  *next = idx + 1;
  return 0;
}

static int parse_array(parser *p, size_t idx, size_t *next, heli_json *arr) {
  const unsigned char *s = p->s;
  size_t n = p->n;
  heli_json *last = NULL;
  idx = skip_ws(p, idx);
  if (idx >= n || s[idx] != ']') {
    for (;;) {
      size_t comma;
      heli_json *val;
      if (scan_value(p, idx, &idx, &val) != 0) return -1;
      append(arr, &last, val);
      idx = skip_ws(p, idx);
      if (idx < n && s[idx] == ']') break;
      if (idx >= n || s[idx] != ',') return fail(p, idx, "Expecting ',' delimiter");
      comma = idx;
      idx = skip_ws(p, idx + 1);
      if (idx < n && s[idx] == ']') return fail(p, comma, "Illegal trailing comma before end of array");
    }
  }
  *next = idx + 1;
  return 0;
}

static int word_at(const parser *p, size_t idx, const char *w) {
  size_t len = strlen(w);
  return p->n - idx >= len && memcmp(p->s + idx, w, len) == 0;
}

static int scan_value(parser *p, size_t idx, size_t *next, heli_json **out) {
  const unsigned char *s = p->s;
  heli_json *j;
  int rc;
  *out = NULL;
  if (idx >= p->n) return fail(p, idx, "Expecting value");
  switch (s[idx]) {
    case '"':
      if (!(j = new_node(p, HELI_JSON_STRING))) return -1;
      *out = j;
      return scan_string(p, idx + 1, next, &j->str, &j->len);
    case '{':
    case '[':
      if (p->depth >= HELI_JSON_MAX_DEPTH)
        return fail(p, idx, "Nested deeper than " HELI_STR(HELI_JSON_MAX_DEPTH) " levels");
      if (!(j = new_node(p, s[idx] == '{' ? HELI_JSON_OBJECT : HELI_JSON_ARRAY))) return -1;
      *out = j;
      ++p->depth;
      rc = s[idx] == '{' ? parse_object(p, idx + 1, next, j) : parse_array(p, idx + 1, next, j);
      --p->depth;
      return rc;
    case 'n':
    case 't':
    case 'f': {
      static const char *const words[] = {"null", "true", "false"};
      static const heli_json_type types[] = {HELI_JSON_NULL, HELI_JSON_TRUE, HELI_JSON_FALSE};
      int w = s[idx] == 'n' ? 0 : s[idx] == 't' ? 1 : 2;
      if (!word_at(p, idx, words[w])) break;
      if (!(j = new_node(p, types[w]))) return -1;
      *out = j;
      *next = idx + strlen(words[w]);
      return 0;
    }
    case 'N':
    case 'I':
    case '-': {
      const char *w = s[idx] == 'N' ? "NaN" : s[idx] == 'I' ? "Infinity" : "-Infinity";
      if (!word_at(p, idx, w)) break;
      soft(p, idx, s[idx] == 'N' ? "NaN is not valid JSON"
                   : s[idx] == 'I' ? "Infinity is not valid JSON"
                                   : "-Infinity is not valid JSON");
      if (!(j = new_node(p, HELI_JSON_NUMBER))) return -1;
      j->num = NAN;
      *out = j;
      *next = idx + strlen(w);
      return 0;
    }
    default:
      break;
  }
  if (!(j = new_node(p, HELI_JSON_NUMBER))) return -1;
  *out = j;
  rc = scan_number(p, idx, next, &j->num);
  if (rc == 1) return fail(p, idx, "Expecting value");
  return rc;
}

/* ---- public -------------------------------------------------------------------- */

int heli_json_utf8_ok(const char *text, size_t n) {
  const unsigned char *s = (const unsigned char *)text;
  size_t i = 0;
  while (i < n) {
    unsigned c = s[i];
    size_t len, k;
    unsigned long cp;
    if (c < 0x80) {
      ++i;
      continue;
    }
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
      return 0;
    }
    if (n - i < len) return 0;
    for (k = 1; k < len; ++k) {
      if ((s[i + k] & 0xC0) != 0x80) return 0;
      cp = (cp << 6) | (s[i + k] & 0x3F);
    }
    if ((len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000) || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
      return 0;
    i += len;
  }
  return 1;
}

void heli_json_free(heli_json_doc *doc) {
  block *b;
  if (!doc) return;
  b = doc->blocks;
  while (b) {
    block *prev = b->prev;
    free(b);
    b = prev;
  }
  free(doc->pool);
  free(doc);
}

const heli_json *heli_json_root(const heli_json_doc *doc) { return doc ? doc->root : NULL; }

int heli_json_parse(const char *text, size_t n, heli_json_doc **doc, size_t *pos, const char **why) {
  parser p;
  size_t idx;
  int rc;
  *doc = NULL;
  *pos = 0;
  *why = NULL;
  memset(&p, 0, sizeof p);
  p.s = (const unsigned char *)text;
  p.n = n;
  p.doc = (heli_json_doc *)calloc(1, sizeof *p.doc);
  if (!p.doc) return -2;
  p.doc->pool = (char *)malloc(n + 1);
  if (!p.doc->pool) {
    heli_json_free(p.doc);
    return -2;
  }
  if (n >= 3 && p.s[0] == 0xEF && p.s[1] == 0xBB && p.s[2] == 0xBF) {
    rc = fail(&p, 0, "Unexpected UTF-8 BOM");
  } else {
    rc = scan_value(&p, skip_ws(&p, 0), &idx, &p.doc->root);
    if (rc == 0) {
      idx = skip_ws(&p, idx);
      if (idx != n) rc = fail(&p, idx, "Extra data");
    }
  }
  if (p.oom) {
    heli_json_free(p.doc);
    return -2;
  }
  if (rc == 0 && p.soft_why) rc = fail(&p, p.soft_pos, p.soft_why);
  if (rc != 0) {
    *pos = p.pos;
    *why = p.why;
    heli_json_free(p.doc);
    return -1;
  }
  *doc = p.doc;
  return 0;
}

void heli_json_line_col(const char *text, size_t off, long *line, long *col) {
  const unsigned char *s = (const unsigned char *)text;
  size_t i;
  *line = 1;
  *col = 1;
  for (i = 0; i < off; ++i) {
    if (s[i] == '\r' || (s[i] == '\n' && !(i > 0 && s[i - 1] == '\r'))) {
      ++*line;
      *col = 1;
    } else if (s[i] == '\n') {
      /* the \n of \r\n: the line already ended at the \r */
    } else if ((s[i] & 0xC0) != 0x80) {
      ++*col;
    }
  }
}
