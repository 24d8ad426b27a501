//! `cargo xtask test`: every test of the project, with the set-up it needs.
//!
//! First installs what the tests need and says so for each: the rustup targets, and QEMU's
//! `qemu-system-arm` and `qemu-system-riscv32` (Debian's qemu-system-arm and qemu-system-misc),
//! `qemu-x86_64` (qemu-user, to run the CLI and the wheel as an older x86-64 CPU) and a C++
//! compiler through `apt-get` when running as root on
//! Debian/Ubuntu (elsewhere it prints the command to run and exits non-zero). Then runs
//! the workspace tests (the reference tools for the Python tests download meanwhile); the
//! Python package's (a virtual environment in the target directory with those tools from PyPI,
//! `pip install ./python`, and pytest); the firmware in QEMU against the host (the Cortex-M4F,
//! Cortex-M0 and RISC-V images, each record compared); the CLI's build
//! without LunarLander, the core's doc build and its cross builds for the microcontroller
//! targets with each feature set, and the board examples' builds (`firmware/boards/`). Stops
//! at the first failure with the command that failed.

use std::process::{Command, ExitCode};

// The firmware's target triples, written once beside the firmware check (which builds for
// each); xtask has no dependencies, so it reads that file rather than the crate.
#[path = "../../host-sim/src/firmware/triples.rs"]
mod triples;

/// The bare-metal targets: the core's and the tasks' cross builds, and the firmware's.
const TARGETS: [&str; 3] = triples::ALL;
/// Feature sets the core must build with on the device (none, each, all).
const CORE_FEATURES: [&str; 6] =
    ["", "micromath", "defmt", "serde", "small-trees", "micromath,defmt,serde,small-trees"];
/// Feature sets the tasks crate must build with on the device (none, the control loop, all).
const TASKS_FEATURES: [&str; 3] = ["", "hal", "micromath,defmt,serde,hal,small-trees"];

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("test") => test(),
        // Only the Python package's part of `test` (after a change to python/).
        Some("test-python") => python_tests(),
        // The Python package's wheel and sdist, in target/wheels.
        Some("wheel") => {
            python_env().and_then(|python| wheel(&python)).map(|w| eprintln!("xtask: wrote {}", w.display()))
        }
        _ => {
            eprintln!("usage: cargo xtask test | cargo xtask test-python | cargo xtask wheel");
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

/// Runs one step, saying what it is before and how long it took after (CI's log shows where
/// the time goes).
fn run(what: &str, cmd: &mut Command) -> Result<(), String> {
    eprintln!("xtask: {what}");
    let start = std::time::Instant::now();
    let status = cmd.status().map_err(|e| format!("{what}: cannot start {cmd:?}: {e}"))?;
    eprintln!("xtask: {what}: {:.0} s", start.elapsed().as_secs_f64());
    if status.success() { Ok(()) } else { Err(format!("{what} failed ({status}): {cmd:?}")) }
}

fn test() -> Result<(), String> {
    install_targets()?;
    firmware_tools()?;
    // The Python tests' reference tools (about 4.5 GB from PyPI) download while the workspace
    // tests build and run: the network and the compiler overlap.
    let python = python_env()?;
    let requirements = {
        let python = python.clone();
        std::thread::spawn(move || python_requirements(&python))
    };
    let tests = run("workspace tests", cargo().args(["test", "--workspace", "--all-targets"]));
    let requirements = requirements.join().unwrap_or_else(|_| Err("pip install: its thread panicked".into()));
    tests?;
    requirements?;
    // Next, while target/debug/embex is still the CLI those tests built (the builds below
    // replace it with other profiles' and features'): the Python tests and the firmware check
    // use it, so neither needs a build of the CLI of its own.
    python_package_tests(&python)?;
    run(
        "firmware in QEMU (Cortex-M4F, Cortex-M0, RISC-V), compared with the host record for record",
        Command::new(test_cli()?).args(["firmware", "check"]),
    )?;
    run(
        "the CLI without LunarLander (a Rust toolchain alone compiles it: no C++ build script)",
        cargo().args(["check", "-p", "embex-host-sim", "--no-default-features"]),
    )?;
    run("doc tests", cargo().args(["test", "--workspace", "--doc"]))?;
    run(
        "core, levels, tasks and io docs (warnings are errors)",
        cargo()
            .args([
                "doc",
                "-p",
                "embex-core",
                "-p",
                "embex-levels",
                "-p",
                "embex-tasks",
                "-p",
                "embex-io",
                "--no-deps",
            ])
            .env("RUSTDOCFLAGS", "-D warnings"),
    )?;
    run(
        "core tests with the micromath backend",
        cargo().args(["test", "-p", "embex-core", "--features", "micromath"]),
    )?;
    // Every feature set type-checks for each target; the last (all features) is also built, as
    // the firmware builds it for the M4F.
    for target in TARGETS {
        for (krate, sets) in [("embex-core", &CORE_FEATURES[..]), ("embex-tasks", &TASKS_FEATURES[..])] {
            for (k, features) in sets.iter().enumerate() {
                let verb = if k + 1 == sets.len() { "build" } else { "check" };
                let mut cmd = cargo();
                cmd.args([verb, "-p", krate, "--no-default-features", "--target", target]);
                if !features.is_empty() {
                    cmd.args(["--features", features]);
                }
                run(&format!("{krate} for {target} [{features}] ({verb})"), &mut cmd)?;
            }
        }
    }
    // The README's embex_core example builds for the Cortex-M4F as it is shown.
    run(
        "the README's example (core/examples/readme.rs) for thumbv7em-none-eabihf (build)",
        cargo().args([
            "build",
            "-p",
            "embex-core",
            "--example",
            "readme",
            "--no-default-features",
            "--target",
            "thumbv7em-none-eabihf",
        ]),
    )?;
    // The board examples build for their parts (there is no hardware here to run them).
    for board in BOARDS {
        run(
            &format!("board example firmware/boards/{board} (build)"),
            cargo()
                .args(["build", "--release", "--quiet"])
                .current_dir(format!("firmware/boards/{board}"))
                .env_remove("CARGO_TARGET_DIR")
                .env_remove("RUSTFLAGS")
                .env_remove("CARGO_ENCODED_RUSTFLAGS")
                .env_remove("CARGO_BUILD_TARGET"),
        )?;
    }
    Ok(())
}

/// The board examples in `firmware/boards/` (STM32F407 Discovery, nRF52840-DK).
const BOARDS: [&str; 2] = ["stm32f4", "nrf52840"];

/// The CLI as the workspace tests build it (target/debug/embex; the test profile, the core
/// optimised), after a build that is a no-op once those tests have run.
fn test_cli() -> Result<std::path::PathBuf, String> {
    run(
        "the CLI as the workspace tests build it",
        cargo().args(["test", "--workspace", "--all-targets", "--no-run"]),
    )?;
    let path = target_dir().join("debug").join("embex");
    std::fs::canonicalize(&path).map_err(|e| format!("{}: {e}", path.display()))
}

/// The target directory cargo uses here.
fn target_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| "target".into(), Into::into)
}

