//! embex-levels: embex-core's hot kernels compiled for several x86-64 levels, one chosen at run
//! time.
//!
//! The host's artifacts (the `embex` CLI, the Python wheel) are built for the x86-64 baseline,
//! so that they run on any x86-64 CPU. The kernels that take the time (DeepSHAP's forward trace
//! and tiled backward products, integrated gradients, exact Shapley values' passes, the
//! TreeSHAP walk) are written once in embex-core, generic over an [`Isa`]; this crate gives
//! them two more levels, each a function compiled with the level's features:
//!
//! | level | features | what the kernels get |
//! |---|---|---|
//! | `baseline` | x86-64 (SSE2) | the build as it is ([`Portable`]) |
//! | `v3` | x86-64-v3: AVX2, FMA, BMI1/2, ... | 8-lane vectors |
//! | `v4` | x86-64-v4: AVX-512 F/BW/CD/DQ/VL and v3 | 16-lane vectors, the wider tiling |
//!
//! [`choice`] picks the best level the CPU has (`std::is_x86_feature_detected!`), or the one the
//! environment variable [`ENV`] (`EMBEX_LEVEL=baseline|v3|v4`) names; a named level the CPU
//! lacks is an error, never a crash. [`dispatch!`] runs an expression generic over the level
//! with the chosen one. Every level computes the same bits: embex-core never fuses or
//! reorders float operations, so the level changes only how many lanes form the same sums
//! (the workspace's tests run the fixture commands at every level and compare the bytes).
//!
//! On other architectures only `baseline` exists (on AArch64 it already has NEON's 4-lane
//! vectors; no wider level is worth a second copy of the kernels yet).
//!
//! This is the one place in embex with `unsafe`: calling a function compiled for features the
//! build does not assume is sound only on a CPU that has them, and a level's token ([`V3`],
//! [`V4`]) can only be made after checking that.

pub use embex_core::isa::{Isa, Kernel, Portable};
use std::fmt;
use std::sync::OnceLock;

/// The environment variable that forces a level: `baseline`, `v3` or `v4`.
pub const ENV: &str = "EMBEX_LEVEL";

/// A CPU level the kernels are compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// The build's own level (x86-64's SSE2 on an x86-64 host).
    Baseline,
    /// x86-64-v3: AVX2, FMA, BMI1, BMI2, F16C, LZCNT, MOVBE (and v2's SSE4.2, POPCNT).
    V3,
    /// x86-64-v4: AVX-512 F, BW, CD, DQ and VL, and v3.
    V4,
}

impl Level {
    /// Every level, lowest first.
    pub const ALL: [Level; 3] = [Level::Baseline, Level::V3, Level::V4];

    /// The level's name, as [`ENV`] takes it.
    pub fn name(self) -> &'static str {
        match self {
            Level::Baseline => "baseline",
            Level::V3 => "v3",
            Level::V4 => "v4",
        }
    }

    /// Parses a name as [`Level::name`] prints it (ASCII case-insensitive; `x86-64-v3` and
    /// `x86-64-v4` too).
    pub fn from_name(name: &str) -> Option<Level> {
        let name = name.trim();
        let short = name.strip_prefix("x86-64-").unwrap_or(name);
        Level::ALL.into_iter().find(|l| l.name().eq_ignore_ascii_case(short))
    }

    /// Whether this CPU runs the level.
    pub fn available(self) -> bool {
        Choice::of(self).is_some()
    }

    /// The first CPU feature of the level this CPU lacks (`None` if it has them all).
    pub fn missing(self) -> Option<&'static str> {
        match self {
            Level::Baseline => None,
            #[cfg(target_arch = "x86_64")]
            Level::V3 => x86::missing_v3(),
            #[cfg(target_arch = "x86_64")]
            Level::V4 => x86::missing_v3().or_else(x86::missing_v4),
            #[cfg(not(target_arch = "x86_64"))]
            Level::V3 | Level::V4 => Some("x86_64"),
        }
    }
}

impl fmt::Display for Level {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The levels this CPU runs, lowest first.
pub fn available() -> Vec<Level> {
    Level::ALL.into_iter().filter(|l| l.available()).collect()
}

/// The best level this CPU runs.
pub fn best() -> Level {
    Level::ALL.into_iter().rev().find(|l| l.available()).unwrap_or(Level::Baseline)
}

/// Why the level [`ENV`] names cannot be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LevelError {
    /// Not a level's name.
    Unknown(String),
    /// A level this CPU lacks a feature of.
    Unavailable {
        /// The level asked for.
        level: Level,
        /// The first feature this CPU lacks.
        missing: &'static str,
    },
}

