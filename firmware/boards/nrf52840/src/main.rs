//! embex on the nRF52840-DK (nRF52840_xxAA, 64 MHz from the 32 MHz crystal): the CartPole
//! control loop of the QEMU firmware (`firmware/src/bin/cartpole.rs`), closed over the board's
//! peripherals. The state sensor is on TWIM0, P0.27 (SCL) and P0.26 (SDA) at 400 kHz (the
//! pins' internal pull-ups are on; add external ones for long wires); the force actuator is
//! PWM0 channel 0 on P0.13 (20 kHz, high for the duty; the pin is also LED1, which is active
//! low, so LED1 is dark while the force is on) with its direction on P0.14 (push-pull output,
//! also LED2; high pushes right); SysTick paces the 20 ms period. The device at I2C address
//! 0x2C (an external plant simulator or the cart's sensor board) must answer a write of
//! register 0x00 followed by a read of 17 bytes with the four CartPole observations (cart
//! position, cart velocity, pole angle, pole angular velocity) as little-endian f32, then a
//! status byte (bit 0: terminated, bit 1: truncated), as `embex_tasks::control::read_state`
//! reads it; after an episode ends it keeps setting a status bit until the plant is reset.
//! Run it with `cargo run --release` in this folder: `probe-rs run`
//! (`cargo install probe-rs-tools --locked`) flashes the image over the DK's on-board J-Link,
//! resets the part and prints the defmt log over RTT.
#![no_std]
#![no_main]
#![deny(unsafe_code)]

// The board-independent loop over the QEMU firmware's compiled-in policy (shared, not
// copied): the firmware library's `board_app`.
use embex_firmware::board_app;

use core::convert::Infallible;
use defmt_rtt as _;
use embedded_hal::pwm::{ErrorType, SetDutyCycle};
use embex_tasks::control::Devices;
use nrf52840_hal::clocks::{Clocks, HFCLK_FREQ};
use nrf52840_hal::gpio::{Level, p0};
use nrf52840_hal::pac::{self, PWM0};
use nrf52840_hal::pwm::{Channel, Pwm, PwmChannel};
use nrf52840_hal::time::Hertz;
use nrf52840_hal::twim::{self, Twim};
use nrf52840_hal::{Delay, pac::twim0::frequency::FREQUENCY_A};
use panic_probe as _;

/// A PWM channel whose output is high for the duty, as the actuator contract (and the
/// STM32 image) has it. nrf-hal's own `SetDutyCycle` for `PwmChannel` writes the compare value
/// with the polarity bit clear, which keeps the pin low for the duty (active low, what the DK's
/// LEDs want); this sets it (nrf-hal's `set_duty_off`).
struct ActiveHigh<'a>(PwmChannel<'a, PWM0>);

impl ErrorType for ActiveHigh<'_> {
    type Error = Infallible;
}

impl SetDutyCycle for ActiveHigh<'_> {
    fn max_duty_cycle(&self) -> u16 {
        self.0.max_duty()
    }

    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.0.set_duty_off(duty);
        Ok(())
    }
}

#[cortex_m_rt::entry]
fn main() -> ! {
    let (Some(p), Some(mut cp)) = (pac::Peripherals::take(), cortex_m::Peripherals::take()) else {
        defmt::error!("the peripherals are already taken");
        loop {
            cortex_m::asm::wfi();
        }
    };
    // The core always runs at 64 MHz; the crystal makes the clock (and the period) accurate.
    let _clocks = Clocks::new(p.CLOCK).enable_ext_hfosc();
    // The cycle counter times the explained steps.
    cp.DCB.enable_trace();
    cp.DWT.enable_cycle_counter();

    let port0 = p0::Parts::new(p.P0);
    let pins = twim::Pins {
        scl: port0.p0_27.into_floating_input().degrade(),
        sda: port0.p0_26.into_floating_input().degrade(),
    };
    let sensor = Twim::new(p.TWIM0, pins, FREQUENCY_A::K400);
    let pwm = Pwm::new(p.PWM0);
    pwm.set_output_pin(Channel::C0, port0.p0_13.into_push_pull_output(Level::Low).degrade());
    pwm.set_period(Hertz(20_000));
    let mut motor = ActiveHigh(PwmChannel::new(&pwm, Channel::C0));
    let _ = motor.set_duty_cycle_fully_off();
    let direction = port0.p0_14.into_push_pull_output(Level::Low);
    let delay = Delay::new(cp.SYST);

    defmt::info!(
        "nRF52840-DK at {=u32} Hz: sensor on TWIM0 (P0.27/P0.26), force on PWM0 (P0.13), direction on P0.14",
        HFCLK_FREQ
    );
    board_app::run(Devices { sensor, motor, direction, delay }, HFCLK_FREQ)
}
