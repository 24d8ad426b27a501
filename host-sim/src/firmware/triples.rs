//! The Rust target triples the firmware is built for, written once: `embex firmware check`
//! builds and runs an image for each, and `cargo xtask` installs them (it reads this file with
//! `#[path]`, having no dependencies, so it holds nothing but these constants).

/// Cortex-M4F, QEMU `mps2-an386`.
pub const M4F: &str = "thumbv7em-none-eabihf";
/// Cortex-M0, no FPU, QEMU `microbit`.
pub const M0: &str = "thumbv6m-none-eabi";
/// RISC-V, no FPU (the ESP32-C3 class), QEMU `virt`.
pub const RISCV32: &str = "riscv32imac-unknown-none-elf";

/// Every triple, in the order the check reports them.
pub const ALL: [&str; 3] = [M4F, M0, RISCV32];
