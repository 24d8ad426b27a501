//! One seeded mission: a simulated rescuer searching the [`Building`] for ten minutes.
//!
//! The mission runs in ticks of [`TICK`] seconds. The rescuer walks at its own speed along
//! corridor centre lines, clears rubble, opens doors, enters rooms (seeing the victims in them)
//! and triages victims; a critical victim not triaged by 300 s dies, and a triage that would end
//! after its victim's expiry fails. Every second the [`Counters`] (the thesis's Table A.7) are
//! recorded; every beep, opened door and triage is an [`Event`].
//!
//! The proximity device: when the rescuer comes within [`BEEP_RANGE`] of a door, it sounds
//! `Beep Beep` if the room holds a living, untriaged critical victim, else `Beep` if it holds a
//! living, untriaged regular victim, else nothing. The device beeps in every condition; what
//! differs is what the rescuer was told (the [`Condition`]).
//!
//! Rescuers choose the next room by a softmax over walking distance (nearer is likelier, with a
//! per-rescuer temperature) and differ by condition:
//! - `NoTriageNoSignal` triages victims in the order it meets them (a few still favour the
//!   critical ones, as people do without being told);
//! - `TriageNoSignal` triages critical victims first and, before 300 s, leaves rooms holding
//!   only regular victims for later (with a per-rescuer compliance), ignoring the beeps (a few
//!   work the device out anyway);
//! - `TriageSignal` does the same and also skips rooms whose door stays silent and puts off
//!   rooms that only `Beep` (with a compliance of its own).
//!
//! Speed, pauses, temperature and compliances are drawn per rescuer, so the conditions overlap.

use super::building::uniform;
use super::building::{self, Building, CORRIDORS, Kind, MapType, ROOMS};
use embex_core::background::SplitMix64;
use std::collections::VecDeque;

type Route = Vec<(f32, f32)>;

/// Simulation step (s).
pub const TICK: f32 = 0.5;
/// Mission length (s).
pub const MISSION_SECONDS: usize = 600;
/// The device reacts to doors within this distance (m).
pub const BEEP_RANGE: f32 = 2.5;
/// Doors in the rescuer's corridor within this distance (m) count as seen.
pub const SIGHT: f32 = 8.0;

/// What the rescuer was told before the mission (the knowledge label).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Condition {
    /// Told to prioritise critical victims and what the beeps mean.
    TriageSignal,
    /// Told to prioritise critical victims, not told what the beeps mean.
    TriageNoSignal,
    /// Told neither.
    NoTriageNoSignal,
}

impl Condition {
    /// All conditions, in label order (the thesis's: 1 TriageSignal, 2 TriageNoSignal,
    /// 3 NoTriageNoSignal, here from 0).
    pub const ALL: [Condition; 3] =
        [Condition::TriageSignal, Condition::TriageNoSignal, Condition::NoTriageNoSignal];
    /// The label value.
    pub fn index(self) -> usize {
        self as usize
    }
    /// The name in the thesis.
    pub fn name(self) -> &'static str {
        match self {
            Condition::NoTriageNoSignal => "NoTriageNoSignal",
            Condition::TriageNoSignal => "TriageNoSignal",
            Condition::TriageSignal => "TriageSignal",
        }
    }
}

/// The two sounds of the device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Beep {
    /// A living, untriaged regular victim (and no critical one) is behind the door.
    Beep,
    /// A living, untriaged critical victim is behind the door.
    BeepBeep,
}

/// Something that happened, with its mission time (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The device sounded at the door of `room`, the rescuer at `(x, z)`.
    Beep {
        /// Mission time (s).
        t: f32,
        /// The room behind the door.
        room: usize,
        /// What it sounded.
        beep: Beep,
        /// Rescuer position.
        x: f32,
        /// Rescuer position.
        z: f32,
    },
    /// A door was opened.
    DoorOpened {
        /// Mission time (s).
        t: f32,
        /// Its room.
        room: usize,
    },
    /// A victim's triage ended successfully.
    Triaged {
        /// Mission time (s).
        t: f32,
        /// Victim index in [`Building::victims`].
        victim: usize,
    },
    /// A victim died untriaged (critical victims at 300 s).
    Expired {
        /// Mission time (s).
        t: f32,
        /// Victim index.
        victim: usize,
    },
}

