//! LunarLander-v3 (discrete actions) on Box2D 2.3 through the `wrapped2d` bindings.
//!
//! Gymnasium's `lunar_lander.py` (gymnasium 1.4.0) operation for operation: the same
//! constants, the terrain from the seeded generator (`uniform(0, H/2, size=12)`), the random
//! initial force on the lander, the engine dispersion (two draws every step, whatever the
//! action), the reward shaping, termination (lander body touches the ground, `|x| >= 1`, or
//! the lander falls asleep: `+100`) and the 1000-step `TimeLimit` truncation. Python's
//! arithmetic is done in f64 as Python does it, and each value crosses into Box2D as an f32 as
//! SWIG casts it. Particles are not modelled: Gymnasium creates them only when rendering, and
//! they collide with nothing but the ground, so they never touch the lander's physics. Wind is
//! off (LunarLander-v3's default).
//!
//! Physics: Gymnasium runs pybox2d 2.3.10 (Box2D 2.3.x, float32); `wrapped2d` 0.4.2 compiles
//! Box2D 2.3.1's C++ (needs `cmake` and a C++ compiler at build time). Measured against
//! Gymnasium's traces in `fixtures/env/lunarlander/` (`tests/tests/env_lunarlander.rs` has the
//! full table):
//!
//! - reset observation and terrain identical to the bit for 103 seeds;
//! - every step identical to the bit until a leg first touches the ground (a 1000-step hover
//!   episode is identical to its truncation);
//! - after touchdown the contact solvers differ in the last bits: over 12 episodes at most
//!   3.1e-5 in an observation and 6.8e-4 in the return, except one long landing that falls
//!   asleep one step early (709 instead of 710 steps, return 0.24 lower).
//!
//! The pure-Rust alternative, `box2d-rs` 0.0.4 (a port of Box2D 2.4.1), was measured with the
//! same environment code on the same fixtures: no reset observation matches (up to 2.4e-4 off
//! after the reset's single step: 2.4 rewrote the revolute joint's limit and motor), the
//! largest observation difference is 8e-3 within 60 steps and 2.8 over whole episodes, 4 of
//! the 6 heuristic landings never come to rest within Gymnasium's actions, and returns differ
//! by up to 306. Hence the 2.3 bindings.
//!
//! One pybox2d detail matters: `revoluteJointDef(bodyA=, bodyB=)` sets `referenceAngle` to the
//! bodies' angle difference, so the legs' joint limits are relative to their initial ±0.05 rad.
//!
//! ```
//! use embex_tasks::env::Environment;
//! use embex_host_sim::sim::lunarlander::{LunarLander, Thrust};
//! let mut env = LunarLander::new(0); // gym.make("LunarLander-v3").reset(seed=0)
//! let mut steps = 0;
//! while !env.step(Thrust::Noop).done() {
//!     steps += 1;
//! }
//! assert!(steps < 200); // free fall ends on the ground
//! ```

use embex_tasks::env::np_random::Generator;
use embex_tasks::env::{EnvError, Environment, Step};
use std::cell::Cell;
use std::fmt;
use std::rc::Rc;
use wrapped2d::b2;
use wrapped2d::dynamics::world::callbacks::ContactAccess;
use wrapped2d::user_data::{UserData, UserDataTypes};

const FPS: f64 = 50.0;
const SCALE: f64 = 30.0;
const MAIN_ENGINE_POWER: f64 = 13.0;
const SIDE_ENGINE_POWER: f64 = 0.6;
const INITIAL_RANDOM: f64 = 1000.0;
const LANDER_POLY: [(f64, f64); 6] =
    [(-14.0, 17.0), (-17.0, 0.0), (-17.0, -10.0), (17.0, -10.0), (17.0, 0.0), (14.0, 17.0)];
const LEG_AWAY: f64 = 20.0;
const LEG_DOWN: f64 = 18.0;
const LEG_W: f64 = 2.0;
const LEG_H: f64 = 8.0;
const LEG_SPRING_TORQUE: f64 = 40.0;
const SIDE_ENGINE_HEIGHT: f64 = 14.0;
const SIDE_ENGINE_AWAY: f64 = 12.0;
const MAIN_ENGINE_Y_LOCATION: f64 = 4.0;
const VIEWPORT_W: f64 = 600.0;
const VIEWPORT_H: f64 = 400.0;
const GRAVITY: f64 = -10.0;
const CHUNKS: usize = 11;

