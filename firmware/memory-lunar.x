/* QEMU mps2-an386 (Cortex-M4F) for the LunarLander application: FLASH and RAM are those of a
   512 KiB-flash / 128 KiB-RAM part (the STM32F411 class). The network's 11,620 parameters take
   45 KiB of flash; the reference buffer of 32 states with their traces takes 30 KiB of RAM and
   DeepSHAP's panels over the 128-unit layer about 36 KiB. `embex firmware check` measures
   static RAM and the stack against the budget (96 KiB + 16 KiB) and fails, naming the figure,
   when either is over. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 512K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
