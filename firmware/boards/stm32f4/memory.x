/* STM32F407VGTx (STM32F407 Discovery): 1 MiB of flash, 128 KiB of SRAM1+SRAM2 (the 64 KiB
   core-coupled RAM at 0x1000_0000 is not used). */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
