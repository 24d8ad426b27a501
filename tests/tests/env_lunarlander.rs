//! LunarLander-v3 against Gymnasium 1.4 / pybox2d 2.3.10 (fixtures by `tools/lunar_traces.py`).
//!
//! embex runs Box2D 2.3.1 (the `wrapped2d` crate); Gymnasium runs pybox2d's Box2D 2.3.x. Measured
//! on x86-64 / glibc 2.36 over the 12 fixture episodes (5 random-action, 6 under Gymnasium's
//! `heuristic()`, 1 hovering to the 1000-step truncation):
//!
//! - reset: observation and terrain identical to the bit for all 103 seeds of `resets.csv`
//!   (terrain heights, the initial random force and the reset's no-op step all match);
//! - flight: every step is identical to the bit (observation, reward, flags) until the first
//!   leg touches the ground, in all 12 episodes: the hover episode is identical for all 1000
//!   steps, truncation included, and 3 of the 6 heuristic landings are identical to the end;
//! - after ground contact the contact solvers differ in the last bits (first difference 1 to 11
//!   steps after the first contact, about 1e-7 at first). Largest |obs difference| on the
//!   continuous components (obs_0..obs_5) over whole episodes of equal length: 3.1e-5 (random
//!   seed 1, in its last, crashing, step); largest |return difference|: 6.8e-4;
//! - by step horizon, the largest |obs_0..obs_5 difference| over all 12 episodes: 0 up to step
//!   60 (the earliest ground contact is at step 61), 4.2e-6 up to 100, 3.1e-5 up to 200 and
//!   300, 2.1e-4 up to 500, 2.9e-2 up to 1000 (heuristic seed 2024 after touchdown);
//! - episode ends: the same kind (terminated or truncated) in all 12; the same length in 11; in
//!   heuristic seed 2024 (710 steps, the longest landing) the lander falls asleep one step early
//!   (709 steps), so that episode's return differs by 0.241 (206.008 vs 205.767).
//!
//! The assertions below are those measured figures: exact where it was exact, the measured
//! bound (rounded up in the last digit) elsewhere.

use embex_host_sim::cmd::replay::{self, ReplayArgs, TrigChoice};
use embex_host_sim::sim::lunarlander::{LunarLander, Thrust};
use embex_tasks::env::Environment;
use embex_tests::fixtures;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn dir() -> PathBuf {
    fixtures().join("env").join("lunarlander")
}

fn json(path: &Path) -> Value {
    embex_tests::read_json(path)
}

type Row = embex_tests::TraceRow<8>;

fn parse_trace(what: &str, text: &str) -> Vec<Row> {
    embex_tests::parse_trace(what, text)
}

/// Every fixture episode: (name, seed, Gymnasium's rows, embex's rows from `embex replay`).
fn episodes() -> Vec<(String, u128, Vec<Row>, Vec<Row>)> {
    let mut names: Vec<String> = std::fs::read_dir(dir())
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            (p.extension()? == "actions").then(|| p.file_stem().unwrap().to_string_lossy().into_owned())
        })
        .collect();
    names.sort();
    assert_eq!(names.len(), 12, "{names:?}");
    names
        .into_iter()
        .map(|name| {
            let meta = json(&dir().join(format!("{name}.json")));
            let seed = meta["seed"].as_u64().unwrap() as u128;
            let expected_path = dir().join(format!("{name}.csv"));
            let expected = parse_trace(&name, &std::fs::read_to_string(&expected_path).unwrap());
            let args = ReplayArgs {
                env: "lunarlander-v3".into(),
                seed,
                actions: dir().join(format!("{name}.actions")),
                out: PathBuf::new(),
                trig: TrigChoice::Libc,
            };
            let got = parse_trace(&name, &replay::trace(&args).unwrap().csv);
            (name, seed, expected, got)
        })
        .collect()
}

fn bits(r: &Row) -> (usize, Option<usize>, Option<u64>, bool, bool, [u32; 8]) {
    (r.step, r.action, r.reward.map(f64::to_bits), r.terminated, r.truncated, r.obs.map(f32::to_bits))
}

