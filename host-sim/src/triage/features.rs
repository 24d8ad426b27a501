//! Feature rows (the thesis's Table A.7) and labels, one row per mission second.
//!
//! | feature | meaning |
//! |---|---|
//! | `mission_timer` | seconds since the mission started (0..599) |
//! | `pos_x`, `pos_z` | the rescuer's position (m; x along the corridors, z across) |
//! | `area` | the area segment the rescuer is in: rooms 0..27 (rows A, B, C, D of 7), 28 the vertical corridor, 29 and 30 the two horizontal corridors |
//! | `map_coverage` | share of the floor (1 m cells) seen so far: cells within 4 m in the rescuer's area, whole rooms once their door opens |
//! | `green_seen`, `yellow_seen` | regular / critical victims seen so far (alive when first seen: on entering their room) |
//! | `doors_seen` | doors seen so far (in the rescuer's corridor within 8 m, or the door of the room the rescuer is in) |
//! | `yellow_triaged`, `green_triaged` | victims triaged so far, by kind |
//! | `doors_opened` | doors opened so far |
//! | `saved_per_door` | `(yellow_triaged + green_triaged) / doors_opened` (0 before the first door) |
//! | `beep`, `beep_beep` | how often the device sounded `Beep` / `Beep Beep` so far |
//! | `map_type` | 0 easy, 1 medium, 2 hard (fires and blocked doors) |
//!
//! Labels: `next_triage`, the kind of the next victim whose triage ends after this second
//! (0 regular, 1 critical, 2 none: no more triages this mission); `knowledge`, the rescuer's
//! condition (0 NoTriageNoSignal, 1 TriageNoSignal, 2 TriageSignal).

use super::building::{Kind, MapType};
use super::sim::{Condition, Counters, Mission};
use embex_core::background::SplitMix64;
pub use embex_core::explain::triage::FEATURES;
use std::fmt::Write;

/// Number of features.
pub const WIDTH: usize = FEATURES.len();

/// One second of one mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Mission number in its set.
    pub mission: usize,
    /// The features, in [`FEATURES`] order.
    pub x: [f32; WIDTH],
    /// Next triage label (0 regular, 1 critical, 2 none).
    pub next_triage: usize,
    /// Knowledge label ([`Condition::index`]).
    pub knowledge: usize,
}

/// The features of one second.
pub fn features(c: &Counters, map_type: MapType) -> [f32; WIDTH] {
    let saved = (c.yellow_triaged + c.green_triaged) as f32;
    let per_door = if c.doors_opened == 0 { 0.0 } else { saved / c.doors_opened as f32 };
    [
        c.t,
        c.x,
        c.z,
        c.area as f32,
        c.coverage,
        c.green_seen as f32,
        c.yellow_seen as f32,
        c.doors_seen as f32,
        c.yellow_triaged as f32,
        c.green_triaged as f32,
        c.doors_opened as f32,
        per_door,
        c.beeps as f32,
        c.beep_beeps as f32,
        map_type.index() as f32,
    ]
}

/// Every second of `m` as a row.
pub fn rows(mission: usize, m: &Mission) -> Vec<Row> {
    let triages = m.triages();
    m.seconds
        .iter()
        .map(|c| {
            let next = triages.iter().find(|(t, _)| *t > c.t).map_or(2, |(_, k)| match k {
                Kind::Regular => 0,
                Kind::Critical => 1,
            });
            Row {
                mission,
                x: features(c, m.building.map_type),
                next_triage: next,
                knowledge: m.rescuer.condition.index(),
            }
        })
        .collect()
}

/// Mission `i` of the set seeded `seed`: condition `i % 3`, map type `(i / 3) % 3`, its own seed.
pub fn mission(seed: u64, i: usize) -> Mission {
    let condition = Condition::ALL[i % 3];
    let map_type = MapType::ALL[(i / 3) % 3];
    let mut g = SplitMix64::new(seed ^ (i as u64).wrapping_mul(0xA076_1D64_78BD_642F));
    Mission::simulate(g.next_u64(), condition, map_type)
}

/// The set of `n` missions seeded `seed`.
pub fn missions(seed: u64, n: usize) -> Vec<Mission> {
    (0..n).map(|i| mission(seed, i)).collect()
}

/// The rows as CSV: `mission,<features>,next_triage,knowledge`.
pub fn to_csv(rows: &[Row]) -> String {
    let mut s = String::with_capacity(rows.len() * 96);
    s.push_str("mission,");
    for f in FEATURES {
        s.push_str(f);
        s.push(',');
    }
    s.push_str("next_triage,knowledge\n");
    for r in rows {
        let _ = write!(s, "{}", r.mission);
        for v in r.x {
            let _ = write!(s, ",{v}");
        }
        let _ = writeln!(s, ",{},{}", r.next_triage, r.knowledge);
    }
    s
}
