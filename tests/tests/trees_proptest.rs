//! TreeSHAP against brute-force Shapley values on small random ensembles.
//!
//! Path-dependent: the game is `v(S) = E[f(x) | x_S]` with the features outside `S`
//! integrated out by the covers along each path (the definition TreeSHAP computes, Lundberg et
//! al. 2020); interventional: `v(S) = mean_z f(x_S, z_rest)`. Both are enumerated over every
//! coalition here and compared with the core's fast algorithms. Linearity over ensembles: an
//! ensemble's attributions are the sum of its trees' attributions.
//!
//! Cases: `EMBEX_PROPTEST_CASES` (default 400; a nightly-style run sets 10000).

use embex_core::background::SplitMix64;
use embex_core::shap::Attribution;
use embex_core::trees::shap::{BATCH, TreeShap, explain_classic, interventional};
use embex_core::trees::{Ensemble, Link, Parts, Source, flags};
use proptest::prelude::*;

/// Owned arrays of a random ensemble.
#[derive(Debug, Clone)]
struct Arrays {
    features: usize,
    groups: usize,
    source: Source,
    base: Vec<f32>,
    tree_start: Vec<u32>,
    tree_group: Vec<u32>,
    tree_depth: Vec<u8>,
    feature: Vec<u32>,
    value: Vec<f32>,
    cover: Vec<f32>,
    right: Vec<u32>,
    flags: Vec<u8>,
}

impl Arrays {
    fn view(&self) -> Ensemble<'_> {
        Ensemble::new_checked(Parts {
            features: self.features,
            groups: self.groups,
            source: self.source,
            link: Link::Identity,
            base: &self.base,
            tree_scale: 0.5,
            tree_start: &self.tree_start,
            tree_group: &self.tree_group,
            tree_depth: &self.tree_depth,
            feature: &self.feature,
            value: &self.value,
            cover: &self.cover,
            right: &self.right,
            flags: &self.flags,
            cat_nodes: &[],
            cat_bounds: &[0],
            cat_words: &[],
        })
        .unwrap()
    }
}

fn cases(default: u32) -> u32 {
    embex_tests::proptest_cases(default)
}

/// Tree `t` of `a` alone, as an ensemble of its own (node ids rebased).
fn single(a: &Arrays, t: usize) -> Arrays {
    let (lo, hi) = (a.tree_start[t] as usize, a.tree_start[t + 1] as usize);
    Arrays {
        tree_start: vec![0, (hi - lo) as u32],
        tree_group: vec![a.tree_group[t]],
        tree_depth: vec![a.tree_depth[t]],
        feature: a.feature[lo..hi].to_vec(),
        value: a.value[lo..hi].to_vec(),
        cover: a.cover[lo..hi].to_vec(),
        right: a.right[lo..hi].iter().map(|&r| if r == 0 { 0 } else { r - lo as u32 }).collect(),
        flags: a.flags[lo..hi].to_vec(),
        ..a.clone()
    }
}