/// Gymnasium's `TimeLimit` for LunarLander-v3 (one fact, with the task's names).
pub use embex_tasks::env::lunarlander::MAX_EPISODE_STEPS;

/// The four discrete actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Thrust {
    /// Action 0: do nothing.
    Noop,
    /// Action 1: fire the left orientation engine (pushes the lander's nose right).
    Left,
    /// Action 2: fire the main engine.
    Main,
    /// Action 3: fire the right orientation engine.
    Right,
}

impl Thrust {
    /// Number of actions.
    pub const COUNT: usize = 4;
    /// Display names, by index.
    pub const NAMES: [&'static str; 4] = ["no-op", "fire left", "main engine", "fire right"];

    /// The action's index in Gymnasium's `Discrete(4)`.
    pub fn index(self) -> usize {
        match self {
            Thrust::Noop => 0,
            Thrust::Left => 1,
            Thrust::Main => 2,
            Thrust::Right => 3,
        }
    }
}

impl TryFrom<i64> for Thrust {
    type Error = EnvError;

    fn try_from(index: i64) -> Result<Self, EnvError> {
        match index {
            0 => Ok(Thrust::Noop),
            1 => Ok(Thrust::Left),
            2 => Ok(Thrust::Main),
            3 => Ok(Thrust::Right),
            _ => Err(EnvError::ActionOutOfRange { index, count: Self::COUNT }),
        }
    }
}

/// Which body a Box2D body is, for the contact listener.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum Part {
    #[default]
    Moon,
    Lander,
    Leg(usize),
}

struct Tags;

impl UserDataTypes for Tags {
    type BodyData = Part;
    type JointData = ();
    type FixtureData = ();
}

/// What Gymnasium's `ContactDetector` records.
#[derive(Debug, Clone, Copy, Default)]
struct Contacts {
    game_over: bool,
    legs: [bool; 2],
}

struct Detector(Rc<Cell<Contacts>>);

impl b2::ContactListener<Tags> for Detector {
    fn begin_contact(&mut self, c: ContactAccess<Tags>) {
        let (a, b) = (*c.body_a.user_data(), *c.body_b.user_data());
        let mut s = self.0.get();
        if a == Part::Lander || b == Part::Lander {
            s.game_over = true;
        }
        for (i, leg) in s.legs.iter_mut().enumerate() {
            if a == Part::Leg(i) || b == Part::Leg(i) {
                *leg = true;
            }
        }
        self.0.set(s);
    }

    fn end_contact(&mut self, c: ContactAccess<Tags>) {
        let (a, b) = (*c.body_a.user_data(), *c.body_b.user_data());
        let mut s = self.0.get();
        for (i, leg) in s.legs.iter_mut().enumerate() {
            if a == Part::Leg(i) || b == Part::Leg(i) {
                *leg = false;
            }
        }
        self.0.set(s);
    }
}

fn v(x: f64, y: f64) -> b2::Vec2 {
    b2::Vec2 { x: x as f32, y: y as f32 }
}

/// LunarLander-v3 with discrete actions, seeded like Gymnasium's `reset(seed=...)`.
pub struct LunarLander {
    rng: Generator,
    world: b2::World<Tags>,
    lander: b2::BodyHandle,
    contacts: Rc<Cell<Contacts>>,
    /// Terrain heights at the 11 chunk borders (Gymnasium's `smooth_y`), in world units.
    terrain: [f64; CHUNKS],
    helipad_y: f64,
    prev_shaping: Option<f64>,
    obs: [f32; 8],
    elapsed: u32,
}

impl fmt::Debug for LunarLander {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LunarLander")
            .field("obs", &self.obs)
            .field("elapsed", &self.elapsed)
            .finish_non_exhaustive()
    }
}

impl LunarLander {
    /// `gym.make("LunarLander-v3")` then `reset(seed=seed)`.
    pub fn new(seed: u128) -> Self {
        let mut rng = Generator::default_rng(seed);
        let (world, lander, contacts, terrain, helipad_y) = Self::build(&mut rng);
        let mut env = LunarLander {
            rng,
            world,
            lander,
            contacts,
            terrain,
            helipad_y,
            prev_shaping: None,
            obs: [0.0; 8],
            elapsed: 0,
        };
        env.obs = env.physics_step(Thrust::Noop).observation;
        env
    }

