"""The embedded default run of ``hgdo-sim``: the paper's lemniscate with its sinusoidal
disturbance, HGDO (eps = 0.01) against SMC only, an RMS table and a figure. Its flights go
through the firmware adapter in C (``fastsim``), bit for bit the closed loop
``closed_loop.fly(..., driver=FirmwareDriver("paper"))`` runs in Python.
"""
from __future__ import annotations

import pathlib
import sys
import time
from typing import Dict

import numpy as np

from ..controller.params import Params
from .closed_loop import Flight


# ---- the embedded default run (hgdo-sim) ---------------------------------------------------

DEFAULT_DURATION_S = 40.0


def default_cases(eps: float = 0.01) -> Dict[str, Params]:
    base = Params.preset("paper")
    return {f"HGDO eps={eps:g}": base.replace(eps1=eps, eps2=eps),
            "SMC only": base.replace(observer="off")}


def run_default(duration_s: float = DEFAULT_DURATION_S, eps: float = 0.01,
                out_dir: pathlib.Path = pathlib.Path("results"), plot: bool = True,
                stream=None) -> Dict[str, Flight]:
    """The embedded default: the paper's lemniscate with its sinusoidal disturbance on the
    paper's vehicle, HGDO (eps for both loops) and SMC only, flown through the firmware
    adapter (controllerOutOfTree at 1 kHz, ``hgdo.fastsim``) with the paper preset."""
    stream = sys.stdout if stream is None else stream
    from . import scenarios  # the firmware-adapter extension loads here

    scn = scenarios.scenario("sinusoid")
    cases = {f"HGDO eps={eps:g}": scenarios.controller("hgdo", eps),
             "SMC only": scenarios.controller("smc")}
    flights = {}
    for name, ctrl in cases.items():
        t0 = time.perf_counter()
        flights[name] = scenarios.fly(scn, ctrl, duration_s)
        wall = time.perf_counter() - t0
        print(f"  flew {name:<16s} {duration_s:g} s at 1 kHz through controllerOutOfTree in "
              f"{wall:.2f} s wall", file=stream)
    print(file=stream)
    print(rms_table(flights), file=stream)
    if plot:
        out_dir.mkdir(parents=True, exist_ok=True)
        path = out_dir / "default_lemniscate.png"
        plot_flights(flights, path)
        print(f"\nfigure: {path}", file=stream)
    return flights


def rms_table(flights: Dict[str, Flight]) -> str:
    """RMS position error [mm] and attitude error against the command [deg] per flight."""
    head = (f"{'controller':<18s} {'x [mm]':>8s} {'y [mm]':>8s} {'z [mm]':>8s} "
            f"{'phi [deg]':>10s} {'theta [deg]':>12s} {'psi [deg]':>10s}")
    lines = ["RMS tracking error (lemniscate, paper's sinusoidal disturbance, "
             "vs command for angles)", head, "-" * len(head)]
    for name, f in flights.items():
        pos = f.rms_position_error() * 1e3
        att = np.degrees(f.rms_attitude(against="command"))
        lines.append(f"{name:<18s} {pos[0]:8.2f} {pos[1]:8.2f} {pos[2]:8.2f} "
                     f"{att[0]:10.3f} {att[1]:12.3f} {att[2]:10.3f}")
    return "\n".join(lines)


def plot_flights(flights: Dict[str, Flight], path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    first = next(iter(flights.values()))
    colour = {name: f"C{i % 10}" for i, name in enumerate(flights)}
    ax = axes[0, 0]
    ax.plot(first.setpoint_position[:, 0], first.setpoint_position[:, 1], "k--", lw=1,
            label="desired")
    for name, f in flights.items():
        ax.plot(f.position[:, 0], f.position[:, 1], lw=1, color=colour[name], label=name)
    ax.set(xlabel="x [m]", ylabel="y [m]", title="trajectory, top view")
    ax.axis("equal")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    for name, f in flights.items():
        ax.plot(f.t, np.linalg.norm(f.position_error(), axis=1) * 1e3, lw=1,
                color=colour[name])
    ax.set(xlabel="t [s]", ylabel="|x_d - x| [mm]", title="position error (colours as left)")
    ax = axes[1, 0]
    # the axis the disturbance acts on most (a fan along y shows y), by the true disturbance
    # where the simulation knows it, else by the estimates (a flight log has no truth)
    has_truth = bool(np.any(np.isfinite(first.d1_true)))
    observed = [f.dhat1 for name, f in flights.items() if "SMC" not in name]
    basis = first.d1_true if has_truth else (observed[0] if observed else first.dhat1)
    axis = int(np.nanargmax(np.sqrt(np.nanmean(np.nan_to_num(basis) ** 2, axis=0))))
    label = "xyz"[axis]
    for name, f in flights.items():
        if "SMC" not in name:
            ax.plot(f.t, f.dhat1[:, axis], lw=0.8, alpha=0.8, color=colour[name],
                    label=f"estimate, {name}")
    if has_truth:                                   # on top of the (noisy) estimates
        ax.plot(first.t, first.d1_true[:, axis], "k", lw=1.5, label=f"true d1_{label}",
                zorder=5)
    ax.set(xlabel="t [s]", ylabel="[m/s^2]",
           title=f"translational disturbance, {label} (its largest axis)")
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    for name, f in flights.items():
        ax.plot(f.t, np.degrees(f.eta[:, 0]), lw=0.8, color=colour[name])
        ax.plot(f.t, np.degrees(f.eta[:, 1]), lw=0.8, ls="--", color=colour[name])
    ax.set(xlabel="t [s]", ylabel="[deg]",
           title="attitude: phi solid, theta dashed (colours as above)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
