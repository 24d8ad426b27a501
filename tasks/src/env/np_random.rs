//! numpy's default random generator, bit for bit: `np.random.default_rng(seed)`.
//!
//! Gymnasium seeds every environment with `np.random.Generator(np.random.PCG64(
//! np.random.SeedSequence(seed)))`, so reproducing its episodes means reproducing three numpy
//! pieces exactly:
//!
//! - [`SeedSequence`]: the seed's 32-bit words are hashed into a 4-word entropy pool
//!   (`mix_entropy`: `hashmix` and `mix`), from which [`SeedSequence::generate_state_u32`]
//!   draws any number of words;
//! - [`Pcg64`]: a 128-bit LCG with the XSL-RR output function, seeded with the four 64-bit
//!   words `generate_state(4, uint64)` returns (state high, state low, increment high,
//!   increment low), as numpy's `pcg64_set_seed` does;
//! - [`Generator`]: `random()` is `(next_uint64 >> 11) * 2^-53` and `uniform(low, high)` is
//!   `low + (high - low) * random()`, numpy's `random_standard_uniform` and `random_uniform`;
//!   `integers(low, high)` is Lemire's bounded draw (see [`Generator::integers`]).
//!
//! Everything is integer arithmetic except `random` and `uniform`, which are single IEEE
//! operations: the results are the same bits on every target. Tested against values printed by
//! numpy 2.4 (`tools/gym_traces.py`, `tests/tests/env_cartpole.rs`; `integers` by
//! `tools/fourrooms_layouts.py`, `tasks/tests/fourrooms.rs`).
//!
//! ```
//! use embex_tasks::env::np_random::Generator;
//! // np.random.default_rng(42).random() == 0.7739560485559633
//! let mut rng = Generator::default_rng(42);
//! assert_eq!(rng.random(), 0.7739560485559633);
//! // np.random.default_rng(0).integers(-2**63, 2**63 - 1) == 2526497193922298462
//! assert_eq!(Generator::default_rng(0).integers(i64::MIN, i64::MAX), 2526497193922298462);
//! ```

/// Words in numpy's entropy pool (`DEFAULT_POOL_SIZE`).
pub const POOL_SIZE: usize = 4;

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;

fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut value = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    value = value.wrapping_mul(*hash_const);
    value ^ (value >> XSHIFT)
}

fn mix(x: u32, y: u32) -> u32 {
    let result = MIX_MULT_L.wrapping_mul(x).wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    result ^ (result >> XSHIFT)
}

/// numpy's `SeedSequence` without spawn keys (what `default_rng(seed)` builds).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeedSequence {
    pool: [u32; POOL_SIZE],
}

impl SeedSequence {
    /// A sequence from entropy given as 32-bit words, least significant first (numpy's
    /// `_coerce_to_uint32_array` of the seed). Any number of words is accepted.
    pub fn new(entropy: &[u32]) -> Self {
        let mut hash_const = INIT_A;
        let mut pool = [0u32; POOL_SIZE];
        let mut words = entropy.iter();
        for slot in pool.iter_mut() {
            *slot = hashmix(words.next().copied().unwrap_or(0), &mut hash_const);
        }
        // Mix all bits together so late bits can affect earlier bits.
        for src in 0..POOL_SIZE {
            for dst in 0..POOL_SIZE {
                if src != dst {
                    let (Some(&s), Some(&d)) = (pool.get(src), pool.get(dst)) else { continue };
                    let mixed = mix(d, hashmix(s, &mut hash_const));
                    if let Some(slot) = pool.get_mut(dst) {
                        *slot = mixed;
                    }
                }
            }
        }
        // Entropy beyond the pool size: mix each remaining word into every pool word.
        for &word in words {
            for slot in pool.iter_mut() {
                *slot = mix(*slot, hashmix(word, &mut hash_const));
            }
        }
        SeedSequence { pool }
    }

