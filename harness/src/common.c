#include "common.h"

#include "heli_api.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

int heli_first_nonfinite(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (!isfinite(v[i])) return i;
  }
  return -1;
}

const char *heli_x_slot_name(int i) { return (i >= 0 && i < HELI_NX) ? heli_names_X[i] : "?"; }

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