    /// Terrain heights at the chunk borders `x = 2 i` (Gymnasium's `smooth_y`), before Box2D
    /// rounds them to f32.
    pub fn terrain(&self) -> [f64; CHUNKS] {
        self.terrain
    }

    /// Steps taken since the reset (what the `TimeLimit` counts).
    pub fn elapsed(&self) -> u32 {
        self.elapsed
    }

    /// Gymnasium's `reset` minus the final no-op step: a new world, terrain, lander and legs,
    /// created in Gymnasium's order (the order decides Box2D's contact order, so the bits).
    #[allow(clippy::type_complexity)]
    fn build(
        rng: &mut Generator,
    ) -> (b2::World<Tags>, b2::BodyHandle, Rc<Cell<Contacts>>, [f64; CHUNKS], f64) {
        let mut world = b2::World::<Tags>::new(&v(0.0, GRAVITY));
        let contacts = Rc::new(Cell::new(Contacts::default()));
        world.set_contact_listener(Box::new(Detector(Rc::clone(&contacts))));
        let (chunk_x, smooth_y, helipad_y) = Self::make_terrain(rng);
        Self::add_moon(&mut world, &chunk_x, &smooth_y);
        let lander = Self::add_lander(&mut world, rng);
        Self::add_legs(&mut world, lander);
        (world, lander, contacts, smooth_y, helipad_y)
    }

    /// The terrain from the generator (`uniform(0, H/2, size=CHUNKS+1)`, flattened under the
    /// helipad, smoothed over neighbours): chunk x positions, smoothed heights, helipad height.
    fn make_terrain(rng: &mut Generator) -> (Vec<f64>, [f64; CHUNKS], f64) {
        let w = VIEWPORT_W / SCALE;
        let h = VIEWPORT_H / SCALE;
        let mut height = [0.0f64; CHUNKS + 1];
        for y in &mut height {
            *y = rng.uniform(0.0, h / 2.0);
        }
        let chunk_x: Vec<f64> = (0..CHUNKS).map(|i| w / (CHUNKS - 1) as f64 * i as f64).collect();
        let helipad_y = h / 4.0;
        for y in &mut height[CHUNKS / 2 - 2..=CHUNKS / 2 + 2] {
            *y = helipad_y;
        }
        // Python's height[i - 1] at i = 0 is height[-1], the last entry.
        let mut smooth_y = [0.0f64; CHUNKS];
        for (i, s) in smooth_y.iter_mut().enumerate() {
            let prev = if i == 0 { height[CHUNKS] } else { height[i - 1] };
            *s = 0.33 * (prev + height[i] + height[i + 1]);
        }
        (chunk_x, smooth_y, helipad_y)
    }

    /// The static moon: the bottom edge, then one edge per terrain chunk.
    fn add_moon(world: &mut b2::World<Tags>, chunk_x: &[f64], smooth_y: &[f64; CHUNKS]) {
        let w = VIEWPORT_W / SCALE;
        let moon = world.create_body_with(&b2::BodyDef::new(), Part::Moon);
        let mut moon = world.body_mut(moon);
        moon.create_fixture(&b2::EdgeShape::new_with(&v(0.0, 0.0), &v(w, 0.0)), &mut b2::FixtureDef::new());
        for i in 0..CHUNKS - 1 {
            let edge =
                b2::EdgeShape::new_with(&v(chunk_x[i], smooth_y[i]), &v(chunk_x[i + 1], smooth_y[i + 1]));
            moon.create_fixture(
                &edge,
                &mut b2::FixtureDef { density: 0.0, friction: 0.1, ..b2::FixtureDef::new() },
            );
        }
    }

    /// A dynamic body at `(x, y)` turned by `angle`.
    fn dynamic(x: f64, y: f64, angle: f64) -> b2::BodyDef {
        b2::BodyDef {
            body_type: b2::BodyType::Dynamic,
            position: v(x, y),
            angle: angle as f32,
            ..b2::BodyDef::new()
        }
    }