/// The per-second state the features are made of (the thesis's Table A.7).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Counters {
    /// Seconds since the mission started.
    pub t: f32,
    /// Position (m).
    pub x: f32,
    /// Position (m).
    pub z: f32,
    /// Area segment id.
    pub area: usize,
    /// Share of the floor seen, 0..1.
    pub coverage: f32,
    /// Regular victims seen.
    pub green_seen: u32,
    /// Critical victims seen (alive when seen).
    pub yellow_seen: u32,
    /// Doors seen.
    pub doors_seen: u32,
    /// Critical victims triaged.
    pub yellow_triaged: u32,
    /// Regular victims triaged.
    pub green_triaged: u32,
    /// Doors opened.
    pub doors_opened: u32,
    /// `Beep`s heard.
    pub beeps: u32,
    /// `Beep Beep`s heard.
    pub beep_beeps: u32,
}

/// A rescuer's habits, drawn per mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rescuer {
    /// What it was told.
    pub condition: Condition,
    /// Walking speed (m/s).
    pub speed: f32,
    /// Seconds spent looking around a room on entering it.
    pub search: f32,
    /// Softmax temperature of room choice over distance (m).
    pub temperature: f32,
    /// Chance per tick of a short pause while walking.
    pub pause_rate: f32,
    /// Chance of triaging a critical victim first when both kinds are in the room.
    pub critical_first: f32,
    /// Chance of leaving a room with only regular victims for later (before 300 s).
    pub defer_regular: f32,
    /// Chance of skipping a room whose door stayed silent.
    pub skip_silent: f32,
    /// Chance of putting off a room that only `Beep`s (before 300 s).
    pub defer_beep: f32,
}

impl Rescuer {
    /// Draws a rescuer of `condition`.
    pub fn draw(condition: Condition, rng: &mut SplitMix64) -> Rescuer {
        let mut u = |lo: f32, hi: f32| lo + (hi - lo) * uniform(rng);
        let speed = u(1.6, 3.0);
        let search = u(2.0, 6.0);
        let temperature = u(4.0, 16.0);
        let pause_rate = u(0.005, 0.04);
        let (critical_first, defer_regular, skip_silent, defer_beep) = match condition {
            Condition::NoTriageNoSignal => (u(0.0, 0.5), u(0.0, 0.15), u(0.0, 0.15), 0.0),
            Condition::TriageNoSignal => (u(0.6, 1.0), u(0.35, 0.9), u(0.0, 0.25), u(0.0, 0.2)),
            Condition::TriageSignal => (u(0.6, 1.0), u(0.35, 0.9), u(0.45, 0.95), u(0.3, 0.9)),
        };
        Rescuer {
            condition,
            speed,
            search,
            temperature,
            pause_rate,
            critical_first,
            defer_regular,
            skip_silent,
            defer_beep,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    MoveTo(f32, f32),
    Wait(f32, Work),
    /// At the front of a door: decide, then clear, open, enter.
    Door(usize),
    /// Entered the room: see what is in it.
    Look(usize),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Work {
    Pause,
    Rubble(usize),
    Open(usize),
    Triage(usize),
}

/// What the rescuer believes about a room.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Belief {
    Unknown,
    /// Entered, or seen on fire.
    Done,
    /// Left for later (regular victims only).
    Later,
    /// Not worth entering (silent door).
    Skip,
}

/// A simulated mission.
#[derive(Debug, Clone)]
pub struct Mission {
    /// The map.
    pub building: Building,
    /// The rescuer.
    pub rescuer: Rescuer,
    /// State at the start of every second `0..MISSION_SECONDS`.
    pub seconds: Vec<Counters>,
    /// Everything that happened, in time order.
    pub events: Vec<Event>,
    /// Points scored.
    pub points: u32,
}

struct State<'a> {
    b: &'a Building,
    r: Rescuer,
    rng: SplitMix64,
    t: f32,
    pos: (f32, f32),
    plan: VecDeque<Step>,
    belief: Vec<Belief>,
    heard: Vec<bool>,
    in_range: Vec<bool>,
    opened: Vec<bool>,
    cleared: Vec<bool>,
    triaged: Vec<bool>,
    dead: Vec<bool>,
    seen_victim: Vec<bool>,
    seen_door: Vec<bool>,
    seen_cell: Vec<bool>,
    seen_cells: usize,
    floor_cells: usize,
    c: Counters,
    events: Vec<Event>,
    points: u32,
}

const GRID_W: usize = building::WIDTH as usize;
const GRID_H: usize = building::DEPTH as usize;

impl State<'_> {
    fn area(&self) -> usize {
        self.b.area_of(self.pos.0, self.pos.1)
    }

