/*
 * heli_rig's log (rig_internal.h): a lock-free ring filled by the loop and
 * drained every 50 ms by a low-priority writer thread into the CSV file.
 *
 * The file is written with write(2) from a static buffer of whole rows.
 * SAFETY: the first failed write (ENOSPC, EFBIG at RLIMIT_FSIZE -- SIGXFSZ is
 * ignored --, EPIPE from a FIFO whose reader left -- SIGPIPE is ignored --,
 * EIO) is reported to the loop, which makes a safe stop: the rig never runs
 * without its log. Rows are never cut mid-line when it can be helped: after a
 * short write, a regular file is truncated back to the end of its last whole
 * row (a pipe's reader is gone by then).
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "rig_internal.h"

#define RIG_RING 8192                  /* rows; power of two */
#define RIG_WRITER_PERIOD_NS 50000000L /* the writer drains every 50 ms */
#define RIG_ROW_MAX 2048               /* bytes: one formatted row at most */

_Static_assert((RIG_RING & (RIG_RING - 1)) == 0, "ring size must be a power of two");
_Static_assert(RIG_NCOL * 25 + 2 < RIG_ROW_MAX, "a row of %.17g numbers fits RIG_ROW_MAX");

static double ring[RIG_RING][RIG_NCOL]; /* static: no allocation in the loop */
static atomic_long ring_head;            /* next row to write (loop thread) */
static atomic_long ring_tail;            /* next row to drain (writer thread) */
static atomic_int writer_done;
static atomic_int writer_exited; /* set by the writer thread as its last act */
static long drop_streak;         /* rows dropped in a row by a full ring (loop thread) */
static atomic_int log_err; /* SAFETY: nonzero once a log write failed (the loop then stops) */
static long ring_dropped;
static pthread_t writer;
static int writer_started;

static int log_fd = -1;
static int log_regular; /* a regular file: a cut row can be truncated away */
static int log_created; /* rig_log_open created the file */
static off_t log_committed; /* bytes of whole rows (and the header) in the file */
static long log_rows;
static char wbuf[1 << 16]; /* whole rows waiting for write(2); static */
static size_t wbuf_used;
static long wbuf_rows;

void rig_log_reset(void) {
  atomic_store(&ring_head, 0);
  atomic_store(&ring_tail, 0);
  atomic_store(&writer_done, 0);
  atomic_store(&writer_exited, 0);
  drop_streak = 0;
  atomic_store(&log_err, 0);
  ring_dropped = 0;
  writer_started = 0;
  log_rows = 0;
  wbuf_used = 0;
  wbuf_rows = 0;
  log_committed = 0;
  memset(ring, 0, sizeof ring); /* pre-fault the static ring */
}

/* write(2) all of p[0..n); 0, or the errno of the failure (*done: bytes written). */
static int write_all(const char *p, size_t n, size_t *done) {
  *done = 0;
  while (*done < n) {
    ssize_t w = write(log_fd, p + *done, n - *done);
    if (w < 0 && errno == EINTR) continue;
    if (w < 0) return errno ? errno : EIO;
    if (w == 0) return EIO;
    *done += (size_t)w;
  }
  return 0;
}

static long count_newlines(const char *p, size_t n) {
  long c = 0;
  size_t i;
  for (i = 0; i < n; ++i) c += p[i] == '\n';
  return c;
}

/* Write the buffered rows. SAFETY: on a failure, record it and keep only whole rows. */
static void wbuf_flush(void) {
  size_t done, whole;
  int e;
  if (wbuf_used == 0) return;
  e = write_all(wbuf, wbuf_used, &done);
  if (e == 0) {
    log_committed += (off_t)wbuf_used;
    log_rows += wbuf_rows;
  } else {
    whole = done;
    while (whole > 0 && wbuf[whole - 1] != '\n') --whole; /* the end of the last whole row */
    log_rows += count_newlines(wbuf, whole);
    log_committed += (off_t)whole;
    if (log_regular && whole < done && ftruncate(log_fd, log_committed) != 0) {
      /* the cut row stays; nothing more can be done about it */
    }
    atomic_store(&log_err, e);
  }
  wbuf_used = 0;
  wbuf_rows = 0;
}

static void wbuf_add_row(const double *r) {
  size_t n = wbuf_used;
  int j;
  if (sizeof wbuf - wbuf_used < RIG_ROW_MAX) {
    wbuf_flush();
    n = 0;
    if (atomic_load(&log_err)) return;
  }
  for (j = 0; j < RIG_NCOL; ++j) {
    int w = snprintf(wbuf + n, sizeof wbuf - n, j ? ",%.17g" : "%.17g", r[j]);
    if (w > 0) n += (size_t)w;
  }
  wbuf[n++] = '\n';
  wbuf_used = n;
  wbuf_rows++;
}

static void ring_drain(void) {
  long t = atomic_load_explicit(&ring_tail, memory_order_relaxed);
  long h = atomic_load_explicit(&ring_head, memory_order_acquire);
  for (; t < h; ++t) {
    if (log_fd >= 0 && !atomic_load(&log_err)) wbuf_add_row(ring[t & (RIG_RING - 1)]);
    atomic_store_explicit(&ring_tail, t + 1, memory_order_release);
  }
  if (log_fd >= 0 && !atomic_load(&log_err)) wbuf_flush();
}

