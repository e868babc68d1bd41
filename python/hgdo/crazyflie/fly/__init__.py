"""hgdo-fly: fly the hgdo controller on a Crazyflie (or on ``hgdo-sitl``) and log it.

``hgdo-fly [options]`` connects (with a timeout), checks that the firmware carries the hgdo
controller, writes the parameters asked for (a preset, a YAML/JSON file, ``--set``) and reads
each back, selects the controller (``stabilizer.controller = 6``), starts logging at 100 Hz,
arms, takes off, flies a scenario, lands, and then prints the same RMS table and writes the
same figure as ``hgdo-sim``, from the logs:

* ``lemniscate`` (default): the paper's figure of eight ``x = A sin(phi)``,
  ``y = A sin(2 phi)`` (``--size`` A, 0.5 m) around the take-off point; the phase rate ramps
  smoothly from rest to 2 pi / ``--period`` and back (``--ramp`` seconds each way), so the
  vehicle starts and ends at rest;
* ``hover``: take off and hold the take-off point for ``--duration`` seconds.

``--commander stream`` (default) streams every phase from the PC at 100 Hz as full-state
setpoints (position, velocity, acceleration, yaw-only quaternion); ``--commander onboard``
uploads the eight to the high-level commander as piecewise 7th-degree polynomials
(C3-continuous Hermite pieces) and lets the Crazyflie fly it.

``hgdo-fly params {list,get,set,store,clear,state}`` reads and writes the ``hgdo`` parameters,
and stores them persistently in the Crazyflie's EEPROM (they are ``PARAM_PERSISTENT``).

Safety: every wait has a timeout; height, size and speed are bounded by room limits unless
raised explicitly. Parameter writes are checked as a whole (table, types, the adapter's check
on the host) before the first. Ctrl-C (or SIGTERM) lands; a second Ctrl-C stops the motors. An
abort or any exception lands; the motors are cut only when the landing itself fails (it stops
descending), and the reason is said. A lost link (the logs go silent for ``--link-timeout``)
lands blind, then stops streaming without a stop setpoint or cflib's zero RPYT. On the
vehicle, a link lost in flight is stopped by the commander watchdog (streamed flights) or the
emergency-stop watchdog, fed only on onboard flights (the firmware never disarms it, so the
vehicle locks afterwards). Exit codes: 0 flown, 1 flight error (landed or stopped), 2 not
flown (connection, firmware, parameters, pre-flight), 3 link lost, 130 interrupted.

Everything cflib-specific is in ``hgdo.crazyflie.link``. Modules: ``common`` (exit codes, log
blocks, room limits), ``trajectory`` (the lemniscate), ``param_file`` (parameter files and
writes), ``logs`` (recorder, report), ``flyer`` (the flight), ``command`` (the command line;
``hgdo-fly`` is ``hgdo.cli.fly``). May import ``hgdo.controller``, ``hgdo.simulation``,
the rest of ``hgdo.crazyflie`` and ``hgdo.cli.common``.
"""
from .command import (build_fly_parser, build_params_parser, fly_main, main,  # noqa: F401
                      params_main)
from .common import *  # noqa: F401,F403
from .flyer import Flyer, FlightAbort, LandingFailed  # noqa: F401
from .logs import Recorder, flight_from_rows, log_summary, report  # noqa: F401
from .param_file import (check_writes, collect_writes, host_check,  # noqa: F401
                         load_param_file, parse_set)
from .trajectory import Lemniscate  # noqa: F401
