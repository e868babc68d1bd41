/* Host stand-in for the DWT cycle counter: a free-running nanosecond count (wraps at 2^32). */
#ifndef HGDO_HOST_CLOCK_H
#define HGDO_HOST_CLOCK_H

#include <stdint.h>

uint32_t hgdo_host_clock_ticks(void);

#endif
