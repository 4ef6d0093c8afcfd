/*
 * Linux target: clock, ISR masking, configuration and weights files, and the CAN
 * transmit hook. Without a bus (hal_linux_can_set_sender not called) frames
 * go to an in-memory outbox that tests read with hal_linux_can_take().
 */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "hal/hal.h"
#include "hal_linux.h"

uint32_t hal_millis(void)
{
    static struct timespec t0;
    static int have_t0;
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    if (!have_t0) {
        t0 = t;
        have_t0 = 1;
    }
    return (uint32_t)((t.tv_sec - t0.tv_sec) * 1000 + (t.tv_nsec - t0.tv_nsec) / 1000000);
}

/* The "sample interrupt" is the timer thread: masking it is a mutex the
 * timer thread takes around each ISR call. */
static pthread_mutex_t isr_mutex = PTHREAD_MUTEX_INITIALIZER;
void hal_isr_lock(void) { pthread_mutex_lock(&isr_mutex); }
void hal_isr_unlock(void) { pthread_mutex_unlock(&isr_mutex); }

/* ---- configuration and weights files ---- */

/* What may be replaced at `path`: nothing yet (0), or a writable regular
 * file (0). A symbolic link, a device, a FIFO, a directory, a read-only
 * file are never replaced: -1 (errno ELOOP for a link, EINVAL for the
 * others that are not regular files, EACCES for a read-only file). */
static int replaceable(const char *path)
{
    struct stat st;
    if (lstat(path, &st) != 0) return errno == ENOENT ? 0 : -1;
    if (S_ISLNK(st.st_mode)) {
        errno = ELOOP;
        return -1;
    }
    if (!S_ISREG(st.st_mode)) {
        errno = EINVAL;
        return -1;
    }
    if ((st.st_mode & 0222) == 0 || access(path, W_OK) != 0) {
        errno = EACCES;
        return -1;
    }
    return 0;
}

/* Write `len` bytes to `path` atomically: a temporary file beside it,
 * fsync, rename over the old one, fsync of the directory (so the rename
 * itself survives a power cut). A crash at any point leaves the old file
 * or the new one, never a mix. Only a regular, writable file is replaced
 * (replaceable()); the temporary is a new file of its own (a stale one, a
 * regular file or a link, is removed first; anything else there fails the
 * write). 0, or -1 (the old file is untouched). */
static int atomic_write(const char *path, const void *data, uint32_t len)
{
    char tmp[PATH_MAX + 8];
    if ((size_t)snprintf(tmp, sizeof tmp, "%s.tmp", path) >= sizeof tmp) {
        errno = ENAMETOOLONG;
        return -1;
    }
    if (replaceable(path) != 0) return -1;
    struct stat st;
    if (lstat(tmp, &st) == 0 && (S_ISREG(st.st_mode) || S_ISLNK(st.st_mode))) (void)unlink(tmp);
    const int fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0) return -1;
    FILE *f = fdopen(fd, "wb");
    if (f == NULL) {
        close(fd);
        unlink(tmp);
        return -1;
    }
    int ok = fwrite(data, 1, len, f) == len;
    ok = fflush(f) == 0 && ok;
    ok = fsync(fileno(f)) == 0 && ok;
    if (fclose(f) != 0 || !ok || replaceable(path) != 0 || rename(tmp, path) != 0) {
        const int e = errno;
        unlink(tmp);
        errno = e;
        return -1;
    }
    char dir[PATH_MAX];
    (void)snprintf(dir, sizeof dir, "%s", path); /* fits: set_path keeps paths < PATH_MAX */
    char *slash = strrchr(dir, '/');
    if (slash == NULL) (void)snprintf(dir, sizeof dir, ".");
    else if (slash == dir) slash[1] = '\0';
    else *slash = '\0';
    const int dfd = open(dir, O_RDONLY | O_DIRECTORY);
    if (dfd >= 0) {
        (void)fsync(dfd); /* best effort: the data is in place either way */
        close(dfd);
    }
    return 0;
}

/* A path as given, or none: one that does not fit (PATH_MAX, which the
 * system refuses too) is not cut to another file's name; it is no file,
 * every use of it fails. */
static void set_path(char *dst, size_t cap, const char *path)
{
    if (path == NULL || strlen(path) >= cap) dst[0] = '\0';
    else memcpy(dst, path, strlen(path) + 1u);
}

