//! CartPole-v1 and numpy seeding against Gymnasium 1.4 / numpy 2.4 (fixtures by
//! `tools/gym_traces.py`).

use embex_host_sim::cmd::replay::{self, ReplayArgs, TrigChoice};
use embex_host_sim::sim::env::LibcTrig;
use embex_host_sim::sim::replay::{self as sim_replay, py_repr};
use embex_tasks::env::cartpole::{CartPole, Push};
use embex_tasks::env::np_random::{Generator, Pcg64, SeedSequence};
use embex_tasks::env::{Environment, LibmTrig, Trig};
use embex_tests::fixtures;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The contract of the issue: whole episodes within 1e-6 of Gymnasium.
const TOLERANCE: f64 = 1e-6;

fn dir() -> PathBuf {
    fixtures().join("env").join("cartpole")
}

fn json(path: &Path) -> Value {
    embex_tests::read_json(path)
}

type Row = embex_tests::TraceRow<4>;

fn parse_trace(what: &str, text: &str) -> Vec<Row> {
    embex_tests::parse_trace(what, text)
}

fn read_trace(path: &Path) -> Vec<Row> {
    parse_trace(&path.display().to_string(), &std::fs::read_to_string(path).unwrap())
}

fn read_actions(path: &Path) -> Vec<Push> {
    sim_replay::read_actions(path, Push::try_from).unwrap()
}

/// Largest |obs difference| between two traces, after checking everything else is identical.
fn compare(what: &str, expected: &[Row], got: &[Row]) -> f64 {
    assert_eq!(expected.len(), got.len(), "{what}: episode length (rows)");
    let mut worst = 0f64;
    for (e, g) in expected.iter().zip(got) {
        assert_eq!(
            (e.step, e.action, e.reward, e.terminated, e.truncated),
            (g.step, g.action, g.reward, g.terminated, g.truncated),
            "{what}: step {}",
            e.step
        );
        for (i, (a, b)) in e.obs.iter().zip(&g.obs).enumerate() {
            let d = (f64::from(*a) - f64::from(*b)).abs();
            assert!(d <= TOLERANCE, "{what}: step {} obs_{i}: Gymnasium {a}, embex {b}", e.step);
            worst = worst.max(d);
        }
    }
    worst
}

/// Every fixture replayable by `embex replay` (a seed and one episode).
fn replay_fixtures() -> Vec<(String, u128)> {
    let mut out: Vec<(String, u128)> = std::fs::read_dir(dir())
        .unwrap()
        .filter_map(|e| {
            let name = e.unwrap().file_name().into_string().unwrap();
            let stem = name.strip_suffix(".json")?.to_string();
            let seed = json(&dir().join(&name))["seed"].as_u64()?; // continued episodes have none
            Some((stem, u128::from(seed)))
        })
        .filter(|(stem, _)| !stem.starts_with("beyond")) // steps past the end: see its own test
        .collect();
    out.sort();
    out
}

#[test]
fn replay_matches_gymnasium_traces() {
    let fx = replay_fixtures();
    assert!(fx.len() >= 14, "fixtures missing: {fx:?}");
    let (mut worst, mut steps, mut truncated) = (0f64, 0, 0);
    let tmp = tempfile::tempdir().unwrap();
    for (name, seed) in &fx {
        let out = tmp.path().join(format!("{name}.csv"));
        let args = ReplayArgs {
            env: "cartpole-v1".into(),
            seed: *seed,
            actions: dir().join(format!("{name}.actions")),
            out: out.clone(),
            trig: TrigChoice::Libc,
        };
        replay::run(&args).unwrap();
        let expected = read_trace(&dir().join(format!("{name}.csv")));
        let got = read_trace(&out);
        worst = worst.max(compare(name, &expected, &got));
        // With glibc's sin/cos (Gymnasium's here) the file is Gymnasium's, byte for byte.
        if cfg!(all(target_os = "linux", target_env = "gnu")) {
            let (a, b) =
                (std::fs::read(dir().join(format!("{name}.csv"))).unwrap(), std::fs::read(&out).unwrap());
            assert!(a == b, "{name}: trace is not byte-identical to Gymnasium's");
        }
        steps += expected.len() - 1;
        truncated += usize::from(expected.last().unwrap().truncated);
    }
    assert!(truncated >= 5, "the balancing fixtures should run to the 500-step limit");
    println!("{} episodes, {steps} steps: max |obs - Gymnasium| = {worst:e}", fx.len());
}

