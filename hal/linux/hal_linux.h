/* Linux-target extras, for host_sim only (the application never includes it). */
#ifndef PLUMB_HAL_LINUX_H
#define PLUMB_HAL_LINUX_H

#include "hal/hal.h"

/** Run the sample handler for `s` now, as the sample ISR (offline, lock-step). */
void hal_linux_sensor_deliver(const hal_sample *s);
/** Put a sample in the sensor mailbox (one slot; newest wins, the older
 *  counted missed) for the next hal_linux_sensor_tick. */
void hal_linux_sensor_inject(const hal_sample *s);
/** One timer tick / data-ready edge: the mailbox's sample through the
 *  handler, or a late period counted. */
void hal_linux_sensor_tick(void);
/** hal_sensor_feed delivers at once (1) or through the mailbox (0, default). */
void hal_linux_sensor_lockstep(int on);
/** The sensor's part of hal_counters (ISR load against `period_ns`). */
void hal_linux_sensor_counters(hal_counters *c, double period_ns);
/** The sample period hal_counters_get reports the ISR load against. */
void hal_linux_set_period(double period_s);
/** How many times the ISR-busy line went high. */
unsigned long hal_linux_isr_busy_count(void);
/** Called with 1/0 around each ISR (the GPIO busy line), or NULL. */
void hal_linux_isr_busy_hook(void (*hook)(int on));

/** File for SAVE_CONFIG / LOAD_CONFIG ("" or NULL: none, commands fail). */
void hal_linux_config_path(const char *path);
/** File for the trained weights image (hal_weights_*; "" or NULL: none,
 *  capacity 0). Written atomically (temporary file, fsync, rename, fsync of
 *  the directory); read at boot by the node. */
void hal_linux_weights_path(const char *path);
/** Where hal_can_send goes (the SocketCAN writer); NULL: the test outbox. */
void hal_linux_can_set_sender(int (*send)(const hal_can_frame *));
/** Next frame from the test outbox: 1, or 0 when empty. */
int hal_linux_can_take(hal_can_frame *f);

#include <stddef.h>

/* Error classes reported by hal_linux_can_recv (linux/can/error.h bits, plus
 * this one for error-passive controller states). */
#define HAL_CAN_ERR_PASSIVE 0x80000000u

/**
 * Open SocketCAN interface `ifname`: raw socket, kernel filters for the
 * `ids` (exact 11-bit matches, at most 8), error frames on, non-blocking;
 * hal_can_send then writes to it. Returns the file descriptor (for poll),
 * or -1 with a message in err (interface missing, down, no CAN support).
 */
int hal_linux_can_open(const char *ifname, const uint32_t *ids, unsigned nids, char *err,
                       size_t errlen);
/** Next received frame: 1 (error frames: *error_class != 0, also counted
 *  for hal_counters), 0 when the socket is empty or the link is down,
 *  HAL_LINUX_CAN_DOWN when the interface has just gone down or away (the
 *  node keeps running; hal_counters' can_down is set until
 *  hal_linux_can_retry brings it back), -1 on another socket error. */
int hal_linux_can_recv(hal_can_frame *f, uint32_t *error_class);
#define HAL_LINUX_CAN_DOWN 2
/** 1 from a HAL_LINUX_CAN_DOWN until the link is back. */
int hal_linux_can_link_down(void);
/** How many times the link went down since the start. */
uint32_t hal_linux_can_link_downs(void);
/** While the link is down: reopen the interface by name (it may have been
 *  removed and created again); 1 when it is up and a new socket is open
 *  (hal_linux_can_fd changes), 0 while it is still down. Never blocks;
 *  call it every 100 ms or so. 1 when the link is not down. */
int hal_linux_can_retry(void);
/** hal_can_set_filter: the socket's CAN_RAW_FILTER (and the list a reopen
 *  uses); without a socket only the list. 0, or -1 (n > 8, setsockopt failed). */
int hal_linux_can_set_filter(const uint32_t *ids, unsigned n);
/** The socket to poll (changes when hal_linux_can_retry reopens it). */
int hal_linux_can_fd(void);
/** Transmit failures other than a full queue (the interface went away...). */
unsigned long hal_linux_can_tx_errors(void);
/** The CAN part of hal_counters (error frames seen, state flags). */
void hal_linux_can_counters(hal_counters *c);
void hal_linux_can_close(void);

/**
 * GPIO through libgpiod: chip by name, path, label or number; each line by
 * offset or name, NULL when not used. The busy line then goes high and low
 * around every ISR; the data-ready line is requested for rising edges.
 * 0, or -1 with a message.
 */
int hal_linux_gpio_open(const char *chip, const char *busy, const char *led, const char *drdy,
                        char *err, size_t errlen);
void hal_linux_gpio_led(int on);
int hal_linux_gpio_has_drdy(void);
/** Rising edges on the data-ready line: count read (>= 1), 0 on timeout, -1 on error. */
int hal_linux_gpio_drdy_wait(int timeout_ms);
/** Busy-line edges driven, and read-backs that did not match. */
void hal_linux_gpio_stats(unsigned long *rise, unsigned long *fall, unsigned long *readback_errors);
void hal_linux_gpio_close(void);

#endif
