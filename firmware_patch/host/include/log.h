/*
 * Host stand-in for the firmware's log.h: LOG_* macros build a table per group
 * (hgdo_host_log_table_<group>()) that the Python harness reads like a log block would.
 */
#ifndef HGDO_HOST_LOG_H
#define HGDO_HOST_LOG_H

#include <stdint.h>

#define LOG_UINT8 1
#define LOG_UINT16 2
#define LOG_UINT32 3
#define LOG_INT8 4
#define LOG_INT16 5
#define LOG_INT32 6
#define LOG_FLOAT 7
#define LOG_FP16 8

/* HGDO_FW_CDEF_BEGIN */
typedef struct hgdo_host_log_s {
    const char *group;
    const char *name;
    uint16_t type;              /* LOG_* */
    const void *address;
} hgdo_host_log_t;
/* HGDO_FW_CDEF_END */

#define LOG_GROUP_START(G) static const hgdo_host_log_t hgdo_host_logs_##G[] = {{#G, 0, 0, 0},
#define LOG_ADD(T, N, A) {0, #N, (uint16_t)(T), (const void *)(A)},
#define LOG_ADD_CORE(T, N, A) LOG_ADD(T, N, A)
#define LOG_GROUP_STOP(G)                                                                      \
    {0, 0, 0xFFFF, 0}};                                                                        \
    const hgdo_host_log_t *hgdo_host_log_table_##G(void);                                      \
    const hgdo_host_log_t *hgdo_host_log_table_##G(void) { return hgdo_host_logs_##G; }

#endif
