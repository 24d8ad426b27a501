"""Timing that embex and the reference tools share (tools/bench_mlp.py, tools/bench_trees.py).

A benchmark is a set of *sides* (embex's CLI, shap, captum, XGBoost, ...), each a function that
runs one pass over the same rows and returns its time per row. `interleaved` calls the sides in
turn, pass after pass, so a slow period of the machine hits every side, and takes each side's
median pass. A benchmark script repeats that for several *runs* and reports, per ratio, the
minimum, median and maximum over the runs (`spread`).

embex is timed by its own `embex bench ...` command, whose last line is `us_per_row=<median
pass>`; `--seconds 0` makes it warm up for a quarter of a second (the default `--warmup`: a
pass over a few rows of a small network lasts about a millisecond, and a core that has just
woken runs the first tens of milliseconds slower) and then time three passes, so one call is
one short pass of its side at the clock the reference tools' long passes run at.
"""

from __future__ import annotations

import statistics
import subprocess
import time
from typing import Callable, Sequence


def timed_pass(fn: Callable[[], object], rows: int) -> float:
    """Microseconds per row of one call of `fn`, which does one pass over `rows` rows."""
    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) / rows * 1e6


def embex_pass(cmd: Sequence[str], env: dict[str, str] | None = None) -> float:
    """Microseconds per row that `embex bench ...` (`cmd`, its whole command line) reports;
    `env`, if given, is its whole environment (EMBEX_LEVEL to choose a CPU level)."""
    proc = subprocess.run(list(cmd), capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise SystemExit(
            f"embex failed ({proc.returncode}): {' '.join(cmd)}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
        )
    lines = [l.strip() for l in proc.stdout.splitlines() if l.strip()]
    if not lines or not lines[-1].startswith("us_per_row="):
        raise SystemExit(f"embex output does not end with 'us_per_row=<float>': {' '.join(cmd)}\n{proc.stdout}")
    return float(lines[-1].split("=", 1)[1])


def interleaved(sides: dict[str, Callable[[], float]], passes: int) -> dict[str, float]:
    """Each side's median microseconds per row over `passes` rounds; in every round each side
    runs one pass, in the order given."""
    times: dict[str, list[float]] = {name: [] for name in sides}
    for _ in range(passes):
        for name, one_pass in sides.items():
            times[name].append(one_pass())
    return {name: statistics.median(t) for name, t in times.items()}


def spread(values: Sequence[float]) -> tuple[float, float, float]:
    """Minimum, median and maximum."""
    return min(values), statistics.median(values), max(values)


def fmt_spread(values: Sequence[float]) -> str:
    """`median (min-max)x` of ratios over runs."""
    lo, mid, hi = spread(values)
    return f"{mid:.1f}x ({lo:.1f}-{hi:.1f})"