    fn alive(&self, v: usize) -> bool {
        !self.triaged[v] && !self.dead[v] && self.t < self.b.victims[v].kind.expires()
    }

    fn beep_of(&self, room: usize) -> Option<Beep> {
        let here = |k: Kind| {
            self.b.victims.iter().enumerate().any(|(i, v)| v.room == room && v.kind == k && self.alive(i))
        };
        if here(Kind::Critical) {
            Some(Beep::BeepBeep)
        } else if here(Kind::Regular) {
            Some(Beep::Beep)
        } else {
            None
        }
    }

    fn see_cells(&mut self, area: usize, centre: Option<(f32, f32)>, radius: f32) {
        let a = self.b.areas[area];
        for z in a.z0 as usize..a.z1 as usize {
            for x in a.x0 as usize..a.x1 as usize {
                if let Some((cx, cz)) = centre {
                    let (dx, dz) = (x as f32 + 0.5 - cx, z as f32 + 0.5 - cz);
                    if dx * dx + dz * dz > radius * radius {
                        continue;
                    }
                }
                let i = z * GRID_W + x;
                if !self.seen_cell[i] {
                    self.seen_cell[i] = true;
                    self.seen_cells += 1;
                }
            }
        }
    }

    /// After moving: the device, doors in sight, floor in sight.
    fn sense(&mut self) {
        let area = self.area();
        for room in 0..ROOMS {
            let d = self.b.doors[room];
            let dist = ((d.x - self.pos.0).powi(2) + (d.z - self.pos.1).powi(2)).sqrt();
            let near = dist <= BEEP_RANGE;
            if near && !self.in_range[room] {
                let beep = self.beep_of(room);
                if let Some(beep) = beep {
                    self.events.push(Event::Beep { t: self.t, room, beep, x: self.pos.0, z: self.pos.1 });
                    match beep {
                        Beep::Beep => self.c.beeps += 1,
                        Beep::BeepBeep => self.c.beep_beeps += 1,
                    }
                }
                if !self.heard[room] && self.belief[room] == Belief::Unknown {
                    self.heard[room] = true;
                    let u = uniform(&mut self.rng);
                    match beep {
                        None if u < self.r.skip_silent => self.belief[room] = Belief::Skip,
                        Some(Beep::Beep) if self.t < 300.0 && u < self.r.defer_beep => {
                            self.belief[room] = Belief::Later
                        }
                        _ => {}
                    }
                }
            }
            self.in_range[room] = near;
            let visible = if area < ROOMS {
                area == room
            } else {
                CORRIDORS.iter().position(|&c| c == area) == Some(d.corridor) && dist <= SIGHT
            };
            if visible && !self.seen_door[room] {
                self.seen_door[room] = true;
                self.c.doors_seen += 1;
            }
        }
        self.see_cells(area, Some(self.pos), 4.0);
    }

