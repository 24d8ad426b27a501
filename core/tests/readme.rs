//! The README's `embex_core` example is `core/examples/readme.rs`, word for word, and what it
//! computes is a DeepSHAP explanation: base value plus attributions is the prediction.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing)]

// The example's `#![no_std]` is a crate-level attribute, inert inside this module.
#[allow(unused_attributes)]
#[path = "../examples/readme.rs"]
mod example;

/// The text between `begin` and `end` (neither included), line endings normalised.
fn between(text: &str, begin: &str, end: &str, name: &str) -> String {
    let text = text.replace("\r\n", "\n");
    let start = text.find(begin).unwrap_or_else(|| panic!("{name}: no `{}`", begin.trim()));
    let rest = &text[start + begin.len()..];
    let stop =
        rest.find(end).unwrap_or_else(|| panic!("{name}: no `{}` after `{}`", end.trim(), begin.trim()));
    rest[..stop].to_string()
}

#[test]
fn readme_shows_the_example() {
    // In the README, a `rust` fence between two HTML comments; in the file, two marker comments.
    let readme = between(
        include_str!("../../README.md"),
        "<!-- core/examples/readme.rs: begin -->\n```rust\n",
        "```\n<!-- core/examples/readme.rs: end -->",
        "README.md",
    );
    let example = between(
        include_str!("../examples/readme.rs"),
        "// README:BEGIN\n",
        "// README:END\n",
        "core/examples/readme.rs",
    );
    assert!(
        readme == example,
        "README.md's example differs from core/examples/readme.rs: copy the file's lines between \
         `// README:BEGIN` and `// README:END` into the README's fence.\n--- README\n{readme}\n--- \
         core/examples/readme.rs\n{example}"
    );
}

#[test]
fn example_is_additive() {
    for obs in [[0.0, 0.0], [0.4, -0.7], [-1.5, 2.0], [3.0, 3.0]] {
        let mut phi = [f32::NAN; 2];
        let (base, prediction) = example::explain(&obs, &mut phi).unwrap();
        let sum = base + phi[0] + phi[1];
        assert!(
            (sum - prediction).abs() <= 1e-5,
            "{obs:?}: base {base} + {phi:?} = {sum}, prediction {prediction}"
        );
    }
    // A non-finite observation is an error, not a NaN attribution.
    assert!(example::explain(&[f32::NAN, 0.0], &mut [0.0; 2]).is_err());
}
