//! Bounded background (reference) buffers: the states attributions are measured against.
//!
//! DeepSHAP and exact Shapley values answer "why this output rather than the average output over
//! the reference states", so the reference must be explicit. Following the policy-rollout
//! reference of Algorithm 1 of the thesis (chapter 3), the buffer holds states visited by the policy, in fixed
//! capacity, under one of two admission policies:
//!
//! - [`Admission::Ring`]: the last `N` states seen (recent behaviour);
//! - [`Admission::Reservoir`]: a uniform sample of every state seen so far (Vitter's
//!   Algorithm R with a seeded [`SplitMix64`]), so the reference does not drift to the latest
//!   episode.
//!
//! [`Admitter`] holds only the admission logic (which slot a new state goes to), so storage of
//! any kind can use it: [`Background`] owns `[[f32; F]; N]` for the firmware, the host keeps a
//! `Vec`. Both decide slots with the same code.
//!
//! ```
//! use embex_core::background::Background;
//! let mut buf: Background<2, 1> = Background::ring();
//! for s in [1.0, 2.0, 3.0] {
//!     buf.observe([s]);
//! }
//! assert_eq!(buf.states(), &[[3.0], [2.0]]); // slot 0 was overwritten by the third state
//! assert_eq!(buf.mean(), [2.5]);
//! ```

/// How a full buffer admits a new state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Admission {
    /// Overwrite the oldest state.
    Ring,
    /// Keep a uniform random sample of all states seen (Algorithm R).
    Reservoir,
}

/// SplitMix64: a small, seeded, statistically sound generator (Steele, Lea, Flood 2014).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

#[cfg(test)]
impl SplitMix64 {
    /// Uniform in `[-1, 1)` from 24 random bits: the random weights and inputs of unit tests.
    pub(crate) fn symmetric_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
}

impl SplitMix64 {
    /// A generator started from `seed`.
    pub const fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform integer in `0..=bound` (multiply-shift; bias below `bound / 2^64`).
    pub fn below_or_equal(&mut self, bound: u64) -> u64 {
        let range = u128::from(bound) + 1;
        ((u128::from(self.next_u64()) * range) >> 64) as u64
    }
}

/// The admission logic of a bounded buffer, separate from its storage.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Admitter {
    policy: Admission,
    capacity: usize,
    seen: u64,
    rng: SplitMix64,
}

impl Admitter {
    /// Admission for a buffer of `capacity` slots. `seed` drives the reservoir's choices (unused
    /// by the ring).
    pub const fn new(policy: Admission, capacity: usize, seed: u64) -> Self {
        Admitter { policy, capacity, seen: 0, rng: SplitMix64::new(seed) }
    }

    /// Decides where the next state goes: `Some(slot)` to write it there (a slot equal to the
    /// current length appends), `None` to discard it.
    pub fn admit(&mut self) -> Option<usize> {
        let t = self.seen;
        self.seen = self.seen.saturating_add(1);
        let capacity = self.capacity as u64;
        if capacity == 0 {
            return None;
        }
        if t < capacity {
            return Some(t as usize);
        }
        match self.policy {
            Admission::Ring => Some((t % capacity) as usize),
            Admission::Reservoir => {
                let j = self.rng.below_or_equal(t);
                (j < capacity).then_some(j as usize)
            }
        }
    }

    /// Filled slots (`min(seen, capacity)`).
    pub fn len(&self) -> usize {
        (self.seen.min(self.capacity as u64)) as usize
    }

    /// True before the first state.
    pub fn is_empty(&self) -> bool {
        self.seen == 0 || self.capacity == 0
    }

    /// States offered so far, admitted or not.
    pub fn seen(&self) -> u64 {
        self.seen
    }

    /// The slot count.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The policy.
    pub fn policy(&self) -> Admission {
        self.policy
    }
}

/// A buffer of at most `N` states of `F` features, stored inline (no heap; fits a `static`).
#[derive(Debug, Clone, PartialEq)]
pub struct Background<const N: usize, const F: usize> {
    states: [[f32; F]; N],
    admit: Admitter,
}

impl<const N: usize, const F: usize> Background<N, F> {
    /// A ring buffer of the last `N` states.
    pub const fn ring() -> Self {
        Background { states: [[0.0; F]; N], admit: Admitter::new(Admission::Ring, N, 0) }
    }

    /// A reservoir sample of every state seen, seeded.
    pub const fn reservoir(seed: u64) -> Self {
        Background { states: [[0.0; F]; N], admit: Admitter::new(Admission::Reservoir, N, seed) }
    }

    /// Offers a state; returns the slot it was written to, or `None` if it was not kept.
    pub fn observe(&mut self, state: [f32; F]) -> Option<usize> {
        let slot = self.admit.admit()?;
        let target = self.states.get_mut(slot)?;
        *target = state;
        Some(slot)
    }

    /// The stored states (slot order).
    pub fn states(&self) -> &[[f32; F]] {
        // The admitter never counts more than the `N` slots.
        crate::slices::proven(&self.states, ..self.admit.len())
    }

    /// The stored states as one row-major slice (`len * F` values).
    pub fn flat(&self) -> &[f32] {
        self.states().as_flattened()
    }

    /// Number of stored states.
    pub fn len(&self) -> usize {
        self.admit.len()
    }

    /// True while nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.admit.is_empty()
    }

    /// The admission state (policy, states seen).
    pub fn admitter(&self) -> &Admitter {
        &self.admit
    }

    /// Feature-wise mean of the stored states (zeros while empty), accumulated in f64.
    pub fn mean(&self) -> [f32; F] {
        let mut acc = [0f64; F];
        for s in self.states() {
            for (a, v) in acc.iter_mut().zip(s) {
                *a += f64::from(*v);
            }
        }
        let n = self.len().max(1) as f64;
        acc.map(|a| (a / n) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    #[test]
    fn ring_keeps_the_last_states() {
        let mut b: Background<3, 1> = Background::ring();
        for i in 0..7 {
            b.observe([i as f32]);
        }
        let mut got: Vec<f32> = b.states().iter().map(|s| s[0]).collect();
        got.sort_by(f32::total_cmp);
        assert_eq!(got, [4.0, 5.0, 6.0]);
        assert_eq!(b.admitter().seen(), 7);
    }

    /// Algorithm R keeps each of the `t` states with probability `N / t`: over many seeds,
    /// every state's inclusion frequency must be close to that (a chi-square style bound).
    #[test]
    fn reservoir_is_uniform() {
        const N: usize = 4;
        const T: usize = 20;
        let trials = 20_000;
        let mut counts = [0u32; T];
        for seed in 0..trials {
            let mut b: Background<N, 1> = Background::reservoir(seed);
            for i in 0..T {
                b.observe([i as f32]);
            }
            for s in b.states() {
                counts[s[0] as usize] += 1;
            }
        }
        let expected = trials as f64 * N as f64 / T as f64;
        let chi2: f64 = counts.iter().map(|&c| (c as f64 - expected).powi(2) / expected).sum();
        // 19 degrees of freedom: P(chi2 > 43.8) = 0.001.
        assert!(chi2 < 43.8, "chi2 = {chi2}, counts = {counts:?}");
    }

    #[test]
    fn zero_capacity_stores_nothing() {
        let mut a = Admitter::new(Admission::Reservoir, 0, 1);
        assert_eq!(a.admit(), None);
        assert!(a.is_empty());
    }
}
