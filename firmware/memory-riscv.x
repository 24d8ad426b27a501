/* QEMU virt (riscv32imac): the image is loaded into DRAM at 0x80000000 (-bios none starts
   there). FLASH stands for the part's flash (the ESP32-C3 class: 4 MiB of external flash,
   400 KiB of SRAM): code and read-only data; RAM for static data; STACK for the stack, whose
   lowest address is _stack_end (as cortex-m-rt names it), painted at the start of main to
   measure its high-water mark. */
MEMORY
{
  FLASH : ORIGIN = 0x80000000, LENGTH = 256K
  RAM   : ORIGIN = 0x80040000, LENGTH = 64K
  STACK : ORIGIN = 0x80050000, LENGTH = 16K
}

REGION_ALIAS("REGION_TEXT", FLASH);
REGION_ALIAS("REGION_RODATA", FLASH);
REGION_ALIAS("REGION_DATA", RAM);
REGION_ALIAS("REGION_BSS", RAM);
REGION_ALIAS("REGION_HEAP", RAM);
REGION_ALIAS("REGION_STACK", STACK);

_stack_end = ORIGIN(STACK);
