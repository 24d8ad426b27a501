//! Which instructions the hot kernels run on: a CPU level as a value.
//!
//! The kernels that take the time (DeepSHAP's forward trace and tiled backward products,
//! integrated gradients, exact Shapley values' passes, the TreeSHAP walk) are written once,
//! as plain Rust. An [`Isa`] value says where one runs: [`Portable`] runs it as this crate was
//! compiled (the device, or the host's baseline), and a type outside this crate (the host's
//! `embex-levels`) can run the same body compiled for a wider instruction set once it has
//! checked that the CPU has it. Every level computes the same bits: the code never fuses or
//! reorders float operations, so wider vectors change only how fast the same sums are formed.
//!
//! This crate holds no `unsafe`: a level that needs it (calling a function compiled for
//! features the build does not assume) implements [`Isa::run`] where that `unsafe` is
//! justified. The `levels` feature makes the kernels' bodies inlinable into such a function
//! (without it, the device's code is exactly that of a build without levels).

/// A CPU level the kernels can run on (a proof, by its existence, that the CPU has it).
pub trait Isa: Copy {
    /// Whether the level has 512-bit vectors: the backward product then takes a wider tile
    /// (every tiling sums in the same order, so the bits are the same).
    const WIDE: bool;

    /// Runs `kernel` compiled for this level.
    fn run<K: Kernel>(self, kernel: K) -> K::Output;
}

/// One call of a hot kernel, its arguments as fields; [`Isa::run`] compiles [`Kernel::call`]
/// for its level, so `call` is `#[inline(always)]` in every implementation.
pub trait Kernel {
    /// What the kernel returns.
    type Output;

    /// Runs the kernel (inlined into the level's function).
    fn call(self) -> Self::Output;
}

/// The level this crate was compiled for: on the device, the device; on the host, the build's
/// baseline (or whatever `-C target-cpu` the build chose).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Portable;

impl Isa for Portable {
    const WIDE: bool = cfg!(target_feature = "avx512f");

    #[inline(always)]
    fn run<K: Kernel>(self, kernel: K) -> K::Output {
        kernel.call()
    }
}
