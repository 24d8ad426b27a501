/* QEMU mps2-an386 (Cortex-M4F): code in ZBT SSRAM1, data in SSRAM2. The lengths are the
   CartPole application's budget, a small Cortex-M4F part: 64 KiB of flash, and 40 KiB of RAM
   for 32 KiB of static data and an 8 KiB stack (cortex-m-rt puts the stack at the top of RAM).
   The linker enforces flash and static data + stack <= 40 KiB; `embex firmware check` enforces
   each figure on its own (static RAM, the stack's measured high-water mark) and fails naming it. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 64K
  RAM   : ORIGIN = 0x20000000, LENGTH = 40K
}
