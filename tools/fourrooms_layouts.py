"""Record Minigrid FourRooms layouts and numpy `Generator.integers` draws for embex's tests.

Run with the reference venv from the repository root (it installs nothing itself; see the
minigrid section of tools/requirements.txt):

    /tmp/ci-new/target/python-venv/bin/python tools/fourrooms_layouts.py

Writes (overwriting):
  fixtures/nav/fourrooms_layouts.txt   per seed, what
      minigrid.envs.FourRoomsEnv(agent_pos=None, goal_pos=None).reset(seed=seed) builds:
          seed <seed>
          agent <x> <y> <dir>        (dir: Minigrid's agent_dir, 0 right, 1 down, 2 left, 3 up)
          goal <x> <y>
          19 rows of 19 characters, row y = 0 first, column x = 0 first:
              '#' Wall, '.' empty (None), 'G' Goal
  fixtures/nav/np_integers.txt          per seed, np.random.default_rng(seed) driven by a
      mixed sequence of calls, one a line:
          seed <seed>
          integers <low> <high> <value>    rng.integers(low, high) (int64, endpoint=False)
          random <repr>                    rng.random()
      random() lines check that a double draw leaves integers()'s buffered 32-bit half alone.
"""

import platform
import random
import shlex
import sys
from pathlib import Path

import gymnasium as gym
import minigrid
import numpy as np
from minigrid.core.world_object import Goal, Wall
from minigrid.envs import FourRoomsEnv

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "fixtures" / "nav"

LAYOUT_SEEDS = list(range(200)) + [2**31 - 1, 123456789, 2**32, 2**32 + 1, 2**63, 2**64 - 1]

# (low, high) pairs for integers(): small ranges, a one-value range (no draw), ranges at the
# 32/64-bit path boundaries, ranges with heavy rejection (just above a power of two), and
# negative lows.
RANGES = [
    (0, 4), (0, 19), (1, 9), (10, 18), (0, 2), (0, 10), (0, 1), (5, 6), (-3, -2),
    (0, 2**31), (0, 2**31 + 1), (0, 3 * 2**30), (0, 2**32 - 1), (0, 2**32), (0, 2**32 + 1),
    (0, 2**40), (0, 2**63 + 1 - 2**62), (0, 2**62 + 1), (0, 2**63 - 1),
    (-10, 10), (-(2**31), 2**31), (-(2**31), 2**31 - 1), (-5, 2**32 - 5), (-(2**40), 7),
    (-(2**63), 2**63 - 1), (-(2**63), 0), (-(2**62), 2**62 + 1), (-(2**63), -(2**63) + 1),
]
INTEGER_SEEDS = [0, 1, 42, 7, 2**32 + 3, 123456789, 2**64 - 1]
CALLS_PER_SEED = 120


def encode_grid(grid):
    rows = []
    for y in range(grid.height):
        row = []
        for x in range(grid.width):
            obj = grid.get(x, y)
            if obj is None:
                row.append(".")
            elif isinstance(obj, Wall):
                row.append("#")
            elif isinstance(obj, Goal):
                row.append("G")
            else:
                raise ValueError(f"unexpected object {obj!r} at ({x}, {y})")
        rows.append("".join(row))
    return rows


def layout(env, seed):
    env.reset(seed=seed)
    u = env.unwrapped
    ax, ay = (int(v) for v in u.agent_pos)
    rows = encode_grid(u.grid)
    goals = [(x, y) for y, r in enumerate(rows) for x, c in enumerate(r) if c == "G"]
    assert len(goals) == 1, goals
    return (ax, ay, int(u.agent_dir)), goals[0], rows


def header():
    cmd = " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv])
    return [
        "# Made by tools/fourrooms_layouts.py; do not edit.",
        f"# command: {cmd}",
        f"# python {platform.python_version()}, numpy {np.__version__}, "
        f"gymnasium {gym.__version__}, minigrid {minigrid.__version__}",
    ]


def write_layouts():
    env = FourRoomsEnv(agent_pos=None, goal_pos=None)
    registered = gym.make("MiniGrid-FourRooms-v0")
    lines = header()
    lines.append("# FourRoomsEnv(agent_pos=None, goal_pos=None).reset(seed=seed)")
    for seed in LAYOUT_SEEDS:
        agent, goal, rows = layout(env, seed)
        # The registered environment (with Gymnasium's wrappers) builds the same map.
        assert layout(registered, seed) == (agent, goal, rows), seed
        lines.append(f"seed {seed}")
        lines.append(f"agent {agent[0]} {agent[1]} {agent[2]}")
        lines.append(f"goal {goal[0]} {goal[1]}")
        lines.extend(rows)
    (OUT / "fourrooms_layouts.txt").write_text("\n".join(lines) + "\n")


def write_integers():
    lines = header()
    lines.append("# np.random.default_rng(seed), then the calls below in order")
    for seed in INTEGER_SEEDS:
        rng = np.random.default_rng(seed)
        # Which call comes next is chosen by Python's own generator, so the sequence mixes
        # every range and interleaves random() at irregular places.
        pick = random.Random(seed)
        lines.append(f"seed {seed}")
        for _ in range(CALLS_PER_SEED):
            if pick.random() < 0.15:
                lines.append(f"random {rng.random()!r}")
            else:
                low, high = pick.choice(RANGES)
                value = int(rng.integers(low, high))
                assert low <= value < high
                lines.append(f"integers {low} {high} {value}")
    (OUT / "np_integers.txt").write_text("\n".join(lines) + "\n")


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    write_layouts()
    write_integers()


if __name__ == "__main__":
    main()
