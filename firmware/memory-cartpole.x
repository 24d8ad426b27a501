/* QEMU mps2-an386 (Cortex-M4F): code in ZBT SSRAM1, data in SSRAM2.
   FLASH is the CartPole application's flash budget (64 KiB), so an image that would not fit
   does not link. RAM is larger than its RAM budget (32 KiB of static data and an 8 KiB stack,
   which cortex-m-rt puts at the top of RAM): `embex firmware check` measures both and fails,
   naming the figure, when either is over; the larger region lets the `refs-sweep`
   measurement image (64 references, never deployed) link as well. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 64K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
