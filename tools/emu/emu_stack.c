/* emu_stack.c - the stack measurement of the emulated images (emu_stack.h). */
#include "emu_stack.h"

enum { EMU_PAINT = 0xC5C5C5C5u, EMU_PAINT_BYTES = 8192 };

extern uint32_t __stack_limit[];
static uint32_t *paint_base;

__attribute__((noinline)) void emu_paint_stack(void)
{
    uint32_t *limit = (uint32_t *)(emu_current_sp() - 64u);
    paint_base = limit - EMU_PAINT_BYTES / 4;
    if (paint_base < __stack_limit) {
        paint_base = __stack_limit;
    }
    for (volatile uint32_t *p = paint_base; (uint32_t *)p < limit; p++) {
        *p = EMU_PAINT;
    }
}

uint32_t emu_deepest_written(void)
{
    const volatile uint32_t *p = paint_base;
    while (*p == EMU_PAINT) {
        p++;
    }
    return (uint32_t)p;
}