/// Gymnasium keeps integrating when stepped past termination: reward 0.0, terminated recomputed.
#[test]
fn steps_past_termination_follow_gymnasium() {
    let expected = read_trace(&dir().join("beyond_seed11.csv"));
    let actions = read_actions(&dir().join("beyond_seed11.actions"));
    let mut env = CartPole::<LibcTrig>::new(11);
    let mut got = vec![Row {
        step: 0,
        action: None,
        reward: None,
        terminated: false,
        truncated: false,
        obs: env.observation(),
    }];
    for (k, a) in actions.iter().enumerate() {
        let s = env.step(*a);
        got.push(Row {
            step: k + 1,
            action: Some(a.index()),
            reward: Some(s.reward),
            terminated: s.terminated,
            truncated: s.truncated,
            obs: s.observation,
        });
    }
    assert!(expected.iter().filter(|r| r.reward == Some(0.0)).count() >= 20, "fixture steps past the end");
    compare("beyond_seed11", &expected, &got);
}

/// `reset()` without a seed continues the generator (episodes 1 and 2 of one environment).
#[test]
fn unseeded_reset_continues_the_generator() {
    let mut env = CartPole::<LibcTrig>::new(31);
    for k in 0..3 {
        let name = format!("continue_seed31_ep{k}");
        if k > 0 {
            env.reset(None);
        }
        let expected = read_trace(&dir().join(format!("{name}.csv")));
        assert_eq!(env.observation(), expected[0].obs, "{name}: reset observation");
        for (row, a) in expected[1..].iter().zip(read_actions(&dir().join(format!("{name}.actions")))) {
            let s = env.step(a);
            assert_eq!(
                (s.reward, s.terminated, s.truncated),
                (row.reward.unwrap(), row.terminated, row.truncated)
            );
            assert_eq!(s.observation, row.obs, "{name}: step {}", row.step);
        }
    }
    // A seeded reset starts over.
    assert_eq!(env.reset(Some(31)), read_trace(&dir().join("continue_seed31_ep0.csv"))[0].obs);
}

fn u128_of(v: &Value) -> Option<u128> {
    v.as_str().and_then(|s| s.parse().ok())
}

#[test]
fn seeding_matches_numpy() {
    let vectors = json(&fixtures().join("env").join("numpy_seeding.json"));
    let vectors = vectors.as_array().unwrap();
    assert!(vectors.len() >= 10);
    let words = |v: &Value| -> Vec<u32> {
        v.as_array().unwrap().iter().map(|w| u32::try_from(w.as_u64().unwrap()).unwrap()).collect()
    };
    let strings_u64 = |v: &Value| -> Vec<u64> {
        v.as_array().unwrap().iter().map(|w| w.as_str().unwrap().parse().unwrap()).collect()
    };
    let floats = |v: &Value| -> Vec<f64> {
        v.as_array().unwrap().iter().map(|w| w.as_str().unwrap().parse().unwrap()).collect()
    };
    let mut from_int = 0;
    for v in vectors {
        let seed = v["seed"].as_str().unwrap();
        let seq = SeedSequence::new(&words(&v["entropy_words"]));
        if let Ok(s) = seed.parse::<u128>() {
            assert_eq!(SeedSequence::from_u128(s), seq, "seed {seed}: entropy words");
            from_int += 1;
        }
        assert_eq!(seq.pool().to_vec(), words(&v["pool"]), "seed {seed}: pool");
        let mut u32s = [0u32; 8];
        seq.generate_state_u32(&mut u32s);
        assert_eq!(u32s.to_vec(), words(&v["generate_state_u32_8"]), "seed {seed}: generate_state u32");
        let mut u64s = [0u64; 4];
        seq.generate_state_u64(&mut u64s);
        assert_eq!(u64s.to_vec(), strings_u64(&v["generate_state_u64_4"]), "seed {seed}: generate_state u64");

        let mut pcg = Pcg64::from_seed_sequence(&seq);
        assert_eq!(pcg.state(), (u128_of(&v["pcg64_state"]).unwrap(), u128_of(&v["pcg64_inc"]).unwrap()));
        let raw: Vec<u64> = (0..12).map(|_| pcg.next_u64()).collect();
        assert_eq!(raw, strings_u64(&v["pcg64_raw"]), "seed {seed}: random_raw");

        let mut g = Generator::from_seed_sequence(&seq);
        let r: Vec<f64> = (0..6).map(|_| g.random()).collect();
        assert_eq!(r, floats(&v["random"]), "seed {seed}: random()");
        let mut g = Generator::from_seed_sequence(&seq);
        let u: Vec<f64> = (0..8).map(|_| g.uniform(-0.05, 0.05)).collect();
        let mut expected = floats(&v["uniform"]);
        expected.extend(floats(&v["uniform_next"]));
        assert_eq!(u, expected, "seed {seed}: uniform(-0.05, 0.05)");
    }
    assert!(from_int >= 12, "most seeds fit u128");
}

