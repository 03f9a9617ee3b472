#include "common.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The CSV layout computed from the vector sizes must be the generated one. */
HELI_STATIC_ASSERT(HELI_CSV_NCOLS == HELI_NCSV, csv_columns_match_heli_ncsv);
HELI_STATIC_ASSERT(HELI_NX == HELI_NZ + HELI_NEST, x_is_z_then_est);

int heli_first_nonfinite(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (!isfinite(v[i])) return i;
  }
  return -1;
}

const char *heli_x_slot_name(int i) {
  /* Names of X: CSV columns HELI_CSV_COL_Z.. and HELI_CSV_COL_EST.. */
  static char names[HELI_NX][32];
  static int ready = 0;
  if (i < 0 || i >= HELI_NX) return "?";
  if (!ready) {
    const char *h = HELI_CSV_HEADER;
    int col = 0, k;
    for (k = 0; k < HELI_NX; ++k) strcpy(names[k], "?");
    while (*h) {
      const char *e = strchr(h, ',');
      size_t len = e ? (size_t)(e - h) : strlen(h);
      int slot = -1;
      if (col >= HELI_CSV_COL_Z && col < HELI_CSV_COL_Z + HELI_NZ) slot = col - HELI_CSV_COL_Z;
      if (col >= HELI_CSV_COL_EST && col < HELI_CSV_COL_EST + HELI_NEST)
        slot = HELI_NZ + col - HELI_CSV_COL_EST;
      if (slot >= 0 && len < sizeof names[0]) {
        memcpy(names[slot], h, len);
        names[slot][len] = '\0';
      }
      ++col;
      if (!e) break;
      h = e + 1;
    }
    ready = 1;
  }
  return names[i];
}

void heli_fmt_repr(char *buf, size_t len, double x) {
  /* Python's repr of a float: the shortest digits that round-trip, in fixed
   * notation for exponents -4..15 and as d.ddde+XX otherwise. */
  char e[40], digits[24], out[64];
  int p, nd = 0, ex, o = 0, i;
  const char *q;
  if (len == 0) return;
  if (isnan(x)) {
    snprintf(buf, len, "nan");
    return;
  }
  if (isinf(x)) {
    snprintf(buf, len, x > 0 ? "inf" : "-inf");
    return;
  }
  for (p = 0; p <= 16; ++p) {
    snprintf(e, sizeof e, "%.*e", p, x);
    if (strtod(e, NULL) == x) break;
  }
  q = e;
  if (*q == '-') out[o++] = *q++;
  for (; *q && *q != 'e'; ++q)
    if (*q >= '0' && *q <= '9') digits[nd++] = *q;
  while (nd > 1 && digits[nd - 1] == '0') --nd;
  digits[nd] = '\0';
  ex = atoi(q + 1);
  if (ex >= -4 && ex <= 15) {
    if (ex < 0) {
      out[o++] = '0';
      out[o++] = '.';
      for (i = 0; i < -ex - 1; ++i) out[o++] = '0';
      for (i = 0; i < nd; ++i) out[o++] = digits[i];
    } else {
      for (i = 0; i <= ex; ++i) out[o++] = i < nd ? digits[i] : '0';
      out[o++] = '.';
      if (nd > ex + 1) {
        for (i = ex + 1; i < nd; ++i) out[o++] = digits[i];
      } else {
        out[o++] = '0';
      }
    }
    out[o] = '\0';
  } else {
    out[o++] = digits[0];
    if (nd > 1) {
      out[o++] = '.';
      for (i = 1; i < nd; ++i) out[o++] = digits[i];
    }
    snprintf(out + o, sizeof out - (size_t)o, "e%c%02d", ex < 0 ? '-' : '+', ex < 0 ? -ex : ex);
  }
  snprintf(buf, len, "%s", out);
}

void heli_fprint_json_number(FILE *f, double x) {
  char buf[40];
  snprintf(buf, sizeof buf, "%.17g", x);
  if (!strpbrk(buf, ".eE")) {
    fprintf(f, "%s.0", buf);
  } else {
    fputs(buf, f);
  }
}