    fn nearest_victim(&self, room: usize, kind: Option<Kind>) -> Option<usize> {
        let d = |i: usize| {
            let v = self.b.victims[i];
            (v.x - self.pos.0).powi(2) + (v.z - self.pos.1).powi(2)
        };
        (0..self.b.victims.len())
            .filter(|&i| {
                let v = self.b.victims[i];
                v.room == room && self.alive(i) && kind.is_none_or(|k| v.kind == k)
            })
            .min_by(|&a, &b| d(a).total_cmp(&d(b)))
    }

    fn triage(&mut self, v: usize) {
        let victim = self.b.victims[v];
        // Stand next to the victim.
        let dx = if victim.x > self.pos.0 { -0.5 } else { 0.5 };
        self.plan.push_back(Step::MoveTo(victim.x + dx, victim.z));
        self.plan.push_back(Step::Wait(victim.kind.triage_seconds(), Work::Triage(v)));
    }

    fn decide(&mut self) {
        let area = self.area();
        let prioritise = self.r.condition != Condition::NoTriageNoSignal;
        if area < ROOMS && self.belief[area] == Belief::Done {
            let critical = self.nearest_victim(area, Some(Kind::Critical)).filter(|_| self.t + 17.0 < 300.0);
            let regular = self.nearest_victim(area, Some(Kind::Regular));
            let any = self
                .nearest_victim(area, None)
                .filter(|&v| self.b.victims[v].kind == Kind::Regular || self.t < 300.0);
            let u = uniform(&mut self.rng);
            let pick = match (critical, regular) {
                (Some(c), _) if u < self.r.critical_first => Some(c),
                (None, Some(g)) if self.t < 280.0 => {
                    // Only regular victims here: leave them for later or not.
                    let rate = if prioritise { self.r.defer_regular } else { self.r.defer_regular * 0.5 };
                    if self.any_unknown() && uniform(&mut self.rng) < rate {
                        self.belief[area] = Belief::Later;
                        None
                    } else {
                        Some(g)
                    }
                }
                _ => any,
            };
            if let Some(v) = pick {
                self.triage(v);
                return;
            }
        }
        self.choose_room(area);
    }

    fn any_unknown(&self) -> bool {
        self.belief.contains(&Belief::Unknown)
    }

    fn choose_room(&mut self, area: usize) {
        let late = self.t >= 290.0 || !self.any_unknown();
        // (room, route, route length)
        let mut cands: Vec<(usize, Route, f32)> = Vec::new();
        for room in 0..ROOMS {
            let ok = match self.belief[room] {
                Belief::Unknown => true,
                Belief::Later => late,
                Belief::Skip | Belief::Done => false,
            };
            if !ok || room == area {
                continue;
            }
            let route = self.b.route(self.pos, area, self.b.inside(room), room);
            let len = Building::length(self.pos, &route);
            cands.push((room, route, len));
        }
        if cands.is_empty() {
            // Nothing left to search: go over skipped rooms, else idle.
            for b in self.belief.iter_mut() {
                if *b == Belief::Skip {
                    *b = Belief::Unknown;
                }
            }
            self.plan.push_back(Step::Wait(1.0, Work::Pause));
            return;
        }
        let best = cands.iter().map(|c| c.2).fold(f32::INFINITY, f32::min);
        let w: Vec<f32> = cands.iter().map(|c| (-(c.2 - best) / self.r.temperature).exp()).collect();
        let total: f32 = w.iter().sum();
        let mut u = uniform(&mut self.rng) * total;
        let mut chosen = cands.len() - 1;
        for (i, wi) in w.iter().enumerate() {
            if u < *wi {
                chosen = i;
                break;
            }
            u -= wi;
        }
        let (room, route, _) = cands.swap_remove(chosen);
        // The route ends door, inside: walk to the front of the door and decide there.
        for &(x, z) in route.iter().take(route.len().saturating_sub(2)) {
            self.plan.push_back(Step::MoveTo(x, z));
        }
        self.plan.push_back(Step::Door(room));
    }