fn uniform(rng: &mut SplitMix64) -> f32 {
    (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32
}

/// Grows a subtree in pre-order; returns (its cover, its depth). Only features
/// `0..used` are split on, so feature `used` (the last) is never used.
fn grow(a: &mut Arrays, rng: &mut SplitMix64, depth_left: usize, used: usize) -> (f32, usize) {
    let id = a.feature.len();
    a.feature.push(0);
    a.value.push(0.0);
    a.cover.push(0.0);
    a.right.push(0);
    a.flags.push(0);
    if depth_left == 0 || rng.below_or_equal(4) == 0 {
        a.value[id] = (uniform(rng) * 8.0 - 4.0).round() / 2.0 + uniform(rng);
        let c = 1.0 + rng.below_or_equal(9) as f32;
        a.cover[id] = c;
        return (c, 0);
    }
    a.feature[id] = rng.below_or_equal(used as u64 - 1) as u32;
    // Thresholds on a coarse grid so repeated features on a path interact.
    a.value[id] = rng.below_or_equal(4) as f32 * 0.25;
    a.flags[id] = if rng.below_or_equal(1) == 0 { flags::DEFAULT_LEFT } else { 0 };
    let (cl, dl) = grow(a, rng, depth_left - 1, used);
    a.right[id] = a.feature.len() as u32;
    let (cr, dr) = grow(a, rng, depth_left - 1, used);
    a.cover[id] = cl + cr;
    (cl + cr, 1 + dl.max(dr))
}

fn ensemble(seed: u64) -> Arrays {
    let mut rng = SplitMix64::new(seed);
    let used = 1 + rng.below_or_equal(4) as usize; // 1..=5 used features
    let groups = 1 + rng.below_or_equal(1) as usize;
    let mut a = Arrays {
        features: used + 1,
        groups,
        source: if rng.below_or_equal(1) == 0 { Source::Xgboost } else { Source::Lightgbm },
        base: (0..groups).map(|g| g as f32 * 0.3 - 0.1).collect(),
        tree_start: vec![0],
        tree_group: vec![],
        tree_depth: vec![],
        feature: vec![],
        value: vec![],
        cover: vec![],
        right: vec![],
        flags: vec![],
    };
    for _ in 0..1 + rng.below_or_equal(2) {
        let max_depth = 1 + rng.below_or_equal(5) as usize;
        let (_, d) = grow(&mut a, &mut rng, max_depth, used);
        a.tree_start.push(a.feature.len() as u32);
        a.tree_group.push(rng.below_or_equal(groups as u64 - 1) as u32);
        a.tree_depth.push(d as u8);
    }
    a
}

fn input(rng: &mut SplitMix64, n: usize) -> Vec<f32> {
    (0..n)
        .map(
            |_| if rng.below_or_equal(7) == 0 { f32::NAN } else { rng.below_or_equal(5) as f32 * 0.25 - 0.1 },
        )
        .collect()
}

/// `E[tree | x_S]` by recursion over the arrays (the test's own, independent walk).
fn cond_exp(a: &Arrays, m: &Ensemble<'_>, node: usize, x: &[f32], s: u32) -> f64 {
    if a.right[node] == 0 {
        return f64::from(a.value[node]);
    }
    let (l, r) = (node + 1, a.right[node] as usize);
    if s & (1 << a.feature[node]) != 0 {
        return cond_exp(a, m, if m.goes_left(node, x) { l } else { r }, x, s);
    }
    let c = f64::from(a.cover[node]);
    (f64::from(a.cover[l]) * cond_exp(a, m, l, x, s) + f64::from(a.cover[r]) * cond_exp(a, m, r, x, s)) / c
}

fn shapley(f: usize, v: impl Fn(u32) -> f64) -> Vec<f64> {
    let fact = |n: usize| (1..=n).map(|k| k as f64).product::<f64>();
    (0..f)
        .map(|i| {
            (0u32..1 << f)
                .filter(|s| s & (1 << i) == 0)
                .map(|s| {
                    let k = s.count_ones() as usize;
                    fact(k) * fact(f - k - 1) / fact(f) * (v(s | 1 << i) - v(s))
                })
                .sum()
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(400), ..ProptestConfig::default() })]

    #[test]
    fn path_dependent_equals_brute_force(seed in any::<u64>(), xseed in any::<u64>()) {
        let a = ensemble(seed);
        let m = a.view();
        let x = input(&mut SplitMix64::new(xseed), a.features);
        let (f, g) = (a.features, a.groups);
        let (mut phi, mut base, mut pred) = (vec![0.0; f * g], vec![0.0; g], vec![0.0; g]);
        let mut out = Attribution::new(g, f, &mut phi, &mut base, &mut pred).unwrap();
        TreeShap::new().explain(&m, &x, &mut out).unwrap();
        for j in 0..g {
            let v = |s: u32| -> f64 {
                let trees = (0..a.tree_group.len()).filter(|&t| a.tree_group[t] as usize == j);
                f64::from(a.base[j]) + 0.5 * trees.map(|t| cond_exp(&a, &m, a.tree_start[t] as usize, &x, s)).sum::<f64>()
            };
            let want = shapley(f, v);
            for (i, (w, got)) in want.iter().zip(out.phi(j)).enumerate() {
                prop_assert!((w - f64::from(*got)).abs() < 1e-5, "group {j} feature {i}: brute force {w}, TreeSHAP {got}");
            }
            prop_assert!((v(0) - f64::from(out.base()[j])).abs() < 1e-5, "base");
            prop_assert!((v((1 << f) - 1) - f64::from(out.prediction()[j])).abs() < 1e-5, "prediction");
            // The last feature is never split on: exactly zero.
            prop_assert_eq!(out.phi(j)[f - 1], 0.0);
        }
        // The classic algorithm agrees with the brute force as well.
        let (mut phi2, mut base2, mut pred2) = (vec![0.0; f * g], vec![0.0; g], vec![0.0; g]);
        let mut classic = Attribution::new(g, f, &mut phi2, &mut base2, &mut pred2).unwrap();
        explain_classic(&m, &x, &mut classic).unwrap();
        for j in 0..g {
            let v = |s: u32| -> f64 {
                let trees = (0..a.tree_group.len()).filter(|&t| a.tree_group[t] as usize == j);
                f64::from(a.base[j]) + 0.5 * trees.map(|t| cond_exp(&a, &m, a.tree_start[t] as usize, &x, s)).sum::<f64>()
            };
            for (i, (w, got)) in shapley(f, v).iter().zip(classic.phi(j)).enumerate() {
                prop_assert!((w - f64::from(*got)).abs() < 1e-5, "classic: group {j} feature {i}: brute force {w}, got {got}");
            }
            prop_assert!((v(0) - f64::from(classic.base()[j])).abs() < 1e-5, "classic base");
            prop_assert_eq!(classic.phi(j)[f - 1], 0.0);
        }
    }

    #[test]
    fn batched_rows_equal_single_rows(seed in any::<u64>(), xseed in any::<u64>()) {
        let a = ensemble(seed);
        let m = a.view();
        let mut rng = SplitMix64::new(xseed);
        let (f, g, n) = (a.features, a.groups, BATCH + BATCH / 4 + 3);
        // A whole batch, a quarter batch and single rows (explain_rows' three steps).
        let xs: Vec<f32> = (0..n).flat_map(|_| input(&mut rng, f)).collect();
        let (mut phi, mut base, mut pred) = (vec![0.0; n * g * f], vec![0.0; g], vec![0.0; n * g]);
        let shap = TreeShap::new();
        shap.explain_rows(&m, &xs, &mut phi, &mut base, &mut pred).unwrap();
        for (r, x) in xs.chunks(f).enumerate() {
            let (mut p1, mut b1, mut y1) = (vec![0.0; f * g], vec![0.0; g], vec![0.0; g]);
            let mut out = Attribution::new(g, f, &mut p1, &mut b1, &mut y1).unwrap();
            shap.explain(&m, x, &mut out).unwrap();
            prop_assert_eq!(out.phi_all(), &phi[r * g * f..(r + 1) * g * f]);
            prop_assert_eq!(out.base(), &base[..]);
            prop_assert_eq!(out.prediction(), &pred[r * g..(r + 1) * g]);
        }
    }

    #[test]
    fn interventional_equals_brute_force(seed in any::<u64>(), xseed in any::<u64>()) {
        let a = ensemble(seed);
        let m = a.view();
        let mut rng = SplitMix64::new(xseed);
        let (f, g) = (a.features, a.groups);
        let x = input(&mut rng, f);
        let bg: Vec<f32> = (0..3).flat_map(|_| input(&mut rng, f)).collect();
        let (mut phi, mut base, mut pred) = (vec![0.0; f * g], vec![0.0; g], vec![0.0; g]);
        let mut out = Attribution::new(g, f, &mut phi, &mut base, &mut pred).unwrap();
        interventional(&m, &x, &bg, &mut out).unwrap();
        for j in 0..g {
            let v = |s: u32| -> f64 {
                let mut total = 0.0;
                for z in bg.chunks(f) {
                    let point: Vec<f32> = (0..f).map(|i| if s & (1 << i) != 0 { x[i] } else { z[i] }).collect();
                    let mut margin = vec![0.0; g];
                    m.predict_margin(&point, &mut margin).unwrap();
                    total += f64::from(margin[j]);
                }
                total / 3.0
            };
            let want = shapley(f, v);
            for (i, (w, got)) in want.iter().zip(out.phi(j)).enumerate() {
                prop_assert!((w - f64::from(*got)).abs() < 1e-5, "group {j} feature {i}: brute force {w}, got {got}");
            }
            prop_assert!((v(0) - f64::from(out.base()[j])).abs() < 1e-5, "base");
            prop_assert_eq!(out.phi(j)[f - 1], 0.0);
        }
    }

    #[test]
    fn ensemble_attribution_is_the_sum_of_its_trees(seed in any::<u64>(), xseed in any::<u64>()) {
        let a = ensemble(seed);
        let x = input(&mut SplitMix64::new(xseed), a.features);
        let (f, g) = (a.features, a.groups);
        let shap = TreeShap::new();
        let explain = |arr: &Arrays| {
            let m = arr.view();
            let (mut phi, mut base, mut pred) = (vec![0.0; f * g], vec![0.0; g], vec![0.0; g]);
            let mut out = Attribution::new(g, f, &mut phi, &mut base, &mut pred).unwrap();
            shap.explain(&m, &x, &mut out).unwrap();
            phi
        };
        let whole = explain(&a);
        let mut sum = vec![0.0f64; f * g];
        for t in 0..a.tree_group.len() {
            for (s, p) in sum.iter_mut().zip(explain(&single(&a, t))) {
                *s += f64::from(p);
            }
        }
        for (i, (w, s)) in whole.iter().zip(&sum).enumerate() {
            prop_assert!((f64::from(*w) - s).abs() < 1e-5, "value {i}: ensemble {w}, sum of trees {s}");
        }
    }
}
