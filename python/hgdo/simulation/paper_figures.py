"""The paper reproduction's figures (matplotlib, one per scenario family)."""
from __future__ import annotations

import pathlib
from typing import List

import numpy as np

from . import scenarios as sc
from .paper_run import PaperRun




# ---- figures -------------------------------------------------------------------------------

COLORS = {"hgdo_0.01": "C0", "hgdo_0.04": "C1", "hgdo_0.08": "C2", "eso": "C5", "smc": "C3",
          "ude": "C9", "ude_paper": "C6"}
DPI = 80


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 8, "axes.titlesize": 9, "legend.fontsize": 7,
                         "lines.linewidth": 0.9})
    return plt


def _save(fig, path):
    """Write a small PNG: rendered at DPI, then reduced to a 256-colour palette."""
    import io

    import warnings

    import matplotlib.pyplot as plt
    with warnings.catch_warnings():   # a short flight can leave too little room: keep going
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png")
    plt.close(fig)
    try:
        from PIL import Image
        buf.seek(0)
        with Image.open(buf) as im:
            im.convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE) \
                .save(path, format="PNG", optimize=True)
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        pathlib.Path(path).write_bytes(buf.getvalue())
    return path


def fig_estimates(run_: PaperRun, name: str, path, title: str):
    """Estimate vs true d1_x: the eps sweep and the baselines, whole flight and first 1.5 s."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 5.6), gridspec_kw={"width_ratios": [2.2, 1]})
    groups = (("eps sweep", ("hgdo_0.01", "hgdo_0.04", "hgdo_0.08")),
              ("baselines", ("hgdo_0.01", "eso", "ude", "ude_paper")))
    for row, (gname, keys) in enumerate(groups):
        first = next((run_.get(name, k) for k in keys if run_.get(name, k)), None)
        if first is None:
            continue
        for col, (src, xmax) in enumerate((("series", None), ("head", 1.5))):
            ax = axes[row, col]
            data = getattr(first, src)
            ax.plot(data["t"], data["d1_true"][:, 0], "k", lw=1.6, label="true $d_{1x}$")
            for k in keys:
                fs = run_.get(name, k)
                if fs is None or fs.diverged:
                    continue
                d = getattr(fs, src)
                ax.plot(d["t"], d["dhat1"][:, 0], color=COLORS[k], label=fs.label, lw=0.9,
                        ls="--" if k == "ude" else "-")
            true = data["d1_true"][:, 0]
            lo, hi = float(np.min(true)), float(np.max(true))
            pad = 0.6 * (hi - lo) + 0.05
            ax.set_ylim(lo - pad, hi + pad)
            if xmax:
                ax.set_xlim(0, xmax)
            ax.set(xlabel="t [s]", ylabel="[m/s$^2$]",
                   title=f"{gname}" + (" (first 1.5 s)" if xmax else ""))
            if col == 0:
                ax.legend(loc="upper right", ncol=2)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


NOISE_WINDOW_S = 10.0


def fig_noise(run_: PaperRun, path):
    plt = _plt()
    levels = [s for s in run_.scenarios if s.group == "noise"]
    if not levels:
        return None
    fig, axes = plt.subplots(len(levels), 1, figsize=(10, 1.9 * len(levels)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, s in zip(axes, levels):
        ref = next((f for f in run_.of(s) if not f.diverged), None)
        if ref is None:
            continue
        ax.plot(ref.series["t"], ref.series["d1_true"][:, 0], "k", lw=1.6, label="true",
                zorder=5)
        for k in ("hgdo_0.01", "hgdo_0.08", "eso"):
            fs = run_.get(s.name, k)
            if fs is None:
                continue
            if fs.diverged:
                ax.plot([], [], color=COLORS[k], label=f"{fs.label}: crashed")
                continue
            sel = fs.series["t"] <= NOISE_WINDOW_S
            ax.plot(fs.series["t"][sel], fs.series["dhat1"][sel, 0], color=COLORS[k], lw=0.6,
                    alpha=0.8, label=fs.label)
        true = ref.series["d1_true"][:, 0]
        ax.set_ylim(float(true.min()) - 1.5, float(true.max()) + 1.5)
        ax.set_xlim(0.0, NOISE_WINDOW_S)
        ax.set(ylabel="$d_{1x}$ [m/s$^2$]", title=s.title.split(": ", 1)[-1])
        ax.legend(loc="upper right", ncol=4)
    axes[-1].set_xlabel("t [s] (first %g s of the 40 s flights)" % NOISE_WINDOW_S)
    fig.suptitle("Sinusoidal disturbance and its estimate with measurement noise "
                 "(paper Fig. noise)", fontsize=10)
    return _save(fig, path)


def _controllers(run_, name):
    return [f for f in run_.of(next(s for s in run_.scenarios if s.name == name))
            if not f.diverged]


def fig_trajectory(run_: PaperRun, name: str, path, title: str):
    plt = _plt()
    fig = plt.figure(figsize=(11, 4.6))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    fl = _controllers(run_, name)
    if not fl:
        return None
    sp = fl[0].series["setpoint_position"]
    ax3.plot(sp[:, 0], sp[:, 1], sp[:, 2], "k--", lw=1.2, label="desired")
    ax2.plot(sp[:, 0], sp[:, 1], "k--", lw=1.2, label="desired")
    for fs in fl:
        p = fs.series["position"]
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=COLORS.get(fs.controller), label=fs.label)
        ax2.plot(p[:, 0], p[:, 1], color=COLORS.get(fs.controller), label=fs.label)
    zs = np.concatenate([sp[:, 2]] + [fs.series["position"][:, 2] for fs in fl])
    zmid = 0.5 * (float(np.nanmax(zs)) + float(np.nanmin(zs)))
    half = max(0.1, 0.5 * (float(np.nanmax(zs)) - float(np.nanmin(zs))) + 0.02)
    ax3.set_zlim(zmid - half, zmid + half)        # no exaggerated millimetres
    ax3.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="3D")
    scn = next(s for s in run_.scenarios if s.name == name)
    for dist in scn.disturbances:
        if isinstance(dist, sc.FanRegion):
            o, u = np.asarray(dist.fan.origin_m), dist.fan.unit_direction()
            ax2.annotate("", xy=(o[0] + 0.25 * u[0], o[1] + 0.25 * u[1]), xytext=(o[0], o[1]),
                         arrowprops=dict(arrowstyle="-|>", color="0.3", lw=1.5))
            # beside the arrow's foot, inside the axes (below it, the label was cut off)
            ax2.text(o[0] + 0.03, o[1] + 0.05, f"fan, {dist.fan.speed_mps:.2f} m/s",
                     fontsize=7, ha="left", va="center", color="0.3")
    ax2.set(xlabel="x [m]", ylabel="y [m]", title="top view")
    ax2.axis("equal")
    ax2.legend(loc="upper left", fontsize=6)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig_position(run_: PaperRun, name: str, path, title: str, error: bool = False):
    plt = _plt()
    fl = _controllers(run_, name)
    if not fl:
        return None
    fig, axes = plt.subplots(3, 1, figsize=(10, 6), sharex=True)
    t = fl[0].series["t"]
    for i, ax in enumerate(axes):
        if not error:
            ax.plot(t, fl[0].series["setpoint_position"][:, i], "k--", lw=1.3, label="desired")
        for fs in fl:
            p, s = fs.series["position"][:, i], fs.series["setpoint_position"][:, i]
            ax.plot(t, (s - p) if error else p, color=COLORS.get(fs.controller), label=fs.label)
        ax.set_ylabel(("$e_%s$" if error else "%s") % "xyz"[i] + " [m]")
    _legend_above(axes[0])
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def _legend_above(ax) -> None:
    """Seven controllers' legend in a row above the axes, where it covers no data."""
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.02, 1.0, 0.2), mode="expand", ncol=4,
              fontsize=7, frameon=False, borderaxespad=0.0)


