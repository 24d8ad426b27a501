/* QEMU microbit (nRF51822, Cortex-M0): 256 KiB of flash, 16 KiB of RAM. The Cortex-M0 image
   runs the CartPole check with 8 references (embex_core::control::CARTPOLE_CHECK_SMALL) so
   that its static data and its stack fit the part's 16 KiB. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 16K
}
