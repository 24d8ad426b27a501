//! The office building: area segments (rooms, corridors) on a metre grid, their doors, the
//! victims, rubble and fires of one seeded map.
//!
//! Layout (x right, z down, metres; rectangles half-open `[x0, x1) x [z0, z1)`):
//!
//! ```text
//!  z  0 +---+--A0--+--A1--+ ... +--A6--+   row A: rooms, doors on z = 8 to corridor 1
//!     8 | V |======= corridor 1 =======|   corridor 1: x 3..59, z 8..11
//!    11 | e +--B0--+--B1--+ ... +--B6--+   row B: doors on z = 11 to corridor 1
//!    19 | r +--C0--+--C1--+ ... +--C6--+   row C: doors on z = 27 to corridor 2
//!    27 | t |======= corridor 2 =======|   corridor 2: x 3..59, z 27..30
//!    30 +---+--D0--+--D1--+ ... +--D6--+   row D: doors on z = 30 to corridor 2
//!    38
//! ```
//!
//! The vertical corridor (x 0..3, z 8..30) joins the two horizontal ones. Each of the 28 rooms
//! (8 m x 8 m) has one door at the middle of its corridor side. A map of type easy / medium /
//! hard has 1 / 2 / 3 rooms on fire (no victims; the rescuer sees the fire when the door opens
//! and does not enter) and 2 / 4 / 6 doors blocked by rubble (cleared in [`RUBBLE_SECONDS`]).

use embex_core::background::SplitMix64;

/// Rooms per row.
pub const ROOMS_PER_ROW: usize = 7;
/// Room side (m).
pub const ROOM_SIDE: f32 = 8.0;
/// Rooms in the building.
pub const ROOMS: usize = 4 * ROOMS_PER_ROW;
/// Areas: the rooms, then the vertical corridor, corridor 1 and corridor 2.
pub const AREAS: usize = ROOMS + 3;
/// Building width (m).
pub const WIDTH: f32 = 3.0 + ROOM_SIDE * ROOMS_PER_ROW as f32;
/// Building depth (m).
pub const DEPTH: f32 = 38.0;
/// Area id of the vertical corridor.
pub const VERTICAL: usize = ROOMS;
/// Area ids of the two horizontal corridors.
pub const CORRIDORS: [usize; 2] = [ROOMS + 1, ROOMS + 2];
/// Centre lines (z) of the two horizontal corridors.
pub const CORRIDOR_Z: [f32; 2] = [9.5, 28.5];
/// Centre line (x) of the vertical corridor.
pub const VERTICAL_X: f32 = 1.5;
/// Seconds to clear the rubble in front of a blocked door.
pub const RUBBLE_SECONDS: f32 = 5.0;

/// How far a door point lies off the wall of a room whose corridor side is its top edge (m).
const DOOR_INSET: f32 = 0.01;

/// Critical (yellow) victims per map.
pub const CRITICAL: usize = 10;
/// Regular (green) victims per map.
pub const REGULAR: usize = 24;

/// Kinds of victim.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Green: expires at 600 s, 7.5 s to triage, 10 points.
    Regular,
    /// Yellow: expires at 300 s, 15 s to triage, 25 points.
    Critical,
}

impl Kind {
    /// Mission time (s) at which an untriaged victim of this kind dies.
    pub fn expires(self) -> f32 {
        match self {
            Kind::Regular => 600.0,
            Kind::Critical => 300.0,
        }
    }
    /// Seconds of triage.
    pub fn triage_seconds(self) -> f32 {
        match self {
            Kind::Regular => 7.5,
            Kind::Critical => 15.0,
        }
    }
    /// Points for a triaged victim.
    pub fn points(self) -> u32 {
        match self {
            Kind::Regular => 10,
            Kind::Critical => 25,
        }
    }
}

/// Map difficulty (the thesis's map type feature).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapType {
    /// 1 fire, 2 blocked doors.
    Easy,
    /// 2 fires, 4 blocked doors.
    Medium,
    /// 3 fires, 6 blocked doors.
    Hard,
}

impl MapType {
    /// All map types, in feature order (0, 1, 2).
    pub const ALL: [MapType; 3] = [MapType::Easy, MapType::Medium, MapType::Hard];
    /// The feature value.
    pub fn index(self) -> usize {
        self as usize
    }
    fn fires(self) -> usize {
        self.index() + 1
    }
    fn blockages(self) -> usize {
        2 * (self.index() + 1)
    }
}

/// An axis-aligned area segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Area {
    /// Left edge (m).
    pub x0: f32,
    /// Top edge (m).
    pub z0: f32,
    /// Right edge (m, exclusive).
    pub x1: f32,
    /// Bottom edge (m, exclusive).
    pub z1: f32,
}