static void *writer_main(void *arg) {
  /* the period in slices, so that the end of the run is seen within one slice */
  struct timespec d = {0, RIG_WRITER_PERIOD_NS / 10};
  int i;
  (void)arg;
  while (!atomic_load(&writer_done)) {
    ring_drain();
    for (i = 0; i < 10 && !atomic_load(&writer_done); ++i) nanosleep(&d, NULL);
  }
  ring_drain();
  atomic_store(&writer_exited, 1);
  return NULL;
}

static int open_log_fd(const char *path) {
  /* O_NONBLOCK: a FIFO without a reader fails at once (ENXIO) instead of blocking the start-up */
  int flags = O_WRONLY | O_CREAT | O_NONBLOCK, fd;
  log_created = 0;
  fd = open(path, flags | O_EXCL, 0666);
  if (fd >= 0) log_created = 1;
  else if (errno == EEXIST) fd = open(path, flags | O_TRUNC, 0666);
  return fd;
}

int rig_log_open(const char *path, char *err, size_t errlen) {
  static const char header[] = HELI_CSV_HEADER RIG_EXTRA_HEADER "\n";
  struct stat st;
  size_t done;
  int e, fl;
  log_fd = open_log_fd(path);
  if (log_fd < 0) {
    e = errno;
    snprintf(err, errlen, "cannot open log %s: %s%s", path, strerror(e),
             e == ENXIO ? " (a FIFO without a reader)" : "");
    return -1;
  }
  fl = fcntl(log_fd, F_GETFL);
  if (fl >= 0) fcntl(log_fd, F_SETFL, fl & ~O_NONBLOCK); /* the writer thread may block; the loop never does */
  log_regular = fstat(log_fd, &st) == 0 && S_ISREG(st.st_mode);
  /* SAFETY: a log that cannot be written (e.g. /dev/full) stops us before any backend is opened */
  e = write_all(header, sizeof header - 1, &done);
  if (e != 0) {
    snprintf(err, errlen, "cannot write log %s: %s (nothing was started)", path, strerror(e));
    close(log_fd);
    log_fd = -1;
    rig_log_discard(path);
    return -1;
  }
  log_committed = (off_t)done;
  return 0;
}

int rig_log_start_writer(void) {
  writer_started = heli_rig_thread_create(&writer, writer_main, NULL) == 0;
  return writer_started ? 0 : -1;
}

int rig_log_push(const double row[RIG_NCOL]) {
  long h = atomic_load_explicit(&ring_head, memory_order_relaxed);
  long t = atomic_load_explicit(&ring_tail, memory_order_acquire);
  if (h - t >= RIG_RING) {
    ring_dropped++; /* never block the loop */
    /* SAFETY: a writer that stays stuck (a log reader that stopped reading) is a log fault: the loop
     * makes its safe stop instead of running on without its log */
    if (++drop_streak >= RIG_LOG_MAX_DROP_STREAK && !atomic_load(&log_err)) atomic_store(&log_err, ENOBUFS);
    return -1;
  }
  drop_streak = 0;
  memcpy(ring[h & (RIG_RING - 1)], row, sizeof ring[0]);
  atomic_store_explicit(&ring_head, h + 1, memory_order_release);
  return 0;
}

void rig_log_push_final(const double row[RIG_NCOL]) {
  int tries;
  /* outside the loop: wait for room, but not forever (a writer blocked on a stalled FIFO) */
  for (tries = 0; rig_log_push(row) != 0 && writer_started && tries < 1000; ++tries) {
    struct timespec d = {0, 1000000L};
    ring_dropped--; /* not dropped: retried */
    nanosleep(&d, NULL);
  }
}

int rig_log_errno(void) { return atomic_load(&log_err); }

void rig_log_finish(void) {
  atomic_store(&writer_done, 1);
  if (writer_started) {
    /* a writer blocked in write() on a stalled reader must not hang the exit: wait a bounded time */
    int waited;
    struct timespec d = {0, 10000000L};
    for (waited = 0; !atomic_load(&writer_exited) && waited < RIG_LOG_JOIN_MS / 10; ++waited) nanosleep(&d, NULL);
    if (atomic_load(&writer_exited)) {
      pthread_join(writer, NULL);
    } else {
      pthread_detach(writer); /* still blocked: the record is incomplete (a log fault), the exit goes on */
      if (!atomic_load(&log_err)) atomic_store(&log_err, ETIMEDOUT);
      writer_started = 0;
      return; /* the fd stays with the blocked writer; the process exit closes it */
    }
  } else {
    ring_drain();
  }
  writer_started = 0;
  if (log_fd >= 0) {
    if (close(log_fd) != 0 && !atomic_load(&log_err)) atomic_store(&log_err, errno ? errno : EIO);
    log_fd = -1;
  }
}

void rig_log_discard(const char *path) {
  if (log_created && path) unlink(path);
  log_created = 0;
}

long rig_log_rows(void) { return log_rows; }
long rig_log_dropped(void) { return ring_dropped; }
int rig_log_is_open(void) { return log_fd >= 0; }
