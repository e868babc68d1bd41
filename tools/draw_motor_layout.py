"""Draw docs/figures/motor_layout.png: the X airframe's motor positions and spin directions
from hgdo.controller.geometry (the constants the tests check against the C mixer)."""
import pathlib
import sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch  # noqa: E402

from hgdo import Params  # noqa: E402
from hgdo.controller.geometry import (MOTOR_NAMES, REACTION_YAW_SIGN,  # noqa: E402
                                      motor_positions_m)


def main(out: pathlib.Path) -> None:
    params = Params.preset("crazyflie")
    pos = motor_positions_m(params.arm_length_m) * 1000.0          # mm
    fig, ax = plt.subplots(figsize=(5.2, 5.2))
    # plot with x (forward) up and y (left) to the left: the view from above
    for (x, y, _), name, sign in zip(pos, MOTOR_NAMES, REACTION_YAW_SIGN):
        u, v = -y, x
        ax.plot([0, u], [0, v], color="0.6", lw=3, zorder=1)
        ax.add_patch(plt.Circle((u, v), 11, fill=False, lw=1.5, color="k"))
        ccw = sign < 0          # reaction -z: the rotor turns counter-clockwise from above
        arc = FancyArrowPatch((u + 14, v), (u, v + 14 if ccw else v - 14),
                              connectionstyle=f"arc3,rad={0.6 if ccw else -0.6}",
                              arrowstyle="-|>", mutation_scale=12,
                              color="tab:blue" if ccw else "tab:red")
        ax.add_patch(arc)
        ax.text(u, v, name, ha="center", va="center", fontsize=10, weight="bold")
        ax.text(u, v - 24 if v < 0 else v + 20,
                f"({x:+.1f}, {y:+.1f}) mm\n{'CCW' if ccw else 'CW'}, torque {'-z' if ccw else '+z'}",
                ha="center", va="center", fontsize=8)
    ax.annotate("", xy=(0, 22), xytext=(0, 0), arrowprops=dict(arrowstyle="->", lw=1.5))
    ax.text(2, 24, "x (forward)", fontsize=8)
    ax.annotate("", xy=(-22, 0), xytext=(0, 0), arrowprops=dict(arrowstyle="->", lw=1.5))
    ax.text(-36, 3, "y (left)", fontsize=8)
    ax.set_xlim(-62, 62)
    ax.set_ylim(-62, 62)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"Crazyflie X seen from above, z up (arm {params.arm_length_m * 1000:.0f} mm)\n"
                 "M1..M4 clockwise; motor[i] x motor_thrust_max_n = force [N]", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "docs/figures/motor_layout.png"))
