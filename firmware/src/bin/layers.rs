//! The activations application: two compiled-in networks whose hidden layers use LeakyReLU,
//! SiLU, GELU and Hardtanh (`generated::layers_a`) and ELU, SELU, GELU's tanh form and Softplus
//! (`generated::layers_b`), each act on and explain recorded inputs with DeepSHAP and exact
//! Shapley values against a reference buffer, so `embex firmware check` can compare every
//! record with the host's, bit for bit (the activations' libm paths, soft float included).
//!
//! The host writes `embex-layers-input.bin`: a `u32` (little-endian) count of reference states,
//! then rows of 6 `f32`, the references first. The references fill each network's buffer (all
//! of them: the buffer holds 32), then every later row is acted on by both networks and
//! explained, network A's two records (DeepSHAP, exact Shapley) before network B's; the records
//! go to `embex-layers-frames.bin`, the figures to `embex-layers-stats.txt`.

#![no_std]
#![no_main]
#![deny(unsafe_code)]

use core::cell::RefCell;
use critical_section::Mutex;
use embex_core::background::Admission;
use embex_core::explain::{Record, frame};
use embex_core::mlp::Mlp;
use embex_core::shap::deep::{DeepBackground, ReferenceStore};
use embex_firmware::board::{self, between};
use embex_firmware::generated::{layers_a, layers_b};
use embex_firmware::hostfile::HostFile;
use embex_firmware::{rejected, stack};
use embex_tasks::control::{self, Controller, LAYERS_CHECK};

const F: usize = layers_a::INPUTS;
const TA: usize = layers_a::TRACE_LEN;
const TB: usize = layers_b::TRACE_LEN;
const REFS: usize = LAYERS_CHECK.refs;
const SCRATCH_A: usize = control::scratch_len(F, &layers_a::LAYER_OUTPUTS);
const SCRATCH_B: usize = control::scratch_len(F, &layers_b::LAYER_OUTPUTS);

static STORE_A: Mutex<RefCell<ReferenceStore<REFS, F, TA>>> = Mutex::new(RefCell::new(ReferenceStore::new()));
static STORE_B: Mutex<RefCell<ReferenceStore<REFS, F, TB>>> = Mutex::new(RefCell::new(ReferenceStore::new()));
static SCRATCH_BUF_A: Mutex<RefCell<[f32; SCRATCH_A]>> = Mutex::new(RefCell::new([0.0; SCRATCH_A]));
static SCRATCH_BUF_B: Mutex<RefCell<[f32; SCRATCH_B]>> = Mutex::new(RefCell::new([0.0; SCRATCH_B]));

/// Per-run figures.
#[derive(Default)]
struct Stats {
    references: u32,
    records: u32,
    dropped: u32,
    faults: u32,
    rows: u32,
    row_sum: u64,
    row_max: u32,
}

#[cfg_attr(target_arch = "arm", cortex_m_rt::entry)]
#[cfg_attr(target_arch = "riscv32", riscv_rt::entry)]
fn main() -> ! {
    board::run_once(run)
}

fn run(cs: critical_section::CriticalSection<'_>) -> bool {
    let borrowed = (
        STORE_A.borrow(cs).try_borrow_mut(),
        STORE_B.borrow(cs).try_borrow_mut(),
        SCRATCH_BUF_A.borrow(cs).try_borrow_mut(),
        SCRATCH_BUF_B.borrow(cs).try_borrow_mut(),
    );
    match borrowed {
        (Ok(mut a), Ok(mut b), Ok(mut sa), Ok(mut sb)) => replay(&mut a, &mut b, &mut sa[..], &mut sb[..]),
        _ => false,
    }
}

/// A controller over `policy` with its buffer and scratch.
fn controller<'m, 'b, const T: usize>(
    policy: Mlp<'m>,
    store: &'b mut ReferenceStore<REFS, F, T>,
    scratch: &'b mut [f32],
) -> Option<Controller<'m, 'b, F>> {
    let (inputs, traces) = store.slices();
    let background =
        match DeepBackground::new(&policy, inputs, traces, Admission::Reservoir, LAYERS_CHECK.reservoir_seed)
        {
            Ok(b) => b,
            Err(e) => {
                rejected("reference buffer", e);
                return None;
            }
        };
    match Controller::new(policy, background, scratch) {
        Ok(c) => Some(c),
        Err(e) => {
            rejected("controller", e);
            None
        }
    }
}

