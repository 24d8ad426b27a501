//! Feature rows (the thesis's Table A.7) and labels, one row per mission second.
//!
//! | feature | meaning |
//! |---|---|
//! | `mission_timer` | seconds since the mission started (0..599) |
//! | `pos_x`, `pos_z` | the rescuer's position (m; x along the corridors, z across) |
//! | `area_present_in` | the area segment the rescuer is in, one-hot (`area_present_in_<area>`, [`COLUMNS`]): rooms `a1`..`a7`, `b1`.., `c1`.., `d1`..`d7` (rows of 7 from north to south), `west` (the vertical corridor), `hall1`, `hall2` (the two horizontal corridors) |
//! | `map_coverage` | share of the floor (1 m cells) seen so far: cells within 4 m in the rescuer's area, whole rooms once their door opens |
//! | `green_seen`, `yellow_seen` | regular (green, less critical) / critical (yellow) victims seen so far (alive when first seen: on entering their room) |
//! | `doors_seen` | doors seen so far (in the rescuer's corridor within 8 m, or the door of the room the rescuer is in) |
//! | `yellow_triaged`, `green_triaged` | victims triaged so far, by kind |
//! | `doors_opened` | doors opened so far |
//! | `green_saved_per_door`, `yellow_saved_per_door` | the thesis's two ratios: less-critical (green) / critical (yellow) victims triaged per door opened (0 before the first door) |
//! | `beep`, `beep_beep` | how often the device sounded `Beep` / `Beep Beep` so far |
//! | `map_type` | the map variant: 0 easy, 1 medium, 2 hard (fires and blocked doors) |
//!
//! Labels: `next_victim`, the kind of the next victim whose triage ends after this second,
//! binary as in the thesis (0 critical, 1 regular; none after the mission's last triage, where
//! such seconds are left out of that label's data); `knowledge`, the rescuer's condition in the
//! thesis's order ([`Condition::index`]: 0 TriageSignal, 1 TriageNoSignal, 2 NoTriageNoSignal).
//!
//! An indicator variant of the knowledge features ([`indicators`]) replaces every count by
//! whether it is non-zero, for the thesis's comparison of indicator and count knowledge models.

use super::building::{Kind, MapType};
use super::mission::{Condition, Counters, Mission};
use embex_core::background::SplitMix64;
pub use embex_tasks::triage::{AREA, AREAS, COLUMNS, FEATURES};
use std::fmt::Write;

/// Number of model input columns ([`COLUMNS`]).
pub const WIDTH: usize = COLUMNS.len();

/// One second of one mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Mission number in its set.
    pub mission: usize,
    /// The model inputs, in [`COLUMNS`] order.
    pub x: [f32; WIDTH],
    /// Next victim label (0 critical, 1 regular), `None` after the mission's last triage.
    pub next_victim: Option<usize>,
    /// Knowledge label ([`Condition::index`]).
    pub knowledge: usize,
}

/// The model inputs of one second, in [`COLUMNS`] order.
pub fn features(c: &Counters, map_type: MapType) -> [f32; WIDTH] {
    let per_door = |n: u32| if c.doors_opened == 0 { 0.0 } else { n as f32 / c.doors_opened as f32 };
    let mut x = [0.0f32; WIDTH];
    x[0] = c.t;
    x[1] = c.x;
    x[2] = c.z;
    x[AREA + c.area.min(AREAS - 1)] = 1.0;
    let rest = [
        c.coverage,
        c.green_seen as f32,
        c.yellow_seen as f32,
        c.doors_seen as f32,
        c.yellow_triaged as f32,
        c.green_triaged as f32,
        c.doors_opened as f32,
        per_door(c.green_triaged),
        per_door(c.yellow_triaged),
        c.beeps as f32,
        c.beep_beeps as f32,
        map_type.index() as f32,
    ];
    x[AREA + AREAS..].copy_from_slice(&rest);
    x
}

/// Columns holding counts (seen, triaged, doors, beeps): what [`indicators`] turns into 0/1.
pub const COUNT_COLUMNS: [&str; 8] = [
    "green_seen",
    "yellow_seen",
    "doors_seen",
    "yellow_triaged",
    "green_triaged",
    "doors_opened",
    "beep",
    "beep_beep",
];

/// `x` with every count column replaced by 1.0 where it is non-zero (the indicator model's
/// inputs).
pub fn indicators(x: &[f32; WIDTH]) -> [f32; WIDTH] {
    let mut out = *x;
    for (v, name) in out.iter_mut().zip(COLUMNS) {
        if COUNT_COLUMNS.contains(&name) && *v != 0.0 {
            *v = 1.0;
        }
    }
    out
}

/// Every second of `m` as a row.
pub fn rows(mission: usize, m: &Mission) -> Vec<Row> {
    let triages = m.triages();
    m.seconds
        .iter()
        .map(|c| {
            let next = triages.iter().find(|(t, _)| *t > c.t).map(|(_, k)| match k {
                Kind::Critical => 0,
                Kind::Regular => 1,
            });
            Row {
                mission,
                x: features(c, m.building.map_type),
                next_victim: next,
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

/// The rows as CSV: `mission,<columns>,next_victim,knowledge` (`next_victim` empty after the
/// mission's last triage).
pub fn to_csv(rows: &[Row]) -> String {
    let mut s = String::with_capacity(rows.len() * 96);
    s.push_str("mission,");
    for f in COLUMNS {
        s.push_str(f);
        s.push(',');
    }
    s.push_str("next_victim,knowledge\n");
    for r in rows {
        let _ = write!(s, "{}", r.mission);
        for v in r.x {
            let _ = write!(s, ",{v}");
        }
        match r.next_victim {
            Some(v) => {
                let _ = writeln!(s, ",{v},{}", r.knowledge);
            }
            None => {
                let _ = writeln!(s, ",,{}", r.knowledge);
            }
        }
    }
    s
}
