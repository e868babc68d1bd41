/*
 * emu_stack.h - what the harnesses of the emulated images share (tools/emu/README.md): the
 * mailbox constants, the calibration loop of startup.S, and the stack measurement (paint the
 * free stack before the first tick, then find the deepest word written).
 */
#ifndef HGDO_EMU_STACK_H
#define HGDO_EMU_STACK_H

#include <stdint.h>

enum { EMU_MAGIC = 0x48474430u };
enum { EMU_MODE_TICKS = 0, EMU_MODE_KNOWN_LOOP = 1 };

/* startup.S: a loop of 7 n + 3 instructions (the counting check) */
uint32_t emu_known_loop(uint32_t n);

static inline uint32_t emu_current_sp(void)
{
    uint32_t sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    return sp;
}

/* Fills the 8 KiB below the caller's frame (the firmware's stabilizer task has an 1800-byte
   stack; QEMU runs keep their input stream in SRAM below it) with a pattern, keeping a 64-byte
   guard. Call it from the function that then calls the measured code. */
void emu_paint_stack(void);

/* The lowest address written since emu_paint_stack(). */
uint32_t emu_deepest_written(void);

#endif
