/* Declarations only, for the CI cross-compile of the adapter without a firmware checkout. */
#ifndef HGDO_STUB_FREERTOS_H
#define HGDO_STUB_FREERTOS_H
#include <stdint.h>
#define M2T(ms) ((uint32_t)(ms))
#endif
