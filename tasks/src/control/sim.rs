//! Simulated devices: a plant behind the sensor, actuator and clock traits.
//!
//! A [`Rig`] owns a [`Plant`] and hands out embedded-hal devices that share it: the sensor
//! answers I2C reads with the plant's observation and status, the PWM channel and direction pin
//! record the commanded force, and the delay advances the plant one step per elapsed control
//! period ([`super::PERIOD_MS`]). Time is simulated, so a run is deterministic; the firmware
//! runs this on the Cortex-M4F in QEMU, and the host runs the same code to reproduce it.

use super::{Devices, PERIOD_MS, REG_STATE, SENSOR_ADDRESS, Status};
use core::cell::{Cell, RefCell};
use embedded_hal::delay::DelayNs;
use embedded_hal::digital::{self, OutputPin};
use embedded_hal::i2c::{self, ErrorKind, I2c, NoAcknowledgeSource, Operation, SevenBitAddress};
use embedded_hal::pwm::{self, SetDutyCycle};

/// A plant with `F` observed values and discrete actions.
pub trait Plant<const F: usize> {
    /// The current observation.
    fn observation(&self) -> [f32; F];
    /// Whether the episode is over.
    fn status(&self) -> Status;
    /// Advances one control period under `action`.
    fn step(&mut self, action: usize);
}

/// A plant with its simulated wiring.
#[derive(Debug)]
pub struct Rig<P> {
    plant: RefCell<P>,
    direction_high: Cell<bool>,
    duty: Cell<u16>,
    elapsed_ns: Cell<u64>,
    register: Cell<u8>,
}

/// Full scale of the simulated PWM channel.
pub const MAX_DUTY: u16 = 1000;
const PERIOD_NS: u64 = PERIOD_MS as u64 * 1_000_000;

impl<P> Rig<P> {
    /// Wires up `plant`.
    pub const fn new(plant: P) -> Self {
        Rig {
            plant: RefCell::new(plant),
            direction_high: Cell::new(false),
            duty: Cell::new(0),
            elapsed_ns: Cell::new(0),
            register: Cell::new(0),
        }
    }

    /// The devices, all borrowing this rig (`F`: the plant's observed values).
    pub fn devices<const F: usize>(
        &self,
    ) -> Devices<Sensor<'_, P, F>, Motor<'_, P>, Direction<'_, P>, Clock<'_, P, F>>
    where
        P: Plant<F>,
    {
        Devices {
            sensor: Sensor { rig: self },
            motor: Motor { rig: self },
            direction: Direction { rig: self },
            delay: Clock { rig: self },
        }
    }

    /// Replaces the plant (a new episode) and clears the wiring's state.
    pub fn replace(&self, plant: P) {
        if let Ok(mut p) = self.plant.try_borrow_mut() {
            *p = plant;
        }
        self.elapsed_ns.set(0);
        self.duty.set(0);
        self.direction_high.set(false);
    }

    /// Runs `f` on the plant (`None` if it is borrowed, which single-threaded use never does).
    pub fn with_plant<R>(&self, f: impl FnOnce(&mut P) -> R) -> Option<R> {
        self.plant.try_borrow_mut().ok().map(|mut p| f(&mut p))
    }
}

/// The state sensor on the I2C bus.
#[derive(Debug)]
pub struct Sensor<'r, P, const F: usize> {
    rig: &'r Rig<P>,
}

impl<P, const F: usize> i2c::ErrorType for Sensor<'_, P, F> {
    type Error = ErrorKind;
}

