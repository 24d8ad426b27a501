//! Properties every MLP attribution must have, on random networks (proptest).
//!
//! - DeepSHAP and exact Shapley are additive: base + sum(phi) == f(x).
//! - On a linear model DeepSHAP equals w * (x - mean(background)) (and so does exact Shapley).
//! - A dummy input (all its weights zero) gets zero attribution from every method.
//! - Symmetric inputs (identical weight columns, identical values) get equal exact Shapley values.
//! - Exact Shapley equals an independent brute force over all feature orderings.
//! - Linearity over ensembles: for the sum of two networks (built as one network with the two
//!   side by side), exact Shapley and DeepSHAP values are the sums of each network's values.
//!
//! Cases: `EMBEX_PROPTEST_CASES` (default 200; a nightly-style run sets 10000).

use embex_core::mlp::{Activation, Layer, Mlp};
use embex_core::shap::{Attribution, deep, exact, gradient};
use proptest::prelude::*;

/// Parameters of a random network, owned.
#[derive(Debug, Clone)]
struct Net {
    sizes: Vec<usize>,
    params: Vec<(Vec<f32>, Vec<f32>)>,
    hidden: Activation,
}

impl Net {
    fn view(&self) -> Mlp<'_> {
        let last = self.params.len() - 1;
        let layers: Vec<Layer<'_>> = self
            .params
            .iter()
            .enumerate()
            .map(|(i, (w, b))| {
                let act = if i == last { Activation::Identity } else { self.hidden };
                Layer::new(self.sizes[i], self.sizes[i + 1], w, b, act).unwrap()
            })
            .collect();
        Mlp::new(&layers).unwrap()
    }

    /// An independent forward pass in f64 (not embex-core's code).
    fn forward64(&self, x: &[f64]) -> Vec<f64> {
        let mut a: Vec<f64> = x.to_vec();
        let last = self.params.len() - 1;
        for (i, (w, b)) in self.params.iter().enumerate() {
            let (n_in, n_out) = (self.sizes[i], self.sizes[i + 1]);
            let mut z = vec![0f64; n_out];
            for o in 0..n_out {
                z[o] = f64::from(b[o]) + (0..n_in).map(|k| f64::from(w[o * n_in + k]) * a[k]).sum::<f64>();
            }
            a = if i == last { z } else { z.iter().map(|&v| embex_tests::act64(self.hidden, v)).collect() };
        }
        a
    }
}

fn cases() -> u32 {
    embex_tests::proptest_cases(200)
}

/// `f + g` as one network: the first layers stacked, hidden layers block-diagonal, the last
/// layers side by side with their biases added. Both must have the same depth, inputs, outputs
/// and hidden activation.
fn sum_net(f: &Net, g: &Net) -> Net {
    let last = f.params.len() - 1;
    let mut sizes = vec![f.sizes[0]];
    let mut params = Vec::new();
    for (i, ((wf, bf), (wg, bg))) in f.params.iter().zip(&g.params).enumerate() {
        let (fi, fo, gi, go) = (f.sizes[i], f.sizes[i + 1], g.sizes[i], g.sizes[i + 1]);
        if i == last && i == 0 {
            // One layer each: both read x, so the weights add.
            sizes.push(fo);
            params.push((
                wf.iter().zip(wg).map(|(a, b)| a + b).collect(),
                bf.iter().zip(bg).map(|(a, b)| a + b).collect(),
            ));
        } else if i == last {
            // out = Wf a_f + Wg a_g + bf + bg
            let n_in = fi + gi;
            let mut w = vec![0.0; fo * n_in];
            for o in 0..fo {
                w[o * n_in..o * n_in + fi].copy_from_slice(&wf[o * fi..(o + 1) * fi]);
                w[o * n_in + fi..(o + 1) * n_in].copy_from_slice(&wg[o * gi..(o + 1) * gi]);
            }
            let b: Vec<f32> = bf.iter().zip(bg).map(|(a, b)| a + b).collect();
            sizes.push(fo);
            params.push((w, b));
        } else {
            let n_in = if i == 0 { fi } else { fi + gi };
            let mut w = vec![0.0; (fo + go) * n_in];
            for o in 0..fo {
                w[o * n_in..o * n_in + fi].copy_from_slice(&wf[o * fi..(o + 1) * fi]);
            }
            let g_off = if i == 0 { 0 } else { fi };
            for o in 0..go {
                let row = (fo + o) * n_in + g_off;
                w[row..row + gi].copy_from_slice(&wg[o * gi..(o + 1) * gi]);
            }
            sizes.push(fo + go);
            params.push((w, bf.iter().chain(bg).copied().collect()));
        }
    }
    Net { sizes, params, hidden: f.hidden }
}

