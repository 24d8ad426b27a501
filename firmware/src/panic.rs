//! The panic handler of every QEMU image.
//!
//! In a release build it calls a function that does not exist, so the image links only if the
//! optimizer removed every panic path (the no-panic proof CI runs, for every application in
//! `src/bin/`). Debug builds, and `--features panic-paths` (to find a panic path the link
//! check reported), report failure to the host and stop instead.

#[cfg(not(any(debug_assertions, feature = "panic-paths")))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    #[allow(unsafe_code)]
    unsafe extern "C" {
        /// Deliberately undefined: a link error names any panic path left in the image.
        fn embex_firmware_panic_path_left_in_release_image() -> !;
    }
    #[allow(unsafe_code)]
    // SAFETY: never linked; if a panic path survived, the link fails before this can run.
    unsafe {
        embex_firmware_panic_path_left_in_release_image()
    }
}

#[cfg(any(debug_assertions, feature = "panic-paths"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    crate::board::debug::exit(crate::board::debug::EXIT_FAILURE);
    #[allow(clippy::empty_loop)]
    loop {}
}