    /// The sequence numpy builds from a non-negative Python integer: its 32-bit words, least
    /// significant first, with `0` as the single word `[0]`.
    pub fn from_u128(seed: u128) -> Self {
        let mut words = [0u32; 4];
        let mut len = 0;
        let mut rest = seed;
        for w in words.iter_mut() {
            if rest == 0 {
                break;
            }
            *w = rest as u32; // the low word; truncation intended
            rest >>= 32;
            len += 1;
        }
        Self::new(words.get(..len.max(1)).unwrap_or(&words))
    }

    /// The mixed entropy pool (numpy's `SeedSequence.pool`).
    pub fn pool(&self) -> [u32; POOL_SIZE] {
        self.pool
    }

    /// Fills `out` like `generate_state(out.len(), np.uint32)`.
    pub fn generate_state_u32(&self, out: &mut [u32]) {
        let mut hash_const = INIT_B;
        for (dst, &src) in out.iter_mut().zip(self.pool.iter().cycle()) {
            let mut v = src ^ hash_const;
            hash_const = hash_const.wrapping_mul(MULT_B);
            v = v.wrapping_mul(hash_const);
            *dst = v ^ (v >> XSHIFT);
        }
    }

    /// Fills `out` like `generate_state(out.len(), np.uint64)`: twice as many 32-bit words,
    /// paired little-endian (the first of each pair is the low half).
    pub fn generate_state_u64(&self, out: &mut [u64]) {
        let mut hash_const = INIT_B;
        let mut words = self.pool.iter().cycle().map(|&src| {
            let mut v = src ^ hash_const;
            hash_const = hash_const.wrapping_mul(MULT_B);
            v = v.wrapping_mul(hash_const);
            v ^ (v >> XSHIFT)
        });
        for dst in out.iter_mut() {
            let lo = u64::from(words.next().unwrap_or(0));
            let hi = u64::from(words.next().unwrap_or(0));
            *dst = lo | (hi << 32);
        }
    }
}

/// PCG64 (PCG XSL RR 128/64), as numpy's `PCG64` bit generator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pcg64 {
    state: u128,
    inc: u128,
    /// The upper half of the last 64-bit output when only its lower half was used by a 32-bit
    /// draw (numpy's `has_uint32` / `uinteger`).
    buffered_u32: Option<u32>,
}

/// The 128-bit LCG multiplier (`PCG_DEFAULT_MULTIPLIER_128`).
const PCG_MULT: u128 = 0x2360_ed05_1fc6_5da4_4385_df64_9fcc_f645;

impl Pcg64 {
    /// `pcg64_srandom_r(initstate, initseq)`: the increment is `2 * initseq + 1`.
    pub fn new(initstate: u128, initseq: u128) -> Self {
        let mut rng = Pcg64 { state: 0, inc: (initseq << 1) | 1, buffered_u32: None };
        rng.step();
        rng.state = rng.state.wrapping_add(initstate);
        rng.step();
        rng
    }

    /// `PCG64(seed_sequence)`: seeded from `generate_state(4, np.uint64)`.
    pub fn from_seed_sequence(seq: &SeedSequence) -> Self {
        let mut w = [0u64; 4];
        seq.generate_state_u64(&mut w);
        let [s_hi, s_lo, i_hi, i_lo] = w;
        let join = |hi: u64, lo: u64| (u128::from(hi) << 64) | u128::from(lo);
        Self::new(join(s_hi, s_lo), join(i_hi, i_lo))
    }

    /// The LCG state and increment (numpy's `bit_generator.state["state"]`).
    pub fn state(&self) -> (u128, u128) {
        (self.state, self.inc)
    }

    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// The next 64 bits (`random_raw()`): advance, then XSL-RR of the new state.
    pub fn next_u64(&mut self) -> u64 {
        self.step();
        let s = self.state;
        let xored = ((s >> 64) as u64) ^ (s as u64); // high ^ low halves; truncation intended
        xored.rotate_right((s >> 122) as u32)
    }