/// The Python package's tests: a virtual environment in the target directory with the
/// reference tools (`python/requirements-test.txt`, installed again only when that file
/// changes), the package's wheel ([`wheel`]) installed as a user installs it into a fresh
/// environment that sees those tools, and pytest there with the CLI the workspace tests build
/// (`EMBEX_BIN`) for the tests that compare with it.
fn python_tests() -> Result<(), String> {
    firmware_tools()?;
    let python = python_env()?;
    python_requirements(&python)?;
    python_package_tests(&python)
}

/// Python 3 (installed with apt-get where missing) and the tests' virtual environment in the
/// target directory; the environment's interpreter.
fn python_env() -> Result<std::path::PathBuf, String> {
    if !on_path("python3") {
        eprintln!(
            "xtask: python3 not found (the Python package's tests): installing python3 and python3-venv"
        );
        apt_install(&["python3", "python3-venv", "python3-pip"])?;
    }
    let venv = target_dir().join("python-venv");
    let python = venv.join("bin").join("python");
    if !python.is_file() {
        let made = run(
            "virtual environment for the Python tests",
            Command::new("python3").arg("-m").arg("venv").arg(&venv),
        );
        if made.is_err() || !python.is_file() {
            // Debian's python3 without ensurepip: the venv module lives in python3-venv.
            eprintln!("xtask: python3 -m venv failed: installing python3-venv");
            apt_install(&["python3-venv"])?;
            let _ = std::fs::remove_dir_all(&venv);
            run(
                "virtual environment for the Python tests",
                Command::new("python3").arg("-m").arg("venv").arg(&venv),
            )?;
        }
    }
    Ok(python)
}

/// The reference tools of `python/requirements-test.txt` in the environment of `python`,
/// installed again only when that file changes (a stamp file in the environment).
fn python_requirements(python: &std::path::Path) -> Result<(), String> {
    let requirements = std::fs::read_to_string("python/requirements-test.txt")
        .map_err(|e| format!("python/requirements-test.txt: cannot read: {e}"))?;
    let stamp = python.parent().and_then(|bin| bin.parent()).unwrap_or(python).join("embex-requirements.txt");
    if std::fs::read_to_string(&stamp).ok().as_deref() != Some(requirements.as_str()) {
        run(
            "pip install -r python/requirements-test.txt (the reference tools; torch is about 4 GB with its CUDA libraries)",
            pip_install(python).args(["-r", "python/requirements-test.txt"]),
        )?;
        std::fs::write(&stamp, &requirements)
            .map_err(|e| format!("{}: cannot write: {e}", stamp.display()))?;
    }
    Ok(())
}