def fig_attitude(run_: PaperRun, name: str, path, title: str):
    plt = _plt()
    fl = _controllers(run_, name)
    if not fl:
        return None
    fig, axes = plt.subplots(3, 1, figsize=(10, 6), sharex=True)
    t = fl[0].series["t"]
    names = ("$\\phi$ (roll)", "$\\theta$ (pitch)", "$\\psi$ (yaw)")
    for i, ax in enumerate(axes):
        ax.axhline(0.0, color="k", ls="--", lw=1.0, label="desired 0 (paper)")
        for fs in fl:
            ax.plot(t, np.degrees(fs.series["eta"][:, i]), color=COLORS.get(fs.controller),
                    label=fs.label)
        ax.set_ylabel(names[i] + " [deg]")
    _legend_above(axes[0])
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig_ground_effect(run_: PaperRun, path):
    plt = _plt()
    cols = [(n, t) for n, t in (("ground_effect_ideal", "ideal sensing"),
                                ("ground_effect", "lab sensing (100 Hz state, noise)"))
            if any(s.name == n for s in run_.scenarios)]
    if not cols:
        return None
    fig, axes = plt.subplots(3, len(cols), figsize=(11, 5.6), sharex=True, squeeze=False)
    for j, (name, ttl) in enumerate(cols):
        fl = [f for f in _controllers(run_, name)
              if f.controller in ("hgdo_0.01", "hgdo_0.04", "hgdo_0.08")]
        if not fl:
            continue
        t = fl[0].series["t"]
        for i in range(3):
            ax = axes[i, j]
            true = fl[0].series["d1_true"][:, i]
            ax.plot(t, true, "k", lw=1.4, label="true", zorder=5)
            for fs in fl:
                est = fs.series["dhat1"][:, i]
                if j > 0:   # noise swamps a 0.03 m/s^2 effect: show the 1 s running mean
                    width = min(100, len(est))      # ("same" is the longer of the two)
                    est = np.convolve(est, np.ones(width) / width, mode="same")
                ax.plot(t, est, color=COLORS[fs.controller], lw=0.8, alpha=0.9,
                        label=fs.label + (" (1 s mean)" if j > 0 else ""))
            lo, hi = float(np.min(true)), float(np.max(true))
            pad = max(0.05, 0.5 * (hi - lo))
            ax.set_ylim(lo - pad, hi + pad)
            ax.set_ylabel(f"$d_{{1{'xyz'[i]}}}$ [m/s$^2$]")
        axes[0, j].set_title(ttl)
        axes[0, j].legend(loc="upper right", ncol=2)
        axes[-1, j].set_xlabel("t [s]")
    fig.suptitle("Disturbance estimates at 0.1 m in ground effect: +0.32 % thrust = "
                 "0.031 m/s$^2$ on z (paper Fig. dis_estimation_gr)", fontsize=10)
    return _save(fig, path)


