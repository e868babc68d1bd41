/* Host build only: the adapter's cycle-count logs read nanoseconds here (not CPU cycles). */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "hgdo_host_clock.h"

uint32_t hgdo_host_clock_ticks(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint32_t)((uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec);
}
