#!/usr/bin/env python3
"""Fit the polynomial coefficients of csrc/hgdo_fastmath.h (needs mpmath; about a minute).

sin r = r + r^3 (S1 + S2 z + S3 z^2 + S4 z^3) and cos r = 1 - z/2 + z^2 (C1 + C2 z + C3 z^2),
z = r^2, on 0 <= r <= R = pi/4 + 1e-4 (the rounded quotient can leave |r| a little above
pi/4). Each is a Remez exchange for the minimax RELATIVE error; the coefficients are rounded
to float32 one at a time, lowest power first, and the remaining ones refitted with the rounded
ones fixed, so the rounding of S1 (the largest term) is partly absorbed by S2..S4.
The same for atan t = t + t^3 A(t^2) on 0 <= t <= 1 (A of degree 8 in t^2).
Prints each coefficient as a C hex-float literal and the final maximum relative error.
"""
import mpmath as mp
import numpy as np

mp.mp.dps = 40
R = mp.mpf("0.7854")
TINY = mp.mpf("1e-30")  # left end of the interval (r = 0 is a removable 0/0)


def to_float32(v):
    return mp.mpf(float(np.float32(float(v))))


def remez(target, powers, weight, fixed, lo, hi, iterations=25):
    """Minimise max |(fixed(x) + sum c_j x^p_j - target(x)) weight(x)| over [lo, hi]."""
    n = len(powers)
    points = [lo + (hi - lo) * (1 - mp.cos(mp.pi * i / n)) / 2 for i in range(n + 1)]
    grid = [lo + (hi - lo) * k / 2000 for k in range(2001)]
    coeffs = None
    for _ in range(iterations):
        a = mp.matrix(n + 1, n + 1)
        b = mp.matrix(n + 1, 1)
        for i, x in enumerate(points):
            for j, p in enumerate(powers):
                a[i, j] = x ** p * weight(x)
            a[i, n] = (-1) ** i
            b[i] = (target(x) - fixed(x)) * weight(x)
        sol = mp.lu_solve(a, b)
        coeffs = [sol[j] for j in range(n)]

        def err(x):
            return (fixed(x) + sum(c * x ** p for c, p in zip(coeffs, powers)) - target(x)) \
                * weight(x)
        values = [err(x) for x in grid]
        extrema = [(grid[k], values[k]) for k in range(len(grid))
                   if k in (0, len(grid) - 1)
                   or (values[k] - values[k - 1]) * (values[k + 1] - values[k]) <= 0]
        alternating = []
        for x, v in extrema:
            if alternating and mp.sign(alternating[-1][1]) == mp.sign(v):
                if abs(v) > abs(alternating[-1][1]):
                    alternating[-1] = (x, v)
            else:
                alternating.append((x, v))
        while len(alternating) > n + 1:
            alternating.pop(0 if abs(alternating[0][1]) < abs(alternating[-1][1]) else -1)
        if len(alternating) == n + 1:
            points = [x for x, _ in alternating]
    return coeffs


def fit(target, powers, weight, fixed, hi=R):
    rounded = []
    for i in range(len(powers)):
        c = remez(target, powers[i:], weight, fixed, TINY, hi)
        ci = to_float32(c[0])
        rounded.append(ci)
        fixed = (lambda f, ci, p: (lambda x: f(x) + ci * x ** p))(fixed, ci, powers[i])
    grid = [TINY + (hi - TINY) * k / 4000 for k in range(4001)]
    worst = max(abs((fixed(x) - target(x)) * weight(x)) for x in grid)
    return rounded, worst


def hex_float32(v):
    m = float(v).hex()  # e.g. -0x1.5555560000000p-3
    mant, exp = m.split("p")
    return f"{mant.rstrip('0').rstrip('.')}p{exp}f"


def main():
    for name, target, powers, fixed, prefix in (
            ("sin", mp.sin, [3, 5, 7, 9], lambda x: x, "S"),
            ("cos", mp.cos, [4, 6, 8], lambda x: 1 - x * x / 2, "C")):
        coeffs, worst = fit(target, powers, lambda x: 1 / target(x), fixed)
        for i, c in enumerate(coeffs, 1):
            print(f"#define HGDO_{name.upper()}_{prefix}{i}_F {hex_float32(c)}")
        print(f"/* {name}: max relative error {mp.nstr(worst, 3)} on [0, {R}] */")
    # atan t = t + t^3 (A1 + A2 z + ... + A9 z^8), z = t^2, on 0 <= t <= 1 (hgdo_atan_unit)
    coeffs, worst = fit(mp.atan, [2 * j + 1 for j in range(1, 10)], lambda x: 1 / mp.atan(x),
                        lambda x: x, hi=mp.mpf(1))
    for i, c in enumerate(coeffs, 1):
        print(f"#define HGDO_ATAN_A{i}_F {hex_float32(c)}")
    print(f"/* atan: max relative error {mp.nstr(worst, 3)} on [0, 1] */")


if __name__ == "__main__":
    main()