def fig_hover(run_: PaperRun, name: str, path, title: str):
    plt = _plt()
    fl = _controllers(run_, name)
    if not fl:
        return None
    fig, axes = plt.subplots(2, 3, figsize=(11, 5), sharex=True)
    t = fl[0].series["t"]
    for fs in fl:
        err = fs.series["setpoint_position"] - fs.series["position"]
        for i in range(3):
            axes[0, i].plot(t, err[:, i], color=COLORS.get(fs.controller), label=fs.label)
            axes[1, i].plot(t, np.degrees(fs.series["eta"][:, i]),
                            color=COLORS.get(fs.controller), label=fs.label)
    for i in range(3):
        axes[0, i].set_ylabel(f"$e_{'xyz'[i]}$ [m]")
        axes[1, i].set_ylabel(("$\\phi$", "$\\theta$", "$\\psi$")[i] + " [deg]")
        axes[1, i].set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper right", fontsize=6)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig_mismatch(run_: PaperRun, path):
    plt = _plt()
    a = run_.get("mismatch", "hgdo_0.01")
    if a is None or a.diverged or "d1_lumped" not in a.series:
        return None
    fig, axes = plt.subplots(2, 2, figsize=(11, 5.4))
    t = a.series["t"]
    for col, i in enumerate((0, 2)):
        ax = axes[0, col]
        ax.plot(t, a.series["d1_true"][:, i], "k", lw=1.2,
                label="external + drag (plant.d1_true)")
        ax.plot(t, a.series["d1_lumped"][:, i], color="0.55", lw=2.4,
                label="lumped in the controller's model")
        ax.plot(t, a.series["dhat1"][:, i], color="C0", lw=0.6, label="HGDO eps=0.01 estimate")
        ax.set(xlabel="t [s]", ylabel=f"$d_{{1{'xyz'[i]}}}$ [m/s$^2$]",
               title=f"what the observer absorbs, {'xyz'[i]}")
        ax.legend(loc="lower right", fontsize=6)
    for col, (scn, ttl) in enumerate((("sinusoid", "paper vehicle (model = plant)"),
                                      ("mismatch", "Crazyflie constants, 30 ms lag, drag"))):
        ax = axes[1, col]
        for k in ("hgdo_0.01", "hgdo_0.08", "smc"):
            fs = run_.get(scn, k)
            if fs is None or fs.diverged:
                continue
            err = np.linalg.norm(fs.series["setpoint_position"] - fs.series["position"], axis=1)
            ax.semilogy(fs.series["t"], np.maximum(err, 1e-5), color=COLORS[k], label=fs.label)
        ax.set(xlabel="t [s]", ylabel="|x_d - x| [m]", title=f"tracking error: {ttl}")
        ax.legend(loc="lower right", fontsize=6)
    fig.suptitle("Plant mismatch: the paper's controller (m = 28 g, J = diag(1.4, 1.4, 2.17)e-5, "
                 "no lag) on the Crazyflie plant", fontsize=10)
    return _save(fig, path)


