//! The exploration application: nearest-frontier exploration (NFBE, the
//! thesis's chapter 7) on Minigrid's FourRooms with clutter, every decision explained.
//!
//! The device builds the maps itself from their seeds (Minigrid's layout, numpy-compatible
//! clutter: `embex_tasks::nav::explore::layout`), one episode per clutter density of
//! `explore::CHECK_EPISODES`, and explores each with a human-like view (120 degrees, 6 cells,
//! 60 steps). Every decision (the chosen frontier, its A* path and reveal count, the runner-up,
//! the frontiers no path reaches) is said in a sentence on the defmt log and framed
//! (`explain::frame::encode_words` of `Record::to_words`) to `embex-explore-frames.bin`; the figures (instructions
//! between decisions, coverage) go to `embex-explore-stats.txt`. `embex firmware check` runs the
//! same episodes on the host and compares every record.

#![no_std]
#![no_main]
#![deny(unsafe_code)]

use core::cell::RefCell;
use critical_section::Mutex;
use embex_core::explain::frame;
use embex_firmware::board::{self, between};
use embex_firmware::hostfile::HostFile;
use embex_firmware::{rejected, stack};
use embex_tasks::nav::explain::write_nfbe;
use embex_tasks::nav::explore::{self, CHECK_EPISODES, Config, FourRoomsPlanner, Nearest};

/// The planner's per-cell arrays and open set (about 19 KiB, zeroed: in `.bss`).
static PLANNER: Mutex<RefCell<FourRoomsPlanner>> = Mutex::new(RefCell::new(explore::planner()));

/// Per-run figures.
#[derive(Default)]
struct Stats {
    episodes: u32,
    records: u32,
    dropped: u32,
    steps: u32,
    seen_free: u32,
    reachable_free: u32,
    /// Instructions from the start of an episode or the end of the previous decision's logging
    /// to the next decision: planning to every frontier, then the moves and looks before it.
    between_sum: u64,
    between_max: u32,
}

#[cfg_attr(target_arch = "arm", cortex_m_rt::entry)]
#[cfg_attr(target_arch = "riscv32", riscv_rt::entry)]
fn main() -> ! {
    board::run_once(run)
}

/// Runs the check episodes; `true` when every one ran and every record was written.
fn run(cs: critical_section::CriticalSection<'_>) -> bool {
    match PLANNER.borrow(cs).try_borrow_mut() {
        Ok(mut planner) => explore_all(&mut planner),
        _ => false,
    }
}

fn explore_all(planner: &mut FourRoomsPlanner) -> bool {
    if !board::start_clock() {
        return false;
    }
    let mut frames = HostFile::create(b"embex-explore-frames.bin\0");
    let mut stats = Stats::default();
    for (episode, &(seed, gamma)) in CHECK_EPISODES.iter().enumerate() {
        let layout = explore::layout(seed, gamma);
        let mut last = board::now();
        let result = explore::run(&layout, &Config::HUMAN, &mut Nearest, planner, |d| {
            let took = between(last, board::now());
            stats.between_sum += u64::from(took);
            stats.between_max = stats.between_max.max(took);
            let record = d.record(episode as u16);
            let mut sentence: heapless::String<200> = heapless::String::new();
            let _ = write_nfbe(&record.decision, &mut sentence);
            defmt::info!(
                "episode {=usize} step {=u16} at ({=u16}, {=u16}): {=str}",
                episode,
                record.step,
                record.agent.x,
                record.agent.y,
                sentence.as_str()
            );
            let mut buf = [0u8; frame::MAX_FRAME];
            let written =
                match (frame::encode_words(stats.records, &record.to_words(), &mut buf), frames.as_mut()) {
                    (Ok(b), Some(f)) => f.write_all(b),
                    _ => false,
                };
            if !written {
                stats.dropped += 1;
            }
            stats.records += 1;
            last = board::now();
        });
        match result {
            Ok(e) => {
                defmt::info!(
                    "episode {=usize} (seed {=u64}): {=u16} steps, {=u16} decisions, saw {=u16} of {=u16} reachable free cells",
                    episode,
                    seed,
                    e.steps,
                    e.decisions,
                    e.seen_free,
                    e.reachable_free
                );
                stats.episodes += 1;
                stats.steps += u32::from(e.steps);
                stats.seen_free += u32::from(e.seen_free);
                stats.reachable_free += u32::from(e.reachable_free);
            }
            Err(e) => return rejected("exploration episode failed", e),
        }
    }
    report(&stats);
    stats.dropped == 0 && stats.records > 0
}

/// The closing line, also written to `embex-explore-stats.txt` for `embex firmware check`.
fn report(stats: &Stats) {
    let mean = stats.between_sum / u64::from(stats.records.max(1));
    let written = HostFile::create(b"embex-explore-stats.txt\0").is_some_and(|mut f| {
        f.write_fields(
            b"stats",
            &[
                (b"episodes", u64::from(stats.episodes)),
                (b"records", u64::from(stats.records)),
                (b"dropped", u64::from(stats.dropped)),
                (b"steps", u64::from(stats.steps)),
                (b"seen_free", u64::from(stats.seen_free)),
                (b"reachable_free", u64::from(stats.reachable_free)),
                (b"stack", u64::from(stack::high_water())),
                (b"insn_per_decision", mean),
                (b"insn_decision_max", u64::from(stats.between_max)),
                (b"calibration", u64::from(board::calibrate())),
            ],
        )
    });
    if !written {
        defmt::warn!("cannot write embex-explore-stats.txt on the host");
    }
    defmt::info!(
        "stats episodes={=u32} records={=u32} dropped={=u32} insn_per_decision={=u64} insn_decision_max={=u32}",
        stats.episodes,
        stats.records,
        stats.dropped,
        mean,
        stats.between_max
    );
}
