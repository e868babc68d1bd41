/*
 * link.ld - memory map of the emulated image: the STM32F405's 1 MiB flash at 0x08000000 and
 * 128 KiB SRAM at 0x20000000 (the real part's sizes, so size and stack figures are those of
 * the chip). The benchmark's input stream does not fit in SRAM: the driver maps it at
 * 0x60000000 (unicorn) or puts a short one in SRAM (QEMU) and passes its address through the
 * mailbox. The mailbox is the first 1 KiB of SRAM, outside every section (so that it is in no
 * ELF segment, is not zeroed by the start-up code, and QEMU's loader may write it): the
 * driver writes it before reset.
 */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
    MAILBOX (rw): ORIGIN = 0x20000000, LENGTH = 1K
    RAM (rwx)   : ORIGIN = 0x20000400, LENGTH = 127K
}

ENTRY(emu_reset)
emu_mailbox = ORIGIN(MAILBOX);

SECTIONS
{
    .text :
    {
        KEEP(*(.vectors))
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

    __data_load = LOADADDR(.data);
    .data : ALIGN(4)
    {
        __data_start = .;
        *(.data .data.*)
        . = ALIGN(4);
        __data_end = .;
    } > RAM AT > FLASH

    .bss (NOLOAD) : ALIGN(4)
    {
        __bss_start = .;
        *(.bss .bss.* COMMON)
        . = ALIGN(4);
        __bss_end = .;
    } > RAM

    /* the rest of SRAM is the stack (the firmware's stabilizer task has 1800 bytes) */
    __stack_limit = ALIGN(8);
    __stack_top = ORIGIN(RAM) + LENGTH(RAM);
    end = __bss_end; /* newlib's _sbrk would start here; nothing allocates */
}