impl fmt::Display for LevelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LevelError::Unknown(name) => {
                write!(f, "{ENV}={name:?}: not a CPU level (baseline, v3 or v4)")
            }
            LevelError::Unavailable { level, missing } => {
                write!(f, "{ENV}={level}: this CPU lacks {missing}, which the level needs")
            }
        }
    }
}

impl std::error::Error for LevelError {}

/// A level this CPU was found to run, with its token: what [`dispatch!`] matches on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// The build's own level.
    Baseline(Portable),
    /// x86-64-v3.
    #[cfg(target_arch = "x86_64")]
    V3(V3),
    /// x86-64-v4.
    #[cfg(target_arch = "x86_64")]
    V4(V4),
}

impl Choice {
    /// The level with its token, if this CPU runs it.
    pub fn of(level: Level) -> Option<Choice> {
        match level {
            Level::Baseline => Some(Choice::Baseline(Portable)),
            #[cfg(target_arch = "x86_64")]
            Level::V3 => V3::new().map(Choice::V3),
            #[cfg(target_arch = "x86_64")]
            Level::V4 => V4::new().map(Choice::V4),
            #[cfg(not(target_arch = "x86_64"))]
            Level::V3 | Level::V4 => None,
        }
    }

    /// Which level this is.
    pub fn level(self) -> Level {
        match self {
            Choice::Baseline(_) => Level::Baseline,
            #[cfg(target_arch = "x86_64")]
            Choice::V3(_) => Level::V3,
            #[cfg(target_arch = "x86_64")]
            Choice::V4(_) => Level::V4,
        }
    }
}

/// The level [`ENV`] names, or the best this CPU runs when it is unset or empty; decided once
/// per process. An unknown name, or a level this CPU lacks, is an error.
pub fn choice() -> Result<Choice, LevelError> {
    static CHOICE: OnceLock<Result<Choice, LevelError>> = OnceLock::new();
    CHOICE.get_or_init(|| choose(std::env::var(ENV).ok().as_deref())).clone()
}

/// The level `name` asks for (`None` or empty: the best this CPU runs).
pub fn choose(name: Option<&str>) -> Result<Choice, LevelError> {
    let level = match name.map(str::trim).filter(|n| !n.is_empty()) {
        None => best(),
        Some(n) => Level::from_name(n).ok_or_else(|| LevelError::Unknown(n.to_owned()))?,
    };
    match level.missing() {
        Some(missing) => Err(LevelError::Unavailable { level, missing }),
        None => Choice::of(level).ok_or(LevelError::Unavailable { level, missing: "x86_64" }),
    }
}

/// Runs `$body` with `$isa` bound to the token of `$choice` (a [`Choice`]): the body is
/// compiled once per level and the chosen copy runs.
///
/// ```
/// use embex_levels::{Isa, Kernel, dispatch};
/// struct Sum<'a>(&'a [f32]);
/// impl Kernel for Sum<'_> {
///     type Output = f32;
///     #[inline(always)]
///     fn call(self) -> f32 {
///         self.0.iter().sum()
///     }
/// }
/// let choice = embex_levels::choose(None).unwrap();
/// let total = dispatch!(choice, |isa| isa.run(Sum(&[1.0, 2.0, 3.5])));
/// assert_eq!(total, 6.5);
/// ```
#[macro_export]
macro_rules! dispatch {
    ($choice:expr, |$isa:ident| $body:expr) => {
        match $choice {
            $crate::Choice::Baseline($isa) => $body,
            #[cfg(target_arch = "x86_64")]
            $crate::Choice::V3($isa) => $body,
            #[cfg(target_arch = "x86_64")]
            $crate::Choice::V4($isa) => $body,
        }
    };
}

