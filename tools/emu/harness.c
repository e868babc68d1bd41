/*
 * harness.c - main of the emulated Cortex-M4 image: runs hgdo_step over an input stream that
 * the emulator driver (tools/emu/emulate.py) placed in memory, exactly as the firmware adapter
 * calls it (one call per 1 kHz tick, stabilizerStep = first_tick + i), and measures the stack
 * the step used by painting the free stack before the first tick.
 *
 * The driver writes emu_mailbox (params, stream address, tick count) before reset and reads the
 * results from it after emu_exit. It counts the instructions of each call from the entry of
 * hgdo_step to the instruction after its call site in emu_run_ticks (a return address it finds
 * by disassembling the image), so nothing of this harness is counted.
 */
#include <stdint.h>
#include <string.h>

#include "hgdo.h"

#include "emu_stack.h"


typedef struct {
    uint32_t magic;               /* EMU_MAGIC, written by the driver */
    uint32_t mode;                /* EMU_MODE_* */
    uint32_t n_ticks;             /* ticks to run, or the loop count of the calibration */
    uint32_t first_tick;          /* stabilizerStep of record 0 */
    uint32_t meas_addr;           /* hgdo_measurement_t[n_ticks] */
    uint32_t sp_addr;             /* hgdo_setpoint_t[n_ticks] */
    uint32_t out_addr;            /* hgdo_output_t[n_ticks] written back, or 0 */
    hgdo_params_t params;
    /* results */
    int32_t init_status;
    uint32_t failures;            /* ticks whose status was not HGDO_OK */
    uint32_t stack_max_bytes;     /* deepest stack below the SP at the call of hgdo_step */
    uint32_t known_loop_result;
    uint32_t sizes[4];            /* sizeof params, measurement, setpoint, output here */
    uint32_t done;
} emu_mailbox_t;

/* at the start of SRAM, defined by link.ld (in no section: the start-up code leaves it) */
extern volatile emu_mailbox_t emu_mailbox;
_Static_assert(sizeof(emu_mailbox_t) <= 1024, "the mailbox is 1 KiB in link.ld");


static hgdo_controller_t controller;
static hgdo_output_t output;

__attribute__((noinline)) static void emu_run_ticks(volatile emu_mailbox_t *mb)
{
    const hgdo_measurement_t *m = (const hgdo_measurement_t *)mb->meas_addr;
    const hgdo_setpoint_t *sp = (const hgdo_setpoint_t *)mb->sp_addr;
    hgdo_output_t *outs = (hgdo_output_t *)mb->out_addr;
    uint32_t failures = 0u;
    uint32_t sp_at_call = emu_current_sp();
    emu_paint_stack();
    for (uint32_t i = 0; i < mb->n_ticks; i++) {
        if (hgdo_step(&controller, &m[i], &sp[i], mb->first_tick + i, &output) != HGDO_OK) {
            failures++;
        }
        if (outs != 0) {
            outs[i] = output;
        }
    }
    mb->failures = failures;
    mb->stack_max_bytes = sp_at_call - emu_deepest_written();
}

int main(void)
{
    volatile emu_mailbox_t *mb = &emu_mailbox;
    mb->sizes[0] = sizeof(hgdo_params_t);
    mb->sizes[1] = sizeof(hgdo_measurement_t);
    mb->sizes[2] = sizeof(hgdo_setpoint_t);
    mb->sizes[3] = sizeof(hgdo_output_t);
    if (mb->magic != EMU_MAGIC) {
        return 1;
    }
    if (mb->mode == EMU_MODE_KNOWN_LOOP) {
        mb->known_loop_result = emu_known_loop(mb->n_ticks);
    } else {
        hgdo_params_t p;
        memcpy(&p, (const void *)&mb->params, sizeof p);
        mb->init_status = hgdo_init(&controller, &p);
        memset(&output, 0, sizeof output);
        if (mb->init_status == HGDO_OK) {
            emu_run_ticks(mb);
        }
    }
    mb->done = 1u;
    return 0;
}