    fn at_door(&mut self, room: usize) {
        if self.belief[room] == Belief::Skip
            || (self.belief[room] == Belief::Later && self.t < 290.0 && self.any_unknown())
        {
            return;
        }
        let d = self.b.doors[room];
        let inside = self.b.inside(room);
        let mut steps = Vec::new();
        if self.b.rubble[room] && !self.cleared[room] {
            steps.push(Step::Wait(building::RUBBLE_SECONDS, Work::Rubble(room)));
        }
        if !self.opened[room] {
            steps.push(Step::Wait(1.0, Work::Open(room)));
        }
        steps.push(Step::MoveTo(d.x, d.z));
        steps.push(Step::MoveTo(inside.0, inside.1));
        steps.push(Step::Wait(self.r.search, Work::Pause));
        steps.push(Step::Look(room));
        for s in steps.into_iter().rev() {
            self.plan.push_front(s);
        }
    }

    fn finish(&mut self, work: Work) {
        match work {
            Work::Pause => {}
            Work::Rubble(room) => self.cleared[room] = true,
            Work::Open(room) => {
                self.opened[room] = true;
                self.c.doors_opened += 1;
                self.events.push(Event::DoorOpened { t: self.t, room });
                if self.b.fire[room] {
                    self.belief[room] = Belief::Done;
                    self.see_cells(room, None, 0.0);
                    self.plan.clear();
                }
            }
            Work::Triage(v) => {
                if self.alive(v) && self.t <= self.b.victims[v].kind.expires() {
                    self.triaged[v] = true;
                    let kind = self.b.victims[v].kind;
                    match kind {
                        Kind::Critical => self.c.yellow_triaged += 1,
                        Kind::Regular => self.c.green_triaged += 1,
                    }
                    self.points += kind.points();
                    self.events.push(Event::Triaged { t: self.t, victim: v });
                }
            }
        }
    }

    fn look(&mut self, room: usize) {
        self.belief[room] = Belief::Done;
        self.see_cells(room, None, 0.0);
        for (i, v) in self.b.victims.iter().enumerate() {
            if v.room == room && !self.seen_victim[i] && self.alive(i) {
                self.seen_victim[i] = true;
                match v.kind {
                    Kind::Critical => self.c.yellow_seen += 1,
                    Kind::Regular => self.c.green_seen += 1,
                }
            }
        }
    }

    /// Advances one tick.
    fn tick(&mut self) {
        let end = self.t + TICK;
        let mut guard = 0;
        while self.t < end - 1e-6 && guard < 64 {
            guard += 1;
            let Some(step) = self.plan.front_mut() else {
                self.decide();
                continue;
            };
            match step {
                Step::MoveTo(x, z) => {
                    let (x, z) = (*x, *z);
                    let dist = ((x - self.pos.0).powi(2) + (z - self.pos.1).powi(2)).sqrt();
                    let can = self.r.speed * (end - self.t);
                    if dist <= can {
                        self.t += dist / self.r.speed;
                        self.pos = (x, z);
                        self.plan.pop_front();
                    } else {
                        let f = can / dist;
                        self.pos = (self.pos.0 + f * (x - self.pos.0), self.pos.1 + f * (z - self.pos.1));
                        self.t = end;
                    }
                    self.sense();
                }
                Step::Wait(left, work) => {
                    let work = *work;
                    if *left <= end - self.t {
                        self.t += *left;
                        self.plan.pop_front();
                        self.finish(work);
                    } else {
                        *left -= end - self.t;
                        self.t = end;
                    }
                }
                Step::Door(room) => {
                    let room = *room;
                    self.plan.pop_front();
                    self.at_door(room);
                }
                Step::Look(room) => {
                    let room = *room;
                    self.plan.pop_front();
                    self.look(room);
                }
            }
            self.expire();
        }
        self.t = end;
        if matches!(self.plan.front(), Some(Step::MoveTo(..))) && uniform(&mut self.rng) < self.r.pause_rate {
            let secs = 1.0 + 3.0 * uniform(&mut self.rng);
            self.plan.push_front(Step::Wait(secs, Work::Pause));
        }
        self.expire();
    }

