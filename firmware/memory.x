/* QEMU mps2-an386 (Cortex-M4F): code in ZBT SSRAM1, data in SSRAM2. The lengths are those of
   a small Cortex-M4F part, so an image that would not fit one does not link. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 512K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
