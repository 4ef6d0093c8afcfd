/* Linux-target extras, for host_sim only (the application never includes it). */
#ifndef PLUMB_HAL_LINUX_H
#define PLUMB_HAL_LINUX_H

#include "hal/hal.h"

/** Put a sample in the sensor mailbox (one slot; newest wins). */
void hal_linux_sensor_inject(const hal_sample *s);
/** How many times the ISR-busy line went high. */
unsigned long hal_linux_isr_busy_count(void);
/** Samples overwritten in the mailbox before the ISR took them. */
unsigned long hal_linux_sensor_overwritten(void);
/** Called with 1/0 around each ISR (the GPIO busy line), or NULL. */
void hal_linux_isr_busy_hook(void (*hook)(int on));

/** File for SAVE_CONFIG / LOAD_CONFIG ("" or NULL: none, commands fail). */
void hal_linux_config_path(const char *path);
/** Where hal_can_send goes (the SocketCAN writer); NULL: the test outbox. */
void hal_linux_can_set_sender(int (*send)(const hal_can_frame *));
/** Next frame from the test outbox: 1, or 0 when empty. */
int hal_linux_can_take(hal_can_frame *f);

#endif