    /// The lander's hull at the top centre, pushed by the generator's initial random force.
    fn add_lander(world: &mut b2::World<Tags>, rng: &mut Generator) -> b2::BodyHandle {
        let lander = world.create_body_with(
            &Self::dynamic(VIEWPORT_W / SCALE / 2.0, VIEWPORT_H / SCALE, 0.0),
            Part::Lander,
        );
        let poly: Vec<b2::Vec2> = LANDER_POLY.iter().map(|&(x, y)| v(x / SCALE, y / SCALE)).collect();
        let mut def = b2::FixtureDef {
            density: 5.0,
            friction: 0.1,
            restitution: 0.0,
            filter: b2::Filter { category_bits: 0x0010, mask_bits: 0x001, group_index: 0 },
            ..b2::FixtureDef::new()
        };
        let mut body = world.body_mut(lander);
        body.create_fixture(&b2::PolygonShape::new_with(&poly), &mut def);
        let fx = rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM);
        let fy = rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM);
        body.apply_force_to_center(&v(fx, fy), true);
        drop(body);
        lander
    }

    /// The two legs, each on a revolute joint with a limit and a spring-like motor.
    fn add_legs(world: &mut b2::World<Tags>, lander: b2::BodyHandle) {
        let (initial_x, initial_y) = (VIEWPORT_W / SCALE / 2.0, VIEWPORT_H / SCALE);
        for (k, i) in [-1.0f64, 1.0].into_iter().enumerate() {
            let leg = world.create_body_with(
                &Self::dynamic(initial_x - i * LEG_AWAY / SCALE, initial_y, i * 0.05),
                Part::Leg(k),
            );
            let mut def = b2::FixtureDef {
                density: 1.0,
                restitution: 0.0,
                filter: b2::Filter { category_bits: 0x0020, mask_bits: 0x001, group_index: 0 },
                ..b2::FixtureDef::new()
            };
            let shape = b2::PolygonShape::new_box((LEG_W / SCALE) as f32, (LEG_H / SCALE) as f32);
            world.body_mut(leg).create_fixture(&shape, &mut def);
            let (lower, upper) = if k == 0 { (0.9 - 0.5, 0.9) } else { (-0.9, -0.9 + 0.5) };
            // pybox2d's revoluteJointDef(bodyA=, bodyB=) sets referenceAngle to the bodies'
            // angle difference (the legs start at -0.05 and +0.05), unlike Box2D's C++ default 0.
            let reference_angle = (i * 0.05) as f32 - 0.0f32;
            let rjd = b2::RevoluteJointDef {
                reference_angle,
                local_anchor_a: v(0.0, 0.0),
                local_anchor_b: v(i * LEG_AWAY / SCALE, LEG_DOWN / SCALE),
                enable_motor: true,
                enable_limit: true,
                max_motor_torque: LEG_SPRING_TORQUE as f32,
                motor_speed: (0.3 * i) as f32,
                lower_angle: lower as f32,
                upper_angle: upper as f32,
                ..b2::RevoluteJointDef::new(lander, leg)
            };
            world.create_joint(&rjd);
        }
    }

    /// The unwrapped environment's `step`: engines, one Box2D step, state, reward, termination.
    fn physics_step(&mut self, action: Thrust) -> Step<[f32; 8]> {
        let (pos, angle) = {
            let b = self.world.body(self.lander);
            (*b.position(), b.angle())
        };
        let angle = f64::from(angle);
        let tip = (angle.sin(), angle.cos());
        let side = (-tip.1, tip.0);
        let d0 = self.rng.uniform(-1.0, 1.0) / SCALE;
        let d1 = self.rng.uniform(-1.0, 1.0) / SCALE;
        let (px, py) = (f64::from(pos.x), f64::from(pos.y));

        let mut m_power = 0.0;
        if action == Thrust::Main {
            m_power = 1.0;
            let ox = tip.0 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * d0) + side.0 * d1;
            let oy = -tip.1 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * d0) - side.1 * d1;
            let at = v(px + ox, py + oy);
            let impulse = v(-ox * MAIN_ENGINE_POWER * m_power, -oy * MAIN_ENGINE_POWER * m_power);
            self.world.body_mut(self.lander).apply_linear_impulse(&impulse, &at, true);
        }
        let mut s_power = 0.0;
        if action == Thrust::Left || action == Thrust::Right {
            s_power = 1.0;
            let direction = action.index() as f64 - 2.0;
            let arm = 3.0 * d1 + direction * SIDE_ENGINE_AWAY / SCALE;
            let ox = tip.0 * d0 + side.0 * arm;
            let oy = -tip.1 * d0 - side.1 * arm;
            let at = v(px + ox - tip.0 * 17.0 / SCALE, py + oy + tip.1 * SIDE_ENGINE_HEIGHT / SCALE);
            let impulse = v(-ox * SIDE_ENGINE_POWER * s_power, -oy * SIDE_ENGINE_POWER * s_power);
            self.world.body_mut(self.lander).apply_linear_impulse(&impulse, &at, true);
        }

        self.world.step((1.0 / FPS) as f32, 6 * 30, 2 * 30);

        let (pos, vel, angle, omega, awake) = {
            let b = self.world.body(self.lander);
            (*b.position(), *b.linear_velocity(), b.angle(), b.angular_velocity(), b.is_awake())
        };
        let contacts = self.contacts.get();
        let leg = |c: bool| if c { 1.0 } else { 0.0 };
        let state = [
            (f64::from(pos.x) - VIEWPORT_W / SCALE / 2.0) / (VIEWPORT_W / SCALE / 2.0),
            (f64::from(pos.y) - (self.helipad_y + LEG_DOWN / SCALE)) / (VIEWPORT_H / SCALE / 2.0),
            f64::from(vel.x) * (VIEWPORT_W / SCALE / 2.0) / FPS,
            f64::from(vel.y) * (VIEWPORT_H / SCALE / 2.0) / FPS,
            f64::from(angle),
            20.0 * f64::from(omega) / FPS,
            leg(contacts.legs[0]),
            leg(contacts.legs[1]),
        ];
        let shaping = -100.0 * (state[0] * state[0] + state[1] * state[1]).sqrt()
            - 100.0 * (state[2] * state[2] + state[3] * state[3]).sqrt()
            - 100.0 * state[4].abs()
            + 10.0 * state[6]
            + 10.0 * state[7];
        let mut reward = match self.prev_shaping {
            Some(prev) => shaping - prev,
            None => 0.0,
        };
        self.prev_shaping = Some(shaping);
        reward -= m_power * 0.30;
        reward -= s_power * 0.03;

        let mut terminated = false;
        if contacts.game_over || state[0].abs() >= 1.0 {
            terminated = true;
            reward = -100.0;
        }
        if !awake {
            terminated = true;
            reward = 100.0;
        }
        Step { observation: state.map(|x| x as f32), reward, terminated, truncated: false }
    }
}

