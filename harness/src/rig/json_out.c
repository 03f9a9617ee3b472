/* JSON output through cJSON (heli_json_out.h). */
#define _POSIX_C_SOURCE 200809L
#include "heli_json_out.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "common.h"

static cJSON *number(double x) {
  char buf[40];
  if (!isfinite(x)) return cJSON_CreateNull(); /* documented: non-finite -> null */
  heli_fmt_repr(buf, sizeof buf, x);
  return cJSON_CreateRaw(buf); /* the exact shortest text; valid JSON for every finite x */
}

static int add(cJSON *obj, const char *name, cJSON *item) {
  if (!item) return -1;
  if (!cJSON_AddItemToObject(obj, name, item)) {
    cJSON_Delete(item);
    return -1;
  }
  return 0;
}

int heli_json_add_number(cJSON *obj, const char *name, double x) { return add(obj, name, number(x)); }

int heli_json_add_int(cJSON *obj, const char *name, long v) { return add(obj, name, cJSON_CreateNumber((double)v)); }

int heli_json_add_numbers(cJSON *obj, const char *name, const double *x, int n) {
  cJSON *a = cJSON_CreateArray();
  int i;
  if (!a) return -1;
  for (i = 0; i < n; ++i) {
    cJSON *e = number(x[i]);
    if (!e || !cJSON_AddItemToArray(a, e)) {
      cJSON_Delete(e);
      cJSON_Delete(a);
      return -1;
    }
  }
  return add(obj, name, a);
}

int heli_json_add_string(cJSON *obj, const char *name, const char *s) {
  return add(obj, name, s ? cJSON_CreateString(s) : cJSON_CreateNull());
}

static int write_fd_all(int fd, const char *p, size_t n) {
  while (n > 0) {
    ssize_t w = write(fd, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return w < 0 ? errno : EIO;
    p += w;
    n -= (size_t)w;
  }
  return 0;
}

int heli_json_write_file(const char *path, const cJSON *obj, char *err, size_t errlen) {
  static char text[1 << 16]; /* static: printing allocates nothing */
  char tmp[4096];
  size_t n;
  int fd, e;
  if (!cJSON_PrintPreallocated((cJSON *)obj, text, (int)sizeof text - 1, 1)) {
    snprintf(err, errlen, "%s: the JSON text does not fit %zu bytes", path, sizeof text);
    return -1;
  }
  n = strlen(text);
  text[n++] = '\n';
  if (snprintf(tmp, sizeof tmp, "%s.tmp", path) >= (int)sizeof tmp) {
    snprintf(err, errlen, "%s: path too long", path);
    return -1;
  }
  fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC, 0666);
  if (fd < 0) {
    snprintf(err, errlen, "cannot write %s: %s", tmp, strerror(errno));
    return -1;
  }
  e = write_fd_all(fd, text, n);
  if (close(fd) != 0 && e == 0) e = errno ? errno : EIO;
  if (e == 0 && rename(tmp, path) != 0) e = errno ? errno : EIO;
  if (e != 0) {
    snprintf(err, errlen, "cannot write %s: %s", path, strerror(e));
    unlink(tmp);
    return -1;
  }
  return 0;
}