/// Runs `CartPole<T>` through a fixture's actions until its episode ends.
fn observations<T: Trig>(seed: u128, actions: &[Push]) -> Vec<[f32; 4]> {
    let mut env = CartPole::<T>::new(seed);
    let mut out = vec![env.observation()];
    for a in actions {
        let s = env.step(*a);
        out.push(s.observation);
        if s.done() {
            break;
        }
    }
    out
}

fn max_abs_diff<const N: usize, T: Copy + Into<f64>>(a: [T; N], b: [T; N]) -> f64 {
    a.iter().zip(&b).map(|(x, y)| ((*x).into() - (*y).into()).abs()).fold(0.0, f64::max)
}

/// The firmware's trigonometry (libm) against the C library's (Gymnasium's): how far episodes
/// drift apart. Measured and printed; the numbers are in `embex_tasks::env`'s docs.
///
/// Asserted: the two sin/cos differ by at most 1 ulp (libm's documented error is below 1 ulp,
/// glibc's is correctly rounded in practice), states stay finite, and a 1-ulp difference, which
/// CartPole amplifies by roughly 1.08 per step (measured), stays below 1e-9 for the first
/// 100 steps (1e-17 * 1.08^100 is about 2e-14: a wide margin).
#[test]
fn libm_trig_divergence_is_measured() {
    let ulps = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
    let (mut sin_ulps, mut cos_ulps, mut differ, n) = (0u64, 0u64, 0usize, 200_001);
    for i in 0..n {
        let x = -0.5 + i as f64 / (n - 1) as f64;
        let (ds, dc) = (ulps(LibmTrig::sin(x), LibcTrig::sin(x)), ulps(LibmTrig::cos(x), LibcTrig::cos(x)));
        sin_ulps = sin_ulps.max(ds);
        cos_ulps = cos_ulps.max(dc);
        differ += usize::from(ds + dc > 0);
    }
    assert!(sin_ulps <= 1 && cos_ulps <= 1, "libm and glibc differ by more than 1 ulp");

    // Gymnasium's own episodes, open loop under libm.
    let (mut vs_gym, mut steps, mut same_length) = (0f64, 0, 0);
    let fx = replay_fixtures();
    for (name, seed) in &fx {
        let expected = read_trace(&dir().join(format!("{name}.csv")));
        let got = observations::<LibmTrig>(*seed, &read_actions(&dir().join(format!("{name}.actions"))));
        same_length += usize::from(got.len() == expected.len());
        for (e, g) in expected.iter().zip(&got) {
            assert!(g.iter().all(|v| v.is_finite()));
            vs_gym = vs_gym.max(max_abs_diff(e.obs, *g));
        }
        steps += expected.len() - 1;
    }

    // Many long episodes: a balancing controller closed loop under libc, the same actions open
    // loop under libm; the largest f64 state difference by step.
    let mut by_step = vec![0f64; 501];
    let mut diverged = 0;
    for seed in 0..1000u128 {
        let mut c = CartPole::<LibcTrig>::new(seed);
        let mut m = CartPole::<LibmTrig>::new(seed);
        let mut obs = c.observation();
        for slot in by_step.iter_mut().skip(1) {
            let a = if obs[2] + 0.5 * obs[3] > 0.0 { Push::Right } else { Push::Left };
            let (sc, _) = (c.step(a), m.step(a));
            obs = sc.observation;
            assert!(m.state().iter().all(|v| v.is_finite()));
            *slot = slot.max(max_abs_diff(c.state(), m.state()));
            if sc.done() {
                break;
            }
        }
        diverged += usize::from(c.state() != m.state());
    }
    let at = |k: usize| by_step[..=k].iter().fold(0f64, |a, b| a.max(*b));
    println!(
        "sin/cos on [-0.5, 0.5]: max {sin_ulps}/{cos_ulps} ulp, {differ} of {n} arguments differ\n\
         Gymnasium fixtures under libm: {} episodes, {steps} steps, {same_length} of the same length, \
         max |obs - Gymnasium| = {vs_gym:e}\n\
         1000 balanced episodes: {diverged} end in a different state; max |state libm - libc| up to \
         step 100: {:e}, 200: {:e}, 300: {:e}, 400: {:e}, 500: {:e}",
        fx.len(),
        at(100),
        at(200),
        at(300),
        at(400),
        at(500)
    );
    assert!(at(100) <= 1e-9, "libm drifted {:e} within 100 steps", at(100));
}

