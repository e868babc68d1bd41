/*
 * firmware_stubs.c - the few firmware functions the emulated controller images reference
 * outside the code being measured (tools/emu/README.md). None runs inside a counted tick except
 * powerDistributionGetMaxThrust, which the stock Lee controller calls every attitude tick (as on
 * the vehicle: the firmware's version is a one-line product of the same two constants).
 */
#include <stdint.h>

#ifdef EMU_HGDO_ADAPTER
void vTaskDelay(uint32_t ticks);

/* appMain of the adapter's app layer waits in vTaskDelay; the harness never calls it. */
void vTaskDelay(uint32_t ticks)
{
    (void)ticks;
}
#else
#include "platform_defaults.h"

float powerDistributionGetMaxThrust(void);

/* Four motors at THRUST_MAX (N), the quadrotor power distribution's figure. */
float powerDistributionGetMaxThrust(void)
{
    return 4.0f * THRUST_MAX;
}
#endif
