"""Dryden wind turbulence (MIL-F-8785C, low-altitude form), discretised exactly (SPEC 9).

Scales, with the height h in feet and W20 the wind speed at 20 ft::

    L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

Shaping filters with T = L / V (V the convection speed: Taylor's frozen turbulence carried
past the vehicle at V)::

    u: 1 / (1 + T_u s)                       (first order)
    v: (1 + sqrt(3) T_v s) / (1 + T_v s)^2   (second order), w the same with T_w

Each filter is a linear SDE x' = A x + B n driven by white noise. It is stepped exactly:
x[k+1] = Phi x[k] + q[k] with Phi = exp(A dt) (closed form) and q[k] ~ N(0, Q),
Q = int_0^dt exp(A s) B B^T exp(A s)^T ds (closed form for u; 16-point Gauss-Legendre on the
exact integrand for v, w: exact to rounding), so there is no Euler error at any dt. The noise
intensity is set so that the stationary variance of each output is sigma^2 exactly, and the
filter starts in its stationary distribution (no start-up transient).

In hover the airspeed is undefined: V is a fixed convection speed, by default 1.11 m/s
(the paper's 4 km/h fan), which is also the mean wind the turbulence rides on. The u channel
is along the mean wind, v horizontal and perpendicular to it, w vertical.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

FT = 0.3048                     # m per ft
SQRT3 = math.sqrt(3.0)

__all__ = ["Dryden", "FirstOrderChannel", "SecondOrderChannel", "FT"]


@dataclass(frozen=True)
class Dryden:
    """Low-altitude Dryden turbulence at a fixed height and convection speed.

    Attributes:
        height_m: altitude h [m] (converted to ft for the MIL-F-8785C formulas).
        w20_mps: wind speed at 20 ft, sets the intensity sigma_w = 0.1 W20 [m/s].
        airspeed_mps: convection speed V [m/s] (T = L/V); 1.11 m/s = 4 km/h.
        mean_wind_mps: steady wind the gusts ride on, world frame [m/s]; its horizontal
            direction is the u axis (x when it is zero).
    """

    height_m: float = 0.5
    w20_mps: float = 2.5
    airspeed_mps: float = 4.0 / 3.6
    mean_wind_mps: Sequence[float] = (4.0 / 3.6, 0.0, 0.0)

    def __post_init__(self):
        for name in ("height_m", "w20_mps", "airspeed_mps"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"dryden.{name}: must be a finite number > 0, got {value!r}")
        mean = np.asarray(self.mean_wind_mps, dtype=float)
        if mean.shape != (3,) or not np.all(np.isfinite(mean)):
            raise ValueError(f"dryden.mean_wind_mps: must be 3 finite numbers, got "
                             f"{self.mean_wind_mps!r}")
        object.__setattr__(self, "mean_wind_mps", tuple(float(v) for v in mean))

    # ---- MIL-F-8785C low-altitude scales ----------------------------------------------
    def scales(self) -> dict:
        """Turbulence scale lengths L [m] and intensities sigma [m/s] per channel."""
        h_ft = self.height_m / FT
        base = 0.177 + 0.000823 * h_ft
        l_w = h_ft * FT
        l_uv = h_ft / base ** 1.2 * FT
        sigma_w = 0.1 * self.w20_mps
        sigma_uv = sigma_w / base ** 0.4
        return {"L_u": l_uv, "L_v": l_uv, "L_w": l_w,
                "sigma_u": sigma_uv, "sigma_v": sigma_uv, "sigma_w": sigma_w}

    def channels(self, dt: float):
        """The three exactly discretised filters (u, v, w) for step dt [s]."""
        s = self.scales()
        v = self.airspeed_mps
        return (FirstOrderChannel(s["L_u"] / v, s["sigma_u"], dt),
                SecondOrderChannel(s["L_v"] / v, s["sigma_v"], dt),
                SecondOrderChannel(s["L_w"] / v, s["sigma_w"], dt))

    def axes(self) -> np.ndarray:
        """Rows: the world directions of u (along the mean wind), v, w (vertical)."""
        mean = np.array(self.mean_wind_mps)
        horiz = np.array([mean[0], mean[1], 0.0])
        n = np.linalg.norm(horiz)
        e_u = horiz / n if n > 0 else np.array([1.0, 0.0, 0.0])
        e_w = np.array([0.0, 0.0, 1.0])
        return np.array([e_u, np.cross(e_w, e_u), e_w])

    def gusts(self, n: int, dt: float, seed: int) -> np.ndarray:
        """Turbulence (u, v, w) [m/s], shape (n, 3), in the u/v/w axes (not the world).
        Each channel draws from its own child of ``SeedSequence(seed)``, so a shorter run
        with the same seed sees the same start of the same turbulence."""
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]
        return np.stack([ch.sample(n, rng) for ch, rng in zip(self.channels(dt), rngs)],
                        axis=1)

    def wind(self, n: int, dt: float, seed: int) -> np.ndarray:
        """Mean wind + turbulence in the world frame [m/s], shape (n, 3)."""
        return np.asarray(self.mean_wind_mps) + self.gusts(n, dt, seed) @ self.axes()


class FirstOrderChannel:
    """1/(1 + T s) with output variance sigma^2: x[k+1] = a x[k] + sigma sqrt(1 - a^2) n[k]."""

    def __init__(self, time_constant_s: float, sigma: float, dt: float):
        if not (time_constant_s > 0 and sigma >= 0 and dt > 0):
            raise ValueError("time constant and dt must be > 0, sigma >= 0")
        self.T, self.sigma, self.dt = float(time_constant_s), float(sigma), float(dt)
        self.a = math.exp(-dt / time_constant_s)
        self.q_std = sigma * math.sqrt(-math.expm1(-2.0 * dt / time_constant_s))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        noise = rng.standard_normal(n + 1)
        out = np.empty(n)
        x = self.sigma * float(noise[0])          # stationary start
        a, q = self.a, self.q_std
        drive = (q * noise[1:]).tolist()
        for k in range(n):
            out[k] = x
            x = a * x + drive[k]
        return out


class SecondOrderChannel:
    """(1 + sqrt(3) T s)/(1 + T s)^2 with output variance sigma^2, exactly discretised.

    State x = [x1, x2], alpha = 1/T: x1' = -alpha x1 + x2, x2' = -alpha x2 + sqrt(q) n, output
    y = alpha^2 (1 - sqrt(3)) x1 + sqrt(3) alpha x2, which is alpha^2 (1 + sqrt(3) T s)/(s +
    alpha)^2 = (1 + sqrt(3) T s)/(1 + T s)^2 applied to sqrt(q) n. Stationary covariance for
    q = 1: P = [[1/(4 alpha^3), 1/(4 alpha^2)], [1/(4 alpha^2), 1/(2 alpha)]], output variance
    C P C^T = alpha; so q = sigma^2 T gives variance sigma^2.
    """

    def __init__(self, time_constant_s: float, sigma: float, dt: float):
        if not (time_constant_s > 0 and sigma >= 0 and dt > 0):
            raise ValueError("time constant and dt must be > 0, sigma >= 0")
        self.T, self.sigma, self.dt = float(time_constant_s), float(sigma), float(dt)
        al = 1.0 / time_constant_s
        q = sigma * sigma * time_constant_s
        e = math.exp(-al * dt)
        self.phi = np.array([[e, dt * e], [0.0, e]])
        self.C = np.array([al * al * (1.0 - SQRT3), SQRT3 * al])
        self.P = q * np.array([[1.0 / (4 * al ** 3), 1.0 / (4 * al ** 2)],
                               [1.0 / (4 * al ** 2), 1.0 / (2 * al)]])
        # Q = q int_0^dt e^(-2 alpha s) [[s^2, s], [s, 1]] ds (exp(A s) B = e^(-alpha s) [s, 1])
        nodes, weights = np.polynomial.legendre.leggauss(16)
        s = 0.5 * dt * (nodes + 1.0)
        w = 0.5 * dt * weights * np.exp(-2.0 * al * s)
        self.Q = q * np.array([[np.sum(w * s * s), np.sum(w * s)],
                               [np.sum(w * s), np.sum(w)]])
        self.L = np.linalg.cholesky(self.Q)
        self.L0 = np.linalg.cholesky(self.P)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        noise = rng.standard_normal((n + 1, 2))
        x1, x2 = (self.L0 @ noise[0]).tolist()
        (p11, p12), (_, p22) = self.phi.tolist()
        (l11, _), (l21, l22) = self.L.tolist()
        c1, c2 = self.C.tolist()
        n1 = noise[1:, 0].tolist()
        n2 = noise[1:, 1].tolist()
        out = np.empty(n)
        for k in range(n):
            out[k] = c1 * x1 + c2 * x2
            a, b = n1[k], n2[k]
            x1, x2 = p11 * x1 + p12 * x2 + l11 * a, p22 * x2 + l21 * a + l22 * b
        return out
