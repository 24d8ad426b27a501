/* QEMU mps2-an386 (Cortex-M4F) for the exploration application: FLASH and RAM are those of a
   256 KiB-flash / 64 KiB-RAM part. The A* planner's per-cell arrays and open set for a 19 x 19
   map take about 19 KiB of RAM; an episode's belief, path and frontier lists live on the
   stack. `embex firmware check` measures static RAM and the stack against the budget
   (32 KiB + 16 KiB) and fails, naming the figure, when either is over. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