    fn expire(&mut self) {
        for (i, v) in self.b.victims.iter().enumerate() {
            if !self.triaged[i] && !self.dead[i] && self.t >= v.kind.expires() {
                self.dead[i] = true;
                self.events.push(Event::Expired { t: v.kind.expires(), victim: i });
            }
        }
    }
}

impl Mission {
    /// Simulates a mission on a map of `map_type` for a rescuer of `condition`, all drawn from
    /// `seed`.
    pub fn simulate(seed: u64, condition: Condition, map_type: MapType) -> Mission {
        let mut rng = SplitMix64::new(seed);
        let building = Building::generate(map_type, &mut rng);
        let rescuer = Rescuer::draw(condition, &mut rng);
        let n = building.victims.len();
        let floor_cells = building.areas.iter().map(|a| a.size() as usize).sum();
        let start = (building::VERTICAL_X, 19.0);
        let mut s = State {
            b: &building,
            r: rescuer,
            rng: SplitMix64::new(rng.next_u64()),
            t: 0.0,
            pos: start,
            plan: VecDeque::new(),
            belief: vec![Belief::Unknown; ROOMS],
            heard: vec![false; ROOMS],
            in_range: vec![false; ROOMS],
            opened: vec![false; ROOMS],
            cleared: vec![false; ROOMS],
            triaged: vec![false; n],
            dead: vec![false; n],
            seen_victim: vec![false; n],
            seen_door: vec![false; ROOMS],
            seen_cell: vec![false; GRID_W * GRID_H],
            seen_cells: 0,
            floor_cells,
            c: Counters::default(),
            events: Vec::new(),
            points: 0,
        };
        s.sense();
        let mut seconds = Vec::with_capacity(MISSION_SECONDS);
        let ticks_per_second = (1.0 / TICK) as usize;
        for sec in 0..MISSION_SECONDS {
            let mut c = s.c;
            c.t = sec as f32;
            c.x = s.pos.0;
            c.z = s.pos.1;
            c.area = s.area();
            c.coverage = s.seen_cells as f32 / s.floor_cells as f32;
            seconds.push(c);
            for _ in 0..ticks_per_second {
                s.tick();
            }
        }
        let (events, points) = (s.events, s.points);
        Mission { building, rescuer, seconds, events, points }
    }

