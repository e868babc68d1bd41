"""What every part of hgdo-fly shares: exit codes, the log blocks, room limits."""
from __future__ import annotations

from typing import Tuple





PROG = "hgdo-fly"
EXIT_OK, EXIT_FLIGHT_ERROR, EXIT_NOT_FLOWN, EXIT_LINK_LOST, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

# Log blocks (at most 26 bytes each): position + setpoint, velocity + attitude, estimates,
# applied thrust and torque with status, cycle counts. Block 0 paces the CSV rows.
LOG_BLOCKS: Tuple[Tuple[str, Tuple[str, ...]], ...] = (
    # position and setpoint in one block: the error is taken from one instant
    ("position", ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z",
                  "ctrltarget.x", "ctrltarget.y", "ctrltarget.z")),
    ("velocity", ("stateEstimate.vx", "stateEstimate.vy", "stateEstimate.vz",
                  "stateEstimate.roll", "stateEstimate.pitch", "stateEstimate.yaw")),
    ("estimates", ("hgdo.d1x", "hgdo.d1y", "hgdo.d1z", "hgdo.d2x", "hgdo.d2y", "hgdo.d2z")),
    ("applied", ("hgdo.thrust", "hgdo.tqx", "hgdo.tqy", "hgdo.tqz", "hgdo.status",
                 "hgdo.spKind", "hgdo.flags", "supervisor.info", "pm.vbat")),
    ("cycles", ("hgdo.cyc", "hgdo.cycMax", "hgdo.cycMean", "hgdo.nBadIn", "hgdo.nRejPar",
                "hgdo.nUnsup")),
)
LOG_PERIOD_MS = 10
# defaults that suit a room; --max-height/--max-speed/--max-size raise them explicitly
ROOM_LIMITS = {"height": 1.5, "speed": 1.5, "size": 1.0}


def say(message: str) -> None:
    print(f"{PROG}: {message}", flush=True)
