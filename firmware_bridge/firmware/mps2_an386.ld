/*
 * Memory layout of the board firmware on the MPS2 AN386 (Cortex-M4), limited to the paper's board:
 * 2 MB of flash and 260 KB of RAM, so a build that would not fit that part fails to link.
 * (The emulated machine has 4 MB of SRAM at 0x00000000 for code and 4 MB at 0x20000000.)
 */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 2048K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 260K
}

STACK_SIZE = 8K;
ENTRY(Reset_Handler)

SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
    .text : { *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
    .ARM.exidx : { *(.ARM.exidx*) } > FLASH
    _sidata = LOADADDR(.data);
    .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
    .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
    .stack (NOLOAD) : { . = ALIGN(8); . = . + STACK_SIZE; _estack = .; } > RAM
}
