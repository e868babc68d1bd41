/*
 * startup.S - bare-metal start of the emulated Cortex-M4 image (tools/emu/README.md).
 *
 * Vector table (initial SP, reset), a reset handler that enables the FPU before any float
 * code (CPACR CP10/CP11 full access, ARMv7-M ARM B3.2.20), copies .data, zeroes .bss and calls
 * main; emu_exit ends the run with a semihosting SYS_EXIT (QEMU), and is the address the
 * unicorn driver stops at. emu_known_loop is the instruction-count calibration: its count is
 * known by construction (see the comment there).
 */
    .syntax unified
    .cpu cortex-m4
    .fpu fpv4-sp-d16
    .thumb

    .section .vectors, "a"
    .align 2
    .global emu_vectors
emu_vectors:
    .word __stack_top
    .word emu_reset + 1
    .rept 14
    .word emu_fault + 1
    .endr

    .text
    .thumb_func
    .global emu_reset
    .type emu_reset, %function
emu_reset:
    ldr r0, =0xE000ED88         /* CPACR */
    ldr r1, [r0]
    orr r1, r1, #(0xF << 20)    /* CP10, CP11: full access */
    str r1, [r0]
    dsb
    isb
    ldr r0, =__data_load        /* copy .data */
    ldr r1, =__data_start
    ldr r2, =__data_end
1:  cmp r1, r2
    bhs 2f
    ldr r3, [r0], #4
    str r3, [r1], #4
    b 1b
2:  ldr r1, =__bss_start        /* zero .bss */
    ldr r2, =__bss_end
    movs r3, #0
3:  cmp r1, r2
    bhs 4f
    str r3, [r1], #4
    b 3b
4:  bl main
    b emu_exit
    .size emu_reset, . - emu_reset

    .thumb_func
    .global emu_exit
    .type emu_exit, %function
emu_exit:
    movs r0, #0x18              /* SYS_EXIT */
    ldr r1, =0x20026            /* ADP_Stopped_ApplicationExit */
    bkpt 0xab
    b emu_exit
    .size emu_exit, . - emu_exit

    .thumb_func
    .type emu_fault, %function
emu_fault:
    movs r0, #0x18
    ldr r1, =0x20023            /* ADP_Stopped_RunTimeErrorUnknown */
    bkpt 0xab
    b emu_fault
    .size emu_fault, . - emu_fault

/*
 * uint32_t emu_known_loop(uint32_t n), n >= 1: executes exactly 7 n + 3 instructions,
 * including an IT block per iteration whose one conditional instruction fails (on every
 * iteration but the third) and whose else-instruction fails on the third:
 *   movs, n x (adds, cmp, ite, moveq, movne, subs, bne), mov, bx
 */
    .thumb_func
    .global emu_known_loop
    .type emu_known_loop, %function
emu_known_loop:
    movs r1, #0
5:  adds r1, r1, #1
    cmp r1, #3
    ite eq
    moveq r2, #1
    movne r2, #2
    subs r0, r0, #1
    bne 5b
    mov r0, r2
    bx lr
    .size emu_known_loop, . - emu_known_loop
    .ltorg