/// `python -m pip install -q` without pip's version check, and without compiling every module
/// to bytecode at install time (most of torch's and the others' modules are never imported by
/// the tests; Python compiles what is imported when it is imported); the caller adds what to
/// install.
fn pip_install(python: &std::path::Path) -> Command {
    let mut cmd = Command::new(python);
    cmd.args(["-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-compile"]);
    cmd
}

/// maturin, the package's build backend (`python/pyproject.toml`), at the version the wheels
/// are made with.
const MATURIN: &str = "maturin==1.16.0";

/// Builds the Python package's abi3 wheel (one file for CPython 3.9 and later; maturin checks
/// the manylinux policy its tag claims) and its sdist into `target/wheels`, with maturin from
/// the environment of `python`; returns the wheel's path.
fn wheel(python: &std::path::Path) -> Result<std::path::PathBuf, String> {
    run(&format!("pip install {MATURIN}"), pip_install(python).arg(MATURIN))?;
    let out = target_dir().join("wheels");
    let version = cargo_version("python/Cargo.toml")?;
    // Only this version's files, so the wheel found below is the one just built.
    for old in list(&out)? {
        if old.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("embexplain-")) {
            std::fs::remove_file(&old).map_err(|e| format!("{}: cannot remove: {e}", old.display()))?;
        }
    }
    // Two steps, so the wheel's build reuses python/target (`build --sdist` would build the
    // wheel from the unpacked sdist, from scratch, every time).
    let maturin = python.with_file_name("maturin");
    run(
        "the Python package's sdist (maturin sdist)",
        Command::new(&maturin).args(["sdist", "--manifest-path", "python/Cargo.toml", "--out"]).arg(&out),
    )?;
    run(
        "the Python package's wheel (maturin build --release)",
        Command::new(&maturin)
            .args(["build", "--release", "--manifest-path", "python/Cargo.toml", "--out"])
            .arg(&out),
    )?;
    list(&out)?
        .into_iter()
        .find(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(&format!("embexplain-{version}-")) && n.ends_with(".whl"))
        })
        .ok_or_else(|| format!("{}: maturin wrote no embexplain-{version} wheel", out.display()))
}