/// A second network shaped like `f` (same depth, inputs, outputs, activation), widths free.
fn partner(f: &Net) -> impl Strategy<Value = Net> + use<> {
    let (depth, inputs, outputs, hidden) = (f.sizes.len(), f.sizes[0], *f.sizes.last().unwrap(), f.hidden);
    prop::collection::vec(1usize..=6, depth - 2).prop_flat_map(move |widths| {
        let mut sizes = vec![inputs];
        sizes.extend(widths);
        sizes.push(outputs);
        let params = sizes
            .windows(2)
            .map(|w| {
                (prop::collection::vec(-1.5f32..1.5, w[0] * w[1]), prop::collection::vec(-0.5f32..0.5, w[1]))
            })
            .collect::<Vec<_>>();
        (Just(sizes), params).prop_map(move |(sizes, params)| Net { sizes, params, hidden })
    })
}

fn activation() -> impl Strategy<Value = Activation> {
    prop_oneof![
        Just(Activation::Relu),
        Just(Activation::Tanh),
        Just(Activation::Sigmoid),
        Just(Activation::Identity),
        Just(Activation::HardTanh),
        Just(Activation::LeakyRelu { slope: 0.1 }),
        Just(Activation::Elu { alpha: 0.7 }),
        Just(Activation::Selu),
        Just(Activation::Silu),
        Just(Activation::Gelu),
        Just(Activation::GeluTanh),
        Just(Activation::Softplus { beta: 2.0, threshold: 3.0 }),
    ]
}

fn net(max_in: usize) -> impl Strategy<Value = Net> {
    (1..=max_in, prop::collection::vec(1usize..=12, 0..=4), 1usize..=3, activation()).prop_flat_map(
        |(inputs, hidden, outputs, act)| {
            let mut sizes = vec![inputs];
            sizes.extend(hidden);
            sizes.push(outputs);
            let shapes: Vec<(usize, usize)> = sizes.windows(2).map(|w| (w[0], w[1])).collect();
            let params = shapes
                .into_iter()
                .map(|(i, o)| {
                    (prop::collection::vec(-1.5f32..1.5, i * o), prop::collection::vec(-0.5f32..0.5, o))
                })
                .collect::<Vec<_>>();
            (Just(sizes), params, Just(act)).prop_map(|(sizes, params, hidden)| Net { sizes, params, hidden })
        },
    )
}

fn rows(features: usize, n: std::ops::RangeInclusive<usize>) -> impl Strategy<Value = Vec<f32>> {
    n.prop_flat_map(move |rows| prop::collection::vec(-2.0f32..2.0, rows * features))
}

struct Out {
    phi: Vec<f32>,
    base: Vec<f32>,
    pred: Vec<f32>,
}

fn run(mlp: &Mlp<'_>, f: impl FnOnce(&mut Attribution<'_>)) -> Out {
    let (o, n) = (mlp.outputs(), mlp.inputs());
    let (mut phi, mut base, mut pred) = (vec![0.0; o * n], vec![0.0; o], vec![0.0; o]);
    let mut a = Attribution::new(o, n, &mut phi, &mut base, &mut pred).unwrap();
    f(&mut a);
    Out { phi, base, pred }
}

fn deepshap(mlp: &Mlp<'_>, bg: &[f32], x: &[f32]) -> Out {
    let mut traces = vec![0.0; bg.len() / mlp.inputs() * mlp.trace_len()];
    let refs = deep::References::build(mlp, bg, &mut traces).unwrap();
    let mut scratch = vec![0.0; deep::scratch_len(mlp)];
    run(mlp, |a| deep::deep_shap(mlp, &refs, x, a, &mut scratch).unwrap())
}

fn exact_shap(mlp: &Mlp<'_>, bg: &[f32], x: &[f32]) -> Out {
    let mut scratch = vec![0.0; exact::scratch_len(mlp)];
    run(mlp, |a| exact::exact_shapley(mlp, bg, x, a, &mut scratch).unwrap())
}