/// Traces print numbers as Python's `repr` does (so they are byte-comparable with Gymnasium's).
#[test]
fn numbers_print_as_python_repr() {
    let vectors = json(&fixtures().join("env").join("py_repr.json"));
    let vectors = vectors.as_array().unwrap();
    assert!(vectors.len() > 4000);
    for v in vectors {
        let x = f64::from_bits(u64::from_str_radix(v["bits"].as_str().unwrap(), 16).unwrap());
        assert_eq!(py_repr(x), v["repr"].as_str().unwrap(), "bits {}", v["bits"]);
    }
}

#[test]
fn bad_inputs_are_one_line_errors_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("trace.csv");
    let case = |env: &str, actions: &str| -> String {
        let file = tmp.path().join("a.actions");
        std::fs::write(&file, actions).unwrap();
        let args =
            ReplayArgs { env: env.into(), seed: 3, actions: file, out: out.clone(), trig: TrigChoice::Libc };
        let e = replay::run(&args).unwrap_err().to_string();
        assert!(!out.exists(), "partial output for {actions:?}");
        assert!(!e.contains('\n'), "{e}");
        e
    };
    let e = case("cartpole-v1", "0\n1\n1.5\n");
    assert!(e.contains("a.actions") && e.contains("line 3") && e.contains("'1.5'"), "{e}");
    let e = case("cartpole-v1", "0\n\n1\n");
    assert!(e.contains("line 2") && e.contains("empty line"), "{e}");
    let e = case("cartpole-v1", "1\n0\n-1\n");
    assert!(e.contains("line 3") && e.contains("out of range"), "{e}");
    let e = case("cartpole-v1", "1\n2\n");
    assert!(e.contains("line 2") && e.contains("out of range"), "{e}");
    let e = case("lunarlander-v3", "0\n2\n4\n");
    assert!(e.contains("line 3") && e.contains("out of range") && e.contains("0 to 3"), "{e}");
    let e = case("mountaincar-v0", "0\n");
    assert!(e.contains("unknown environment") && e.contains("cartpole-v1"), "{e}");
    let missing = ReplayArgs {
        env: "cartpole-v1".into(),
        seed: 0,
        actions: tmp.path().join("missing.actions"),
        out: out.clone(),
        trig: TrigChoice::Libc,
    };
    let e = replay::run(&missing).unwrap_err().to_string();
    assert!(e.contains("missing.actions") && e.contains("cannot read"), "{e}");
    assert!(!out.exists());
}
