"""The lemniscate as high-level-commander pieces (and as streamed setpoints)."""
from __future__ import annotations

import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ..crtp_planner import PP_SIZE, hermite7, poly_eval



# ---- the lemniscate as high-level-commander pieces ---------------------------------------

def _smoothstep(u: float) -> Tuple[float, float, float, float]:
    """S(u) = integral of s, s, s', s'' for the septic smoothstep s (s(0)=0, s(1)=1, the first
    three derivatives zero at both ends)."""
    u = min(max(u, 0.0), 1.0)
    s = 35 * u**4 - 84 * u**5 + 70 * u**6 - 20 * u**7
    ds = 140 * u**3 - 420 * u**4 + 420 * u**5 - 140 * u**6
    dds = 420 * u**2 - 1680 * u**3 + 2100 * u**4 - 840 * u**5
    integral = 7 * u**5 - 14 * u**6 + 10 * u**7 - 2.5 * u**8
    return integral, s, ds, dds


class Lemniscate:
    """x = A sin(phi), y = A sin(2 phi), z = 0 (relative), yaw 0, with the phase rate ramped
    smoothly from 0 to omega = 2 pi / period over ``ramp`` seconds, held for ``loops``
    periods' worth of phase, and ramped back to 0: ``duration = loops * period + ramp``."""

    def __init__(self, period_s: float, loops: int = 1, ramp_s: Optional[float] = None,
                 amplitude_m: float = 0.5):
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"period: must be > 0 [s], got {period_s}")
        if loops < 1:
            raise ValueError(f"loops: must be >= 1, got {loops}")
        self.period = float(period_s)
        self.loops = int(loops)
        self.ramp = min(2.0, period_s / 4.0) if ramp_s is None else float(ramp_s)
        if not 0.0 <= self.ramp <= loops * period_s:
            raise ValueError(f"ramp: must be in 0..loops*period, got {self.ramp}")
        self.amplitude = float(amplitude_m)
        self.omega = 2.0 * math.pi / self.period
        self.duration = self.loops * self.period + self.ramp

    def phase(self, t: float) -> Tuple[float, float, float, float]:
        """phi and its first three derivatives at t."""
        w, tr, d = self.omega, self.ramp, self.duration
        t = min(max(t, 0.0), d)
        if tr > 0 and t < tr:
            integral, s, ds, dds = _smoothstep(t / tr)
            return w * tr * integral, w * s, w * ds / tr, w * dds / tr ** 2
        if tr > 0 and t > d - tr:
            integral, s, ds, dds = _smoothstep((d - t) / tr)
            total = 2.0 * math.pi * self.loops
            return total - w * tr * integral, w * s, -w * ds / tr, w * dds / tr ** 2
        return w * (tr / 2.0 + (t - tr)), w, 0.0, 0.0

    def derivatives(self, t: float) -> np.ndarray:
        """[axis][order]: x, y, z, yaw, each value and three derivatives."""
        p, dp, ddp, dddp = self.phase(t)
        out = np.zeros((4, 4))
        for axis, k in ((0, 1.0), (1, 2.0)):
            a = self.amplitude
            s, c = math.sin(k * p), math.cos(k * p)
            out[axis, 0] = a * s
            out[axis, 1] = a * k * dp * c
            out[axis, 2] = a * k * (ddp * c - k * dp * dp * s)
            out[axis, 3] = a * k * (dddp * c - 3 * k * dp * ddp * s - k * k * dp ** 3 * c)
        return out

    def position(self, t: float) -> np.ndarray:
        return self.derivatives(t)[:3, 0]

    def _boundaries(self, max_length: float) -> List[float]:
        """Piece boundaries: the ramps and the constant-rate middle split separately (the
        phase is only C4 where a ramp ends), no piece longer than ``max_length``."""
        edges = [0.0]
        spans = [(0.0, self.ramp), (self.ramp, self.duration - self.ramp),
                 (self.duration - self.ramp, self.duration)] if self.ramp > 0 else \
            [(0.0, self.duration)]
        for a, b in spans:
            if b - a <= 1e-9:
                continue
            limit = max_length if (a, b) == spans[len(spans) // 2] or self.ramp == 0 \
                else min(max_length, self.ramp / 3.0)
            n = max(1, math.ceil((b - a) / limit - 1e-9))
            edges.extend(a + (b - a) * (i + 1) / n for i in range(n))
        return edges

    def pieces(self, max_pieces: int = 31,
               tolerance_m: float = 5e-5) -> Tuple[List[Tuple[np.ndarray, float]], float]:
        """Hermite pieces for the trajectory memory (at most ``max_pieces``) and the largest
        position error of the fit [m], sampled: pieces shrink until the error is below
        ``tolerance_m`` or the memory is full (about twelve pieces per period suffice)."""
        length = self.period / 12.0
        best = None
        while True:
            edges = self._boundaries(length)
            if len(edges) - 1 > max_pieces:
                break
            pieces, worst = self._fit(edges)
            best = (pieces, worst)
            if worst <= tolerance_m:
                break
            length *= 0.8
        if best is None:                           # too long for the memory: uniform pieces
            best = self._fit(list(np.linspace(0.0, self.duration, max_pieces + 1)))
        return best

    def _fit(self, edges: Sequence[float]):
        pieces = []
        worst = 0.0
        for t0, t1 in zip(edges[:-1], edges[1:]):
            h = t1 - t0
            a, b = self.derivatives(t0), self.derivatives(t1)
            coeffs = np.zeros((4, PP_SIZE))
            for axis in range(4):
                coeffs[axis] = hermite7(h, a[axis], b[axis])
            pieces.append((coeffs, h))
            for tau in np.linspace(0.0, h, 9):
                fit = np.array([poly_eval(coeffs[axis], tau) for axis in range(3)])
                worst = max(worst, float(np.max(np.abs(fit - self.position(t0 + tau)))))
        return pieces, worst