#[cfg(target_arch = "x86_64")]
pub use x86::{V3, V4};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Isa, Kernel};

    /// The first of the features named this CPU lacks.
    macro_rules! first_missing {
        ($($f:tt),*) => {{
            let mut missing = None;
            $(if missing.is_none() && !std::is_x86_feature_detected!($f) {
                missing = Some($f);
            })*
            missing
        }};
    }

    /// The first x86-64-v3 feature this CPU lacks.
    pub(super) fn missing_v3() -> Option<&'static str> {
        first_missing!(
            "sse3",
            "ssse3",
            "sse4.1",
            "sse4.2",
            "popcnt",
            "cmpxchg16b",
            "avx",
            "avx2",
            "bmi1",
            "bmi2",
            "f16c",
            "fma",
            "lzcnt",
            "movbe",
            "xsave"
        )
    }

    /// The first x86-64-v4 feature (beyond v3's) this CPU lacks.
    pub(super) fn missing_v4() -> Option<&'static str> {
        first_missing!("avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl")
    }

    /// x86-64-v3, found on this CPU: only [`V3::new`] makes one.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct V3 {
        _checked: (),
    }

    impl V3 {
        /// The token, if this CPU has every x86-64-v3 feature.
        pub fn new() -> Option<V3> {
            missing_v3().is_none().then_some(V3 { _checked: () })
        }
    }

    impl Isa for V3 {
        const WIDE: bool = false;

        #[inline(always)]
        fn run<K: Kernel>(self, kernel: K) -> K::Output {
            // SAFETY: `run_v3` needs the x86-64-v3 features, and a `V3` exists only once
            // `V3::new` found every one of them on this CPU.
            unsafe { run_v3(kernel) }
        }
    }

    #[target_feature(
        enable = "sse3,ssse3,sse4.1,sse4.2,popcnt,cmpxchg16b,avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,xsave"
    )]
    fn run_v3<K: Kernel>(kernel: K) -> K::Output {
        kernel.call()
    }

    /// x86-64-v4, found on this CPU: only [`V4::new`] makes one.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct V4 {
        _checked: (),
    }

    impl V4 {
        /// The token, if this CPU has every x86-64-v4 feature.
        pub fn new() -> Option<V4> {
            (missing_v3().is_none() && missing_v4().is_none()).then_some(V4 { _checked: () })
        }
    }

    impl Isa for V4 {
        const WIDE: bool = true;

        #[inline(always)]
        fn run<K: Kernel>(self, kernel: K) -> K::Output {
            // SAFETY: `run_v4` needs the x86-64-v4 features, and a `V4` exists only once
            // `V4::new` found every one of them on this CPU.
            unsafe { run_v4(kernel) }
        }
    }

    #[target_feature(
        enable = "sse3,ssse3,sse4.1,sse4.2,popcnt,cmpxchg16b,avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,xsave,avx512f,avx512bw,avx512cd,avx512dq,avx512vl"
    )]
    fn run_v4<K: Kernel>(kernel: K) -> K::Output {
        kernel.call()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for l in Level::ALL {
            assert_eq!(Level::from_name(l.name()), Some(l));
            assert_eq!(Level::from_name(&l.name().to_uppercase()), Some(l));
        }
        assert_eq!(Level::from_name("x86-64-v4"), Some(Level::V4));
        assert_eq!(Level::from_name("avx9"), None);
    }

    #[test]
    fn the_environment_picks_or_refuses() {
        assert_eq!(choose(None).map(Choice::level), Ok(best()));
        assert_eq!(choose(Some("  ")).map(Choice::level), Ok(best()));
        assert_eq!(choose(Some("baseline")).map(Choice::level), Ok(Level::Baseline));
        let err = choose(Some("sse9")).unwrap_err();
        assert_eq!(err.to_string(), "EMBEX_LEVEL=\"sse9\": not a CPU level (baseline, v3 or v4)");
        for l in Level::ALL {
            match choose(Some(l.name())) {
                Ok(c) => assert!(c.level() == l && l.missing().is_none()),
                Err(LevelError::Unavailable { level, missing }) => {
                    assert_eq!((level, Some(missing)), (l, l.missing()));
                    assert!(!l.available());
                }
                Err(e) => panic!("{e}"),
            }
        }
        // Levels are cumulative: what a CPU runs is a prefix of ALL.
        let n = available().len();
        assert_eq!(available(), Level::ALL[..n].to_vec());
        assert_eq!(best(), Level::ALL[n - 1]);
    }

    /// A kernel whose result depends on every rounding: the same bits at every level.
    struct Dot<'a>(&'a [f32], &'a [f32]);

    impl Kernel for Dot<'_> {
        type Output = f32;

        #[inline(always)]
        fn call(self) -> f32 {
            let mut acc = [0f32; 16];
            for (c, (a, b)) in self.0.chunks_exact(16).zip(self.1.chunks_exact(16)).enumerate() {
                for ((s, x), y) in acc.iter_mut().zip(a).zip(b) {
                    *s += x * y + c as f32 * 1e-7;
                }
            }
            acc.iter().fold(0.0, |s, v| s + v)
        }
    }

    #[test]
    fn every_level_computes_the_same_bits() {
        let a: Vec<f32> = (0..4096).map(|i| ((i * 7919) % 1013) as f32 / 97.0 - 5.0).collect();
        let b: Vec<f32> = (0..4096).map(|i| ((i * 104_729) % 997) as f32 / 89.0 - 5.5).collect();
        let want = Portable.run(Dot(&a, &b)).to_bits();
        for l in available() {
            let c = Choice::of(l).unwrap();
            assert_eq!(dispatch!(c, |isa| isa.run(Dot(&a, &b))).to_bits(), want, "level {l}");
        }
    }
}
