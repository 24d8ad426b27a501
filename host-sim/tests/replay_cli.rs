//! `embex replay` as a process: exit status, one-line errors, no partial output.

use std::path::Path;
use std::process::Command;

fn embex(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_embex")).args(args).output().unwrap();
    (out.status.success(), String::from_utf8(out.stderr).unwrap())
}

fn fixture(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/env/cartpole").join(name);
    p.to_str().unwrap().to_string()
}

#[test]
fn replays_a_gymnasium_episode_and_fails_cleanly_on_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("trace.csv");
    let out_s = out.to_str().unwrap();
    let actions = fixture("random_seed42.actions");
    let (ok, err) =
        embex(&["replay", "--env", "cartpole-v1", "--seed", "42", "--actions", &actions, "--out", out_s]);
    assert!(ok, "{err}");
    // Gymnasium's trace (tools/gym_traces.py), byte for byte, with glibc's sin/cos.
    if cfg!(all(target_os = "linux", target_env = "gnu")) {
        assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(fixture("random_seed42.csv")).unwrap());
    }
    std::fs::remove_file(&out).unwrap();

    let bad = tmp.path().join("bad.actions");
    std::fs::write(&bad, "1\n0\nleft\n").unwrap();
    let (ok, err) = embex(&[
        "replay",
        "--env",
        "cartpole-v1",
        "--seed",
        "1",
        "--actions",
        bad.to_str().unwrap(),
        "--out",
        out_s,
    ]);
    assert!(!ok);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("bad.actions: line 3: 'left' is not an integer action"), "{err}");
    assert!(!out.exists());

    // LunarLander has eight observations and four actions: 4 is out of range.
    let (ok, err) =
        embex(&["replay", "--env", "lunarlander-v3", "--seed", "1", "--actions", &actions, "--out", out_s]);
    assert!(ok, "{err}");
    let header = std::fs::read_to_string(&out).unwrap().lines().next().unwrap().to_string();
    assert!(header.ends_with("obs_6,obs_7"), "{header}");
    std::fs::remove_file(&out).unwrap();
    let four = tmp.path().join("four.actions");
    std::fs::write(&four, "2\n4\n").unwrap();
    let (ok, err) = embex(&[
        "replay",
        "--env",
        "lunarlander-v3",
        "--seed",
        "1",
        "--actions",
        four.to_str().unwrap(),
        "--out",
        out_s,
    ]);
    assert!(!ok && err.contains("four.actions: line 2"), "{err}");
    assert!(!out.exists());
}
