//! The exploration application (`firmware/src/bin/explore.rs`): nearest-frontier exploration
//! of FourRooms maps with clutter, every decision's record and the coverage compared with the
//! host's.

use crate::firmware::{App, CALIBRATION, Check, Target, budget, runner};
use embex_io::error::{Error, Result};
use std::path::Path;

/// The exploration application (`firmware/src/bin/explore.rs`): the device explores the maps of
/// [`CHECK_EPISODES`](embex_tasks::nav::explore::CHECK_EPISODES) with NFBE and frames every
/// decision; the host runs the same episodes and every record is compared, then the coverage. Prints `app=explore
/// target=thumbv7em-none-eabihf records=...` (`insn_per_step` is per decision).
pub fn check(args: &Check, work: &Path) -> Result<()> {
    use embex_tasks::nav::explore::{self, CHECK_EPISODES, Config, Nearest, RECORD_WORDS};
    let budget = budget(App::Explore, Target::M4f)?;
    let dir = work.join("explore");
    std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
    eprintln!("building the exploration application (--bin explore)");
    let elf = runner::build(&args.firmware, Target::M4f, App::Explore, &[])?;
    let (flash, ram) = runner::elf_sizes(&elf)?;
    let log = runner::run_qemu(Target::M4f, &elf, &dir, args.timeout)?;
    runner::keep_log(&elf, &dir, &log)?;

    let mut host = Vec::new();
    let (mut seen, mut reachable) = (0u64, 0u64);
    let mut planner = Box::new(explore::planner());
    for (episode, &(seed, gamma)) in CHECK_EPISODES.iter().enumerate() {
        let e =
            explore::run(&explore::layout(seed, gamma), &Config::HUMAN, &mut Nearest, &mut planner, |d| {
                host.push(d.record(episode as u16))
            })
            .map_err(|e| Error::usage(format!("exploration episode {episode} on the host: {e}")))?;
        seen += u64::from(e.seen_free);
        reachable += u64::from(e.reachable_free);
    }

    let (stats, frames_path, bytes) =
        runner::AppOutput::read_raw(&dir, "explore", "the exploration application")?;
    let mut scratch = [0u8; embex_core::explain::frame::MAX_FRAME];
    let device: Vec<Option<(u32, explore::Record)>> = bytes
        .split(|b| *b == 0)
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (seq, words) =
                embex_core::explain::frame::decode_words::<RECORD_WORDS>(p, &mut scratch).ok()?;
            Some((seq, explore::Record::from_words(&words)?))
        })
        .collect();
    let matches = |i: usize, h: &explore::Record| {
        device.get(i).is_some_and(|d| d.is_some_and(|(seq, r)| seq as usize == i && r == *h))
    };
    let identical = host.iter().enumerate().filter(|(i, h)| matches(*i, h)).count();
    let field = |key: &str| stats.field(key);
    let (stack, per_decision, decision_max) =
        (field("stack")?, field("insn_per_decision")?, field("insn_decision_max")?);
    println!(
        "app=explore target=thumbv7em-none-eabihf records={} identical={identical} flash={flash} ram={ram} stack={stack} insn_per_step={per_decision}",
        host.len()
    );
    println!("step app=explore mean={per_decision} max={decision_max}");
    println!("budget app=explore {}", budget.line());
    let (dev_seen, dev_reachable) = (field("seen_free")?, field("reachable_free")?);
    let calibration = field("calibration")?;
    eprintln!(
        "explore: {} decisions over {} episodes ({} on the device); coverage {dev_seen} of {dev_reachable} reachable free cells on the device, {seen} of {reachable} on the host; calibration loop {calibration} of {CALIBRATION}",
        host.len(),
        CHECK_EPISODES.len(),
        device.len()
    );
    if identical != host.len() || device.len() != host.len() {
        let first = host.iter().enumerate().position(|(i, h)| !matches(i, h)).unwrap_or(host.len());
        return Err(Error::file(
            &frames_path,
            format!(
                "exploration record {first} differs between the device and the host ({identical} of {} identical, {} on the device)",
                host.len(),
                device.len()
            ),
        ));
    }
    if (dev_seen, dev_reachable) != (seen, reachable) {
        return Err(Error::file(
            &stats.path,
            format!(
                "the device saw {dev_seen} of {dev_reachable} free cells, the host {seen} of {reachable}"
            ),
        ));
    }
    stats.check_calibration(calibration)?;
    let over = budget.over(flash, ram, stack, decision_max, (0, 0));
    if !over.is_empty() {
        return Err(Error::file(&elf, over.join("; ")));
    }
    Ok(())
}
