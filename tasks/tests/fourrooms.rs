//! FourRooms maps and numpy's `integers` against what Minigrid and numpy produced
//! (`tools/fourrooms_layouts.py`; versions in the fixtures' headers).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing)]

use embex_tasks::env::fourrooms::{FourRooms, Position, SIZE};
use embex_tasks::env::np_random::Generator;

const LAYOUTS: &str = include_str!("../../fixtures/nav/fourrooms_layouts.txt");
const INTEGERS: &str = include_str!("../../fixtures/nav/np_integers.txt");

/// Under Miri, a few records of each fixture (the generator is the same code for every seed).
fn budget() -> usize {
    if cfg!(miri) { 3 } else { usize::MAX }
}

fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().map(|(i, l)| (i + 1, l)).filter(|(_, l)| !l.starts_with('#') || l.len() == SIZE)
}

struct Recorded {
    line: usize,
    seed: u64,
    agent: (usize, usize, u8),
    goal: (usize, usize),
    rows: Vec<String>,
}

fn field<'a>(line: (usize, &'a str), tag: &str) -> Vec<&'a str> {
    let mut words = line.1.split_whitespace();
    assert_eq!(words.next(), Some(tag), "line {}: expected `{tag} ...`, got {:?}", line.0, line.1);
    words.collect()
}

/// The recorded layouts, parsed as they are consumed (under Miri only the first few are).
fn layouts() -> impl Iterator<Item = Recorded> {
    // Comment lines start with '#', as do wall rows: a row is exactly SIZE characters.
    let mut lines = data_lines(LAYOUTS);
    core::iter::from_fn(move || {
        let first = lines.next()?;
        let seed = field(first, "seed")[0].parse().unwrap();
        let a = field(lines.next().unwrap(), "agent");
        let g = field(lines.next().unwrap(), "goal");
        let rows = (0..SIZE).map(|_| lines.next().unwrap().1.to_owned()).collect();
        Some(Recorded {
            line: first.0,
            seed,
            agent: (a[0].parse().unwrap(), a[1].parse().unwrap(), a[2].parse().unwrap()),
            goal: (g[0].parse().unwrap(), g[1].parse().unwrap()),
            rows,
        })
    })
}

#[test]
fn layouts_match_minigrid() {
    let mut checked = 0;
    for r in layouts().take(budget()) {
        checked += 1;
        let layout = FourRooms::generate(r.seed);
        let at = format!("seed {} (fixture line {})", r.seed, r.line);
        let agent = layout.agent();
        assert_eq!((agent.x, agent.y, layout.agent_dir().index()), r.agent, "agent, {at}");
        assert_eq!(layout.goal(), Position { x: r.goal.0, y: r.goal.1 }, "goal, {at}");
        for (y, (row, want)) in layout.cells().iter().zip(&r.rows).enumerate() {
            let got: String = row.iter().map(|c| c.symbol()).collect();
            assert_eq!(&got, want, "row {y}, {at}");
        }
    }
    assert_eq!(checked, if cfg!(miri) { budget() } else { 206 });
}

#[test]
fn integers_match_numpy() {
    let mut rng = None;
    let (mut seeds, mut calls) = (0, 0);
    for line in INTEGERS.lines().enumerate().map(|(i, l)| (i + 1, l)).filter(|(_, l)| !l.starts_with('#')) {
        // Splitting a line costs Miri tens of milliseconds: skip the rest of a seed's calls
        // before splitting them.
        if cfg!(miri) && calls >= 20 && !line.1.starts_with("seed") {
            continue;
        }
        let words: Vec<&str> = line.1.split_whitespace().collect();
        match words[..] {
            ["seed", seed] => {
                seeds += 1;
                if seeds > budget() {
                    break;
                }
                rng = Some(Generator::default_rng(seed.parse().unwrap()));
                calls = 0;
            }
            ["integers", low, high, value] => {
                calls += 1;
                let (low, high): (i64, i64) = (low.parse().unwrap(), high.parse().unwrap());
                let got = rng.as_mut().unwrap().integers(low, high);
                assert_eq!(got, value.parse::<i64>().unwrap(), "integers({low}, {high}), line {}", line.0);
            }
            ["random", value] => {
                calls += 1;
                let got = rng.as_mut().unwrap().random();
                assert_eq!(got, value.parse::<f64>().unwrap(), "random(), line {}", line.0);
            }
            _ => panic!("line {}: unexpected {:?}", line.0, line.1),
        }
    }
    assert_eq!(seeds, if cfg!(miri) { budget() + 1 } else { 7 });
}

#[test]
fn generate_with_continues_like_reset_without_seed() {
    // reset(seed=s) then reset() draws the second map from where the first left np_random;
    // two maps drawn in turn from one generator differ from the seed's first map.
    let mut rng = Generator::default_rng(0);
    let first = FourRooms::generate_with(&mut rng);
    assert_eq!(first, FourRooms::generate(0));
    let second = FourRooms::generate_with(&mut rng);
    assert_ne!(first, second);
}
