/*
 * Host stand-in for the firmware's param.h: the same macro names and type codes, but each
 * group becomes a plain table (hgdo_host_param_table_<group>()) that the Python harness reads
 * to list, get and set parameters the way the param task does (write, then call the callback).
 */
#ifndef HGDO_HOST_PARAM_H
#define HGDO_HOST_PARAM_H

#include <stdint.h>

#define PARAM_INT8 0x00
#define PARAM_INT16 0x01
#define PARAM_INT32 0x02
#define PARAM_FLOAT 0x06
#define PARAM_UINT8 0x08
#define PARAM_UINT16 0x09
#define PARAM_UINT32 0x0A
#define PARAM_CORE (1 << 5)
#define PARAM_RONLY (1 << 6)
#define PARAM_PERSISTENT (1 << 8)

/* HGDO_FW_CDEF_BEGIN */
/* One entry; the first of a table names the group (name NULL), the last has type 0xFFFF. */
typedef struct hgdo_host_param_s {
    const char *group;
    const char *name;
    uint16_t type;              /* PARAM_* type code ORed with the flags */
    void *address;
    void (*callback)(void);
} hgdo_host_param_t;
/* HGDO_FW_CDEF_END */

#define HGDO_HOST_TABLE_END 0xFFFF

#define PARAM_GROUP_START(G)                                                                   \
    static const hgdo_host_param_t hgdo_host_params_##G[] = {{#G, 0, 0, 0, 0},
#define PARAM_ADD(T, N, A) {0, #N, (uint16_t)(T), (void *)(A), 0},
#define PARAM_ADD_CORE(T, N, A) PARAM_ADD((T) | PARAM_CORE, N, A)
#define PARAM_ADD_WITH_CALLBACK(T, N, A, CB) {0, #N, (uint16_t)(T), (void *)(A), (CB)},
#define PARAM_ADD_CORE_WITH_CALLBACK(T, N, A, CB) PARAM_ADD_WITH_CALLBACK((T) | PARAM_CORE, N, A, CB)
#define PARAM_GROUP_STOP(G)                                                                    \
    {0, 0, HGDO_HOST_TABLE_END, 0, 0}};                                                        \
    const hgdo_host_param_t *hgdo_host_param_table_##G(void);                                  \
    const hgdo_host_param_t *hgdo_host_param_table_##G(void) { return hgdo_host_params_##G; }

#endif