fn scale(v: &[f32]) -> f32 {
    v.iter().fold(1.0f32, |m, x| m.max(x.abs()))
}

/// Brute force: average marginal contribution over every ordering of the features, with
/// v(S) = mean_k f(x_S, b_k,rest) evaluated by the independent f64 forward pass.
fn brute_force(net: &Net, bg: &[f32], x: &[f32], output: usize) -> Vec<f64> {
    let n = net.sizes[0];
    let value = |mask: &[bool]| -> f64 {
        let rows = bg.len() / n;
        (0..rows)
            .map(|k| {
                let p: Vec<f64> =
                    (0..n).map(|i| f64::from(if mask[i] { x[i] } else { bg[k * n + i] })).collect();
                net.forward64(&p)[output]
            })
            .sum::<f64>()
            / rows as f64
    };
    let mut order: Vec<usize> = (0..n).collect();
    let mut phi = vec![0f64; n];
    let mut count = 0usize;
    permute(&mut order, 0, &mut |perm| {
        let mut mask = vec![false; n];
        let mut prev = value(&mask);
        for &i in perm {
            mask[i] = true;
            let v = value(&mask);
            phi[i] += v - prev;
            prev = v;
        }
        count += 1;
    });
    phi.iter().map(|p| p / count as f64).collect()
}

