//! Gives each application in `src/bin/` its linker `memory.x`, written into its own folder of
//! OUT_DIR and put on that binary's link search path alone: on the Cortex-M4F
//! `memory-cartpole.x`, `memory-triage.x`, `memory-lunar.x` (the `lunarlander` image) and
//! `memory-explore.x` (and `memory-lunar.x` for `layers`), each the flash budget of its application; every image for
//! `thumbv6m-none-eabi` (QEMU microbit) gets `memory-m0.x` and for RISC-V (QEMU virt)
//! `memory-riscv.x`. (No `memory.x` sits in the package root: the linker would find that one
//! first; and none on the package's search path, which crates depending on the library, the
//! board examples, would inherit.)
// A build script reports failure by panicking.
#![allow(clippy::expect_used)]

use std::{env, fs, path::PathBuf};

/// Each binary and its Cortex-M4F layout.
const M4F_LAYOUTS: [(&str, &[u8]); 5] = [
    ("cartpole", include_bytes!("memory-cartpole.x")),
    ("triage", include_bytes!("memory-triage.x")),
    ("lunarlander", include_bytes!("memory-lunar.x")),
    ("explore", include_bytes!("memory-explore.x")),
    // The activations check has the LunarLander image's part (its reference buffers, 28 KiB).
    ("layers", include_bytes!("memory-lunar.x")),
];

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    let target = env::var("TARGET").unwrap_or_default();
    for (bin, m4f) in M4F_LAYOUTS {
        let layout: &[u8] = if target.starts_with("riscv32") {
            include_bytes!("memory-riscv.x")
        } else if target.starts_with("thumbv6m") {
            include_bytes!("memory-m0.x")
        } else {
            m4f
        };
        let dir = out.join(bin);
        fs::create_dir_all(&dir).expect("create the layout's folder");
        fs::write(dir.join("memory.x"), layout).expect("write memory.x");
        println!("cargo:rustc-link-arg-bin={bin}=-L{}", dir.display());
    }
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
