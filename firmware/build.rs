//! Writes the linker's `memory.x` into OUT_DIR: `memory-cartpole.x` (the CartPole application
//! on the Cortex-M4F), `memory-triage.x` with `--features triage`, `memory-lunar.x` with
//! `--features lunar`, `memory-explore.x` with `--features explore`, `memory-m0.x` for
//! `thumbv6m-none-eabi` (QEMU microbit) and `memory-riscv.x` for RISC-V (QEMU virt). (No
//! `memory.x` sits in the package root: the linker would find that one first.)
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    let target = env::var("TARGET").unwrap_or_default();
    let layout: &[u8] = if target.starts_with("riscv32") {
        include_bytes!("memory-riscv.x")
    } else if target.starts_with("thumbv6m") {
        include_bytes!("memory-m0.x")
    } else if env::var_os("CARGO_FEATURE_TRIAGE").is_some() {
        include_bytes!("memory-triage.x")
    } else if env::var_os("CARGO_FEATURE_LUNAR").is_some() {
        include_bytes!("memory-lunar.x")
    } else if env::var_os("CARGO_FEATURE_EXPLORE").is_some() {
        include_bytes!("memory-explore.x")
    } else {
        include_bytes!("memory-cartpole.x")
    };
    fs::write(out.join("memory.x"), layout).expect("write memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    for file in [
        "memory-cartpole.x",
        "memory-triage.x",
        "memory-lunar.x",
        "memory-explore.x",
        "memory-m0.x",
        "memory-riscv.x",
    ] {
        println!("cargo:rerun-if-changed={file}");
    }
}
