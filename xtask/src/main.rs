//! `cargo xtask test`: every test of the project, with the set-up it needs.
//!
//! Installs what the toolchain can install itself (rustup targets), then runs the workspace
//! tests, the core's doc build and its cross builds for the microcontroller targets with each
//! feature set. Stops at the first failure with the command that failed.

use std::process::{Command, ExitCode};

const TARGETS: [&str; 2] = ["thumbv7em-none-eabihf", "thumbv6m-none-eabi"];
/// Feature sets the core must build with on the device (none, each, all).
const CORE_FEATURES: [&str; 7] =
    ["", "micromath", "defmt", "serde", "hal", "small-trees", "micromath,defmt,serde,hal,small-trees"];

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("test") => test(),
        _ => {
            eprintln!("usage: cargo xtask test");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}

fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

fn run(what: &str, cmd: &mut Command) -> Result<(), String> {
    eprintln!("xtask: {what}");
    let status = cmd.status().map_err(|e| format!("{what}: cannot start {cmd:?}: {e}"))?;
    if status.success() { Ok(()) } else { Err(format!("{what} failed ({status}): {cmd:?}")) }
}

fn test() -> Result<(), String> {
    install_targets()?;
    firmware_tools()?;
    run("workspace tests", cargo().args(["test", "--workspace", "--all-targets"]))?;
    run("doc tests", cargo().args(["test", "--workspace", "--doc"]))?;
    run(
        "core docs (warnings are errors)",
        cargo().args(["doc", "-p", "embex-core", "--no-deps"]).env("RUSTDOCFLAGS", "-D warnings"),
    )?;
    run(
        "core tests with the micromath backend",
        cargo().args(["test", "-p", "embex-core", "--features", "micromath"]),
    )?;
    for target in TARGETS {
        for features in CORE_FEATURES {
            let mut cmd = cargo();
            cmd.args(["build", "-p", "embex-core", "--no-default-features", "--target", target]);
            if !features.is_empty() {
                cmd.args(["--features", features]);
            }
            run(&format!("embex-core for {target} [{features}]"), &mut cmd)?;
        }
    }
    run(
        "firmware in QEMU, compared with the host record for record",
        cargo().args(["run", "--quiet", "-p", "embex-host-sim", "--", "firmware", "check"]),
    )?;
    Ok(())
}

/// QEMU cannot be installed by the toolchain: say how. defmt-print can: install it.
fn firmware_tools() -> Result<(), String> {
    if !on_path("qemu-system-arm") {
        return Err("qemu-system-arm not found: install it with `sudo apt-get install qemu-system-arm` (Debian/Ubuntu)".into());
    }
    if !on_path("defmt-print") {
        run("cargo install defmt-print", cargo().args(["install", "defmt-print", "--locked"]))?;
    }
    Ok(())
}

fn on_path(tool: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(tool).is_file()))
}

/// Adds the cross targets with rustup, or says exactly what to run if that is not possible.
fn install_targets() -> Result<(), String> {
    let installed = Command::new("rustup").args(["target", "list", "--installed"]).output().map_err(|e| {
        format!("rustup not found ({e}); install the targets with: rustup target add {}", TARGETS.join(" "))
    })?;
    let have = String::from_utf8_lossy(&installed.stdout).to_string();
    let missing: Vec<&str> = TARGETS.into_iter().filter(|t| !have.lines().any(|l| l.trim() == *t)).collect();
    if missing.is_empty() {
        return Ok(());
    }
    run("rustup target add", Command::new("rustup").arg("target").arg("add").args(&missing))
}