impl Environment for LunarLander {
    type Observation = [f32; 8];
    type Action = Thrust;

    fn reset(&mut self, seed: Option<u128>) -> [f32; 8] {
        if let Some(seed) = seed {
            self.rng = Generator::default_rng(seed);
        }
        let (world, lander, contacts, terrain, helipad_y) = Self::build(&mut self.rng);
        self.world = world;
        self.lander = lander;
        self.contacts = contacts;
        self.terrain = terrain;
        self.helipad_y = helipad_y;
        self.prev_shaping = None;
        self.elapsed = 0;
        self.obs = self.physics_step(Thrust::Noop).observation;
        self.obs
    }

    fn step(&mut self, action: Thrust) -> Step<[f32; 8]> {
        let mut s = self.physics_step(action);
        self.elapsed = self.elapsed.saturating_add(1);
        s.truncated = self.elapsed >= MAX_EPISODE_STEPS;
        self.obs = s.observation;
        s
    }

    fn observation(&self) -> [f32; 8] {
        self.obs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actions_round_trip() {
        for i in 0..4 {
            assert_eq!(Thrust::try_from(i).unwrap().index() as i64, i);
        }
        assert_eq!(Thrust::try_from(4), Err(EnvError::ActionOutOfRange { index: 4, count: 4 }));
    }

    #[test]
    fn reset_reseeds() {
        let mut env = LunarLander::new(3);
        let first = env.observation();
        env.step(Thrust::Main);
        assert_eq!(env.reset(Some(3)), first);
        assert_eq!(env.elapsed(), 0);
    }
}
