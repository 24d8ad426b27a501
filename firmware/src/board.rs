//! What differs between the targets the firmware runs on: the entry point's runtime, the
//! instruction counter, semihosting and the exit to the host.
//!
//! | target | QEMU machine | counter |
//! |---|---|---|
//! | `thumbv7em-none-eabihf` (Cortex-M4F) | `mps2-an386` | SysTick at 25 MHz: 40 instructions per tick |
//! | `thumbv6m-none-eabi` (Cortex-M0) | `microbit` | SysTick at 16 MHz: 62.5 instructions per tick |
//! | `riscv32imac-unknown-none-elf` | `virt` | `minstret`, one per instruction |
//!
//! QEMU runs with `-icount shift=0`: one instruction per nanosecond of virtual time, so a timer
//! at f MHz ticks every 1000/f instructions. [`calibrate`] checks that figure on every run
//! against a loop of a known number of instructions, and the host fails the check if it is off.

#![allow(unsafe_code)]

#[cfg(target_arch = "arm")]
pub use cortex_m_semihosting::{debug, nr, syscall};
#[cfg(target_arch = "riscv32")]
pub use riscv_semihosting::{debug, nr, syscall};

/// A part with 16 KiB of RAM (the Cortex-M0 image, for QEMU's `microbit`): the check run keeps
/// 8 references instead of 32 ([`embex_tasks::control::CARTPOLE_CHECK_SMALL`]).
pub const SMALL_RAM: bool = cfg!(all(target_arch = "arm", not(target_has_atomic = "32")));

#[cfg(target_arch = "arm")]
mod counter {
    use cortex_m::peripheral::{SYST, syst::SystClkSource};

    /// Instructions per SysTick tick as a fraction: the mps2 board clocks SysTick at 25 MHz,
    /// the microbit's nRF51 at 16 MHz.
    const PER_TICK: (u32, u32) = if cfg!(target_has_atomic = "32") { (40, 1) } else { (125, 2) };

    /// Starts SysTick as a free-running 24-bit down-counter of core cycles.
    pub fn start() -> bool {
        let Some(mut core) = cortex_m::Peripherals::take() else { return false };
        core.SYST.set_clock_source(SystClkSource::Core);
        core.SYST.set_reload(0x00FF_FFFF);
        core.SYST.clear_current();
        core.SYST.enable_counter();
        true
    }

    /// The counter now (SysTick counts down).
    #[inline(always)]
    pub fn now() -> u32 {
        SYST::get_current()
    }

    /// Instructions from the reading `from` to the later reading `to` (less than one SysTick
    /// period apart: 671 M instructions on the M4F, 1,048 M on the M0).
    pub fn between(from: u32, to: u32) -> u32 {
        let ticks = from.wrapping_sub(to) & 0x00FF_FFFF;
        // ticks < 2^24, so ticks * 125 < 2^31.
        ticks * PER_TICK.0 / PER_TICK.1
    }

    /// `n` turns of a two-instruction loop (`subs`, `bne`): 2n instructions.
    #[inline(never)]
    pub fn spin(n: u32) {
        if n == 0 {
            return;
        }
        // SAFETY: only the named register and the flags are touched.
        unsafe {
            core::arch::asm!(
                "2:",
                "subs {n}, {n}, #1",
                "bne 2b",
                n = inout(reg) n => _,
                options(nomem, nostack),
            );
        }
    }
}

#[cfg(target_arch = "riscv32")]
mod counter {
    /// `minstret` needs no start.
    pub fn start() -> bool {
        true
    }

    /// Instructions retired (low 32 bits).
    #[inline(always)]
    pub fn now() -> u32 {
        riscv::register::minstret::read() as u32
    }

    /// Instructions from the reading `from` to the later reading `to`.
    pub fn between(from: u32, to: u32) -> u32 {
        to.wrapping_sub(from)
    }

    /// `n` turns of a two-instruction loop (`addi`, `bnez`): 2n instructions.
    #[inline(never)]
    pub fn spin(n: u32) {
        if n == 0 {
            return;
        }
        // SAFETY: only the named register is touched.
        unsafe {
            core::arch::asm!(
                "2:",
                "addi {n}, {n}, -1",
                "bnez {n}, 2b",
                n = inout(reg) n => _,
                options(nomem, nostack),
            );
        }
    }
}

pub use counter::{between, now, start as start_clock};

/// Instructions since the reading `earlier`.
pub fn insn_since(earlier: u32) -> u32 {
    between(earlier, now())
}

/// Turns of the calibration loop, two instructions each:
/// [`CALIBRATION_INSTRUCTIONS`](embex_tasks::control::CALIBRATION_INSTRUCTIONS).
pub const CALIBRATION_TURNS: u32 = embex_tasks::control::CALIBRATION_INSTRUCTIONS / 2;

/// The counter's reading of a loop of exactly `2 * CALIBRATION_TURNS` instructions (plus the
/// few of the call), which the host compares with the calibration's instruction count.
pub fn calibrate() -> u32 {
    let start = now();
    counter::spin(CALIBRATION_TURNS);
    insn_since(start)
}

/// Runs an application once, as every image does under QEMU: paints the stack (for its
/// high-water mark), runs `app` in one critical section (nothing else runs on this core: no
/// interrupts are used) and exits to the host, with success when `app` returns `true`.
/// Inlined into the application's entry point, so the stack is painted below its frame.
#[inline(always)]
pub fn run_once(app: impl FnOnce(critical_section::CriticalSection<'_>) -> bool) -> ! {
    paint_stack();
    let ok = critical_section::with(app);
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    #[allow(clippy::empty_loop)]
    loop {}
}

/// Paints the stack below the current frame (RISC-V: riscv-rt has no `paint-stack`; on
/// Cortex-M, cortex-m-rt paints it at reset), leaving 256 bytes under the caller's frame.
#[cfg(target_arch = "riscv32")]
pub fn paint_stack() {
    unsafe extern "C" {
        static _stack_end: u32;
    }
    let sp: usize;
    // SAFETY: reads the stack pointer.
    unsafe { core::arch::asm!("mv {}, sp", out(reg) sp, options(nomem, nostack)) };
    let mut addr = core::ptr::addr_of!(_stack_end) as usize;
    while addr + 256 < sp {
        // SAFETY: between `_stack_end` (memory-riscv.x) and 256 bytes below the live frame the
        // stack region holds nothing yet.
        unsafe { core::ptr::write_volatile(addr as *mut u32, STACK_PAINT_VALUE) };
        addr += 4;
    }
}

/// On Cortex-M the stack is painted by cortex-m-rt at reset.
#[cfg(target_arch = "arm")]
pub fn paint_stack() {}

/// The word a painted stack holds until used.
#[cfg(target_arch = "arm")]
pub const STACK_PAINT_VALUE: u32 = cortex_m_rt::STACK_PAINT_VALUE;
/// The word a painted stack holds until used (cortex-m-rt's value).
#[cfg(target_arch = "riscv32")]
pub const STACK_PAINT_VALUE: u32 = 0xCCCC_CCCC;
