/* Declarations only, for the CI cross-compile of the adapter without a firmware checkout. */
#ifndef HGDO_STUB_TASK_H
#define HGDO_STUB_TASK_H
#include <stdint.h>
void vTaskDelay(uint32_t ticks);
#endif
