//! The plumbing of the firmware check: `cargo build` of one application for one target, QEMU
//! with exact instruction counting, the ELF's flash and RAM, the defmt log, and the files the
//! firmware writes through semihosting.

use super::{App, CALIBRATION, Target};
use embex_io::error::{Error, Result};
use embex_io::frames::decode_stream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
use wait_timeout::ChildExt;

/// `cargo build --release --target <triple> --bin <app>` in the firmware workspace, with the
/// application's features and `extra` ones; returns the ELF's path. A panic path left in a
/// release image fails the link (the firmware's panic handler).
pub fn build(dir: &Path, target: Target, app: App, extra: &[&str]) -> Result<PathBuf> {
    let features: Vec<&str> = app.features().iter().chain(extra).copied().collect();
    let mut cargo = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cargo.args(["build", "--release", "--quiet", "--target", target.triple(), "--bin", app.bin()]);
    if !features.is_empty() {
        cargo.args(["--features", &features.join(",")]);
    }
    let status = cargo
        .current_dir(dir)
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .status()
        .map_err(|e| Error::usage(format!("cannot run cargo: {e}")))?;
    if !status.success() {
        return Err(Error::file(
            dir,
            format!(
                "firmware build for {} failed (a panic path left in the image fails the link; a missing target: rustup target add {})",
                target.triple(),
                target.triple()
            ),
        ));
    }
    Ok(dir.join("target").join(target.triple()).join("release").join(app.bin()))
}

/// Each target's QEMU is on PATH, or an error that says how to install it. (defmt-print, which
/// turns the firmware's defmt log into text, is optional: the check reads what it needs from
/// files the firmware writes.)
pub fn check_tools(targets: &[Target]) -> Result<()> {
    for target in targets {
        let (qemu, _, package) = target.qemu();
        if which(qemu).is_none() {
            return Err(Error::usage(format!(
                "{qemu} not found (runs the {} image); install it with: apt-get install {package}",
                target.triple()
            )));
        }
    }
    Ok(())
}

/// An application's stats file (`embex-<app>-stats.txt`, `key=value` fields).
pub struct AppOutput {
    /// The stats file.
    pub path: PathBuf,
    text: String,
}

impl AppOutput {
    /// The stats, the frames' path and the decoded frames (`embex-<app>-frames.bin`) that the
    /// application (`what`, for the error) left in `dir`.
    pub fn read(
        dir: &Path,
        app: &str,
        what: &str,
    ) -> Result<(AppOutput, PathBuf, embex_io::frames::Decoded)> {
        let (stats, frames, bytes) = AppOutput::read_raw(dir, app, what)?;
        Ok((stats, frames, decode_stream(&bytes)))
    }

    /// [`read`](Self::read) with the frames' bytes undecoded.
    pub fn read_raw(dir: &Path, app: &str, what: &str) -> Result<(AppOutput, PathBuf, Vec<u8>)> {
        let path = dir.join(format!("embex-{app}-stats.txt"));
        let text = std::fs::read_to_string(&path)
            .map_err(|e| Error::file(&path, format!("{what} did not write its stats: {e}")))?;
        let frames = dir.join(format!("embex-{app}-frames.bin"));
        let bytes = std::fs::read(&frames).map_err(|e| Error::file(&frames, format!("not readable: {e}")))?;
        Ok((AppOutput { path, text }, frames, bytes))
    }

    /// An error naming this file when the counter's reading of the calibration loop is not
    /// within 0.1% of [`CALIBRATION`].
    pub fn check_calibration(&self, calibration: u64) -> Result<()> {
        if calibration.abs_diff(CALIBRATION) > CALIBRATION / 1000 {
            return Err(Error::file(
                &self.path,
                format!(
                    "the instruction counter read {calibration} for a loop of {CALIBRATION} instructions"
                ),
            ));
        }
        Ok(())
    }

    /// Field `key`, or an error naming the file.
    pub fn field(&self, key: &str) -> Result<u64> {
        self.text
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('=')?.parse().ok())
            .ok_or_else(|| Error::file(&self.path, format!("no {key}=<number>")))
    }
}

/// `tool`'s path, if it is on PATH.
pub fn which(tool: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|d| d.join(tool))
        .find(|p| p.is_file())
}

