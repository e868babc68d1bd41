"""The simulated Crazyflie (``hgdo-sitl``), which unmodified cflib can connect to.

A UDP server on ``udp://HOST:PORT`` (one CRTP packet per datagram, as cflib's UDP driver
sends them: header byte + up to 30 data bytes, no checksum) that answers as the Crazyflie
firmware 2026.08 does on the ports cflib uses, and behind it runs *our controller through the
firmware adapter* (``controllerOutOfTree`` in ``hgdo._hgdo_fw_cffi``) at 1 kHz against the
reference plant (``hgdo.plant.Plant``, RK4) in real time.

What is simulated, each read from the firmware's sources and written here anew (the firmware is
GPL-3.0; nothing of it is copied):

* link service (port 15): echo, source ("Bitcraze Crazyflie"), sink; the 0xFF null packet is
  answered (cflib's UDP scan);
* platform service (port 13): protocol version 12, firmware version, device type name, the
  deprecated arming request;
* parameters (port 2, TOC v2): TOC info and items, read, write (the firmware's echo), set by
  name, extended types, persistent store/get state/clear, default values. The ``hgdo`` group is
  the adapter's real table, read and written at the addresses the host build exposes, with the
  adapter's own write callback; a few stock groups (``stabilizer``, ``commander``,
  ``hlCommander``, ``kalman``, ``supervisor``, ``pm``, ``powerDist``, ``crtpsrv``) carry the
  firmware's names, types and flags;
* logging (port 5, TOC v2): create/append block v2, start (v1 and v2 period), stop, delete,
  reset, at most 16 blocks, 128 variables, 26 bytes per block; data packets with the 24-bit
  millisecond timestamp; the ``hgdo`` log group plus ``stateEstimate``, ``ctrltarget``,
  ``stabilizer``, ``acc``, ``gyro``, ``motor``, ``pm``, ``sys``, ``supervisor``, ``kalman``
  (variances only), ``crtp``;
* memory (port 4): one trajectory memory (type 0x12, 4096 bytes), read and write;
* high-level commander (port 8): see ``hgdo.crtp_planner``;
* generic commander (port 7) setpoints: stop, velocity world, z distance, hover, full state
  (position, velocity, acceleration, compressed quaternion, rates), position, manual, their legacy forms, and the notify-setpoint-stop meta command; the legacy RPYT
  setpoint (port 3, what cflib's ``close_link`` sends); setpoint priorities (streamed setpoints
  stop the high-level commander until notify-setpoint-stop);
* supervisor (port 9): the firmware's state machine (pre-flight checks, arming, ready to fly,
  flying, landed, reset, level-out warning, free fall, locked, crashed) with the commander
  watchdog (level out after 0.5 s without setpoints, motors off after 2 s), the
  emergency-stop watchdog (1 s), the tumble check, auto-arming unless ``--require-arming``,
  arming requests, crash recovery, emergency stop and the state bitfield.

The stabilizer loop is the firmware's order: state estimate, high-level commander at 100 Hz,
commander, supervisor at 25 Hz, supervisor override, controller, motors (only in the states
that allow them). The state estimate is the plant's state, sampled at ``--state-rate`` Hz with
``--noise`` (the gyro fresh every tick), as ``hgdo.sim.fly`` gives it. The plant stands on a
ground plane at z = 0 (inelastic contact, no sliding).

Malformed packets (empty, longer than 31 bytes, too short for their command, unknown ports)
are dropped or answered as the firmware would; where the firmware would read stale bytes of its
packet buffer or assert, the SITL drops the packet instead and counts it. Nothing a client
sends can stop the server.

Deliberate differences from the firmware, besides those drops: high-level commands with
non-finite or float32-denormal arguments, a non-positive duration or a plan longer than 1e6 s
answer EINVAL (the firmware would plan with them); an exception in our high-level handler
answers EIO and is printed; compressed trajectories and spirals answer ENOEXEC; the CPPM and
altitude-hold setpoints are not decoded and act as the stop setpoint (every unknown type
does, as in the firmware); log variables given by memory address read 0; a memory-info
request for an unknown memory gets a short answer (the firmware asserts); the TOC CRCs are
our own; there is one memory (the trajectory memory), no console output, a constant 4.0 V
battery, ``crtp.rxRate``/``txRate`` read 0, and the Kalman variances only decay after
``kalman.resetEstimation``. Any controller other than the out-of-tree one (``stabilizer.
controller`` 1..5) is not simulated: the motors stay off while it is selected. The link is
always "connected" once a client has sent a packet (the newest client address gets the
answers); localhost UDP neither loses nor delays packets unless ``--fault-link-drop-after``
(or ``--fault-downlink-drop-after``) says so.

Modules by CRTP service: ``constants``, ``supervisor`` (port 9's state machine), ``vehicle``
(what is behind the radio), ``param_log`` (ports 2 and 5: parameter and log TOCs),
``commander`` (ports 3, 4, 7, 8, 9: memory, high-level and generic commander), ``server``
(the UDP server, link and platform ports, the real-time loop); the command line is
``hgdo.cli.sitl``. May import ``hgdo.controller``, ``hgdo.simulation`` and the rest of
``hgdo.crazyflie``. Run ``python -m hgdo.sitl --help``. In tests, ``Sitl(...).start()`` runs
it in a thread.
"""
from .constants import *  # noqa: F401,F403
from .commander import decompress_quaternion  # noqa: F401
from .server import Sitl  # noqa: F401
from .supervisor import Supervisor  # noqa: F401
from .vehicle import Vehicle  # noqa: F401