/// The files in `dir` (none if it does not exist).
fn list(dir: &std::path::Path) -> Result<Vec<std::path::PathBuf>, String> {
    match std::fs::read_dir(dir) {
        Ok(entries) => Ok(entries.filter_map(|e| e.ok().map(|e| e.path())).collect()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(format!("{}: cannot list: {e}", dir.display())),
    }
}

/// The `version` of the package in `manifest`.
fn cargo_version(manifest: &str) -> Result<String, String> {
    let text = std::fs::read_to_string(manifest).map_err(|e| format!("{manifest}: cannot read: {e}"))?;
    text.lines()
        .find_map(|l| l.strip_prefix("version = \"").and_then(|v| v.strip_suffix('"')))
        .map(str::to_string)
        .ok_or_else(|| format!("{manifest}: no version line"))
}

/// The wheel ([`wheel`]) installed into a fresh virtual environment, as a user installs it,
/// that also sees the reference tools of the environment of `python` (a `.pth` file, so they
/// are not installed twice), and the pytest suite run there against that wheel.
fn python_package_tests(python: &std::path::Path) -> Result<(), String> {
    let wheel = wheel(python)?;
    let venv = target_dir().join("python-wheel-venv");
    let _ = std::fs::remove_dir_all(&venv);
    run("a fresh virtual environment for the wheel", Command::new(python).args(["-m", "venv"]).arg(&venv))?;
    let venv = std::fs::canonicalize(&venv).map_err(|e| format!("{}: {e}", venv.display()))?;
    let fresh = venv.join("bin").join("python");
    let site = |py: &std::path::Path| -> Result<String, String> {
        let out = Command::new(py)
            .args(["-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
            .output()
            .map_err(|e| format!("{}: cannot start: {e}", py.display()))?;
        Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    // The wheel first, then the tools' path: pip must not see another install as the package.
    run(
        &format!("pip install {} (the wheel, into the fresh environment)", wheel.display()),
        pip_install(&fresh).args(["--no-deps"]).arg(&wheel),
    )?;
    let (tools, own) = (site(python)?, site(&fresh)?);
    let pth = std::path::Path::new(&own).join("embex-reference-tools.pth");
    std::fs::write(&pth, format!("{tools}\n"))
        .map_err(|e| format!("{}: cannot write: {e}", pth.display()))?;
    // The package the tests import is the wheel's, not a source tree or an older install.
    let imported = Command::new(&fresh)
        .args(["-c", "import embexplain; print(embexplain.__file__)"])
        .current_dir(&venv)
        .output()
        .map_err(|e| format!("{}: cannot start: {e}", fresh.display()))?;
    let imported = String::from_utf8_lossy(&imported.stdout).trim().to_string();
    if !imported.starts_with(&own) {
        return Err(format!(
            "the fresh environment imports embexplain from '{imported}', not from the wheel in {own}"
        ));
    }
    let embex = test_cli()?;
    run(
        "Python package tests (pytest, against the installed wheel)",
        // The pytest script run by the fresh environment's interpreter, not `python -m pytest`,
        // which would put the working directory first on sys.path.
        Command::new(&fresh)
            .arg(python.with_file_name("pytest"))
            .args(["-q", "-p", "no:cacheprovider", "python/tests"])
            .env("EMBEX_BIN", &embex),
    )?;
    // What is handed to users runs on any x86-64: the wheel and the CLI as a CPU without AVX
    // (the baseline kernels), with the bits this CPU's best level computes.
    if std::env::consts::ARCH == "x86_64" {
        run(
            "the wheel and the CLI as an older CPU (qemu-x86_64 -cpu Nehalem), the same bits",
            Command::new(&fresh).arg("tools/older_cpu.py").arg("--embex").arg(&embex),
        )?;
    }
    Ok(())
}

/// System programs the tests need, with the Debian package that provides each.
const SYSTEM_TOOLS: [(&str, &str, &str); 4] = [
    ("qemu-system-arm", "qemu-system-arm", "runs the firmware (Cortex-M4F, mps2-an386; Cortex-M0, microbit)"),
    ("qemu-system-riscv32", "qemu-system-misc", "runs the firmware (RISC-V, virt)"),
    ("qemu-x86_64", "qemu-user", "runs the CLI and the wheel as an older x86-64 CPU (Nehalem: no AVX)"),
    ("c++", "g++", "compiles Box2D for LunarLander-v3"),
];

/// Installs what the firmware check, the older-CPU check and the build need: the system
/// programs through apt-get (as root on Debian/Ubuntu; otherwise one line with the command to
/// run). defmt-print is not needed: the check reads the firmware's stats from a file it writes,
/// and decodes its defmt log only where defmt-print is installed.
fn firmware_tools() -> Result<(), String> {
    let missing: Vec<(&str, &str, &str)> =
        SYSTEM_TOOLS.into_iter().filter(|(cmd, _, _)| !on_path(cmd)).collect();
    if !missing.is_empty() {
        for (cmd, pkg, why) in &missing {
            eprintln!("xtask: {cmd} not found ({why}): installing the Debian package {pkg}");
        }
        let packages: Vec<&str> = missing.iter().map(|(_, pkg, _)| *pkg).collect();
        apt_install(&packages)?;
        if let Some((cmd, pkg, _)) = missing.iter().find(|(cmd, _, _)| !on_path(cmd)) {
            return Err(format!("apt-get installed {pkg}, but {cmd} is still not on PATH"));
        }
    }
    Ok(())
}

/// `apt-get update` then `apt-get install -y PACKAGES`, when this process is root and apt-get
/// exists; otherwise an error that is the exact command to run.
fn apt_install(packages: &[&str]) -> Result<(), String> {
    let command = format!("sudo apt-get update && sudo apt-get install -y {}", packages.join(" "));
    if !on_path("apt-get") {
        return Err(format!(
            "cannot install {} here (no apt-get): install them with your package manager (Debian/Ubuntu: {command})",
            packages.join(", ")
        ));
    }
    if !is_root() {
        return Err(format!(
            "installing {} needs root: run `{command}`, then `cargo xtask test` again",
            packages.join(", ")
        ));
    }
    let apt = || {
        let mut c = Command::new("apt-get");
        c.env("DEBIAN_FRONTEND", "noninteractive");
        c
    };
    run("apt-get update", apt().args(["update", "-qq"]))?;
    run(
        &format!("apt-get install {}", packages.join(" ")),
        apt().args(["install", "-y", "-qq", "--no-install-recommends"]).args(packages),
    )
}

/// Whether this process runs as root (`id -u` prints 0).
fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == "0")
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
    eprintln!(
        "xtask: rust targets {} not installed (the core's bare-metal builds, the firmware): adding them",
        missing.join(", ")
    );
    run("rustup target add", Command::new("rustup").arg("target").arg("add").args(&missing))
}