    /// The next 32 bits (`next_uint32`, numpy's `pcg64_next32`): the lower half of a fresh
    /// 64-bit output, keeping its upper half for the following call.
    ///
    /// The kept half lives in the bit generator, so it carries over from one `integers` call
    /// to the next; 64-bit draws ([`Pcg64::next_u64`], `random`) neither use nor clear it.
    pub fn next_u32(&mut self) -> u32 {
        if let Some(upper) = self.buffered_u32.take() {
            return upper;
        }
        let next = self.next_u64();
        self.buffered_u32 = Some((next >> 32) as u32); // the upper half; truncation intended
        next as u32 // the lower half; truncation intended
    }

    /// The upper half kept by the last [`Pcg64::next_u32`], if unused (numpy's
    /// `state["has_uint32"]` and `state["uinteger"]`).
    pub fn buffered_u32(&self) -> Option<u32> {
        self.buffered_u32
    }
}

/// numpy's `Generator` over [`Pcg64`], with the two draws Gymnasium's classic-control
/// environments use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Generator {
    bits: Pcg64,
}

impl Generator {
    /// `np.random.default_rng(seed)` for a seed below 2^128.
    pub fn default_rng(seed: u128) -> Self {
        Self::from_seed_sequence(&SeedSequence::from_u128(seed))
    }

    /// `Generator(PCG64(seq))`.
    pub fn from_seed_sequence(seq: &SeedSequence) -> Self {
        Generator { bits: Pcg64::from_seed_sequence(seq) }
    }

    /// The bit generator.
    pub fn bit_generator(&self) -> &Pcg64 {
        &self.bits
    }

    /// `random()`: a double in `[0, 1)` with 53 random bits.
    pub fn random(&mut self) -> f64 {
        const TWO_POW_MINUS_53: f64 = 1.0 / 9_007_199_254_740_992.0;
        // Below 2^53, so the conversion is exact.
        (self.bits.next_u64() >> 11) as f64 * TWO_POW_MINUS_53
    }