impl Area {
    /// Whether `(x, z)` lies inside.
    pub fn contains(&self, x: f32, z: f32) -> bool {
        x >= self.x0 && x < self.x1 && z >= self.z0 && z < self.z1
    }
    /// Floor area (m^2).
    pub fn size(&self) -> f32 {
        (self.x1 - self.x0) * (self.z1 - self.z0)
    }
}

/// A room's door.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Door {
    /// Position on the wall (m).
    pub x: f32,
    /// Position on the wall (m).
    pub z: f32,
    /// Which horizontal corridor (0 or 1) it opens onto.
    pub corridor: usize,
    /// Unit step (z) from the door into the room.
    pub inward: f32,
}

/// A victim.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Victim {
    /// Regular or critical.
    pub kind: Kind,
    /// The room it lies in.
    pub room: usize,
    /// Position (m).
    pub x: f32,
    /// Position (m).
    pub z: f32,
}

/// One seeded map.
#[derive(Debug, Clone, PartialEq)]
pub struct Building {
    /// Rooms (ids `0..ROOMS`), then the corridors.
    pub areas: Vec<Area>,
    /// Door of room `i`.
    pub doors: Vec<Door>,
    /// Whether room `i` is on fire.
    pub fire: Vec<bool>,
    /// Whether the door of room `i` is blocked by rubble.
    pub rubble: Vec<bool>,
    /// The victims, critical ones first.
    pub victims: Vec<Victim>,
    /// Difficulty.
    pub map_type: MapType,
}

