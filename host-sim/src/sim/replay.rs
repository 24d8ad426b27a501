//! Open-loop replays of a seeded episode: a file of actions in, Gymnasium's trace out
//! (`embex replay`, [`crate::cmd::replay`], documents the trace's format).
//!
//! Numbers are written as Python's `repr(float(v))` writes them ([`py_repr`]), so a trace that
//! agrees with Gymnasium's is byte-identical to the file `tools/gym_traces.py` or
//! `tools/lunar_traces.py` wrote.

use embex_io::error::{Error, Result};
use embex_tasks::env::Environment;
use std::fmt::Write as _;
use std::path::Path;

/// A finished replay.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    /// The CSV text.
    pub csv: String,
    /// Steps taken.
    pub steps: usize,
    /// Actions left unused because the episode ended first.
    pub unused: usize,
    /// How the episode ended: "terminated", "truncated", or "actions ran out".
    pub ending: &'static str,
}

/// Reads an actions file: one integer per line, each checked by `convert`. Errors name the
/// file and the 1-based line.
pub fn read_actions<A>(
    path: &Path,
    convert: impl Fn(i64) -> std::result::Result<A, embex_tasks::env::EnvError>,
) -> Result<Vec<A>> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = bytes.get(..e.valid_up_to()).map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count()) + 1;
        Error::file(path, format!("line {line}: not valid UTF-8"))
    })?;
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            let cell = line.trim();
            let n = i + 1;
            let index: i64 = cell.parse().map_err(|_| {
                let shown = if cell.is_empty() { "an empty line".to_string() } else { format!("'{cell}'") };
                Error::file(path, format!("line {n}: {shown} is not an integer action"))
            })?;
            convert(index).map_err(|e| Error::file(path, format!("line {n}: {e}")))
        })
        .collect()
}

/// Runs `env` (already reset) through `actions`, rendering the trace.
pub fn replay<E, const N: usize>(
    env: &mut E,
    actions: &[E::Action],
    index: impl Fn(E::Action) -> usize,
) -> Replay
where
    E: Environment<Observation = [f32; N]>,
{
    let mut csv = String::from("step,action,reward,terminated,truncated");
    for i in 0..N {
        let _ = write!(csv, ",obs_{i}");
    }
    csv.push('\n');
    let push_obs = |csv: &mut String, obs: &[f32; N]| {
        for v in obs {
            csv.push(',');
            csv.push_str(&py_repr(f64::from(*v)));
        }
        csv.push('\n');
    };
    csv.push_str("0,,,0,0");
    push_obs(&mut csv, &env.observation());
    let mut ending = "actions ran out";
    let mut steps = 0;
    for (k, &a) in actions.iter().enumerate() {
        let s = env.step(a);
        steps = k + 1;
        let _ = write!(
            csv,
            "{},{},{},{},{}",
            steps,
            index(a),
            py_repr(s.reward),
            u8::from(s.terminated),
            u8::from(s.truncated)
        );
        push_obs(&mut csv, &s.observation);
        if s.done() {
            ending = if s.terminated { "terminated" } else { "truncated" };
            break;
        }
    }
    Replay { csv, steps, unused: actions.len() - steps, ending }
}

/// `repr(x)` of a Python float: the shortest digits that round-trip, in fixed notation for
/// decimal exponents -4 to 15 (with `.0` on whole numbers), else `d.ddde+XX` / `de-XX`.
pub fn py_repr(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf".into() } else { "-inf".into() };
    }
    // Rust's `{:e}` finds how many digits the shortest round-trip needs; when two strings of
    // that length round-trip equally well, Python keeps the one nearest the exact value (ties
    // to even), which is what Rust's exact `{:.Ne}` rounding gives.
    let shortest = format!("{:e}", x.abs());
    let n_digits = shortest.split('e').next().map_or(1, |m| m.chars().filter(char::is_ascii_digit).count());
    let sci = format!("{:.*e}", n_digits.saturating_sub(1), x.abs());
    let (mantissa, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
    let sign = if x.is_sign_negative() { "-" } else { "" };
    let n = digits.len() as i32;
    let body = if (-4..16).contains(&exp) {
        let point = exp + 1; // digits before the decimal point
        if point <= 0 {
            format!("0.{}{digits}", "0".repeat((-point) as usize))
        } else if point < n {
            let (int, frac) = digits.split_at(point as usize);
            format!("{int}.{frac}")
        } else {
            format!("{digits}{}.0", "0".repeat((point - n) as usize))
        }
    } else {
        let (first, rest) = digits.split_at(1.min(digits.len()));
        let frac = if rest.is_empty() { String::new() } else { format!(".{rest}") };
        let esign = if exp < 0 { '-' } else { '+' };
        format!("{first}{frac}e{esign}{:02}", exp.abs())
    };
    format!("{sign}{body}")
}

#[cfg(test)]
mod tests {
    use super::py_repr;

    /// Expected strings printed by Python 3.11's `repr`.
    #[test]
    fn py_repr_matches_python() {
        let cases = [
            (1.0, "1.0"),
            (0.0, "0.0"),
            (-0.0, "-0.0"),
            (1e-05, "1e-05"),
            (1.5e-05, "1.5e-05"),
            (0.0001, "0.0001"),
            (0.00012345, "0.00012345"),
            (1e16, "1e+16"),
            (1.2345e16, "1.2345e+16"),
            (123456789012345.6, "123456789012345.6"),
            (9999999999999998.0, "9999999999999998.0"),
            (-2.5e-300, "-2.5e-300"),
            (5e-324, "5e-324"),
            (1.7976931348623157e308, "1.7976931348623157e+308"),
            (0.1, "0.1"),
            (-1.515_785_217_285_156_2, "-1.5157852172851562"), // an exact tie at 17 digits,
            (2.5, "2.5"),
            (100.0, "100.0"),
            (f64::INFINITY, "inf"),
            (f64::NAN, "nan"),
        ];
        for (x, s) in cases {
            assert_eq!(py_repr(x), s, "{x:e}");
        }
    }
}
