"""Record Gymnasium CartPole-v1 traces and numpy seeding vectors for embex's conformance tests.

Run with the reference venv from the repository root:

    /opt/refvenv/bin/python tools/gym_traces.py

Writes (overwriting):
  fixtures/env/cartpole/<name>.actions   one action per line (0 = push left, 1 = push right)
  fixtures/env/cartpole/<name>.csv       the trace in `embex replay`'s format:
      step,action,reward,terminated,truncated,obs_0,obs_1,obs_2,obs_3
      row 0 is the reset observation, with action and reward empty (no action was taken, and
      an empty cell cannot be confused with the reward 0.0 Gymnasium gives after termination);
      flags are 0/1; values are repr() of the float32 observation widened to float64, so they
      parse back to the exact float32.
  fixtures/env/cartpole/<name>.json      how it was made (seed, policy, and for continued
                                         episodes the episodes before it)
  fixtures/env/numpy_seeding.json        SeedSequence / PCG64 / Generator vectors
  fixtures/env/meta.json                 versions of everything that made the files
"""

import json
import math
import platform
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "fixtures" / "env"
CARTPOLE = OUT / "cartpole"


def fmt(v):
    return repr(float(v))


def row(step, action, reward, terminated, truncated, obs):
    a = "" if action is None else str(int(action))
    r = "" if reward is None else fmt(reward)
    return ",".join([str(step), a, r, str(int(terminated)), str(int(truncated))] + [fmt(x) for x in obs])


HEADER = "step,action,reward,terminated,truncated,obs_0,obs_1,obs_2,obs_3"


def balance(obs):
    return 1 if obs[2] + 0.5 * obs[3] > 0 else 0


def random_policy(rng):
    return lambda obs: int(rng.integers(0, 2))


def run_episode(env, seed, policy, max_actions=600, beyond=0):
    """One episode under `policy(obs) -> action`, stepping `beyond` steps past its end.

    Returns (actions fed, trace lines, step the episode ended at). `seed=None` continues the
    generator, as Gymnasium's reset() does."""
    obs, _ = env.reset(seed=seed)
    lines = [row(0, None, None, False, False, obs)]
    actions = []
    step = 0
    ended_at = None
    while len(actions) < max_actions:
        a = policy(obs)
        actions.append(a)
        obs, reward, terminated, truncated, _ = env.step(a)
        step += 1
        lines.append(row(step, a, reward, terminated, truncated, obs))
        if ended_at is None and (terminated or truncated):
            ended_at = step
        if ended_at is not None and step >= ended_at + beyond:
            break
    return actions, lines, ended_at


def write_trace(name, actions, lines, meta, extra_actions=()):
    (CARTPOLE / f"{name}.actions").write_text("".join(f"{a}\n" for a in list(actions) + list(extra_actions)))
    (CARTPOLE / f"{name}.csv").write_text(HEADER + "\n" + "\n".join(lines) + "\n")
    (CARTPOLE / f"{name}.json").write_text(json.dumps(meta, indent=1) + "\n")


def cartpole_traces():
    CARTPOLE.mkdir(parents=True, exist_ok=True)
    summary = []
    # Random actions from a separate generator; the actions file holds 200 actions, more than the
    # episode lasts, so replay must stop at termination and leave the rest unused.
    for seed in [0, 1, 2, 3, 42, 123, 2**32 + 5, 987654321]:
        env = gym.make("CartPole-v1")
        arng = np.random.default_rng(10_000 + seed)
        planned = [int(arng.integers(0, 2)) for _ in range(200)]
        it = iter(planned)
        actions, lines, ended = run_episode(env, seed, lambda obs: next(it), max_actions=200)
        name = f"random_seed{seed}"
        write_trace(name, actions, lines, {"seed": seed, "policy": "random", "actions_rng_seed": 10_000 + seed,
                                            "steps": ended}, planned[len(actions):])
        summary.append((name, ended))
    # Balancing controller: long episodes that run to the 500-step TimeLimit truncation.
    for seed in [0, 1, 7, 42, 2024]:
        env = gym.make("CartPole-v1")
        actions, lines, ended = run_episode(env, seed, balance, max_actions=500)
        name = f"balance_seed{seed}"
        write_trace(name, actions, lines, {"seed": seed, "policy": "angle + 0.5 * angular_velocity > 0",
                                            "steps": ended})
        summary.append((name, ended))
    # Actions run out before the episode ends (replay stops after the last action).
    env = gym.make("CartPole-v1")
    actions, lines, _ = run_episode(env, 5, balance, max_actions=25)
    write_trace("short_seed5", actions, lines, {"seed": 5, "policy": "balance, 25 actions", "steps": None})
    summary.append(("short_seed5", None))
    # Gymnasium's behaviour when stepped past termination (reward 0.0, terminated recomputed from
    # the state): 30 steps beyond the terminating step. Used by the core test, not by replay.
    env = gym.make("CartPole-v1")
    arng = np.random.default_rng(777)
    actions, lines, ended = run_episode(env, 11, random_policy(arng), max_actions=400, beyond=30)
    write_trace("beyond_seed11", actions, lines, {"seed": 11, "policy": "random, 30 steps past termination",
                                                   "actions_rng_seed": 777, "steps": ended})
    summary.append(("beyond_seed11", ended))
    # reset() without a seed continues the generator: episode 0 seeded, episodes 1 and 2 not.
    env = gym.make("CartPole-v1")
    arng = np.random.default_rng(4242)
    eps = []
    for k in range(3):
        actions, lines, ended = run_episode(env, 31 if k == 0 else None, random_policy(arng), max_actions=200)
        eps.append(actions)
        write_trace(f"continue_seed31_ep{k}", actions, lines,
                    {"seed": 31 if k == 0 else None, "first_seed": 31, "episode": k,
                     "previous_episode_actions": [f"continue_seed31_ep{j}.actions" for j in range(k)],
                     "policy": "random", "actions_rng_seed": 4242, "steps": ended})
        summary.append((f"continue_seed31_ep{k}", ended))
    return summary


