/* Linux-target extras, for host_sim only (the application never includes it). */
#ifndef PLUMB_HAL_LINUX_H
#define PLUMB_HAL_LINUX_H

#include "hal/hal.h"

/** Put a sample in the sensor mailbox (one slot; newest wins). */
void hal_linux_sensor_inject(const hal_sample *s);
/** How many times the ISR-busy line went high. */
unsigned long hal_linux_isr_busy_count(void);

#endif