fn replay(
    store_a: &mut ReferenceStore<REFS, F, TA>,
    store_b: &mut ReferenceStore<REFS, F, TB>,
    scratch_a: &mut [f32],
    scratch_b: &mut [f32],
) -> bool {
    if !board::start_clock() {
        return false;
    }
    let (a, b) = match (layers_a::policy(), layers_b::policy()) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => return rejected("network rejected", e),
    };
    let (Some(mut ctl_a), Some(mut ctl_b)) =
        (controller(a, store_a, scratch_a), controller(b, store_b, scratch_b))
    else {
        return false;
    };
    let Some(mut input) = HostFile::open(b"embex-layers-input.bin\0") else {
        defmt::error!("cannot open embex-layers-input.bin on the host");
        return false;
    };
    let mut count = [0u8; 4];
    if !input.read_exact(&mut count) {
        defmt::error!("embex-layers-input.bin has no reference count");
        return false;
    }
    let references = u32::from_le_bytes(count);
    let mut frames = HostFile::create(b"embex-layers-frames.bin\0");
    let mut stats = Stats { references, ..Stats::default() };
    let (mut bytes, mut state) = ([0u8; F * 4], [0f32; F]);
    let mut outputs = [0f32; layers_a::OUTPUTS];
    let mut row = 0u32;
    while input.read_exact(&mut bytes) {
        for (v, b) in state.iter_mut().zip(bytes.chunks_exact(4)) {
            *v = f32::from_le_bytes(<[u8; 4]>::try_from(b).unwrap_or([0; 4]));
        }
        row += 1;
        if row <= references {
            if let (Err(e), _) | (_, Err(e)) = (ctl_a.observe(state), ctl_b.observe(state)) {
                return rejected("reference state", e);
            }
            continue;
        }
        let step = row - references - 1;
        let start = board::now();
        for ctl in [&mut ctl_a, &mut ctl_b] {
            let (action, fault) = match ctl.decide(&state, &mut outputs) {
                Ok(d) => d,
                Err(e) => return rejected("forward pass failed", e),
            };
            if fault.is_some() {
                stats.faults += 1;
                continue;
            }
            let (deep, exact) = match ctl.explain(step, &state, action, &outputs, &mut |_| {}) {
                Ok(r) => r,
                Err(e) => return rejected("explanation failed", e),
            };
            for rec in [&deep, &exact] {
                if !write(&mut frames, stats.records, rec) {
                    stats.dropped += 1;
                }
                stats.records += 1;
            }
        }
        let whole = between(start, board::now());
        stats.rows += 1;
        stats.row_sum += u64::from(whole);
        stats.row_max = stats.row_max.max(whole);
    }
    report(&stats);
    stats.dropped == 0 && stats.rows > 0
}

/// Frames record `seq` to `frames`; `false` when it could not be written.
fn write(frames: &mut Option<HostFile>, seq: u32, rec: &Record) -> bool {
    let mut buf = [0u8; frame::MAX_FRAME];
    match (frame::encode(seq, rec, &mut buf), frames.as_mut()) {
        (Ok(b), Some(f)) => f.write_all(b),
        _ => false,
    }
}

/// The closing line, also written to `embex-layers-stats.txt` for `embex firmware check`.
fn report(stats: &Stats) {
    let rows = u64::from(stats.rows.max(1));
    let mean = stats.row_sum / rows;
    let written = HostFile::create(b"embex-layers-stats.txt\0").is_some_and(|mut f| {
        f.write_fields(
            b"stats",
            &[
                (b"records", u64::from(stats.records)),
                (b"dropped", u64::from(stats.dropped)),
                (b"faults", u64::from(stats.faults)),
                (b"references", u64::from(stats.references)),
                (b"stack", u64::from(stack::high_water())),
                (b"insn_per_row", mean),
                (b"insn_row_max", u64::from(stats.row_max)),
                (b"refs", REFS as u64),
                (b"calibration", u64::from(board::calibrate())),
            ],
        )
    });
    if !written {
        defmt::warn!("cannot write embex-layers-stats.txt on the host");
    }
    defmt::info!(
        "stats records={=u32} dropped={=u32} faults={=u32} insn_per_row={=u64} insn_row_max={=u32}",
        stats.records,
        stats.dropped,
        stats.faults,
        mean,
        stats.row_max
    );
}