fn permute(v: &mut Vec<usize>, k: usize, f: &mut impl FnMut(&[usize])) {
    if k == v.len() {
        f(v);
        return;
    }
    for i in k..v.len() {
        v.swap(k, i);
        permute(v, k + 1, f);
        v.swap(k, i);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn deepshap_is_additive(
        (net, bg, x) in net(8).prop_flat_map(|n| { let f = n.sizes[0]; (Just(n), rows(f, 1..=20), rows(f, 1..=1)) })
    ) {
        let mlp = net.view();
        let out = deepshap(&mlp, &bg, &x);
        let f = mlp.inputs();
        for j in 0..mlp.outputs() {
            let phi = &out.phi[j * f..(j + 1) * f];
            let sum: f32 = phi.iter().sum();
            let tol = 1e-4 * scale(phi).max(out.pred[j].abs()).max(out.base[j].abs());
            prop_assert!((out.base[j] + sum - out.pred[j]).abs() <= tol,
                "output {j}: base {} + sum {sum} != prediction {}", out.base[j], out.pred[j]);
        }
    }

    #[test]
    fn exact_shapley_is_additive_and_matches_brute_force(
        (net, bg, x) in net(5).prop_flat_map(|n| { let f = n.sizes[0]; (Just(n), rows(f, 1..=6), rows(f, 1..=1)) })
    ) {
        let mlp = net.view();
        let out = exact_shap(&mlp, &bg, &x);
        let f = mlp.inputs();
        for j in 0..mlp.outputs() {
            let phi = &out.phi[j * f..(j + 1) * f];
            let sum: f32 = phi.iter().sum();
            prop_assert!((out.base[j] + sum - out.pred[j]).abs() <= 1e-4 * scale(phi).max(out.pred[j].abs()));
            let bf = brute_force(&net, &bg, &x, j);
            for (i, (a, b)) in phi.iter().zip(&bf).enumerate() {
                prop_assert!((f64::from(*a) - b).abs() <= 1e-4 * f64::from(scale(phi)),
                    "output {j} feature {i}: exact {a}, brute force {b}");
            }
        }
    }

    #[test]
    fn linear_model_deepshap_is_weight_times_distance_to_mean(
        (n, o, w, b, bg, x) in (1usize..=8, 1usize..=3).prop_flat_map(|(n, o)| (
            Just(n), Just(o),
            prop::collection::vec(-2.0f32..2.0, n * o), prop::collection::vec(-1.0f32..1.0, o),
            rows(n, 1..=16), rows(n, 1..=1)))
    ) {
        let layer = Layer::new(n, o, &w, &b, Activation::Identity).unwrap();
        let mlp = Mlp::new(&[layer]).unwrap();
        let out = deepshap(&mlp, &bg, &x);
        let ex = exact_shap(&mlp, &bg, &x);
        let rows = bg.len() / n;
        for j in 0..o {
            for i in 0..n {
                let mean = (0..rows).map(|k| f64::from(bg[k * n + i])).sum::<f64>() / rows as f64;
                let expected = f64::from(w[j * n + i]) * (f64::from(x[i]) - mean);
                prop_assert!((f64::from(out.phi[j * n + i]) - expected).abs() <= 1e-5 * expected.abs().max(1.0));
                prop_assert!((f64::from(ex.phi[j * n + i]) - expected).abs() <= 1e-5 * expected.abs().max(1.0));
            }
        }
    }

    #[test]
    fn dummy_input_gets_zero_attribution(
        (mut net, dummy, bg, x) in net(6).prop_flat_map(|n| {
            let f = n.sizes[0];
            (Just(n), 0..f, rows(f, 1..=8), rows(f, 1..=1))
        })
    ) {
        let n = net.sizes[0];
        let h = net.sizes[1];
        for o in 0..h {
            net.params[0].0[o * n + dummy] = 0.0;
        }
        let mlp = net.view();
        let f = mlp.inputs();
        let mean: Vec<f32> = (0..f).map(|i| (0..bg.len() / f).map(|k| bg[k * f + i]).sum::<f32>() / (bg.len() / f) as f32).collect();
        let mut scratch = vec![0.0; gradient::scratch_len(&mlp)];
        let ig = run(&mlp, |a| gradient::integrated_gradients(&mlp, &x, &mean, 16, a, &mut scratch).unwrap());
        for out in [deepshap(&mlp, &bg, &x), exact_shap(&mlp, &bg, &x), ig] {
            for j in 0..mlp.outputs() {
                prop_assert_eq!(out.phi[j * f + dummy], 0.0);
            }
        }
    }

    #[test]
    fn symmetric_inputs_get_equal_exact_shapley(
        (mut net, mut bg, mut x) in net(5).prop_filter("two inputs", |n| n.sizes[0] >= 2)
            .prop_flat_map(|n| { let f = n.sizes[0]; (Just(n), rows(f, 1..=6), rows(f, 1..=1)) })
    ) {
        let n = net.sizes[0];
        let h = net.sizes[1];
        for o in 0..h {
            net.params[0].0[o * n + 1] = net.params[0].0[o * n];
        }
        x[1] = x[0];
        for k in 0..bg.len() / n {
            bg[k * n + 1] = bg[k * n];
        }
        let mlp = net.view();
        let out = exact_shap(&mlp, &bg, &x);
        for j in 0..mlp.outputs() {
            let (a, b) = (out.phi[j * n], out.phi[j * n + 1]);
            prop_assert!((a - b).abs() <= 1e-5 * scale(&out.phi).max(1.0), "{a} vs {b}");
        }
    }

    #[test]
    fn attributions_are_linear_over_ensembles(
        (f, g, bg, x) in net(5).prop_flat_map(|n| {
            let k = n.sizes[0];
            (Just(n.clone()), partner(&n), rows(k, 1..=6), rows(k, 1..=1))
        })
    ) {
        let sum = sum_net(&f, &g);
        // The combined network really is f + g (up to the f32 rounding of the added biases).
        let x64: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
        for ((a, b), c) in f.forward64(&x64).iter().zip(g.forward64(&x64)).zip(sum.forward64(&x64)) {
            prop_assert!((a + b - c).abs() < 1e-6 * (1.0 + a.abs() + b.abs()), "{a} + {b} != {c}");
        }
        let (mf, mg, ms) = (f.view(), g.view(), sum.view());
        let k = mf.inputs();
        for method in [exact_shap as fn(&Mlp<'_>, &[f32], &[f32]) -> Out, deepshap] {
            let (of, og, os) = (method(&mf, &bg, &x), method(&mg, &bg, &x), method(&ms, &bg, &x));
            let tol = 1e-4 * scale(&of.phi).max(scale(&og.phi));
            for j in 0..mf.outputs() {
                for i in 0..k {
                    let (a, b, c) = (of.phi[j * k + i], og.phi[j * k + i], os.phi[j * k + i]);
                    prop_assert!((a + b - c).abs() <= tol, "output {j} feature {i}: {a} + {b} != {c}");
                }
                prop_assert!((of.base[j] + og.base[j] - os.base[j]).abs() <= tol, "base");
            }
        }
    }
}