    /// `uniform(low, high)`: `low + (high - low) * random()`, one draw.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.random()
    }

    /// `integers(low, high)`: an integer in `[low, high)`, numpy's default `int64` dtype with
    /// `endpoint=False`, bit for bit.
    ///
    /// numpy (`random_bounded_uint64_fill`) draws `off + x` with `off = low` and `x` uniform in
    /// `0..=rng`, `rng = high - 1 - low`, by one of four paths:
    ///
    /// - `rng == 0` (one value): no draw;
    /// - `rng < 2^32 - 1`: Lemire's method on 32-bit draws (`buffered_bounded_lemire_uint32`),
    ///   each the lower or the kept upper half of a 64-bit output ([`Pcg64::next_u32`]);
    /// - `rng == 2^32 - 1`: one 32-bit draw as it is;
    /// - wider: Lemire's method on 64-bit draws (`bounded_lemire_uint64`).
    ///
    /// Lemire's method takes `m = draw * (rng + 1)` in double width, redraws while the low
    /// half is below `2^bits mod (rng + 1)`, and returns the high half.
    ///
    /// numpy raises `ValueError` for an empty range (`high <= low`); this returns `low` and
    /// draws nothing. (numpy also accepts `high = 2^63`, which an `i64` cannot hold.)
    pub fn integers(&mut self, low: i64, high: i64) -> i64 {
        if high <= low {
            return low;
        }
        // high - 1 - low in two's complement: the span fits in u64 even for i64::MIN..i64::MAX.
        let rng = (high as u64).wrapping_sub(1).wrapping_sub(low as u64);
        let x = if rng == 0 {
            0
        } else if rng < u64::from(u32::MAX) {
            u64::from(self.bounded_lemire_u32(rng as u32)) // rng < 2^32 - 1 here
        } else if rng == u64::from(u32::MAX) {
            u64::from(self.bits.next_u32())
        } else {
            self.bounded_lemire_u64(rng)
        };
        (low as u64).wrapping_add(x) as i64
    }

    /// Uniform in `0..=rng` from 32-bit draws, for `rng < 2^32 - 1` (numpy's
    /// `buffered_bounded_lemire_uint32`).
    fn bounded_lemire_u32(&mut self, rng: u32) -> u32 {
        let rng_excl = rng.wrapping_add(1);
        let draw = |bits: &mut Pcg64| u64::from(bits.next_u32()) * u64::from(rng_excl);
        let mut m = draw(&mut self.bits);
        let mut leftover = m as u32; // the low half; truncation intended
        if leftover < rng_excl {
            // 2^32 mod rng_excl, as numpy computes it: (UINT32_MAX - rng) % rng_excl.
            let threshold = (u32::MAX - rng) % rng_excl;
            while leftover < threshold {
                m = draw(&mut self.bits);
                leftover = m as u32;
            }
        }
        (m >> 32) as u32
    }

    /// Uniform in `0..=rng` from 64-bit draws, for `2^32 - 1 < rng < 2^64 - 1` (numpy's
    /// `bounded_lemire_uint64`).
    fn bounded_lemire_u64(&mut self, rng: u64) -> u64 {
        let rng_excl = rng.wrapping_add(1);
        let draw = |bits: &mut Pcg64| u128::from(bits.next_u64()) * u128::from(rng_excl);
        let mut m = draw(&mut self.bits);
        let mut leftover = m as u64; // the low half; truncation intended
        if leftover < rng_excl {
            let threshold = (u64::MAX - rng) % rng_excl;
            while leftover < threshold {
                m = draw(&mut self.bits);
                leftover = m as u64;
            }
        }
        (m >> 64) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_u128_uses_minimal_words() {
        assert_eq!(SeedSequence::from_u128(0), SeedSequence::new(&[0]));
        assert_eq!(SeedSequence::from_u128(7), SeedSequence::new(&[7]));
        assert_eq!(SeedSequence::from_u128((1 << 32) + 5), SeedSequence::new(&[5, 1]));
        // Short entropy is padded with zero words up to the pool size, as numpy does.
        assert_eq!(SeedSequence::new(&[5]), SeedSequence::new(&[5, 0, 0, 0]));
        assert_ne!(SeedSequence::new(&[5, 0, 0, 0]), SeedSequence::new(&[5, 0, 0, 0, 0]));
    }

    #[test]
    fn next_u32_halves_one_output_low_first_and_keeps_the_rest_across_u64_draws() {
        let seq = SeedSequence::from_u128(11);
        let (mut a, mut b) = (Pcg64::from_seed_sequence(&seq), Pcg64::from_seed_sequence(&seq));
        let whole = b.next_u64();
        assert_eq!(a.next_u32(), whole as u32);
        assert_eq!(a.buffered_u32(), Some((whole >> 32) as u32));
        // A 64-bit draw in between uses the next output and leaves the kept half alone.
        assert_eq!(a.next_u64(), b.next_u64());
        assert_eq!(a.next_u32(), (whole >> 32) as u32);
        assert_eq!(a.buffered_u32(), None);
    }

    #[test]
    fn integers_of_one_value_or_an_empty_range_draw_nothing() {
        let mut rng = Generator::default_rng(3);
        let before = rng;
        assert_eq!(rng.integers(5, 6), 5);
        assert_eq!(rng.integers(i64::MIN, i64::MIN + 1), i64::MIN);
        assert_eq!(rng.integers(7, 7), 7);
        assert_eq!(rng.integers(7, -1), 7);
        assert_eq!(rng, before);
    }

    #[test]
    fn u64_state_pairs_u32_words_little_endian() {
        let seq = SeedSequence::from_u128(3);
        let (mut a, mut b) = ([0u32; 8], [0u64; 4]);
        seq.generate_state_u32(&mut a);
        seq.generate_state_u64(&mut b);
        for (i, w) in b.iter().enumerate() {
            assert_eq!(*w, u64::from(a[2 * i]) | (u64::from(a[2 * i + 1]) << 32));
        }
    }
}
