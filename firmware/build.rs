//! Writes the linker's `memory.x` into OUT_DIR: `memory-cartpole.x` (the CartPole
//! application), or `memory-triage.x` with `--features triage`. (No `memory.x` sits in the
//! package root: the linker would find that one first.)
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    let layout: &[u8] = if env::var_os("CARGO_FEATURE_TRIAGE").is_some() {
        include_bytes!("memory-triage.x")
    } else {
        include_bytes!("memory-cartpole.x")
    };
    fs::write(out.join("memory.x"), layout).expect("write memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory-cartpole.x");
    println!("cargo:rerun-if-changed=memory-triage.x");
}