#[test]
fn reset_observation_and_terrain_match_gymnasium_for_103_seeds() {
    let text = std::fs::read_to_string(dir().join("resets.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 1 + 8 + 11);
    let mut n = 0;
    for line in lines {
        let c: Vec<&str> = line.split(',').collect();
        let seed: u128 = c[0].parse().unwrap();
        let env = LunarLander::new(seed);
        let obs: [f32; 8] = std::array::from_fn(|i| c[1 + i].parse().unwrap());
        let terrain: [f64; 11] = std::array::from_fn(|i| c[9 + i].parse().unwrap());
        assert_eq!(
            env.observation().map(f32::to_bits),
            obs.map(f32::to_bits),
            "seed {seed}: reset observation"
        );
        assert_eq!(env.terrain().map(f64::to_bits), terrain.map(f64::to_bits), "seed {seed}: terrain");
        n += 1;
    }
    assert_eq!(n, 103);
}

#[test]
fn flight_is_identical_to_the_bit_until_a_leg_touches_the_ground() {
    let mut identical_episodes = 0;
    for (name, _, expected, got) in episodes() {
        let contact = expected.iter().position(|r| r.obs[6] == 1.0 || r.obs[7] == 1.0);
        // Measured: the first difference comes 1 to 11 steps after the first contact, so the rows up
        // to and including the first contact row are identical.
        let upto = contact.map_or(expected.len(), |c| c + 1);
        for (e, g) in expected[..upto].iter().zip(&got[..upto]) {
            assert_eq!(bits(e), bits(g), "{name}: step {}", e.step);
        }
        if expected.len() == got.len() && expected.iter().zip(&got).all(|(e, g)| bits(e) == bits(g)) {
            identical_episodes += 1;
        }
    }
    // hover_seed5 (1000 steps, truncated), heuristic seeds 0, 2 and 42.
    assert_eq!(identical_episodes, 4);
}

#[test]
fn hover_episode_runs_to_the_time_limit_identically() {
    let (_, _, expected, got) = episodes().into_iter().find(|(n, ..)| n == "hover_seed5").unwrap();
    assert_eq!(expected.len(), 1001);
    assert_eq!(got, expected);
    assert!(got[1000].truncated && !got[1000].terminated);
    assert!(got[..1000].iter().all(|r| !r.truncated && !r.terminated));
}

/// Largest |obs_0..5 difference| over all 12 episodes within the first `h` steps (rows both
/// traces have), printed per horizon.
#[test]
fn difference_by_step_horizon_is_as_measured() {
    let eps = episodes();
    let mut table = Vec::new();
    for h in [50, 60, 100, 200, 300, 500, 1000] {
        let worst = eps
            .iter()
            .flat_map(|(_, _, e, g)| e.iter().zip(g).take(h + 1))
            .flat_map(|(e, g)| (0..6).map(|i| (f64::from(e.obs[i]) - f64::from(g.obs[i])).abs()))
            .fold(0f64, f64::max);
        println!("steps 1..={h:4}: max |obs_0..5 diff| {worst:.3e}");
        table.push((h, worst));
    }
    // Exact for the first 60 steps of every episode (the earliest ground contact is at step 61).
    assert_eq!(table[0].1, 0.0);
    assert_eq!(table[1].1, 0.0);
    // Then the after-contact differences: 4.2e-6 by step 100, 3.1e-5 by 200 (random seed 1's
    // crash), 2.1e-4 by 500 and 2.9e-2 by 1000 (heuristic seed 2024 settling on the ground).
    let bounds = [0.0, 0.0, 4.2e-6, 3.2e-5, 3.2e-5, 2.1e-4, 2.9e-2];
    for ((h, worst), bound) in table.iter().zip(bounds) {
        assert!(*worst <= bound, "steps 1..={h}: {worst} > {bound}");
    }
}

/// Per-episode agreement, printed as the table the module doc summarises.
#[test]
fn whole_episodes_agree_as_measured() {
    let mut worst_obs = 0f64;
    let mut worst_return = 0f64;
    println!("episode                 steps gym/embex  end        first diff  max|obs_0..5|  |return diff|");
    for (name, _, expected, got) in episodes() {
        let (e_last, g_last) = (expected.last().unwrap(), got.last().unwrap());
        assert_eq!(
            (e_last.terminated, e_last.truncated),
            (g_last.terminated, g_last.truncated),
            "{name}: ending"
        );
        let ret = |rows: &[Row]| rows.iter().filter_map(|r| r.reward).sum::<f64>();
        let d_return = (ret(&expected) - ret(&got)).abs();
        let first_diff = expected.iter().zip(&got).position(|(e, g)| bits(e) != bits(g));
        let max_obs = expected
            .iter()
            .zip(&got)
            .flat_map(|(e, g)| (0..6).map(|i| (f64::from(e.obs[i]) - f64::from(g.obs[i])).abs()))
            .fold(0f64, f64::max);
        println!(
            "{name:24} {:4}/{:<4}  {:10} {:>10}  {max_obs:13.3e}  {d_return:13.3e}",
            expected.len() - 1,
            got.len() - 1,
            if e_last.truncated { "truncated" } else { "terminated" },
            first_diff.map_or("-".to_string(), |s| s.to_string()),
        );
        if name == "heuristic_seed2024" {
            // Falls asleep one step early: 709 steps instead of 710, return 205.767 vs 206.008.
            assert_eq!((expected.len() - 1, got.len() - 1), (710, 709));
            assert!(d_return < 0.242, "{name}: {d_return}");
            continue;
        }
        assert_eq!(expected.len(), got.len(), "{name}: episode length");
        worst_obs = worst_obs.max(max_obs);
        worst_return = worst_return.max(d_return);
    }
    println!(
        "equal-length episodes: max |obs_0..5 diff| {worst_obs:.3e}, max |return diff| {worst_return:.3e}"
    );
    assert!(worst_obs < 3.2e-5, "{worst_obs}");
    assert!(worst_return < 6.9e-4, "{worst_return}");
}

#[test]
fn replay_file_is_byte_identical_for_an_exact_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("trace.csv");
    let args = ReplayArgs {
        env: "LunarLander-v3".into(),
        seed: 0,
        actions: dir().join("heuristic_seed0.actions"),
        out: out.clone(),
        trig: TrigChoice::Libc,
    };
    replay::run(&args).unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(dir().join("heuristic_seed0.csv")).unwrap());
}

#[test]
fn reset_without_seed_continues_the_generator_and_reseeding_repeats() {
    let mut env = LunarLander::new(11);
    let first = env.observation();
    let terrain = env.terrain();
    for _ in 0..30 {
        env.step(Thrust::Main);
    }
    let second = env.reset(None);
    assert_ne!(second, first);
    assert_ne!(env.terrain(), terrain);
    assert_eq!(env.reset(Some(11)), first);
    assert_eq!(env.terrain(), terrain);
}
