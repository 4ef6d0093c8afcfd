/*
 * Linux target: GPIO lines through libgpiod (v1 API, as Debian 12 ships):
 * the ISR-busy output, the status LED output, and the optional data-ready
 * input whose rising edges run the ISR instead of the timer. Every line is
 * optional; lines are given by offset or by name.
 */
#include <errno.h>
#include <gpiod.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hal_linux.h"

static struct gpiod_chip *chip;
static struct gpiod_line *busy_line, *led_line, *drdy_line;
static unsigned long busy_rise, busy_fall, busy_readback_errors;

static struct gpiod_line *find_line(const char *spec)
{
    char *end;
    const long off = strtol(spec, &end, 10);
    if (end != spec && *end == '\0' && off >= 0) return gpiod_chip_get_line(chip, (unsigned)off);
    return gpiod_chip_find_line(chip, spec);
}

static int request(struct gpiod_line **dst, const char *spec, const char *what, int output,
                   char *err, size_t errlen)
{
    if (spec == NULL) return 0;
    struct gpiod_line *l = find_line(spec);
    if (l == NULL) {
        (void)snprintf(err, errlen, "GPIO line '%s' (%s) not found on chip %s", spec, what,
                       gpiod_chip_name(chip));
        return -1;
    }
    const int r = output ? gpiod_line_request_output(l, "plumb-hostsim", 0)
                         : gpiod_line_request_rising_edge_events(l, "plumb-hostsim");
    if (r < 0) {
        (void)snprintf(err, errlen, "cannot request GPIO line '%s' (%s) on %s: %s", spec, what,
                       gpiod_chip_name(chip), strerror(errno));
        return -1;
    }
    *dst = l;
    return 0;
}

static void busy_hook(int on)
{
    if (gpiod_line_set_value(busy_line, on ? 1 : 0) < 0) return;
    if (on)
        busy_rise++;
    else
        busy_fall++;
    /* read back what the kernel holds for the line */
    if (gpiod_line_get_value(busy_line) != (on ? 1 : 0)) busy_readback_errors++;
}

int hal_linux_gpio_open(const char *chipname, const char *busy, const char *led,
                        const char *drdy, char *err, size_t errlen)
{
    chip = gpiod_chip_open_lookup(chipname);
    if (chip == NULL) {
        (void)snprintf(err, errlen, "GPIO chip '%s' not found: %s (gpiodetect lists the chips)",
                       chipname, strerror(errno));
        return -1;
    }
    if (request(&busy_line, busy, "ISR busy", 1, err, errlen) < 0 ||
        request(&led_line, led, "status LED", 1, err, errlen) < 0 ||
        request(&drdy_line, drdy, "data ready", 0, err, errlen) < 0) {
        hal_linux_gpio_close();
        return -1;
    }
    if (busy_line != NULL) hal_linux_isr_busy_hook(busy_hook);
    return 0;
}

void hal_linux_gpio_led(int on)
{
    if (led_line != NULL) (void)gpiod_line_set_value(led_line, on ? 1 : 0);
}

int hal_linux_gpio_has_drdy(void) { return drdy_line != NULL; }

int hal_linux_gpio_drdy_wait(int timeout_ms)
{
    const struct timespec ts = {timeout_ms / 1000, (long)(timeout_ms % 1000) * 1000000L};
    const int r = gpiod_line_event_wait(drdy_line, &ts);
    if (r <= 0) return r;
    struct gpiod_line_event ev[16];
    const int n = gpiod_line_event_read_multiple(drdy_line, ev, 16);
    return n < 0 ? -1 : n;
}

void hal_linux_gpio_stats(unsigned long *rise, unsigned long *fall, unsigned long *readback_errors)
{
    *rise = busy_rise;
    *fall = busy_fall;
    *readback_errors = busy_readback_errors;
}

void hal_linux_gpio_close(void)
{
    hal_linux_isr_busy_hook(NULL);
    if (busy_line) gpiod_line_release(busy_line);
    if (led_line) gpiod_line_release(led_line);
    if (drdy_line) gpiod_line_release(drdy_line);
    busy_line = led_line = drdy_line = NULL;
    if (chip) gpiod_chip_close(chip);
    chip = NULL;
}