def fig_realistic(run_: PaperRun, path):
    plt = _plt()
    fl = _controllers(run_, "realistic")
    if not fl:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.4))
    for fs in fl:
        err = np.linalg.norm(fs.series["setpoint_position"] - fs.series["position"], axis=1)
        axes[0].semilogy(fs.series["t"], np.maximum(err, 1e-5), color=COLORS.get(fs.controller),
                         label=fs.label)
    axes[0].set(xlabel="t [s]", ylabel="|x_d - x| [m]", title="tracking error")
    axes[0].legend(loc="lower right", fontsize=6, ncol=2)
    a = next((f for f in fl if f.controller == "hgdo_0.04"), fl[0])
    axes[1].plot(a.series["t"], a.series["d1_true"][:, 0], "k", lw=1.2, label="true",
                 zorder=5)
    axes[1].plot(a.series["t"], a.series["dhat1"][:, 0], color="C1", lw=0.6,
                 label=f"{a.label} estimate")
    axes[1].set(xlabel="t [s]", ylabel="$d_{1x}$ [m/s$^2$]", title="estimate (x)")
    axes[1].legend(loc="upper right", fontsize=6)
    fig.suptitle("Realistic Crazyflie: crazyflie preset and plant (30 ms motor lag, drag), "
                 "100 Hz state, sensor noise", fontsize=10)
    return _save(fig, path)


FIGURES = (
    ("fig_sinusoid_estimates.png", lambda r, p: fig_estimates(
        r, "sinusoid", p, "Sinusoidal disturbance and its estimate (paper Fig. SimSin), start "
        "on the trajectory")),
    ("fig_dryden_estimates.png", lambda r, p: fig_estimates(
        r, "dryden", p, "Dryden turbulence: drag disturbance and its estimate (paper Fig. "
        "SimDryden)")),
    ("fig_noise_estimates.png", fig_noise),
    ("fig_trajectory_3d.png", lambda r, p: fig_trajectory(
        r, "sinusoid_rest", p, "Trajectory, from rest at the origin, sinusoidal disturbance "
        "(paper Fig. 3D_trajectory_sim)")),
    ("fig_position_tracking.png", lambda r, p: fig_position(
        r, "sinusoid_rest", p, "Position tracking from rest, sinusoidal disturbance "
        "(paper Fig. position_tracking_sim)")),
    ("fig_tracking_error.png", lambda r, p: fig_position(
        r, "lemniscate_fan", p, "Position tracking error, lemniscate past a fan, lab sensing "
        "(paper Fig. error_position_im)", error=True)),
    ("fig_attitude_tracking.png", lambda r, p: fig_attitude(
        r, "lemniscate_fan", p, "Attitude, lemniscate past a fan, lab sensing "
        "(paper Fig. Euler_angles_tracking)")),
    ("fig_lab_trajectories.png", lambda r, p: fig_trajectory(
        r, "lemniscate_fan", p, "Lemniscate past a fan (jet along +y from (0.5, -0.5)), lab "
        "sensing (paper Fig. 3D_trajectory_im)")),
    ("fig_ground_effect.png", fig_ground_effect),
    ("fig_hover_fan.png", lambda r, p: fig_hover(
        r, "hover_fan", p, "Take-off and hover next to a fan, lab sensing (paper Figs. "
        "error_position_ho, Euler_angles_hold)")),
    ("fig_hover_fan_moment.png", lambda r, p: fig_hover(
        r, "hover_fan_moment", p, "Hover next to the fan with the drag 2 mm above the centre "
        "of mass (a roll moment)")),
    ("fig_mismatch.png", fig_mismatch),
    ("fig_realistic.png", fig_realistic),
)


def figures(run_: PaperRun, out_dir: pathlib.Path) -> List[pathlib.Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for fname, fn in FIGURES:
        try:
            p = fn(run_, out_dir / fname)
        except StopIteration:  # a scenario it needs was not flown
            p = None
        if p is not None:
            paths.append(pathlib.Path(p))
    return paths
