//! Stack high-water mark: the stack is painted with `0xCCCC_CCCC` (by cortex-m-rt at reset,
//! `paint-stack`; on RISC-V by [`crate::board::paint_stack`] at the start of `main`); the lowest
//! word no longer painted marks the deepest use.

#![allow(unsafe_code)]

unsafe extern "C" {
    static _stack_end: u32;
    static _stack_start: u32;
}

/// Bytes of stack used so far (deepest point since reset).
pub fn high_water() -> u32 {
    let end = core::ptr::addr_of!(_stack_end) as usize;
    let start = core::ptr::addr_of!(_stack_start) as usize;
    let mut addr = end;
    while addr < start {
        // SAFETY: every word between `_stack_end` and `_stack_start` is RAM reserved for the
        // stack by the linker script; reading it has no side effects.
        let word = unsafe { core::ptr::read_volatile(addr as *const u32) };
        if word != crate::board::STACK_PAINT_VALUE {
            break;
        }
        addr += 4;
    }
    (start - addr) as u32
}
