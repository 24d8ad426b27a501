/* QEMU mps2-an386 (Cortex-M4F), the triage application (`src/bin/triage.rs`): FLASH is its
   flash budget, 256 KiB (a part such as an STM32F401RC): two XGBoost models, the core and the
   sentence tables. RAM as for the CartPole application; `embex firmware check` measures static
   RAM and the stack against the triage budget. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