def int_to_words(n):
    if n == 0:
        return [0]
    words = []
    while n > 0:
        words.append(n & 0xFFFFFFFF)
        n >>= 32
    return words


def seeding_vectors():
    seeds = [0, 1, 2, 42, 12345, 2**32 - 1, 2**32 + 5, 2**63 + 17, 2**64 - 1, 2**64 + 7,
             2**100 + 3, 2**127 + 2**64 + 99, 2**128 - 1, 3**150]
    out = []
    for s in seeds:
        ss = np.random.SeedSequence(s)
        pcg = np.random.PCG64(np.random.SeedSequence(s))
        st = pcg.state["state"]
        raw = [str(int(v)) for v in pcg.random_raw(12)]
        g = np.random.default_rng(s)
        doubles = [fmt(v) for v in g.random(6)]
        g = np.random.default_rng(s)
        uni = [fmt(v) for v in g.uniform(low=-0.05, high=0.05, size=(4,))]
        uni_next = [fmt(v) for v in g.uniform(low=-0.05, high=0.05, size=(4,))]
        out.append({
            "seed": str(s),
            "entropy_words": int_to_words(s),
            "pool": [int(v) for v in ss.pool],
            "generate_state_u32_8": [int(v) for v in ss.generate_state(8, np.uint32)],
            "generate_state_u64_4": [str(int(v)) for v in ss.generate_state(4, np.uint64)],
            "pcg64_state": str(st["state"]),
            "pcg64_inc": str(st["inc"]),
            "pcg64_raw": raw,
            "random": doubles,
            "uniform": uni,
            "uniform_next": uni_next,
        })
    (OUT / "numpy_seeding.json").write_text(json.dumps(out, indent=1) + "\n")
    return len(out)


def repr_vectors():
    """repr() of float32 values widened to float64 (how traces print observations), and of some
    float64 values: the reference for embex's Python-style number printing."""
    rng = np.random.default_rng(2718)
    f32 = rng.standard_normal(3000).astype(np.float32) * np.float32(10.0) ** rng.integers(-8, 9, 3000).astype(np.float32)
    f64 = rng.standard_normal(1000) * 10.0 ** rng.integers(-20, 21, 1000)
    values = [float(v) for v in f32] + [float(v) for v in f64] + [0.0, -0.0, 1.0, 1e16, 1e-5, 5e-324]
    out = [{"bits": f"{np.float64(v).view(np.uint64):016x}", "repr": repr(v)} for v in values]
    (OUT / "py_repr.json").write_text(json.dumps(out, indent=0) + "\n")
    return len(out)


def trig_check():
    """Gymnasium calls np.sin/np.cos on float64 scalars; check they are the C library's here."""
    rng = np.random.default_rng(99)
    xs = rng.uniform(-0.5, 0.5, 100_000)
    mismatches = sum(1 for x in xs if np.sin(np.float64(x)) != math.sin(x) or np.cos(np.float64(x)) != math.cos(x))
    return {"samples": len(xs), "range": [-0.5, 0.5], "mismatches": mismatches}


def main():
    gym.logger.min_level = 40  # beyond_seed11 steps past termination on purpose
    summary = cartpole_traces()
    n = seeding_vectors()
    n_repr = repr_vectors()
    meta = {
        "made_by": "tools/gym_traces.py",
        "python": sys.version.split()[0],
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "libc": " ".join(platform.libc_ver()),
        "machine": platform.machine(),
        "np_sin_cos_equal_math_sin_cos": trig_check(),
        "cartpole_traces": {name: steps for name, steps in summary},
        "seeding_vectors": n,
        "repr_vectors": n_repr,
    }
    (OUT / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    for name, steps in summary:
        print(f"{name}: {steps} steps")
    print(json.dumps(meta["np_sin_cos_equal_math_sin_cos"]))


if __name__ == "__main__":
    main()
