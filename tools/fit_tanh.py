#!/usr/bin/env python3
"""Fits the rational tanh of embex_core::math and measures its error over every f32 in [0, 9].

    python tools/fit_tanh.py            # prints the coefficients and the error bound

tanh(x) = x P(x^2) / Q(x^2) for |x| < 8 (P of degree 5 with P(0) = 1, Q of degree 3 with
Q(0) = 1), +-1 from there on (1 - tanh(8) = 2.25e-7). The coefficients minimize the
largest relative error of P/Q against tanh(x)/x on 6000 points of [0, 9] (a linear program,
iterated on the denominator, Loeb's method; scipy's HiGHS). The error is then measured for the
f32 evaluation exactly as the core computes it (Horner in x^2, each operation rounded to f32,
no fused multiply-add: numpy's float32 arithmetic is IEEE single precision), against
numpy's float64 tanh, over every f32 value in [0, 9] (the function is odd), and the quotient
is checked never to exceed 1 below the clamp (it first does at 8.07, which is why the clamp is at
8). The numbers it prints are the ones stated in core/src/math.rs; its test re-measures them.
"""
import numpy as np
from scipy.optimize import linprog

C = 9.0  # the fitted range
CLAMP = 8.0  # +-1 from here on
NP, NQ = 6, 4  # coefficients of P and Q


def fit(iters=12, n=3000):
    x = C * (1 - np.cos(np.linspace(0, np.pi / 2, n)))
    x = np.unique(np.concatenate([x, np.linspace(0, C, n)]))
    x[x == 0] = 1e-6
    y, g = x * x, np.tanh(x) / x
    d = np.ones_like(y)
    vp = np.vander(y, NP, increasing=True)[:, 1:]  # p0 = 1 fixed
    vq = np.vander(y, NQ, increasing=True)[:, 1:]  # q0 = 1 fixed
    for _ in range(iters):
        # |1 + P1(y) - g (1 + Q1(y))| <= t g D(y)
        a1 = np.hstack([vp, -(g[:, None] * vq), -(g * d)[:, None]])
        b1 = g - 1.0
        res = linprog(
            np.r_[np.zeros(NP + NQ - 2), 1.0],
            A_ub=np.vstack([a1, np.hstack([-vp, g[:, None] * vq, -(g * d)[:, None]])]),
            b_ub=np.r_[b1, -b1],
            bounds=[(None, None)] * (NP + NQ - 2) + [(0, None)],
            method="highs",
        )
        p = np.r_[1.0, res.x[: NP - 1]]
        q = np.r_[1.0, res.x[NP - 1 : NP + NQ - 2]]
        d = np.polyval(q[::-1], y)
    return p.astype(np.float32), q.astype(np.float32)


def tanh32(p, q, x):
    """The core's evaluation, operation by operation in f32."""
    x2 = x * x
    pv = np.full_like(x, p[-1])
    for c in p[-2::-1]:
        pv = pv * x2 + c
    qv = np.full_like(x, q[-1])
    for c in q[-2::-1]:
        qv = qv * x2 + c
    r = (x * pv) / qv
    return r, np.where(x >= CLAMP, np.float32(1), r)


def main():
    p, q = fit()
    # Shortest decimal forms that round back to these f32 values (the core's literals).
    print("P =", ", ".join(str(np.float32(v)) for v in p))
    print("Q =", ", ".join(str(np.float32(v)) for v in q))
    worst_abs, worst_ulp, at = 0.0, 0.0, 0.0
    hi = np.float32(C).view(np.uint32)
    step = 1 << 24
    for start in range(0, int(hi) + 1, step):
        bits = np.arange(start, min(start + step, int(hi) + 1), dtype=np.uint32)
        x = bits.view(np.float32)
        raw, got = tanh32(p, q, x)
        assert not np.any(raw[x < CLAMP] > 1), "the quotient exceeds 1 below the clamp"
        got = got.astype(np.float64)
        want = np.tanh(x.astype(np.float64))
        err = np.abs(got - want)
        ulp = np.spacing(want.astype(np.float32)).astype(np.float64)
        i = int(np.argmax(err))
        if err[i] > worst_abs:
            worst_abs, at = float(err[i]), float(x[i])
        worst_ulp = max(worst_ulp, float(np.max(err / ulp)))
    print(f"every f32 in [0, {C}] (quotient <= 1 below {CLAMP}): max abs error {worst_abs:.3e} (at {at}), max {worst_ulp:.2f} ulp")


if __name__ == "__main__":
    main()