/// A uniform float in `[0, 1)`.
pub fn uniform(rng: &mut SplitMix64) -> f32 {
    (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32
}

/// Picks `n` distinct values of `0..len` (partial Fisher-Yates).
fn pick(rng: &mut SplitMix64, len: usize, n: usize, exclude: &[bool]) -> Vec<usize> {
    let mut pool: Vec<usize> = (0..len).filter(|&i| !exclude.get(i).copied().unwrap_or(false)).collect();
    let n = n.min(pool.len());
    for i in 0..n {
        let j = i + rng.below_or_equal((pool.len() - 1 - i) as u64) as usize;
        pool.swap(i, j);
    }
    pool.truncate(n);
    pool
}

impl Building {
    /// The map of `map_type` drawn from `rng`.
    pub fn generate(map_type: MapType, rng: &mut SplitMix64) -> Building {
        let mut areas = Vec::with_capacity(AREAS);
        let mut doors = Vec::with_capacity(ROOMS);
        // (row top z, door z, corridor, inward)
        // A door is a point just on the corridor side of the wall (areas are half-open).
        let (b, d) = (11.0 - DOOR_INSET, 30.0 - DOOR_INSET);
        let rows = [(0.0, 8.0, 0, -1.0), (11.0, b, 0, 1.0), (19.0, 27.0, 1, -1.0), (30.0, d, 1, 1.0)];
        for &(z0, dz, corridor, inward) in &rows {
            for i in 0..ROOMS_PER_ROW {
                let x0 = 3.0 + ROOM_SIDE * i as f32;
                areas.push(Area { x0, z0, x1: x0 + ROOM_SIDE, z1: z0 + ROOM_SIDE });
                doors.push(Door { x: x0 + ROOM_SIDE / 2.0, z: dz, corridor, inward });
            }
        }
        areas.push(Area { x0: 0.0, z0: 8.0, x1: 3.0, z1: 30.0 });
        areas.push(Area { x0: 3.0, z0: 8.0, x1: WIDTH, z1: 11.0 });
        areas.push(Area { x0: 3.0, z0: 27.0, x1: WIDTH, z1: 30.0 });
        let mut fire = vec![false; ROOMS];
        for r in pick(rng, ROOMS, map_type.fires(), &[]) {
            fire[r] = true;
        }
        let mut rubble = vec![false; ROOMS];
        for r in pick(rng, ROOMS, map_type.blockages(), &fire) {
            rubble[r] = true;
        }
        let mut victims = Vec::with_capacity(CRITICAL + REGULAR);
        for v in 0..CRITICAL + REGULAR {
            let kind = if v < CRITICAL { Kind::Critical } else { Kind::Regular };
            let room = pick(rng, ROOMS, 1, &fire)[0];
            let a = areas[room];
            let x = a.x0 + 1.0 + 6.0 * uniform(rng);
            let z = a.z0 + 1.0 + 6.0 * uniform(rng);
            victims.push(Victim { kind, room, x, z });
        }
        Building { areas, doors, fire, rubble, victims, map_type }
    }

    /// The area holding `(x, z)` (rooms first; a point on a door lies in the corridor). Points
    /// outside the building map to the nearest corridor's id.
    pub fn area_of(&self, x: f32, z: f32) -> usize {
        self.areas.iter().position(|a| a.contains(x, z)).unwrap_or(CORRIDORS[0])
    }

    /// The point in the corridor in front of room `room`'s door.
    pub fn front(&self, room: usize) -> (f32, f32) {
        let d = self.doors[room];
        (d.x, CORRIDOR_Z[d.corridor])
    }

    /// The point just inside room `room`'s door.
    pub fn inside(&self, room: usize) -> (f32, f32) {
        let d = self.doors[room];
        (d.x, d.z + 1.5 * d.inward)
    }

    /// Waypoints from `from` (in area `from_area`) to `to` in area `to_area`, walking through
    /// doors and along corridor centre lines.
    pub fn route(
        &self,
        from: (f32, f32),
        from_area: usize,
        to: (f32, f32),
        to_area: usize,
    ) -> Vec<(f32, f32)> {
        let mut w = Vec::new();
        if from_area == to_area && from_area < ROOMS {
            w.push(to);
            return w;
        }
        // Where we are in the corridor network: (corridor index or None for vertical, point).
        let at: (Option<usize>, (f32, f32)) = if from_area < ROOMS {
            let d = self.doors[from_area];
            w.push((d.x, d.z));
            let f = self.front(from_area);
            w.push(f);
            (Some(d.corridor), f)
        } else if from_area == VERTICAL {
            (None, from)
        } else {
            let c = if from_area == CORRIDORS[0] { 0 } else { 1 };
            let p = (from.0, CORRIDOR_Z[c]);
            w.push(p);
            (Some(c), p)
        };
        let (goal_c, goal) = if to_area < ROOMS {
            (Some(self.doors[to_area].corridor), self.front(to_area))
        } else if to_area == VERTICAL {
            (None, to)
        } else {
            let c = if to_area == CORRIDORS[0] { 0 } else { 1 };
            (Some(c), (to.0, CORRIDOR_Z[c]))
        };
        if at.0 != goal_c {
            // Through the vertical corridor.
            w.push((VERTICAL_X, at.1.1));
            w.push((VERTICAL_X, goal_c.map_or(goal.1, |c| CORRIDOR_Z[c])));
        }
        w.push(goal);
        if to_area < ROOMS {
            let d = self.doors[to_area];
            w.push((d.x, d.z));
            w.push(to);
        } else if to != goal {
            w.push(to);
        }
        w
    }

    /// Length (m) of a route from `from`.
    pub fn length(from: (f32, f32), route: &[(f32, f32)]) -> f32 {
        let mut p = from;
        let mut s = 0.0;
        for &q in route {
            s += ((q.0 - p.0).powi(2) + (q.1 - p.1).powi(2)).sqrt();
            p = q;
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_consistent() {
        let b = Building::generate(MapType::Hard, &mut SplitMix64::new(3));
        assert_eq!(b.areas.len(), AREAS);
        assert_eq!(b.fire.iter().filter(|&&f| f).count(), 3);
        assert_eq!(b.rubble.iter().filter(|&&f| f).count(), 6);
        for r in 0..ROOMS {
            let (x, z) = b.inside(r);
            assert_eq!(b.area_of(x, z), r, "inside of room {r}");
            let (x, z) = b.front(r);
            assert!(b.area_of(x, z) >= ROOMS, "front of room {r}");
            let d = b.doors[r];
            assert!(b.area_of(d.x, d.z) >= ROOMS, "door of room {r} counts as corridor");
        }
        for v in &b.victims {
            assert_eq!(b.area_of(v.x, v.z), v.room);
            assert!(!b.fire[v.room]);
        }
        assert_eq!(b.victims.iter().filter(|v| v.kind == Kind::Critical).count(), CRITICAL);
        assert_eq!(b.victims.len(), CRITICAL + REGULAR);
    }

    #[test]
    fn routes_stay_in_the_building() {
        let b = Building::generate(MapType::Easy, &mut SplitMix64::new(1));
        for from in 0..ROOMS {
            for to in 0..ROOMS {
                let p = b.inside(from);
                let q = b.inside(to);
                let r = b.route(p, from, q, to);
                // Every straight leg stays on walkable floor: sample it.
                let mut a = p;
                for &w in &r {
                    for k in 0..=20 {
                        let t = k as f32 / 20.0;
                        let (x, z) = (a.0 + t * (w.0 - a.0), a.1 + t * (w.1 - a.1));
                        let area = b.area_of(x, z);
                        assert!(
                            area == from || area == to || area >= ROOMS,
                            "{from}->{to} crosses room {area}"
                        );
                    }
                    a = w;
                }
                assert_eq!(*r.last().unwrap(), q);
            }
        }
    }
}
