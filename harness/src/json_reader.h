/*
 * Strict JSON reader for the scenario files: the grammar, the first error
 * found, its position and its reason are those of Python's json module
 * (json.loads, the C scanner of CPython's Modules/_json.c), so that
 * models/scenario.py and harness/src/scenario.c report the same problem for
 * the same text. On top of Python's grammar (shared with models/scenario.py
 * read_json):
 *
 *   - nesting deeper than HELI_JSON_MAX_DEPTH arrays/objects is an error at
 *     the bracket that opens the level too many;
 *   - a comma before a closing bracket is reported at the comma
 *     ("Illegal trailing comma before end of array/object", as Python >= 3.13);
 *   - NaN, Infinity, -Infinity, an escaped NUL (\u0000) and a lone surrogate
 *     escape are errors, reported (first in file order) only when the text has
 *     no syntax error.
 *
 * Positions are byte offsets into the text; heli_json_line_col turns one into
 * the line and character column both readers print.
 */
#ifndef HELI_JSON_READER_H
#define HELI_JSON_READER_H

#include <stddef.h>

#define HELI_JSON_MAX_DEPTH 64

typedef enum {
  HELI_JSON_NULL,
  HELI_JSON_FALSE,
  HELI_JSON_TRUE,
  HELI_JSON_NUMBER,
  HELI_JSON_STRING,
  HELI_JSON_ARRAY,
  HELI_JSON_OBJECT
} heli_json_type;

typedef struct heli_json heli_json;
struct heli_json {
  heli_json_type type;
  double num;          /* NUMBER: the literal rounded to double (strtod), +-inf on overflow */
  const char *str;     /* STRING: decoded UTF-8, NUL-terminated (never contains a NUL) */
  size_t len;          /* STRING: bytes of str */
  const char *key;     /* member of an OBJECT: its decoded name, NUL-terminated */
  size_t key_len;
  heli_json *child;    /* ARRAY/OBJECT: first element/member, in file order */
  heli_json *next;     /* next element/member of the parent */
  long count;          /* ARRAY/OBJECT: number of elements/members (duplicates included) */
};

typedef struct heli_json_doc heli_json_doc;

/* 1 when text[0..n) is UTF-8 as Python's strict decoder accepts it (no
 * overlong forms, no surrogates, nothing above U+10FFFF). */
int heli_json_utf8_ok(const char *text, size_t n);

/* Parse text[0..n) (UTF-8, checked before). Returns 0 and *doc (free with
 * heli_json_free); -1 for invalid JSON with *pos (byte offset) and *why (a
 * static reason text); -2 when out of memory. */
int heli_json_parse(const char *text, size_t n, heli_json_doc **doc, size_t *pos, const char **why);

const heli_json *heli_json_root(const heli_json_doc *doc);

void heli_json_free(heli_json_doc *doc);

/* Line and column (both from 1) of byte offset off: a line ends at "\n",
 * "\r\n" or "\r"; the column counts characters (UTF-8 sequences), not bytes. */
void heli_json_line_col(const char *text, size_t off, long *line, long *col);

#endif /* HELI_JSON_READER_H */
