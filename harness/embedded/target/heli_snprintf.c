/*
 * snprintf for the target image, without heap: the image links with
 * -Wl,--wrap=snprintf, so every snprintf call in it (the generated layout
 * check heli_api_f32_layout_check formats its message with one) lands here
 * instead of newlib's, whose vfprintf allocates (_malloc_r -> _sbrk, absent:
 * the link would fail). Conversions: %s %c %d %i %u %ld %lu %lld %llu %%;
 * any other (floating point included) is written as '?'. The result is always
 * NUL-terminated within n bytes; the return value is the length the whole
 * text would have had, as C99 snprintf's.
 */
#include <stdarg.h>
#include <stddef.h>

int __wrap_snprintf(char *buf, size_t n, const char *fmt, ...);

typedef struct {
  char *buf;
  size_t n;
  size_t len;
} out_t;

static void emit(out_t *o, char c) {
  if ((o->n != 0u) && ((o->len + 1u) < o->n)) {
    o->buf[o->len] = c;
  }
  o->len++;
}

static void emit_u(out_t *o, unsigned long long value, int neg) {
  char tmp[24];
  int k = 0;
  unsigned long long v = value;
  if (neg != 0) {
    emit(o, '-');
  }
  do {
    tmp[k] = "0123456789"[v % 10u];
    ++k;
    v /= 10u;
  } while (v != 0u);
  while (k > 0) {
    --k;
    emit(o, tmp[k]);
  }
}

static void emit_signed(out_t *o, long long v) {
  /* the magnitude of LLONG_MIN in unsigned arithmetic */
  if (v < 0) {
    emit_u(o, 0u - (unsigned long long)v, 1);
  } else {
    emit_u(o, (unsigned long long)v, 0);
  }
}

int __wrap_snprintf(char *buf, size_t n, const char *fmt, ...) {
  out_t o;
  va_list ap;
  const char *f = fmt;
  o.buf = buf;
  o.n = n;
  o.len = 0u;
  va_start(ap, fmt);
  while (*f != '\0') {
    int longs = 0;
    if (*f != '%') {
      emit(&o, *f);
      ++f;
      continue;
    }
    ++f;
    while (*f == 'l') {
      ++longs;
      ++f;
    }
    switch (*f) {
      case 's': {
        const char *s = va_arg(ap, const char *);
        if (s == NULL) {
          s = "(null)";
        }
        while (*s != '\0') {
          emit(&o, *s);
          ++s;
        }
        break;
      }
      case 'c':
        emit(&o, (char)va_arg(ap, int));
        break;
      case 'd':
      case 'i':
        if (longs >= 2) {
          emit_signed(&o, va_arg(ap, long long));
        } else if (longs == 1) {
          emit_signed(&o, (long long)va_arg(ap, long));
        } else {
          emit_signed(&o, (long long)va_arg(ap, int));
        }
        break;
      case 'u':
        if (longs >= 2) {
          emit_u(&o, va_arg(ap, unsigned long long), 0);
        } else if (longs == 1) {
          emit_u(&o, (unsigned long long)va_arg(ap, unsigned long), 0);
        } else {
          emit_u(&o, (unsigned long long)va_arg(ap, unsigned), 0);
        }
        break;
      case '%':
        emit(&o, '%');
        break;
      case '\0':
        --f; /* a lone '%' at the end */
        break;
      default:
        emit(&o, '?'); /* unsupported conversion: its argument is not consumed */
        break;
    }
    ++f;
  }
  va_end(ap);
  if (n != 0u) {
    buf[(o.len < n) ? o.len : (n - 1u)] = '\0';
  }
  return (int)o.len;
}
