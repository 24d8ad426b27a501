"""Record Gymnasium LunarLander-v3 traces for embex's conformance tests.

Run with the reference venv from the repository root:

    /opt/refvenv/bin/python tools/lunar_traces.py

Writes (overwriting) under fixtures/env/lunarlander/:
  resets.csv            seed,obs_0..obs_7,terrain_0..terrain_10 for many seeds: the reset
                        observation (after Gymnasium's internal no-op step) and the terrain
                        heights (smooth_y, read from the env's sky polygons), repr() of each.
  <name>.actions        one action per line (0 noop, 1 fire left, 2 main, 3 fire right)
  <name>.csv            the trace in `embex replay`'s format:
      step,action,reward,terminated,truncated,obs_0..obs_7 (row 0 = reset observation, action
      and reward empty; flags 0/1; observations are repr() of the float32 values widened to
      float64; rewards repr() of the float64 reward)
  <name>.json           how it was made (seed, policy, steps, how it ended, return)
  meta.json             versions of everything that made the files

Policies: random actions (a separate numpy generator), Gymnasium's own `heuristic()` from
lunar_lander.py (lands, comes to rest, terminates by sleep with +100), and a hover controller
that keeps the lander aloft until the 1000-step TimeLimit truncates the episode.
"""

import json
import platform
import sys
from pathlib import Path

import Box2D
import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d.lunar_lander import heuristic

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "fixtures" / "env" / "lunarlander"
HEADER = "step,action,reward,terminated,truncated," + ",".join(f"obs_{i}" for i in range(8))


def fmt(v):
    return repr(float(v))


def row(step, action, reward, terminated, truncated, obs):
    a = "" if action is None else str(int(action))
    r = "" if reward is None else fmt(reward)
    return ",".join([str(step), a, r, str(int(terminated)), str(int(truncated))] + [fmt(x) for x in obs])


def hover(s):
    """Heuristic-style hover at y = 0.6 over the pad, ignoring leg contact: never lands."""
    angle_targ = np.clip(s[0] * 0.5 + s[2] * 1.0, -0.4, 0.4)
    angle_todo = (angle_targ - s[4]) * 0.5 - s[5] * 1.0
    hover_todo = (0.6 - s[1]) * 0.5 - s[3] * 0.5
    if hover_todo > abs(angle_todo) and hover_todo > 0.05:
        return 2
    if angle_todo < -0.05:
        return 3
    if angle_todo > 0.05:
        return 1
    return 0


def run_episode(seed, policy, max_actions=1000):
    env = gym.make("LunarLander-v3")
    obs, _ = env.reset(seed=seed)
    lines = [row(0, None, None, False, False, obs)]
    actions = []
    total = 0.0
    ending = "actions ran out"
    while len(actions) < max_actions:
        a = policy(env, obs)
        actions.append(a)
        obs, reward, terminated, truncated, _ = env.step(a)
        total += float(reward)
        lines.append(row(len(actions), a, reward, terminated, truncated, obs))
        if terminated or truncated:
            ending = "terminated" if terminated else "truncated"
            break
    return actions, lines, ending, total


def write_trace(name, actions, lines, meta, extra_actions=()):
    (OUT / f"{name}.actions").write_text("".join(f"{a}\n" for a in list(actions) + list(extra_actions)))
    (OUT / f"{name}.csv").write_text(HEADER + "\n" + "\n".join(lines) + "\n")
    (OUT / f"{name}.json").write_text(json.dumps(meta, indent=1) + "\n")


def resets(seeds):
    lines = ["seed," + ",".join(f"obs_{i}" for i in range(8)) + "," + ",".join(f"terrain_{i}" for i in range(11))]
    for seed in seeds:
        env = gym.make("LunarLander-v3")
        obs, _ = env.reset(seed=seed)
        u = env.unwrapped
        # sky_polys[i] = [p1, p2, ...] with p1 = (chunk_x[i], smooth_y[i]); the last p2 holds smooth_y[10].
        terrain = [p[0][1] for p in u.sky_polys] + [u.sky_polys[-1][1][1]]
        lines.append(",".join([str(seed)] + [fmt(x) for x in obs] + [fmt(y) for y in terrain]))
    (OUT / "resets.csv").write_text("\n".join(lines) + "\n")
    return len(seeds)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    summary = {}
    for seed in [0, 1, 2, 3, 42]:
        arng = np.random.default_rng(20_000 + seed)
        planned = [int(arng.integers(0, 4)) for _ in range(1000)]
        it = iter(planned)
        actions, lines, ending, ret = run_episode(seed, lambda env, obs: next(it))
        name = f"random_seed{seed}"
        meta = {"seed": seed, "policy": "random", "actions_rng_seed": 20_000 + seed,
                "steps": len(actions), "ending": ending, "return": ret}
        write_trace(name, actions, lines, meta, planned[len(actions):len(actions) + 20])
        summary[name] = meta
    for seed in [0, 1, 2, 7, 42, 2024]:
        actions, lines, ending, ret = run_episode(seed, heuristic)
        name = f"heuristic_seed{seed}"
        meta = {"seed": seed, "policy": "gymnasium.envs.box2d.lunar_lander.heuristic",
                "steps": len(actions), "ending": ending, "return": ret}
        write_trace(name, actions, lines, meta)
        summary[name] = meta
    actions, lines, ending, ret = run_episode(5, lambda env, obs: hover(obs))
    meta = {"seed": 5, "policy": "hover at y=0.6 (tools/lunar_traces.py hover())",
            "steps": len(actions), "ending": ending, "return": ret}
    write_trace("hover_seed5", actions, lines, meta)
    summary["hover_seed5"] = meta
    n_resets = resets(list(range(100)) + [2**32 + 5, 987654321, 2**100 + 3])
    meta = {
        "made_by": "tools/lunar_traces.py",
        "python": sys.version.split()[0],
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "Box2D": Box2D.__version__,
        "libc": " ".join(platform.libc_ver()),
        "machine": platform.machine(),
        "traces": {k: {"steps": v["steps"], "ending": v["ending"], "return": v["return"]} for k, v in summary.items()},
        "resets": n_resets,
    }
    (OUT / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    for k, v in summary.items():
        print(f"{k}: {v['steps']} steps, {v['ending']}, return {v['return']:.3f}")


if __name__ == "__main__":
    main()
