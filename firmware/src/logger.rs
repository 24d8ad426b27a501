//! The defmt global logger: frames written to the host's console through semihosting.
//!
//! Like `defmt-semihosting`, but with no panic path: a nested `acquire` (impossible here, as
//! nothing logs from an interrupt) drops the nested message instead of panicking, so the
//! release image keeps its no-panic link check.

#![allow(unsafe_code)]

use core::cell::RefCell;
use critical_section::Mutex;

struct State {
    encoder: defmt::Encoder,
    depth: u32,
    console: Option<crate::hostfile::HostFile>,
}

static STATE: Mutex<RefCell<State>> =
    Mutex::new(RefCell::new(State { encoder: defmt::Encoder::new(), depth: 0, console: None }));

fn with_state(f: impl FnOnce(&mut State)) {
    critical_section::with(|cs| {
        if let Ok(mut s) = STATE.borrow(cs).try_borrow_mut() {
            f(&mut s);
        }
    });
}

fn emit(console: &mut Option<crate::hostfile::HostFile>, bytes: &[u8]) {
    if console.is_none() {
        *console = crate::hostfile::HostFile::create(b":tt\0");
    }
    if let Some(c) = console.as_mut() {
        let _ = c.write_all(bytes);
    }
}

#[defmt::global_logger]
struct Logger;

// SAFETY: acquire/release pair up as defmt requires; all state is behind a critical-section
// mutex, and writes outside an acquired frame are ignored.
unsafe impl defmt::Logger for Logger {
    fn acquire() {
        with_state(|s| {
            s.depth += 1;
            if s.depth == 1 {
                let State { encoder, console, .. } = s;
                encoder.start_frame(|b| emit(console, b));
            }
        });
    }

    unsafe fn flush() {}

    unsafe fn release() {
        with_state(|s| {
            if s.depth == 1 {
                let State { encoder, console, .. } = s;
                encoder.end_frame(|b| emit(console, b));
            }
            s.depth = s.depth.saturating_sub(1);
        });
    }

    unsafe fn write(bytes: &[u8]) {
        with_state(|s| {
            if s.depth == 1 {
                let State { encoder, console, .. } = s;
                encoder.write(bytes, |b| emit(console, b));
            }
        });
    }
}