/// Flash and static RAM from the ELF's sections: flash is every allocated section the image
/// loads (code, read-only data, `.data`'s initial values; on Cortex-M `.vector_table + .text +
/// .rodata + .data`), static RAM every writable one (`.data`, `.bss`, `.uninit`), leaving out
/// the stack and heap regions riscv-rt describes as sections.
pub fn elf_sizes(elf: &Path) -> Result<(u64, u64)> {
    use object::{Object, ObjectSection, SectionFlags, SectionKind, elf};
    let data = std::fs::read(elf).map_err(|e| Error::file(elf, format!("not readable: {e}")))?;
    let file = object::File::parse(&*data).map_err(|e| Error::file(elf, format!("not an ELF file: {e}")))?;
    let (mut flash, mut ram) = (0, 0);
    for section in file.sections() {
        let SectionFlags::Elf { sh_flags } = section.flags() else { continue };
        if sh_flags & u64::from(elf::SHF_ALLOC) == 0 || matches!(section.name(), Ok(".stack" | ".heap")) {
            continue;
        }
        let writable = sh_flags & u64::from(elf::SHF_WRITE) != 0;
        match section.kind() {
            SectionKind::UninitializedData | SectionKind::UninitializedTls => ram += section.size(),
            _ => {
                flash += section.size();
                if writable {
                    ram += section.size();
                }
            }
        }
    }
    Ok((flash, ram))
}

/// Runs the image on the target's QEMU machine; returns the raw defmt bytes it wrote to the
/// console.
pub fn run_qemu(target: Target, elf: &Path, work: &Path, timeout: u64) -> Result<Vec<u8>> {
    let (qemu, machine, _) = target.qemu();
    let mut child = Command::new(qemu)
        .args(machine)
        .args(["-nographic", "-monitor", "none", "-serial", "none"])
        .args(["-icount", "shift=0", "-semihosting-config", "enable=on,target=native", "-kernel"])
        .arg(elf)
        .current_dir(work)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| Error::usage(format!("cannot start {qemu}: {e}")))?;
    let mut stdout = child.stdout.take().ok_or_else(|| Error::usage("qemu has no stdout"))?;
    let reader = std::thread::spawn(move || {
        let mut buf = Vec::new();
        let _ = std::io::Read::read_to_end(&mut stdout, &mut buf);
        buf
    });
    let status = match child.wait_timeout(Duration::from_secs(timeout)).map_err(Error::usage)? {
        Some(s) => s,
        None => {
            let _ = child.kill();
            let _ = child.wait();
            return Err(Error::file(elf, format!("QEMU did not finish within {timeout} s")));
        }
    };
    let log = reader.join().unwrap_or_default();
    if !status.success() {
        let mut err = String::new();
        if let Some(mut e) = child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut e, &mut err);
        }
        return Err(Error::file(elf, format!("the firmware exited with {status}: {}", err.trim())));
    }
    Ok(log)
}

/// Keeps the firmware's defmt log in `work`: as text in `defmt.log` where defmt-print is on
/// PATH (returned), else the raw bytes in `defmt.bin` with the command that decodes them.
pub fn keep_log(elf: &Path, work: &Path, log: &[u8]) -> Result<Option<String>> {
    if which("defmt-print").is_some() {
        let text = defmt_text(elf, log)?;
        let path = work.join("defmt.log");
        std::fs::write(&path, &text).map_err(|e| Error::file(&path, e))?;
        return Ok(Some(text));
    }
    let path = work.join("defmt.bin");
    std::fs::write(&path, log).map_err(|e| Error::file(&path, e))?;
    eprintln!(
        "defmt-print not found: the firmware's defmt log is not decoded (`cargo install defmt-print`; with \
         --keep DIR the raw log stays in DIR/defmt.bin: `defmt-print -e {} < DIR/defmt.bin`)",
        elf.display()
    );
    Ok(None)
}

/// The defmt log as text, decoded by defmt-print with the ELF's string table.
fn defmt_text(elf: &Path, log: &[u8]) -> Result<String> {
    use std::io::Write;
    let mut child = Command::new("defmt-print")
        .arg("-e")
        .arg(elf)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| Error::usage(format!("cannot start defmt-print: {e}")))?;
    // Fed from a thread while the output is read here: a log longer than the pipe's buffer
    // would otherwise block both sides.
    let writer = child.stdin.take().map(|mut stdin| {
        let log = log.to_vec();
        std::thread::spawn(move || {
            let _ = stdin.write_all(&log);
        })
    });
    let out = child.wait_with_output().map_err(|e| Error::usage(format!("defmt-print failed: {e}")))?;
    if let Some(w) = writer {
        let _ = w.join();
    }
    Ok(String::from_utf8_lossy(&out.stdout).to_string())
}