static char config_path[PATH_MAX];

void hal_linux_config_path(const char *path) { set_path(config_path, sizeof config_path, path); }

/* Written at once, atomically: the answer waits for the next hal_config_poll. */
static int save_result = -2; /* -2: no save started */

int hal_config_save_start(const void *data, uint32_t len)
{
    if (config_path[0] == '\0' || save_result != -2) return -1;
    save_result = atomic_write(config_path, data, len);
    return 0;
}

int hal_config_poll(void)
{
    const int r = save_result == -2 ? -1 : save_result;
    save_result = -2;
    return r;
}

/* Exactly `len` bytes, as the board's store (hal/stm32f4/flash.c): a file
 * shorter or longer is another layout, refused. */
int hal_config_load(void *data, uint32_t len)
{
    if (config_path[0] == '\0') return -1;
    FILE *f = fopen(config_path, "rb");
    if (f == NULL) return -1;
    const int ok = fread(data, 1, len, f) == len && fgetc(f) == EOF && !ferror(f);
    (void)fclose(f);
    return ok ? 0 : -1;
}

/* The weights image: its own file, the same atomic write. The capacity
 * covers any window the estimators allow (K <= 2^16). */
#define WEIGHTS_CAPACITY (128u + 12u * 65536u)
static char weights_path[PATH_MAX];
static uint32_t weights_buf[WEIGHTS_CAPACITY / 4u];
static int weights_result = -2; /* -2: no save started */

void hal_linux_weights_path(const char *path) { set_path(weights_path, sizeof weights_path, path); }

uint32_t hal_weights_capacity(void) { return weights_path[0] == '\0' ? 0u : WEIGHTS_CAPACITY; }

void *hal_weights_buffer(void) { return weights_path[0] == '\0' ? NULL : weights_buf; }

int hal_weights_save_start(const void *data, uint32_t len)
{
    if (weights_path[0] == '\0' || weights_result != -2 || len > WEIGHTS_CAPACITY) return -1;
    weights_result = atomic_write(weights_path, data, len);
    return 0;
}

int hal_weights_poll(void)
{
    const int r = weights_result == -2 ? -1 : weights_result;
    weights_result = -2;
    return r;
}

int32_t hal_weights_load(void *data, uint32_t cap)
{
    if (weights_path[0] == '\0' || weights_result != -2) return -1;
    FILE *f = fopen(weights_path, "rb");
    if (f == NULL) return -1;
    const size_t n = fread(data, 1, cap, f);
    const int more = fgetc(f) != EOF; /* longer than cap: refused */
    const int err = ferror(f);
    (void)fclose(f);
    return more || err || n > (size_t)INT32_MAX ? -1 : (int32_t)n;
}

/* ---- counters, reset cause ---- */
static double period_ns;

void hal_linux_set_period(double period_s) { period_ns = period_s * 1e9; }

void hal_counters_get(hal_counters *out)
{
    *out = (hal_counters){0};
    hal_linux_sensor_counters(out, period_ns);
    hal_linux_can_counters(out);
}

void hal_reset_info_get(hal_reset_info *out) { *out = (hal_reset_info){.cause = HAL_RESET_POWER_ON}; }

/* No unique ID here: the simulator's fixed one, "PLUMB-SIM" (hal.h). */
void hal_device_uid(uint32_t uid[3])
{
    uid[0] = 0x4D554C50u;
    uid[1] = 0x49532D42u;
    uid[2] = 0x0000004Du;
}

/* ---- CAN transmit ---- */
static int (*sender)(const hal_can_frame *);
#define OUTBOX 256u
static hal_can_frame outbox[OUTBOX];
static unsigned out_head, out_tail;

void hal_linux_can_set_sender(int (*send)(const hal_can_frame *)) { sender = send; }

int hal_can_set_filter(const uint32_t *ids, unsigned n) { return hal_linux_can_set_filter(ids, n); }

int hal_can_send(const hal_can_frame *f)
{
    if (sender != NULL) return sender(f);
    if (out_head - out_tail >= OUTBOX) return -1;
    outbox[out_head++ % OUTBOX] = *f;
    return 0;
}

int hal_linux_can_take(hal_can_frame *f)
{
    if (out_head == out_tail) return 0;
    *f = outbox[out_tail++ % OUTBOX];
    return 1;
}
