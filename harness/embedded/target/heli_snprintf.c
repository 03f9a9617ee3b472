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
  size_t n, len;
} out_t;

static void emit(out_t *o, char c) {
  if (o->n != 0u && o->len + 1u < o->n) o->buf[o->len] = c;
  o->len++;
}

static void emit_u(out_t *o, unsigned long long v, int neg) {
  char tmp[24];
  int k = 0;
  if (neg) emit(o, '-');
  do {
    tmp[k++] = (char)('0' + (int)(v % 10u));
    v /= 10u;
  } while (v != 0u);
  while (k > 0) emit(o, tmp[--k]);
}

static void emit_signed(out_t *o, long long v) {
  /* the magnitude of LLONG_MIN in unsigned arithmetic */
  if (v < 0) emit_u(o, 0u - (unsigned long long)v, 1);
  else emit_u(o, (unsigned long long)v, 0);
}

int __wrap_snprintf(char *buf, size_t n, const char *fmt, ...) {
  out_t o;
  va_list ap;
  o.buf = buf;
  o.n = n;
  o.len = 0u;
  va_start(ap, fmt);
  while (*fmt != '\0') {
    int longs = 0;
    if (*fmt != '%') {
      emit(&o, *fmt++);
      continue;
    }
    ++fmt;
    while (*fmt == 'l') {
      ++longs;
      ++fmt;
    }
    switch (*fmt) {
      case 's': {
        const char *s = va_arg(ap, const char *);
        if (!s) s = "(null)";
        while (*s != '\0') emit(&o, *s++);
        break;
      }
      case 'c': emit(&o, (char)va_arg(ap, int)); break;
      case 'd':
      case 'i':
        emit_signed(&o, longs >= 2 ? va_arg(ap, long long) : longs == 1 ? (long long)va_arg(ap, long)
                                                                          : (long long)va_arg(ap, int));
        break;
      case 'u':
        emit_u(&o, longs >= 2 ? va_arg(ap, unsigned long long) : longs == 1 ? (unsigned long long)va_arg(ap, unsigned long)
                                                                              : (unsigned long long)va_arg(ap, unsigned),
               0);
        break;
      case '%': emit(&o, '%'); break;
      case '\0': --fmt; break;
      default: emit(&o, '?'); break; /* unsupported conversion: its argument is not consumed */
    }
    ++fmt;
  }
  va_end(ap);
  if (n != 0u) buf[o.len < n ? o.len : n - 1u] = '\0';
  return (int)o.len;
}
