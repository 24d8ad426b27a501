//! embex on the STM32F407 Discovery (STM32F407VGTx, 168 MHz from the board's 8 MHz crystal):
//! the CartPole control loop of the QEMU firmware (`firmware/src/bin/cartpole.rs`), closed over the
//! board's peripherals. The state sensor is on I2C1, PB6 (SCL) and PB7 (SDA) at 400 kHz; the
//! force actuator is TIM4 channel 1 on PD12 (20 kHz PWM, also the green LED) with its direction
//! on PD13 (push-pull output, also the orange LED; high pushes right); SysTick paces the 20 ms
//! period. The device at I2C address 0x2C (an external plant simulator or the cart's sensor
//! board; the bus needs pull-ups) must answer a write of register 0x00 followed by a read of 17
//! bytes with the four CartPole observations (cart position, cart velocity, pole angle, pole
//! angular velocity) as little-endian f32, then a status byte (bit 0: terminated, bit 1:
//! truncated), as `embex_tasks::control::read_state` reads it; after an episode ends it keeps
//! setting a status bit until the plant is reset. Run it with `cargo run --release` in this
//! folder: `probe-rs run` (`cargo install probe-rs-tools --locked`) flashes the image over the
//! on-board ST-LINK, resets the part and prints the defmt log over RTT.
#![no_std]
#![no_main]
#![deny(unsafe_code)]

// The board-independent loop over the QEMU firmware's compiled-in policy (shared, not
// copied): the firmware library's `board_app`.
use embex_firmware::board_app;

use defmt_rtt as _;
use embex_tasks::control::Devices;
use panic_probe as _;
use stm32f4xx_hal::i2c::{self, I2c};
use stm32f4xx_hal::pac;
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::rcc::Config;

#[cortex_m_rt::entry]
fn main() -> ! {
    let (Some(dp), Some(mut cp)) = (pac::Peripherals::take(), cortex_m::Peripherals::take()) else {
        defmt::error!("the peripherals are already taken");
        loop {
            cortex_m::asm::wfi();
        }
    };
    // 168 MHz from the 8 MHz HSE through the PLL; APB1 (I2C1, TIM4) at 42 MHz.
    let mut rcc = dp.RCC.freeze(Config::hse(8.MHz()).sysclk(168.MHz()));
    let core_hz = rcc.clocks.sysclk().raw();
    // The cycle counter times the explained steps.
    cp.DCB.enable_trace();
    cp.DWT.enable_cycle_counter();

    let gpiob = dp.GPIOB.split(&mut rcc);
    let gpiod = dp.GPIOD.split(&mut rcc);
    let sensor = I2c::new(
        dp.I2C1,
        (gpiob.pb6, gpiob.pb7),
        i2c::Mode::fast(400.kHz(), i2c::DutyCycle::Ratio2to1),
        &mut rcc,
    );
    // The manager owns the timer; it stays alive as long as `main` does (for ever).
    let (_pwm, (ch1, ..)) = dp.TIM4.pwm_hz(20.kHz(), &mut rcc);
    let mut motor = ch1.with(gpiod.pd12);
    motor.set_duty(0);
    motor.enable();
    let direction = gpiod.pd13.into_push_pull_output();
    let delay = cp.SYST.delay(&rcc.clocks);

    defmt::info!(
        "STM32F407 Discovery at {=u32} Hz: sensor on I2C1 (PB6/PB7), force on TIM4 CH1 (PD12), direction on PD13",
        core_hz
    );
    board_app::run(Devices { sensor, motor, direction, delay }, core_hz)
}