impl<P: Plant<F>, const F: usize> I2c<SevenBitAddress> for Sensor<'_, P, F> {
    fn transaction(&mut self, address: u8, operations: &mut [Operation<'_>]) -> Result<(), Self::Error> {
        if address != SENSOR_ADDRESS {
            return Err(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address));
        }
        for op in operations {
            match op {
                Operation::Write(bytes) => {
                    if let Some(&reg) = bytes.first() {
                        self.rig.register.set(reg);
                    }
                }
                Operation::Read(buf) => {
                    if self.rig.register.get() != REG_STATE {
                        return Err(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data));
                    }
                    let (obs, status) =
                        self.rig.with_plant(|p| (p.observation(), p.status())).ok_or(ErrorKind::Bus)?;
                    let mut bytes = obs.iter().flat_map(|v| v.to_le_bytes());
                    let flags = u8::from(status.terminated) | (u8::from(status.truncated) << 1);
                    for (i, b) in buf.iter_mut().enumerate() {
                        *b = if i < 4 * F {
                            bytes.next().unwrap_or(0)
                        } else if i == 4 * F {
                            flags
                        } else {
                            0
                        };
                    }
                }
            }
        }
        Ok(())
    }
}

/// The force actuator's PWM channel.
#[derive(Debug)]
pub struct Motor<'r, P> {
    rig: &'r Rig<P>,
}

impl<P> pwm::ErrorType for Motor<'_, P> {
    type Error = pwm::ErrorKind;
}

impl<P> SetDutyCycle for Motor<'_, P> {
    fn max_duty_cycle(&self) -> u16 {
        MAX_DUTY
    }

    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Self::Error> {
        self.rig.duty.set(duty.min(MAX_DUTY));
        Ok(())
    }
}

/// The force direction pin (high: push right).
#[derive(Debug)]
pub struct Direction<'r, P> {
    rig: &'r Rig<P>,
}

impl<P> digital::ErrorType for Direction<'_, P> {
    type Error = digital::ErrorKind;
}

impl<P> OutputPin for Direction<'_, P> {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        self.rig.direction_high.set(false);
        Ok(())
    }

    fn set_high(&mut self) -> Result<(), Self::Error> {
        self.rig.direction_high.set(true);
        Ok(())
    }
}

/// Simulated time: each elapsed control period steps the plant under the commanded action.
#[derive(Debug)]
pub struct Clock<'r, P, const F: usize> {
    rig: &'r Rig<P>,
}

impl<P: Plant<F>, const F: usize> DelayNs for Clock<'_, P, F> {
    fn delay_ns(&mut self, ns: u32) {
        let mut elapsed = self.rig.elapsed_ns.get() + u64::from(ns);
        while elapsed >= PERIOD_NS {
            elapsed -= PERIOD_NS;
            let action = usize::from(self.rig.direction_high.get());
            self.rig.with_plant(|p| p.step(action));
        }
        self.rig.elapsed_ns.set(elapsed);
    }
}

/// CartPole as a plant: action 1 pushes right, 0 left (the duty cycle is always full, as
/// CartPole's force is).
#[derive(Debug, Clone)]
pub struct CartPolePlant<T: crate::env::Trig = crate::env::LibmTrig> {
    env: crate::env::cartpole::CartPole<T>,
    status: Status,
}

impl<T: crate::env::Trig> CartPolePlant<T> {
    /// A plant reset like Gymnasium's `reset(seed=seed)`.
    pub fn new(seed: u128) -> Self {
        CartPolePlant { env: crate::env::cartpole::CartPole::new(seed), status: Status::default() }
    }

    /// The environment inside.
    pub fn env(&self) -> &crate::env::cartpole::CartPole<T> {
        &self.env
    }
}

impl<T: crate::env::Trig> Plant<4> for CartPolePlant<T> {
    fn observation(&self) -> [f32; 4] {
        crate::env::Environment::observation(&self.env)
    }

    fn status(&self) -> Status {
        self.status
    }

    fn step(&mut self, action: usize) {
        let push =
            if action == 1 { crate::env::cartpole::Push::Right } else { crate::env::cartpole::Push::Left };
        let s = crate::env::Environment::step(&mut self.env, push);
        self.status = Status { terminated: s.terminated, truncated: s.truncated };
    }
}
