"""CRTP ports and the firmware's stabilizer, commander and supervisor constants (firmware
2026.08), as the simulated Crazyflie uses them."""
from __future__ import annotations

# ---- CRTP ------------------------------------------------------------------------------------
PORT_CONSOLE, PORT_PARAM, PORT_SETPOINT, PORT_MEM, PORT_LOG = 0, 2, 3, 4, 5
PORT_LOCALIZATION, PORT_SETPOINT_GENERIC, PORT_SETPOINT_HL, PORT_SUPERVISOR = 6, 7, 8, 9
PORT_PLATFORM, PORT_LINK = 13, 15
CRTP_MAX_DATA = 30
CRTP_PROTOCOL_VERSION = 12
FIRMWARE_VERSION = "2026.08"
DEVICE_TYPE_NAME = "CF21 SITL"
PARAM_NOT_FOUND = 2

# ---- stabilizer, commander, supervisor constants (firmware 2026.08) -----------------------
CONTROLLER_OOT = 6
CONTROLLER_COUNT = 7
CONTROLLER_NAMES = {0: "auto", 1: "PID", 2: "Mellinger", 3: "INDI", 4: "Brescianini", 5: "Lee",
                    6: "out-of-tree (hgdo)"}
PRIORITY_DISABLE, PRIORITY_HIGHLEVEL, PRIORITY_CRTP = 0, 1, 2
WDT_STABILIZE_MS, WDT_SHUTDOWN_MS = 500, 2000
EMERGENCY_STOP_WATCHDOG_MS = 1000
IS_FLYING_HYSTERESIS_MS = 2000
TUMBLE_TILT_ACCZ, TUMBLE_TILT_MS = 0.5, 1000
TUMBLE_UPSIDE_DOWN_ACCZ, TUMBLE_UPSIDE_DOWN_MS = -0.2, 100
RPYT_MIN_THRUST, RPYT_MAX_THRUST = 1000, 60000

(S_NOT_INITIALIZED, S_PREFLIGHT_NOT_PASSED, S_PREFLIGHT_PASSED, S_ARMING, S_READY, S_FLYING,
 S_LANDED, S_RESET, S_WARNING_LEVEL_OUT, S_FREE_FALL, S_LOCKED, S_CRASHED) = range(12)
STATE_NAMES = ["Not initialized", "Pre-flight checks not passed", "Pre-flight checks passed",
               "Arming", "Ready to fly", "Flying", "Landed", "Reset", "Warning, level out",
               "Exception, free fall", "Locked", "Crashed"]

GRAVITY = 9.81
OVERRUN_REPORT_MS = 20       # a loop this far behind real time is reported as it happens


def crtp_header(port: int, channel: int) -> int:
    return ((port & 0x0F) << 4) | (channel & 0x03)