    /// Mission times (s) and kinds of the triages, in order.
    pub fn triages(&self) -> Vec<(f32, Kind)> {
        self.events
            .iter()
            .filter_map(|e| match *e {
                Event::Triaged { t, victim } => Some((t, self.building.victims[victim].kind)),
                _ => None,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::triage::features;

    fn sample() -> Vec<Mission> {
        features::missions(11, 18)
    }

    #[test]
    fn critical_victims_expire_at_five_minutes() {
        for m in sample() {
            for (i, v) in m.building.victims.iter().enumerate() {
                let triaged = m.events.iter().find_map(|e| match *e {
                    Event::Triaged { t, victim } if victim == i => Some(t),
                    _ => None,
                });
                let expired = m.events.iter().find_map(|e| match *e {
                    Event::Expired { t, victim } if victim == i => Some(t),
                    _ => None,
                });
                match (triaged, expired) {
                    (Some(t), None) => assert!(t <= v.kind.expires(), "victim {i} triaged at {t}"),
                    (None, Some(t)) => assert_eq!(t, v.kind.expires()),
                    (None, None) => {
                        assert_eq!(v.kind, Kind::Regular, "critical victim {i} neither saved nor dead")
                    }
                    (Some(_), Some(_)) => panic!("victim {i} both triaged and expired"),
                }
            }
        }
    }

    #[test]
    fn points_and_counters_add_up() {
        for m in sample() {
            let triages = m.triages();
            let yellow = triages.iter().filter(|(_, k)| *k == Kind::Critical).count() as u32;
            let green = triages.len() as u32 - yellow;
            assert_eq!(m.points, 25 * yellow + 10 * green);
            // Counters at second s count the events before s (the last second lags by at most one).
            let last = m.seconds.last().unwrap();
            let before = |s: f32| triages.iter().filter(|(t, _)| *t < s).count() as u32;
            assert_eq!(last.yellow_triaged + last.green_triaged, before(last.t + 1e-4));
            assert!(last.yellow_triaged <= yellow && last.green_triaged <= green);
            assert!(yellow <= building::CRITICAL as u32 && green <= building::REGULAR as u32);
            // One triage at a time: completions are at least a triage apart.
            for w in triages.windows(2) {
                assert!(w[1].0 - w[0].0 >= w[1].1.triage_seconds() - 1e-3, "{w:?}");
            }
            for s in m.seconds.windows(2) {
                assert!(s[1].coverage >= s[0].coverage && s[1].doors_opened >= s[0].doors_opened);
            }
        }
    }

    #[test]
    fn beeps_only_near_doors_of_living_victims() {
        let mut heard = [0usize; 2];
        for m in sample() {
            for e in &m.events {
                let Event::Beep { t, room, beep, x, z } = *e else { continue };
                let d = m.building.doors[room];
                assert!(((d.x - x).powi(2) + (d.z - z).powi(2)).sqrt() <= BEEP_RANGE + 1e-4);
                let alive = |k: Kind| {
                    m.building.victims.iter().enumerate().any(|(i, v)| {
                        v.room == room
                            && v.kind == k
                            && t < v.kind.expires()
                            && !m.events.iter().any(
                                |e| matches!(*e, Event::Triaged { t: tt, victim } if victim == i && tt <= t),
                            )
                    })
                };
                match beep {
                    Beep::BeepBeep => assert!(alive(Kind::Critical), "Beep Beep at {t} s, room {room}"),
                    Beep::Beep => {
                        assert!(alive(Kind::Regular) && !alive(Kind::Critical), "Beep at {t} s, room {room}")
                    }
                }
                heard[beep as usize] += 1;
            }
        }
        assert!(heard[0] > 0 && heard[1] > 0, "{heard:?}");
    }

    #[test]
    fn missions_are_reproducible_from_the_seed() {
        let rows = |seed| {
            features::missions(seed, 6)
                .iter()
                .enumerate()
                .flat_map(|(i, m)| features::rows(i, m))
                .collect::<Vec<_>>()
        };
        let a = rows(4);
        assert_eq!(a, rows(4));
        assert_ne!(a, rows(5));
    }

    #[test]
    fn conditions_differ_on_average() {
        // The knowledge the rescuers were given shows, though individuals overlap.
        let ms = features::missions(3, 60);
        let mean = |c: Condition, f: &dyn Fn(&Mission) -> f32| {
            let v: Vec<f32> = ms.iter().filter(|m| m.rescuer.condition == c).map(f).collect();
            v.iter().sum::<f32>() / v.len() as f32
        };
        let yellow = |m: &Mission| m.seconds.last().unwrap().yellow_triaged as f32;
        let opened = |m: &Mission| m.seconds.last().unwrap().doors_opened as f32;
        assert!(mean(Condition::TriageNoSignal, &yellow) > mean(Condition::NoTriageNoSignal, &yellow));
        assert!(mean(Condition::TriageSignal, &opened) < mean(Condition::TriageNoSignal, &opened));
    }
}
